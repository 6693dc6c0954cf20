"""A trained gate's scores at other thresholds, on the protocol's jobs (docs/new-people-transfer.md, reading 4).

    python scripts/readings/gate_thresholds.py RESULTS --spec reacher-far --row rma-gate-both-a100-transfer --thresholds 0,-1,-2 --out F.json

RESULTS is a ``reproduce --preset protocol`` directory whose jobs kept their weights. For each draw the
job's gate is loaded, its ``threshold`` (the mean logit at or above which the own member acts; the
learner's ``gate_threshold``, 0 by default) set to each value, and evaluated as the job was: its IND,
OOD and OOD-person people, the protocol's episodes, the job's seed; normalized mean return against the
folder's references. At the job's own threshold it gives the job's evaluation again (a check of the
reading). Read on the test splits, so a threshold chosen from it is chosen on test data: a diagnostic,
not a candidate. Resumes: the draws already in ``--out`` are kept.
"""

from __future__ import annotations

import argparse
import logging
import os

from experiments.cli import draw_list
from readings_common import measured, protocol_job_people, protocol_job_scores, start


def thresholds_list(text: str) -> tuple[float, ...]:
    """``"0,-1,-2"`` -> (0.0, -1.0, -2.0)."""
    try:
        values = tuple(float(part) for part in text.split(",") if part.strip())
    except ValueError as err:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers (mean logits), got {text!r}") from err
    if not values:
        raise argparse.ArgumentTypeError("expected at least one threshold")
    return values


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("results")
    parser.add_argument("--spec", required=True, help="a protocol setting, e.g. reacher-far")
    parser.add_argument("--row", required=True, help="a gate row of the preset, e.g. rma-gate-both-a100-transfer")
    parser.add_argument("--draws", type=draw_list, default=tuple(range(10)), help="comma-separated replicates (population draws)")
    parser.add_argument("--thresholds", type=thresholds_list, default=(0.0, -1.0, -2.0), help="comma-separated mean logits")
    parser.add_argument("--out", required=True, help="JSON of the scores by draw and threshold (resumes)")
    args = parser.parse_args()
    start()
    from assistive_marl.files import write_json_atomic
    from experiments.pipeline import run_path
    from learners.api import load_policy

    found = measured(args.out)
    for draw in args.draws:
        if str(draw) in found:
            continue
        policy = load_policy(run_path(args.results, f"{args.spec}@{draw}", args.row, draw))
        if not hasattr(policy, "threshold"):
            raise SystemExit(f"{args.row}: not a gate (its policy has no threshold)")
        splits = protocol_job_people(args.results, args.spec, args.row, draw)  # loaded once for every threshold
        scores = {}
        for threshold in args.thresholds:
            policy.threshold = threshold
            scores[str(threshold)] = protocol_job_scores(splits, draw, policy)
        found[str(draw)] = scores
        write_json_atomic(args.out, found, indent=1)
        logging.info("%s@%d: %s", args.spec, draw, scores)


if __name__ == "__main__":
    main()
