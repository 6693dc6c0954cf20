"""Is there more of the person in an episode than in PALM's 4-step window? The headroom probe of
docs/online-adaptation.md, on trained PALM runs.

For every PALM run of a results directory (``reproduce``'s layout), the policy plays 2 episodes with
every train and every test member and the encoder's mean latent ``mu_t`` is kept at every step. A
ridge probe (``populations.probe.decoding_r2``) fit on the train members' first episodes decodes the
task (goal angle, itch place) on the train members' second episodes (IND) and on the test members
(OOD), at step t from (a) ``mu_t`` alone (what the policy reads) and (b) the mean of ``mu_5..mu_t``
(what pooling over the episode would give). If (b) decodes no better than (a), no within-episode
method over this latent can add much.

Run: ``python scripts/readings/latent_headroom.py RESULTS --spec itch-d1 --out headroom-itch-d1.json``.
"""

from __future__ import annotations

import os
import sys

import numpy as np


STEPS = (5, 10, 20, 40, 60, 80, 99)
SKIP = 5  # the window fills in 4 steps


def trace_latents(population, policy, split: str, episodes: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """([scenes, T, k] latents, [scenes, task_dim] tasks, [scenes] episode index) of every member's episodes."""
    from learners.rollout import play_scenes

    members = population.members(split)
    assign = np.array([i for i in range(len(members)) for _ in range(episodes)], dtype=np.int64)
    trace: dict[int, np.ndarray] = {}

    def keep(step, part: slice) -> None:
        z = policy.latent()
        if step.t not in trace:
            trace[step.t] = np.zeros((len(assign), z.shape[-1]))
        trace[step.t][part] = z

    last = play_scenes(population, members, policy, assign, seed=seed, on_step=keep)
    tasks = np.concatenate([np.asarray(info["task"], dtype=np.float64) for info in last])
    latents = np.stack([trace[t] for t in sorted(trace)], axis=1)
    return latents, tasks, np.tile(np.arange(episodes), len(members))


def headroom(run_dir: str, population, episodes: int = 2, seed: int = 0) -> dict:
    from learners.api import read_run_info
    from populations.probe import decoding_r2

    learner, _ = read_run_info(run_dir)
    policy = type(learner).load(run_dir)
    train_z, train_task, train_episode = trace_latents(population, policy, "train", episodes, seed)
    test_z, test_task, _ = trace_latents(population, policy, "test", episodes, seed)
    fit, held = train_episode == 0, train_episode == 1
    rows = []
    for t in STEPS:
        row = {"t": t}
        for name, pick in (("window", lambda z: z[:, t]), ("pooled", lambda z: z[:, SKIP:t + 1].mean(axis=1))):
            x_train, x_test = pick(train_z), pick(test_z)
            row[f"{name}_ind"] = decoding_r2(x_train[fit], train_task[fit], x_train[held], train_task[held])
            row[f"{name}_ood"] = decoding_r2(x_train[fit], train_task[fit], x_test, test_task)
        rows.append(row)
    return {"run": os.path.basename(run_dir), "rows": rows}


def main(argv: list[str] | None = None) -> int:
    from readings_common import measure_palm_runs, reading_parser, results_population, start

    start()
    args = reading_parser(__doc__, episodes=2, episodes_help="episodes per member (the probe fits on the first)",
                          split=False).parse_args(argv)
    population = results_population(args.results, args.spec)
    found = measure_palm_runs(args.results, args.spec, args.out, lambda run_dir: headroom(run_dir, population, args.episodes))
    sys.stdout.write(f"{args.spec}: task decoding R^2 from the latent, mean over {len(found)} runs\n")
    sys.stdout.write("| step t | window IND | pooled IND | window OOD | pooled OOD |\n|---|---|---|---|---|\n")
    for i, t in enumerate(STEPS):
        means = {k: np.mean([run["rows"][i][k] for run in found.values()]) for k in ("window_ind", "pooled_ind", "window_ood", "pooled_ood")}
        sys.stdout.write(f"| {t} | {means['window_ind']:.2f} | {means['pooled_ind']:.2f} | {means['window_ood']:.2f} | {means['pooled_ood']:.2f} |\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
