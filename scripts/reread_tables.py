"""Re-read a results.md whose jobs are gone with the intervals of ``experiments.intervals``.

Where only a table survives (the quick preset's, latent-size's, paper-core's itch D1), each row's
normalized mean return is printed as ``mean +- sd`` over its seeds. A t interval of a mean and Welch's
interval and p of a difference depend on the replicate scores only through their mean, sample sd and
count, so each row is stood in for by ``n`` scores with exactly that mean and sd, and the library's
own functions are called on them. The sds are printed to two decimals, so each is taken at the top
of its rounding, sd + 0.005 (a shown 0.00 is at most 0.005): the intervals are a little wider than the
jobs' own would be, never narrower. Rows of one policy before and after adapting need their per-seed pairs (a paired
test), which a table does not keep: they are left out. Usage::

    python scripts/reread_tables.py docs/data/quick-results-intervals.md --seeds 3 > reread.md
"""

from __future__ import annotations

import argparse
import math
import re
import sys

import numpy as np

CELL = re.compile(r"^\s*(-?[\d.]+)(?:\s*\+-\s*([\d.]+))?")
SUFFIXES = ("+adapt", "@adapted", "+online", "@online")


def parse_results(text: str) -> dict[str, dict[str, dict[str, tuple[float, float]]]]:
    """{spec: {split: {robot: (mean, sd)}}} from a results.md's per-spec tables (norm. mean return columns)."""
    out: dict[str, dict[str, dict[str, tuple[float, float]]]] = {}
    spec, columns = None, None
    for line in text.splitlines():
        if line.startswith("## "):
            spec, columns = line[3:].strip(), None
        elif spec and line.startswith("| robot |"):
            columns = [c.strip() for c in line.strip("|").split("|")]
        elif spec and columns and line.startswith("| ") and not line.startswith("|---"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if len(cells) != len(columns):
                columns = None  # the next table of the section
                continue
            for split in ("IND", "OOD"):
                match = CELL.match(cells[columns.index(f"{split} norm. mean return")])
                if match:
                    sd = float(match.group(2)) if match.group(2) else 0.0
                    out.setdefault(spec, {}).setdefault(split, {})[cells[0]] = (float(match.group(1)), sd)
        elif not line.startswith("|"):
            columns = None if line.strip() else columns
    return out


def stand_in(mean: float, sd: float, n: int) -> np.ndarray:
    """``n`` scores whose mean is ``mean`` and sample sd ``sd``."""
    z = np.arange(n, dtype=float)
    z = (z - z.mean()) / z.std(ddof=1)
    return mean + sd * z


ROUNDING = 0.005  #: half the last printed digit of a table's sd


def reread(text: str, seeds: int, focus: str = "palm", specs: tuple[str, ...] | None = None) -> list[str]:
    """Markdown lines: each learner's t interval and each pair with ``focus`` by Welch, per spec and split
    (``specs``: only these)."""
    from experiments.intervals import METHOD, difference, mean_interval

    references = {"zero robot", "goal-blind scripted", "oracle (expert)"}
    lines = [f"Re-read from the table's mean +- sd over {seeds} seeds, each sd taken {ROUNDING} higher (its rounding; "
             f"`scripts/reread_tables.py`). {METHOD}", ""]
    for spec, splits in parse_results(text).items():
        if specs is not None and spec not in specs:
            continue
        lines += [f"## {spec}", "", f"| split | robot | mean [95 % CI] | {focus} - robot | p (Welch) |", "|---|---|---|---|---|"]
        for split, robots in splits.items():
            learners = {r: (m, sd + ROUNDING) for r, (m, sd) in robots.items() if r not in references}
            for robot, (mean, sd) in learners.items():
                estimate = mean_interval(stand_in(*learners[robot], seeds))
                cell, p = "-", "-"
                if focus in learners and robot != focus and not _same_policy(robot, focus):
                    test = difference(stand_in(*learners[focus], seeds), stand_in(*learners[robot], seeds))
                    cell = f"{test.estimate:+.3f} [{test.low:+.3f}, {test.high:+.3f}]"
                    p = f"{test.p:.3f}" if math.isfinite(test.p) else "-"
                lines.append(f"| {split} | {robot} | {mean:.2f} [{estimate.low:.2f}, {estimate.high:.2f}] | {cell} | {p} |")
        lines.append("")
    return lines


def _same_policy(a: str, b: str) -> bool:
    base = lambda name: next((name[: -len(s)] for s in SUFFIXES if name.endswith(s)), name)  # noqa: E731
    return base(a) == base(b)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("results", help="a results.md written by reproduce")
    parser.add_argument("--seeds", type=int, default=3, help="seeds per learner row (the presets': 3)")
    parser.add_argument("--focus", default="palm", help="the learner every other is compared with")
    parser.add_argument("--specs", default=None, help="comma-separated populations to re-read (default all)")
    args = parser.parse_args(argv)
    if args.seeds < 2:
        parser.error(f"--seeds: expected at least 2 (an interval over seeds), got {args.seeds}")
    with open(args.results, encoding="utf-8") as handle:
        specs = tuple(args.specs.split(",")) if args.specs else None
        sys.stdout.write("\n".join(reread(handle.read(), args.seeds, args.focus, specs)) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
