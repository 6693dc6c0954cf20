"""The one metrics logger of training runs: a CSV with a row per step, optionally mirrored to TensorBoard.

``MetricLog(path, resume_from=k)`` keeps the rows of steps below ``k`` already in the file and drops
the rest, so a run resumed from its checkpoint at step k logs every step once (the rows past the
checkpoint were written by the killed process and are written again). The file is rewritten
atomically when rows are dropped. The columns are those of the first row; a later row with a key
the header lacks is refused by name, a missing key is left empty. TensorBoard event files are
append-only: a resumed run's steps past the checkpoint appear there twice (TensorBoard draws the
newer).
"""

from __future__ import annotations

import csv
import logging
import os
from typing import Mapping

from assistive_marl.files import atomic_path

__all__ = ["MetricLog", "logged_seconds", "read_log", "rows_seconds"]

logger = logging.getLogger(__name__)


def read_log(path: str) -> list[dict[str, str]]:
    """The rows of a :class:`MetricLog` CSV (empty if there is no file)."""
    if not os.path.isfile(path):
        return []
    with open(path, encoding="utf-8", newline="") as handle:
        return list(csv.DictReader(handle))


def logged_seconds(path: str, column: str = "seconds") -> float:
    """The sum of ``column`` over a :class:`MetricLog` CSV's rows (0 without a file or the column): a
    resumed run's time over every invocation, each step counted once (the rows a killed process wrote
    past its checkpoint are dropped on resume, so the work it lost is not counted)."""
    return rows_seconds(read_log(path), column)


def rows_seconds(rows: list[dict[str, str]], column: str = "seconds") -> float:
    """The sum of ``column`` over a log's rows (:func:`read_log`'s), rows without it counting 0."""
    return sum(float(row[column]) for row in rows if row.get(column))


class MetricLog:
    """Rows of scalars keyed by step, written as they come."""

    def __init__(self, path: str, resume_from: int = 0, step_key: str = "iteration", tensorboard_dir: str | None = None) -> None:
        self.path, self.step_key = path, step_key
        os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
        self.columns: list[str] | None = None
        rows = read_log(path)
        if rows:
            self.columns = list(rows[0])
            kept = [r for r in rows if int(float(r[step_key])) < resume_from]
            if len(kept) < len(rows):
                logger.info("%s: dropping %d rows at or past step %d (resumed run)", path, len(rows) - len(kept), resume_from)
                self._rewrite(kept)
        elif os.path.exists(path):
            os.remove(path)  # an empty or header-only file from a run killed before its first row
        self._tensorboard = None
        if tensorboard_dir is not None:
            from torch.utils.tensorboard import SummaryWriter

            self._tensorboard = SummaryWriter(tensorboard_dir)

    def _rewrite(self, rows: list[dict[str, str]]) -> None:
        with atomic_path(self.path) as partial, open(partial, "w", encoding="utf-8", newline="") as handle:
            writer = csv.DictWriter(handle, fieldnames=self.columns)
            writer.writeheader()
            writer.writerows(rows)

    def log(self, step: int, values: Mapping[str, float]) -> None:
        """Append the row of ``step`` (floats written with 6 significant digits)."""
        row = {self.step_key: step, **values}
        new = self.columns is None
        if new:
            self.columns = list(row)
        unknown = [k for k in row if k not in self.columns]
        if unknown:
            raise ValueError(f"{self.path}: keys {unknown} are not among the log's columns {self.columns}")
        with open(self.path, "a", encoding="utf-8", newline="") as handle:
            if new:
                handle.write(",".join(self.columns) + "\n")
            handle.write(",".join(_format(row.get(k, "")) for k in self.columns) + "\n")
        if self._tensorboard is not None:
            for key, value in values.items():
                self._tensorboard.add_scalar(key, value, global_step=step)

    def close(self) -> None:
        if self._tensorboard is not None:
            self._tensorboard.close()
            self._tensorboard = None


def _format(value: object) -> str:
    return f"{value:.6g}" if isinstance(value, float) else str(value)
