"""Issue 23's curves: a robot's help as a function of the steps it has seen of a new person, for PALM
without adaptation, PALM adapting within the episode (``adapt_online="offset"``) and PALM's
Algorithm 2 in its loop form (one plain gradient step on L_pred after each episode, on every episode
so far, at the rate chosen on train humans; ``adapt_schedule="per-episode"``).

For every PALM run of a results directory (``reproduce``'s layout) and every member of the split,
each method plays ``--episodes`` (default 26) consecutive episodes with the member, one member at a
time, on the same scene seeds; what a method learned of the person carries from one episode to the
next. Episode k is played after k x 100 steps with the person, so episode 1 reads "after one
episode" (issue 23's target 1) and episode 25 "after the paper's 25 episodes" (target 2). Printed:
per episode, each method's normalized mean return and the paired difference from no adaptation with
its 95 % t interval over seeds; written: the JSON of every return (it resumes) and, with
``--figure``, the curves (normalized mean return against steps seen, with the intervals) and the
first episode's return up to each step, adapting minus not.

Every member plays scene key 0 of the same evaluation seed, so the scenes' small start noise (up to
1 cm, 0.02 rad) is shared across members; each run's score averages over them.
The curves of docs/online-adaptation.md were measured at commit fe30a5c, whose Algorithm 2 loop
seeded its steps' latent samples with the learner's seed itself (now, as the library does, with
``derive_seed(seed, "adaptation-steps")``).

Run: ``python tools/online_curves.py RESULTS --spec itch-d1 --out F.json [--figure F.png] [--split test]``.
"""

from __future__ import annotations

import dataclasses
import sys

import numpy as np


METHODS = ("plain", "online", "algorithm2")  #: no adaptation, within the episode, Algorithm 2's loop


class Algorithm2Loop:
    """Algorithm 2's loop for one scene: the policy as adapted so far plays an episode; at the start of
    the next, one step on L_pred over every window and human action seen of the person."""

    def __init__(self, policy, config, lr: float, episodes: int) -> None:
        from assistive_marl.randomness import derive_seed
        from learners.palm.adaptation import adapter_for

        self.base, self.config, self.lr, self.interactions = policy, config, lr, episodes
        steps_seed = derive_seed(config.seed, "adaptation-steps")  # as the library's adaptation seeds its steps
        self.make = lambda: adapter_for(policy, config, lr, steps_seed)
        self.adapter, self.current, self.windows, self.actions = self.make(), policy, [], []
        self.env = None

    def attach(self, env) -> None:
        self.env = env
        self.current.attach(env)

    def start_episode(self, new_human: np.ndarray) -> None:
        import torch
        from tensordict import TensorDict

        if np.asarray(new_human).shape != (1,):
            raise ValueError("Algorithm2Loop: plays one scene (one person) at a time")
        if new_human[0]:
            self.adapter, self.windows, self.actions = self.make(), [], []
        elif self.windows:
            self.adapter.step(TensorDict({"history": torch.cat(self.windows), "human_action": torch.cat(self.actions)},
                                         batch_size=[len(self.windows)]))
        self.current = self.adapter.snapshot()
        if self.env is not None:
            self.current.attach(self.env)
        self.current.start_episode(new_human)

    def reset(self, num_envs: int) -> None:
        self.current.reset(num_envs)

    def act(self, observation: np.ndarray) -> np.ndarray:
        action = self.current.act(observation)
        self.windows.append(self.current.inputs[0].clone())
        return action

    def observe(self, human_action: np.ndarray, robot_action: np.ndarray) -> None:
        import torch

        self.current.observe(human_action, robot_action)
        self.actions.append(torch.as_tensor(human_action, dtype=torch.float32))


def per_member_rewards(population, members, make_policy, episodes: int, seed: int) -> np.ndarray:
    """[members, episodes, T] rewards of a fresh ``make_policy()`` playing ``episodes`` consecutive
    episodes with each member, one member at a time (scene key 0, evaluation seed ``seed``)."""
    from learners.rollout import play_scenes

    out = []
    for member in members:
        policy = make_policy()
        policy.interactions = episodes
        rewards: dict[tuple[int, int], float] = {}

        def keep(step, part: slice) -> None:
            rewards[(step.interaction, step.t)] = float(step.reward[0])

        play_scenes(population, [member], policy, np.zeros(1, dtype=np.int64), seed=seed, on_step=keep)
        steps = 1 + max(t for _, t in rewards)
        out.append([[rewards[(k, t)] for t in range(steps)] for k in range(episodes)])
    return np.array(out)


def measure_run(run_dir: str, population, split: str, episodes: int) -> dict:
    """Every method's rewards with every member of ``split`` for one PALM run, and what was chosen."""
    from learners.api import read_run_info
    from learners.palm.adaptation import select_adaptation
    from learners.palm.online import make_online_policy

    learner, _ = read_run_info(run_dir)
    plain = type(learner).load(run_dir)
    config = dataclasses.replace(learner.config, adapt_online="offset", online_episodes=episodes,
                                 adapt_schedule="per-episode", adapt_optimizer="sgd", adapt_parameters="encoder")
    chosen = select_adaptation(plain, population, config)  # Algorithm 2's rate, chosen on train humans only
    online = make_online_policy(plain, population, config)  # its bias measured on train humans
    members = population.members(split)
    seed = config.seed
    makers = {"plain": lambda: type(learner).load(run_dir),
              "online": online.fresh,
              "algorithm2": lambda: Algorithm2Loop(plain, config, chosen["lr"], episodes)}
    rewards = {name: per_member_rewards(population, members, makers[name], episodes, seed).tolist() for name in METHODS}
    return {"rewards": rewards, "algorithm2": chosen, "online": online.settings, "split": split}


def summarize(found: dict, refs: dict, episodes: int) -> list[dict]:
    """Per episode k: each method's normalized mean return [95 % CI] and its paired difference from plain."""
    from experiments.intervals import normalized_mean_return_score
    from readings_common import over_runs, paired_over_runs

    rows = []
    for k in range(episodes):
        runs = [{name: np.array(r["rewards"][name])[:, k].sum(-1) for name in METHODS} | refs for r in found.values()]
        row = {"episode": k, "steps_seen": 100 * k}
        for name in METHODS:
            row[name] = over_runs(runs, lambda run, name=name: normalized_mean_return_score(run, name))
            if name != "plain":
                row[f"{name}-plain"] = paired_over_runs(runs, lambda run, name=name: normalized_mean_return_score(run, name),
                                                         lambda run: normalized_mean_return_score(run, "plain"))
        rows.append(row)
    return rows


def plot(rows: list[dict], found: dict, path: str, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (curves, first) = plt.subplots(1, 2, figsize=(11, 4))
    labels = {"plain": "PALM, no adaptation", "online": "adapting within the episode (offset)",
              "algorithm2": "Algorithm 2, a step after each episode"}
    x = [r["steps_seen"] for r in rows]
    for name in METHODS:
        curves.plot(x, [r[name][0] for r in rows], label=labels[name])
        curves.fill_between(x, [r[name][1] for r in rows], [r[name][2] for r in rows], alpha=0.2)
    curves.set_xlabel("steps seen of the person before the episode")
    curves.set_ylabel("normalized mean return of the episode")
    curves.set_title(title)
    curves.legend(fontsize=8)
    for name in ("online", "algorithm2"):  # summed to each step: single steps' rewards are spiky (a scratch or not)
        gap = np.concatenate([np.array(r["rewards"][name])[:, 0] - np.array(r["rewards"]["plain"])[:, 0] for r in found.values()])
        first.plot(np.arange(1, gap.shape[1] + 1), gap.cumsum(1).mean(0), label=labels[name])
    first.axhline(0.0, color="grey", lw=0.8)
    first.set_xlabel("steps of the first episode with the person")
    first.set_ylabel("return so far, minus no adaptation's")
    first.set_title("within the first episode (mean over runs and people)")
    first.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv: list[str] | None = None) -> int:
    from readings_common import measure_palm_runs, reading_parser, results_population, start

    start()
    from experiments.pipeline import reference_returns

    parser = reading_parser(__doc__, episodes=26, episodes_help="consecutive episodes with each member (26: one after the paper's 25)")
    parser.add_argument("--figure", default=None, help="also draw the curves here (.png)")
    args = parser.parse_args(argv)
    population = results_population(args.results, args.spec)
    found = measure_palm_runs(args.results, args.spec, args.out,
                              lambda run_dir: measure_run(run_dir, population, args.split, args.episodes),
                              reading={"split": args.split, "episodes": args.episodes})
    rows = summarize(found, reference_returns(args.results, args.spec, args.split), args.episodes)
    sys.stdout.write(f"{args.spec} {args.split}, {len(found)} runs; normalized mean return [95 % CI], and minus no adaptation\n")
    sys.stdout.write("| episode (steps seen) | no adaptation | online | online - none | Algorithm 2 loop | Algorithm 2 - none |\n"
                     "|---|---|---|---|---|---|\n")
    cell = lambda v: f"{v[0]:.3f} [{v[1]:.3f}, {v[2]:.3f}]"  # noqa: E731
    diff = lambda v: f"{v[0]:+.3f} [{v[1]:+.3f}, {v[2]:+.3f}]"  # noqa: E731
    for r in rows:
        sys.stdout.write(f"| {r['episode']} ({r['steps_seen']}) | {cell(r['plain'])} | {cell(r['online'])} | {diff(r['online-plain'])} "
                         f"| {cell(r['algorithm2'])} | {diff(r['algorithm2-plain'])} |\n")
    if args.figure:
        plot(rows, found, args.figure, f"{args.spec}, {'OOD' if args.split == 'test' else 'IND'} people")
    return 0


if __name__ == "__main__":
    sys.exit(main())
