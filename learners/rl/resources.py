"""Peak resident memory of a job: what the scene budget bounds, measured where it happens.

A pool worker runs many jobs in one process, so the process's lifetime peak (``ru_maxrss``) would
charge every job with the largest one's. On Linux the kernel's high-water mark (``VmHWM``) can be
reset by writing 5 to ``/proc/self/clear_refs``, so each job measures its own peak; where that is
not possible, the lifetime peak is reported and marked as such.
"""

from __future__ import annotations

import os
import platform
import resource
import sys
from typing import Any

__all__ = ["JOB_MEMORY_MB", "PeakMemory", "check_workers_fit", "current_rss_mb", "machine_record", "peak_rss_mb",
           "reset_peak_rss"]

#: what one job may take at the default scene budget (32 scenes: the records' largest peak, 1.3-1.5 GB)
JOB_MEMORY_MB = 1536.0


def physical_memory_mb() -> float | None:
    """This machine's RAM (None where the OS does not say)."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**20
    except (ValueError, OSError, AttributeError):
        return None


def check_workers_fit(workers: int) -> None:
    """A ValueError when ``workers`` local jobs at once could need more memory than the machine has."""
    total = physical_memory_mb()
    if total is not None and workers * JOB_MEMORY_MB > total:
        most = max(1, int(total // JOB_MEMORY_MB))
        raise ValueError(f"workers: expected at most {most} on this machine ({total / 1024:.1f} GB of memory, about "
                         f"{JOB_MEMORY_MB / 1024:.1f} GB a job at the default scene budget), got {workers}")


def machine_record() -> dict[str, Any]:
    """What ran a job: the CPU's model name, its core count, the OS and Python. A job's figures are
    bit-identical only on the same kind of machine, so a result that may be read beside ones from
    another sitting carries this."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as handle:
            names = [line.split(":", 1)[1].strip() for line in handle if line.startswith("model name")]
        cpu = names[0] if names else cpu
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "system": platform.system(), "python": platform.python_version()}


def _status_mb(field: str) -> float | None:
    try:
        with open("/proc/self/status", encoding="ascii") as handle:
            for line in handle:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) / 1024.0  # kB
    except OSError:
        return None
    return None


def reset_peak_rss() -> bool:
    """Start a new high-water mark of this process's resident memory; False where the OS cannot."""
    try:
        with open("/proc/self/clear_refs", "w", encoding="ascii") as handle:
            handle.write("5")
        return True
    except OSError:
        return False


def peak_rss_mb() -> float:
    """This process's peak resident memory in MB since the last reset (or its whole life)."""
    peak = _status_mb("VmHWM")
    if peak is not None:
        return peak
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 1024.0**2 if sys.platform == "darwin" else peak / 1024.0  # bytes on macOS, kB elsewhere


def current_rss_mb() -> float:
    """This process's resident memory now, in MB."""
    now = _status_mb("VmRSS")
    return now if now is not None else peak_rss_mb()


class PeakMemory:
    """``with PeakMemory() as peak: ...`` then ``peak.mb``: the block's peak resident memory (the
    process's, from the block's start; ``peak.scope`` says "job" or, without a reset, "process")."""

    def __enter__(self) -> "PeakMemory":
        self.scope = "job" if reset_peak_rss() else "process"
        self.mb = 0.0
        return self

    def __exit__(self, *exc: Any) -> None:
        self.mb = peak_rss_mb()

    def record(self) -> dict[str, Any]:
        return {"peak_rss_mb": round(self.mb, 1), "peak_rss_scope": self.scope}
