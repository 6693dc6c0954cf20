"""What the reading tools (``adaptation_readings``, ``latent_headroom``, ``online_readings``) share: the
start of a run (the CPU paths pinned before torch loads, one thread, logging), a results directory's
population (the one ``reproduce`` built there), and the resumable JSON of what was measured so far."""

from __future__ import annotations

import json
import logging
import os
from typing import Any


def start() -> None:
    """Pin the math libraries' CPU paths (before torch loads), compute on one thread, log at INFO."""
    from assistive_marl.determinism import pin_cpu_paths

    pin_cpu_paths()
    import torch

    torch.set_num_threads(1)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")


def results_population(results: str, spec: str) -> Any:
    """The population ``reproduce`` built for ``spec`` in the results directory ``results``."""
    from populations.archive import Population

    return Population.load(os.path.join(results, "populations", spec))


def measured(out: str) -> dict[str, Any]:
    """What an earlier invocation wrote to ``out`` (a tool resumes from it), or nothing."""
    if not os.path.isfile(out):
        return {}
    with open(out, encoding="utf-8") as handle:
        return json.load(handle)
