"""A protocol row against others, paired by population draw, per split; and what it keeps with new people
(the figures of docs/new-people*.md's records).

    python scripts/readings/protocol_pairs.py RESULTS --spec reacher-far --row rma-gate-a100 --against gru,rma-param-a100,mlp

RESULTS is a ``reproduce --preset protocol`` directory or its export (``results.csv`` is read; run
``reproduce --tables-only`` on it first). Per split: the row's mean normalized mean return with its 95 %
t interval over replicates, and for each other row the paired difference (t interval and p) over the
draws both have; ``gru`` stands for the better of ``rnn`` and ``rnn-w32`` on that split (by mean), the
control issue 40's targets name. Then what the row keeps with new people: mean OOD-person over mean
IND, and OOD-person - 0.8 IND per draw with its t interval (the 80 % target).
"""

from __future__ import annotations

import argparse
import ast
import csv
import os

import numpy as np

SPLITS = ("IND", "OOD", "OOD-person", "OOD-both")
GRUS = ("rnn", "rnn-w32")  #: the GRU's windows; ``gru`` is the better of them on each split


def per_draw(results: str, spec: str) -> dict[tuple[str, str], dict[str, float]]:
    """{(row, split): {draw: normalized mean return}} of ``spec`` in ``results/results.csv``."""
    found = {}
    with open(os.path.join(results, "results.csv"), encoding="utf-8") as handle:
        for record in csv.DictReader(handle):
            if record["spec"] == spec and record.get("pooled_per_seed"):
                found[(record["robot"], record["split"])] = dict(zip(ast.literal_eval(record["draws"]),
                                                                     ast.literal_eval(record["pooled_per_seed"])))
    return found


def other_row(rows: dict, name: str, split: str) -> str | None:
    """``name``, or for ``gru`` the better of the GRU rows on ``split``; None if it has no scores there."""
    if name == "gru":
        present = [g for g in GRUS if (g, split) in rows]
        return max(present, key=lambda g: np.mean(list(rows[(g, split)].values()))) if present else None
    return name if (name, split) in rows else None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("results")
    parser.add_argument("--spec", required=True, help="a protocol setting, e.g. reacher-far")
    parser.add_argument("--row", required=True, help="the row (a learner or a variant label) to read")
    parser.add_argument("--against", default="gru", help="comma-separated rows to pair it with (gru: the better GRU)")
    args = parser.parse_args()
    from experiments.intervals import difference, mean_interval

    rows = per_draw(args.results, args.spec)
    if not any(key[0] == args.row for key in rows):
        raise SystemExit(f"{args.results}: no row {args.row!r} on {args.spec!r} in results.csv")
    for split in SPLITS:
        if (args.row, split) not in rows:
            continue
        mine = rows[(args.row, split)]
        estimate = mean_interval(np.array(list(mine.values())))
        parts = [f"{split:10s} {args.row} {estimate.estimate:.3f} [{estimate.low:.2f}, {estimate.high:.2f}] n={len(mine)}"]
        for name in args.against.split(","):
            other = other_row(rows, name, split)
            if other is None:
                continue
            theirs = rows[(other, split)]
            common = [d for d in mine if d in theirs]
            if len(common) < 2:
                continue
            gap = difference(np.array([mine[d] for d in common]), np.array([theirs[d] for d in common]), paired=True)
            parts.append(f"- {other}: {gap.estimate:+.3f} [{gap.low:+.3f}, {gap.high:+.3f}] p={gap.p:.3f}")
        print("  ".join(parts))
    ind, person = rows.get((args.row, "IND"), {}), rows.get((args.row, "OOD-person"), {})
    common = [d for d in ind if d in person]
    if len(common) >= 2:
        margin = mean_interval(np.array([person[d] - 0.8 * ind[d] for d in common]))
        keeps = np.mean([person[d] for d in common]) / np.mean([ind[d] for d in common])
        print(f"keeps {keeps:.2f} of its IND score with new people; OOD-person - 0.8 IND {margin.estimate:+.3f} "
              f"[{margin.low:+.3f}, {margin.high:+.3f}] over {len(common)} draws")


if __name__ == "__main__":
    main()
