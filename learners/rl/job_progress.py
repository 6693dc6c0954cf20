"""Progress of a pool of jobs, as a tqdm bar: jobs done, running and left, with an ETA. Used by the
population build (one bar over every co-optimization run) and by ``reproduce``'s training jobs.

The ETA is the pool's wall time per finished job so far times the jobs left: that rate already
counts the workers running side by side (two workers finishing a 10 s job each every 10 s make a
rate of 5 s a job), so it is not divided by the workers again. A job an earlier invocation finished
(``finished(ran=False)``: a resume reads its result) counts as done but not in the rate.

A job's own bars (a training run's iterations) are for a job run alone: jobs running side by side in
a pool would write their bars over the pool's and each other's. ``with run_bars(False):`` turns them
off for what runs inside (:func:`run_bars_enabled` is what a training loop reads).
"""

from __future__ import annotations

import contextlib
import time
from typing import Callable, Iterator

from tqdm import tqdm

__all__ = ["JobProgress", "eta_seconds", "run_bars", "run_bars_enabled"]

_RUN_BARS = [True]  # whether a job's own progress bars show, in this process


def eta_seconds(elapsed: float, done: int, left: int) -> float | None:
    """Seconds to finish ``left`` jobs at the rate of ``done`` jobs in ``elapsed`` wall seconds; None
    before the first job has finished."""
    if done <= 0:
        return None
    return elapsed / done * left


class JobProgress:
    """A bar over ``total`` jobs run by ``workers`` at once, of which ``to_run`` run (default all; the
    others were finished before and are only read); call :meth:`finished` as each one ends."""

    def __init__(self, total: int, workers: int, desc: str, *, to_run: int | None = None, disable: bool = False,
                 clock: Callable[[], float] = time.perf_counter) -> None:
        self.total, self.workers, self.done, self.ran = total, max(1, workers), 0, 0
        self.to_run = total if to_run is None else to_run
        self._clock = clock
        self._start = clock()
        self.bar = tqdm(total=total, desc=desc, unit="job", disable=disable)
        self.bar.set_postfix(self.postfix(), refresh=False)

    def postfix(self) -> dict[str, str | int]:
        """What the bar shows beside its count (done): running, left (not started) and the ETA in minutes."""
        remaining = self.total - self.done
        running = min(self.workers, self.to_run - self.ran, remaining)
        eta = eta_seconds(self._clock() - self._start, self.ran, remaining)
        return {"running": running, "left": remaining - running, "eta": "?" if eta is None else f"{eta / 60:.1f}min"}

    def finished(self, ran: bool = True) -> None:
        """One job more done; ``ran=False`` for one finished before (its result read, no work)."""
        self.done += 1
        self.ran += ran
        self.bar.update(1)
        self.bar.set_postfix(self.postfix())

    def close(self) -> None:
        self.bar.close()


def run_bars_enabled() -> bool:
    """Whether a job's own progress bars show here (False inside ``run_bars(False)``)."""
    return _RUN_BARS[-1]


@contextlib.contextmanager
def run_bars(enabled: bool) -> Iterator[None]:
    """Show (or hide) the progress bars of the jobs run inside the context."""
    _RUN_BARS.append(enabled)
    try:
        yield
    finally:
        _RUN_BARS.pop()
