"""The same bits on any x86-64 machine: pin the math libraries' CPU paths before they load.

A build or a training run is deterministic on one machine kind, but two libraries pick their
kernels by the CPU they find, and their results differ in the last bits between kernels:

- **MKL** (torch's matrix products): its AVX-512 and AVX2 GEMM kernels round differently, and
  without ``STRICT`` its reproducible mode still depends on memory alignment. ``MKL_CBWR=AVX2,STRICT``
  makes every x86-64 CPU with AVX2 (Intel since 2013, AMD since 2015) take the same kernels.
- **ATen** (torch's vectorized element-wise kernels: tanh, exp, log, softplus): compiled for
  AVX-512, AVX2 and plain C++, chosen at first use. ``ATEN_CPU_CAPABILITY=avx2`` fixes it.

Measured on this project's development machine (Intel Xeon with AVX-512): a small co-optimization
run's weights change with either library's path (``ATEN_CPU_CAPABILITY`` avx512 / avx2 / default:
three different hashes; ``MKL_CBWR=AVX2`` or an AVX2-only MKL: another), numpy's SIMD dispatch
(``NPY_DISABLE_CPU_FEATURES`` of the AVX-512 targets) and oneDNN (``ONEDNN_MAX_CPU_ISA=AVX2``) change
nothing, and with both variables pinned the run gives the same hashes natively and with MKL, numpy
and oneDNN restricted to AVX2 as on an AVX2-only CPU (``tests/test_determinism.py``). PyBullet is
compiled without runtime CPU dispatch.

The variables must be in the environment before torch loads. The ``assistive-marl`` command sets
them first thing (pool and Ray workers inherit them); a script that imports torch itself calls
:func:`pin_cpu_paths` before ``import torch``, or sets them in the shell. A variable the user set
already is left alone; ``ASSISTIVE_MARL_NATIVE_CPU=1`` skips the pinning (each machine's fastest
kernels, and numbers that reproduce only on the same CPU kind).
"""

from __future__ import annotations

import logging
import os
import sys
from typing import MutableMapping

__all__ = ["NATIVE_VARIABLE", "PINNED_CPU_PATHS", "cpu_paths", "pin_cpu_paths"]

logger = logging.getLogger(__name__)

#: the variables and values that pin the CPU paths
PINNED_CPU_PATHS = {"MKL_CBWR": "AVX2,STRICT", "ATEN_CPU_CAPABILITY": "avx2"}
#: set to 1 to keep each machine's own kernels
NATIVE_VARIABLE = "ASSISTIVE_MARL_NATIVE_CPU"


def pin_cpu_paths(environ: MutableMapping[str, str] | None = None) -> dict[str, str]:
    """Set the pinned values of :data:`PINNED_CPU_PATHS` that are not set yet; returns those now in
    effect (empty when ``ASSISTIVE_MARL_NATIVE_CPU=1``). Warns when torch loaded before: too late for it."""
    env = os.environ if environ is None else environ
    if env.get(NATIVE_VARIABLE, "") not in ("", "0"):
        return {}
    for name, value in PINNED_CPU_PATHS.items():
        env.setdefault(name, value)
    if environ is None and "torch" in sys.modules and not _torch_pinned():
        logger.warning("torch was imported before the CPU paths were pinned: this process's numbers match only machines "
                       "of its own CPU kind (set %s before importing torch)", ", ".join(PINNED_CPU_PATHS))
    return {name: env[name] for name in PINNED_CPU_PATHS}


def _torch_pinned() -> bool:
    torch = sys.modules["torch"]
    try:
        return torch.backends.cpu.get_cpu_capability().lower() == PINNED_CPU_PATHS["ATEN_CPU_CAPABILITY"]
    except Exception:  # noqa: BLE001 (an old torch without the query)
        return False


def cpu_paths() -> dict[str, str]:
    """What this process runs on: the pinning variables as set, and ATen's capability if torch is loaded."""
    out = {name: os.environ.get(name, "") for name in (*PINNED_CPU_PATHS, NATIVE_VARIABLE)}
    if "torch" in sys.modules:
        out["aten capability"] = sys.modules["torch"].backends.cpu.get_cpu_capability()
    return out
