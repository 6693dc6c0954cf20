"""Measure the readings of the paper's Algorithm 2 on trained PALM runs: the same OOD humans before
and after adaptation, per setting (issue 22, item 2).

    python scripts/readings/adaptation_readings.py RESULTS_DIR --spec reacher --members 6 --out readings-reacher.json

RESULTS_DIR is a ``reproduce`` directory (its ``runs/<spec>/palm-s*`` and the references in
``populations/``). Every setting starts from the ``algorithm2`` adapter's defaults, then changes what
the setting names. Prints
one line per setting: the normalized mean return before and after on the same humans, the
difference with its 95 % t interval over seeds, and what was chosen.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import time

import numpy as np

from assistive_marl.files import write_json_atomic

SETTINGS = {  # name: (what it is, the config changes)
    "letter": ("batch schedule, encoder, plain gradient steps, step count chosen on held-out data (the default)", {}),
    "letter-1e-4": ("the letter with the paper's rate alone (1e-4; the step count still chosen on held-out data)",
                    {"lr_candidates": (1e-4,)}),
    "per-episode": ("Algorithm 2's loop: one step after each episode, encoder", {"schedule": "per-episode"}),
    "decoder": ("batch schedule, the decoder adapted (Algorithm 1's D_theta)", {"parameters": "decoder"}),
    "adam-fit": ("the earlier default: a fresh Adam, rates 1e-4..1e-3, the step with the lowest loss on the data fit",
                 {"optimizer": "adam", "step_rule": "fit", "lr_candidates": (1e-4, 3e-4, 1e-3)}),
}


def main(argv: list[str] | None = None) -> int:
    from readings_common import measured, results_population, start

    start()
    from experiments.intervals import normalized_mean_return_score
    from readings_common import over_runs, paired_over_runs
    from learners.api import read_run_info
    from experiments.pipeline import learner_runs, reference_returns
    from learners.adapters import make_adapter
    from learners.evaluation import evaluate_learner

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("results")
    parser.add_argument("--spec", required=True)
    parser.add_argument("--members", type=int, default=6, help="OOD members adapted to per seed")
    parser.add_argument("--episodes", type=int, default=2, help="evaluation episodes per member")
    parser.add_argument("--settings", default=",".join(SETTINGS), help="comma-separated names of SETTINGS")
    parser.add_argument("--out", required=True, help="JSON of every measurement (resumes: settings already there are kept)")
    args = parser.parse_args(argv)
    population = results_population(args.results, args.spec)
    refs = {name: returns[: args.members] for name, returns in reference_returns(args.results, args.spec, "test").items()}
    found = measured(args.out)
    runs = learner_runs(args.results, args.spec, "palm")
    for setting in args.settings.split(","):
        for run_dir in runs:
            key = f"{setting}|{os.path.basename(run_dir)}"
            if key in found:
                continue
            learner, _ = read_run_info(run_dir)
            policy = type(learner).load(run_dir)
            t0 = time.perf_counter()
            out = evaluate_learner(learner, policy, population, args.episodes, adapters=[make_adapter("algorithm2", SETTINGS[setting][1])],
                                   adapt_members=args.members, splits=())
            found[key] = {"before": out["adapted_before"]["returns"], "after": out["adapted"]["returns"],
                          "choice": out["adaptation"], "records": out["adaptation_records"], "seconds": time.perf_counter() - t0}
            logging.info("%s: %.0f s, chosen %s", key, found[key]["seconds"], {k: out["adaptation"].get(k) for k in ("lr", "steps")})
            write_json_atomic(args.out, found, indent=1)
    for run_dir in runs:  # the yardstick of a latent shift: how far apart the train members' latent means are
        key = f"spread|{os.path.basename(run_dir)}"
        if key not in found:
            from experiments.latents import latent_points

            points = latent_points(population, type(read_run_info(run_dir)[0]).load(run_dir), episodes=args.episodes)
            train = points["train"]["latents"].reshape(len(population.members("train")), args.episodes, -1).mean(1)
            found[key] = {"spread": float(np.sqrt(((train - train.mean(0)) ** 2).sum(-1).mean())), "latent_dim": int(train.shape[-1])}
            write_json_atomic(args.out, found, indent=1)
    spread = float(np.mean([found[f"spread|{os.path.basename(r)}"]["spread"] for r in runs]))
    sys.stdout.write(f"{args.spec} | spread of the train members' latent means (RMS distance from their centre, mean over "
                     f"seeds): {spread:.4f}\n")
    for setting in args.settings.split(","):
        measured = [found[f"{setting}|{os.path.basename(r)}"] for r in runs]
        runs_data = [{"before": np.array(m["before"]), "after": np.array(m["after"]), "zero": refs["zero"],
                      "expert": refs["expert"]} for m in measured]
        before = over_runs(runs_data, lambda r: normalized_mean_return_score(r, "before"))
        after = over_runs(runs_data, lambda r: normalized_mean_return_score(r, "after"))
        diff = paired_over_runs(runs_data, lambda r: normalized_mean_return_score(r, "after"),
                                 lambda r: normalized_mean_return_score(r, "before"))
        shifts = [x["latent_shift"] for m in measured for x in m["records"] if x and "latent_shift" in x]
        sigmas = [x["sigma"] for m in measured for x in m["records"] if x and "sigma" in x]
        chosen = [(m["choice"].get("lr"), m["choice"].get("steps")) for m in measured]
        sys.stdout.write(f"{args.spec} | {setting} | before {before[0]:.3f} | after {after[0]:.3f} | after - before {diff[0]:+.3f} "
                         f"[{diff[1]:+.3f}, {diff[2]:+.3f}] | chosen (lr, steps) {chosen} | latent shift "
                         f"{np.mean(shifts) if shifts else float('nan'):.4f} ({np.mean(shifts) / spread if shifts else float('nan'):.2f} of the spread) | sigma {np.mean(sigmas) if sigmas else float('nan'):.4f}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
