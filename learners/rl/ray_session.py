"""One Ray session for a pool of jobs: join a cluster at ``address``, or start one on this machine
with ``workers`` CPUs, and shut down at the end only what was started here. Used by the population
build and by ``reproduce``'s training jobs alike; Ray is the ``distributed`` extra."""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import threading
from typing import Any, Iterator

from assistive_marl.determinism import NATIVE_VARIABLE, PINNED_CPU_PATHS
from assistive_marl.vector import SCENE_BUDGET_VARIABLE

__all__ = ["BACKENDS", "ray_session"]

BACKENDS = ("local", "ray")


@contextlib.contextmanager
def ray_session(workers: int, address: str | None = None) -> Iterator[Any]:
    """Yield the ``ray`` module with a session open."""
    try:
        import ray
    except ImportError as err:
        raise ValueError("backend 'ray' needs the distributed extra: pip install 'assistive-marl[distributed]'") from err
    started_here = not ray.is_initialized()
    # the scene budget and the pinned CPU paths travel to the workers, on this machine or a cluster's
    names = (SCENE_BUDGET_VARIABLE, NATIVE_VARIABLE, *PINNED_CPU_PATHS)
    env_vars = {name: os.environ[name] for name in names if os.environ.get(name)}
    runtime_env = {"env_vars": env_vars} if env_vars else None
    if started_here:
        main_thread = threading.current_thread() is threading.main_thread()
        on_sigterm = signal.getsignal(signal.SIGTERM) if main_thread else None
        if address:
            ray.init(address=address, runtime_env=runtime_env)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, logging_level=logging.WARNING, runtime_env=runtime_env)
        if main_thread and on_sigterm is not None:  # ray.init installs its own: the command's (a clean stop) comes back
            signal.signal(signal.SIGTERM, on_sigterm)
    try:
        yield ray
    finally:
        if started_here:
            ray.shutdown()
