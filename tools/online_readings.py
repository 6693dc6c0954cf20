"""Issue 23's candidates measured: PALM with an online latent estimate (``learners.palm.online``) against
the same PALM without it, on the same OOD (or train) humans, same scene seeds.

For every PALM run of a results directory (``reproduce``'s layout) both policies play ``--episodes``
consecutive episodes with every member of the split (what the online policy learned carried from one
to the next). Per episode k: the normalized mean return of each policy against the split's zero and
expert references, and the paired difference online - plain with its 95 % t interval over seeds
(``experiments.intervals``). Episode 0 is "the first episode, adapting as it goes"; episode
1 is "the next episode after one episode of the person".

Methods (``--method``): ``offset`` (candidate 1; ``--relative`` subtracts the train humans' mean offset
after the same number of steps), ``pooled`` (the window's latent pooled over the steps with the
person, ``--blend``), ``posterior`` (candidate 2: a filter over the train members' latents; the
likelihood's width is the decoder's error on train humans, times ``--temperature``). What a method
needs of the train humans (the bias, the members' latents, the decoder's error) is measured on one
episode with each train member, never on the humans it is read on.

Run: ``python tools/online_readings.py RESULTS --spec itch-d1 --out F.json [--split test] [--method M]``.
"""

from __future__ import annotations

import os
import sys

import numpy as np



def episode_returns(population, policy, split: str, episodes: int, seed: int = 0) -> np.ndarray:
    """[episodes, members] returns of ``policy`` playing ``episodes`` consecutive episodes with each member."""
    from learners.rollout import play_scenes

    members = population.members(split)
    policy.interactions = episodes
    totals = np.zeros((episodes, len(members)))

    def add(step, part: slice) -> None:
        totals[step.interaction, part] += step.reward

    play_scenes(population, members, policy, np.arange(len(members)), seed=seed, on_step=add)
    return totals


def train_member_latents(population, model) -> tuple["torch.Tensor", float]:
    """The train members' mean latents [K, k] (one episode each, steps 5 on) and the decoder's error
    std per action entry on them (PALM acting as it would)."""
    import torch

    from learners.palm.online import OnlineLatentPolicy

    members = population.members("train")
    sums = torch.zeros(len(members), model.net_config.latent_dim)
    counts = torch.zeros(len(members))
    errors = []

    class Recording(OnlineLatentPolicy):
        def learn(self) -> None:
            mu, action = self._last_mu, self.history.actions[:, self.history.size - 1]
            with torch.no_grad():
                errors.append((self.model.decoder(mu) - action).pow(2).mean().item())
            if self.history.size > 4:
                rows = torch.as_tensor(self.keys(mu.shape[0]))
                sums.index_add_(0, rows, mu)
                counts.index_add_(0, rows, torch.ones(len(rows)))

    episode_returns(population, Recording(model), "train", 1)
    return sums / counts.clamp(min=1.0)[:, None], float(np.sqrt(np.mean(errors)))


def make_online(method: str, args, population, model) -> tuple["object", dict]:
    """The online policy of ``method`` on ``model`` and its settings (as stored with the readings)."""
    from assistive_marl.randomness import derive_seed
    from learners.palm.online import LatentOffsetPolicy, MemberPosteriorPolicy, PooledLatentPolicy, train_offsets

    if method == "offset":
        settings = {"prior_weight": args.prior_weight, "lr": args.lr, "steps": args.steps, "max_norm": args.max_norm}
        # on its own rollout seed, as PALM's adapt_online measures it (readings before 17b2ae9 used seed 0, the
        # scenes a --split train reading then plays: each train person was 1/36 or 1/96 of the bias read on them)
        bias = train_offsets(population, model, settings, seed=derive_seed(0, "online-bias")) if args.relative else None
        return LatentOffsetPolicy(model, bias=bias, **settings), {**settings, "relative": args.relative}
    if method == "pooled":
        return PooledLatentPolicy(model, blend=args.blend), {"blend": args.blend}
    anchors, noise = train_member_latents(population, model)
    return (MemberPosteriorPolicy(model, anchors, noise=noise, temperature=args.temperature, recentre=args.recentre),
            {"temperature": args.temperature, "noise": noise, "members": len(anchors), "recentre": args.recentre})


def posterior_accuracy(population, policy) -> dict[str, float]:
    """The member posterior on the train members themselves after one episode: how often its largest
    weight is the member's own, and the mean weight it gives the member's own (a check of whether the
    decoder's likelihood of a person's actions tells the train members apart at all)."""
    from learners.rollout import play_scenes

    members = population.members("train")
    own = np.zeros(len(members))
    top = np.zeros(len(members), dtype=bool)

    def keep(step, part: slice) -> None:
        if step.truncated.all():
            weights = policy.weights().numpy()
            rows = np.arange(part.start, part.stop)
            own[rows], top[rows] = weights[np.arange(len(rows)), rows], weights.argmax(1) == rows

    play_scenes(population, members, policy, np.arange(len(members)), seed=0, on_step=keep)
    return {"top_is_own": float(top.mean()), "own_weight": float(own.mean()), "chance": 1.0 / len(members)}


def main(argv: list[str] | None = None) -> int:
    from readings_common import measure_palm_runs, reading_parser, results_population, start

    start()
    from experiments.intervals import normalized_mean_return_score
    from readings_common import over_runs, paired_over_runs
    from experiments.pipeline import learner_runs, reference_returns
    from learners.api import read_run_info

    parser = reading_parser(__doc__, episodes=2, episodes_help="consecutive episodes with each member")
    parser.add_argument("--method", default="offset", choices=("offset", "pooled", "posterior"))
    parser.add_argument("--prior-weight", type=float, default=1.0, help="offset: weight of |delta|^2")
    parser.add_argument("--lr", type=float, default=0.1, help="offset: step size")
    parser.add_argument("--steps", type=int, default=3, help="offset: gradient steps after every env step")
    parser.add_argument("--max-norm", type=float, default=None, help="offset: cap on its norm")
    parser.add_argument("--relative", action="store_true", help="offset: minus the train humans' mean offset")
    parser.add_argument("--blend", type=float, default=1.0, help="pooled: weight of the pooled latent")
    parser.add_argument("--temperature", type=float, default=1.0, help="posterior: > 1 flattens it")
    parser.add_argument("--recentre", action="store_true", help="posterior: move the person's mean latent onto the member's")
    parser.add_argument("--diagnose", action="store_true",
                        help="posterior: only check it on the train members themselves (prints, writes nothing)")
    args = parser.parse_args(argv)
    if args.diagnose:
        population = results_population(args.results, args.spec)
        for run_dir in learner_runs(args.results, args.spec, "palm"):
            learner, _ = read_run_info(run_dir)
            model = type(learner).load(run_dir).model
            online, settings = make_online("posterior", args, population, model)
            sys.stdout.write(f"{os.path.basename(run_dir)} {settings} {posterior_accuracy(population, online)}\n")
        return 0
    population = results_population(args.results, args.spec)
    refs = reference_returns(args.results, args.spec, args.split)
    def measure(run_dir: str) -> dict:
        learner, _ = read_run_info(run_dir)
        plain = type(learner).load(run_dir)
        online, settings = make_online(args.method, args, population, plain.model)
        return {"plain": episode_returns(population, plain, args.split, args.episodes).tolist(),
                "online": episode_returns(population, online, args.split, args.episodes).tolist(),
                "method": args.method, "settings": settings, "split": args.split}

    found = measure_palm_runs(args.results, args.spec, args.out, measure,
                              reading={"split": args.split, "episodes": args.episodes, "method": args.method})
    first = next(iter(found.values()))
    sys.stdout.write(f"{args.spec} {args.split}, {len(found)} runs, {first.get('method', 'offset')} {first['settings']}\n")
    sys.stdout.write("| episode | plain | online | online - plain [95 % CI] |\n|---|---|---|---|\n")
    for k in range(args.episodes):
        runs = [{"plain": np.array(r["plain"][k]), "online": np.array(r["online"][k]), **refs} for r in found.values()]
        plain_nmr = over_runs(runs, lambda run: normalized_mean_return_score(run, "plain"))
        online_nmr = over_runs(runs, lambda run: normalized_mean_return_score(run, "online"))
        diff = paired_over_runs(runs, lambda run: normalized_mean_return_score(run, "online"),
                                 lambda run: normalized_mean_return_score(run, "plain"))
        sys.stdout.write(f"| {k} | {plain_nmr[0]:.3f} | {online_nmr[0]:.3f} | {diff[0]:+.3f} [{diff[1]:+.3f}, {diff[2]:+.3f}] |\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
