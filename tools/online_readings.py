"""Issue 23's first candidate measured: PALM with an online latent offset (``learners.palm.online``)
against the same PALM without it, on the same OOD (or train) humans, same scene seeds.

For every PALM run of a results directory (``reproduce``'s layout) both policies play ``--episodes``
consecutive episodes with every member of the split (the offset carried from one to the next). Per
episode k: the normalized mean return of each policy against the split's zero and expert references,
and the paired difference online - plain with its 95 % two-level bootstrap interval
(``experiments.intervals``). Episode 0 is "the first episode, adapting as it goes"; episode 1 is
"the next episode after one episode of the person".

Run: ``python tools/online_readings.py RESULTS --spec itch-d1 --out online-itch-d1.json [--split test]``.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys

import numpy as np

from assistive_marl.files import write_json_atomic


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


def main(argv: list[str] | None = None) -> int:
    from readings_common import measured, results_population, start

    start()
    from experiments.intervals import bootstrap, normalized_mean_return_score, paired_difference
    from learners.api import read_run_info
    from experiments.pipeline import learner_runs, reference_returns
    from learners.palm.online import LatentOffsetPolicy

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("results")
    parser.add_argument("--spec", required=True)
    parser.add_argument("--split", default="test", choices=("test", "train"))
    parser.add_argument("--episodes", type=int, default=2, help="consecutive episodes with each member")
    parser.add_argument("--prior-weight", type=float, default=1.0)
    parser.add_argument("--lr", type=float, default=0.1)
    parser.add_argument("--steps", type=int, default=3, help="gradient steps on the offset after every env step")
    parser.add_argument("--max-norm", type=float, default=None, help="cap on the offset's norm")
    parser.add_argument("--out", required=True, help="JSON of every run's returns (resumes)")
    args = parser.parse_args(argv)
    population = results_population(args.results, args.spec)
    refs = reference_returns(args.results, args.spec, args.split)
    found = measured(args.out)
    settings = {"prior_weight": args.prior_weight, "lr": args.lr, "steps": args.steps, "max_norm": args.max_norm}
    for run_dir in learner_runs(args.results, args.spec, "palm"):
        name = os.path.basename(run_dir)
        if name in found:
            continue
        learner, _ = read_run_info(run_dir)
        plain = type(learner).load(run_dir)
        online = LatentOffsetPolicy(plain.model, **settings)
        found[name] = {"plain": episode_returns(population, plain, args.split, args.episodes).tolist(),
                       "online": episode_returns(population, online, args.split, args.episodes).tolist(),
                       "settings": settings, "split": args.split}
        write_json_atomic(args.out, found, indent=1)
        logging.info("%s done", name)
    sys.stdout.write(f"{args.spec} {args.split}, {len(found)} runs, settings {settings}\n")
    sys.stdout.write("| episode | plain | online | online - plain [95 % CI] |\n|---|---|---|---|\n")
    for k in range(args.episodes):
        runs = [{"plain": np.array(r["plain"][k]), "online": np.array(r["online"][k]), **refs} for r in found.values()]
        plain_nmr = bootstrap(runs, lambda run: normalized_mean_return_score(run, "plain"))
        online_nmr = bootstrap(runs, lambda run: normalized_mean_return_score(run, "online"))
        diff = paired_difference(runs, lambda run: normalized_mean_return_score(run, "online"),
                                 lambda run: normalized_mean_return_score(run, "plain"))
        sys.stdout.write(f"| {k} | {plain_nmr[0]:.3f} | {online_nmr[0]:.3f} | {diff[0]:+.3f} [{diff[1]:+.3f}, {diff[2]:+.3f}] |\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
