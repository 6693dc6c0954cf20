"""Checkpoints that resume a killed run: weights, optimizer state, counters and RNG states.

A checkpoint is two files, ``ckpt-<step>.safetensors`` (every tensor: module weights, optimizer
moments, torch's RNG state, and any state a training loop carries between iterations, ``state``) and ``ckpt-<step>.json`` (everything else: optimizer hyper-parameters,
counters, numpy RNG states, the config), then ``latest.json`` is replaced atomically to point at
them. A crash mid-write leaves ``latest.json`` on the previous whole checkpoint. No pickle anywhere.
"""

from __future__ import annotations

import json
import logging
import os
import re
from typing import Any, Mapping

import torch
from safetensors.torch import load_file, save_file

from assistive_marl.files import atomic_path, write_json_atomic

__all__ = ["CHECKPOINT_DIR", "LATEST", "checkpoint_extra", "latest_pointer", "load_checkpoint", "save_checkpoint"]

LATEST = "latest.json"
STATE_PREFIX = "state."  #: the tensors of a checkpoint's ``state`` (what the loop carries between iterations)
CHECKPOINT_DIR = "checkpoints"  #: a training run's folder of checkpoints, inside its run directory
_NAME = re.compile(r"^ckpt-(\d{8})\.json$")

logger = logging.getLogger(__name__)


def _flatten_optimizer(prefix: str, optimizer: torch.optim.Optimizer, tensors: dict[str, torch.Tensor]) -> dict:
    state = optimizer.state_dict()
    meta: dict[str, Any] = {"param_groups": state["param_groups"], "state": {}}
    for index, values in state["state"].items():
        meta["state"][str(index)] = {}
        for key, value in values.items():
            if torch.is_tensor(value):
                tensors[f"{prefix}.{index}.{key}"] = value.detach().cpu().contiguous()
                meta["state"][str(index)][key] = "tensor"
            else:
                meta["state"][str(index)][key] = value
    return meta


def _restore_optimizer(prefix: str, optimizer: torch.optim.Optimizer, meta: dict, tensors: dict[str, torch.Tensor]) -> None:
    state: dict[int, dict[str, Any]] = {}
    for index, values in meta["state"].items():
        state[int(index)] = {
            key: tensors[f"{prefix}.{index}.{key}"] if value == "tensor" else value for key, value in values.items()
        }
    optimizer.load_state_dict({"state": state, "param_groups": meta["param_groups"]})


def save_checkpoint(
    directory: str,
    step: int,
    modules: Mapping[str, torch.nn.Module],
    optimizers: Mapping[str, torch.optim.Optimizer],
    extra: Mapping[str, Any],
    keep: int = 2,
    state: Mapping[str, torch.Tensor] | None = None,
) -> str:
    """Write checkpoint ``step`` and point ``latest.json`` at it; keeps the newest ``keep``. ``state``:
    tensors the loop carries between iterations (read back through ``load_checkpoint``'s ``state``)."""
    os.makedirs(directory, exist_ok=True)
    tensors: dict[str, torch.Tensor] = {"rng.torch": torch.get_rng_state()}
    tensors.update({f"{STATE_PREFIX}{key}": value.detach().cpu().contiguous() for key, value in (state or {}).items()})
    for name, module in modules.items():
        for key, value in module.state_dict().items():
            tensors[f"module.{name}.{key}"] = value.detach().cpu().contiguous()
    optim_meta = {name: _flatten_optimizer(f"optim.{name}", opt, tensors) for name, opt in optimizers.items()}
    base = os.path.join(directory, f"ckpt-{step:08d}")
    with atomic_path(base + ".safetensors", fsync=True) as partial:
        save_file(tensors, partial)
    _write_json(base + ".json", {"step": step, "optimizers": optim_meta, "extra": dict(extra)})
    _write_json(os.path.join(directory, LATEST), {"step": step, "name": os.path.basename(base)})
    old = sorted(f for f in os.listdir(directory) if f.startswith("ckpt-") and f.endswith(".json"))[:-keep]
    for name in old:
        for suffix in (".json", ".safetensors"):
            path = os.path.join(directory, name[: -len(".json")] + suffix)
            if os.path.exists(path):
                os.remove(path)
    return base


def _steps_newest_first(directory: str) -> list[tuple[int, str]]:
    """(step, name) of every checkpoint whose two files are in ``directory``, newest first."""
    found = []
    for file in os.listdir(directory):
        match = _NAME.match(file)
        if match and os.path.isfile(os.path.join(directory, file[: -len(".json")] + ".safetensors")):
            found.append((int(match.group(1)), file[: -len(".json")]))
    return sorted(found, reverse=True)


def _read_pointer(directory: str) -> dict[str, Any] | None:
    """``latest.json`` as written, or None (with a warning) when it is corrupt or names no whole checkpoint."""
    pointer = os.path.join(directory, LATEST)
    try:
        with open(pointer, encoding="utf-8") as handle:
            latest = json.load(handle)
        step, name = int(latest["step"]), str(latest["name"])
    except (OSError, ValueError, KeyError, TypeError) as err:
        logger.warning("%s: unreadable (%s); using the newest whole checkpoint beside it", pointer, err)
        return None
    if not all(os.path.isfile(os.path.join(directory, name + suffix)) for suffix in (".json", ".safetensors")):
        logger.warning("%s: points at %s, which is not there whole; using the newest whole checkpoint beside it", pointer, name)
        return None
    return {"step": step, "name": name}


def _candidates(directory: str) -> list[dict[str, Any]]:
    """The checkpoints to resume from, best first: the pointer's, then the others newest first."""
    if not os.path.isfile(os.path.join(directory, LATEST)):
        return []  # no pointer yet (a first checkpoint's files without it are an interrupted first write)
    pointed = _read_pointer(directory)
    others = [{"step": step, "name": name} for step, name in _steps_newest_first(directory)
              if pointed is None or name != pointed["name"]]
    return ([pointed] if pointed else []) + others


def latest_pointer(directory: str) -> dict[str, Any] | None:
    """The checkpoint a resume starts from: ``latest.json``'s ``step`` and file ``name``, or, where it is
    corrupt or names files that are gone, the newest whole checkpoint's (None when there is none yet)."""
    candidates = _candidates(directory)
    return candidates[0] if candidates else None


def checkpoint_extra(directory: str) -> dict[str, Any]:
    """The ``extra`` of the latest checkpoint (configs, counters), without reading its tensors."""
    for candidate in _candidates(directory):
        try:
            with open(os.path.join(directory, candidate["name"] + ".json"), encoding="utf-8") as handle:
                return json.load(handle)["extra"]
        except (OSError, ValueError, KeyError, TypeError) as err:
            logger.warning("%s/%s.json: unreadable (%s); trying the checkpoint before it", directory, candidate["name"], err)
    raise ValueError(f"{directory}: no readable checkpoint")


def load_checkpoint(
    directory: str,
    modules: Mapping[str, torch.nn.Module],
    optimizers: Mapping[str, torch.optim.Optimizer],
    restore_rng: bool = True,
    state: dict[str, torch.Tensor] | None = None,
) -> tuple[int, dict[str, Any]] | None:
    """Restore the latest checkpoint in place; returns (step, extra), or None if there is none.

    ``restore_rng=False`` leaves torch's global RNG alone (loading a model to use, not to resume);
    ``state``, if given, receives the checkpoint's ``state`` tensors (none if it has none)."""
    candidates = _candidates(directory)
    if not candidates:
        return None
    for candidate in candidates:
        base = os.path.join(directory, candidate["name"])
        try:
            tensors = load_file(base + ".safetensors")
            with open(base + ".json", encoding="utf-8") as handle:
                meta = json.load(handle)
            break
        except Exception as err:  # noqa: BLE001 - OSError, a JSON ValueError, or safetensors' own SafetensorError
            logger.warning("%s: checkpoint unreadable (%s); trying the one before it", base, err)
    else:
        raise ValueError(f"{directory}: no readable checkpoint (tried {[c['name'] for c in candidates]})")
    for module_name, module in modules.items():
        prefix = f"module.{module_name}."
        module.load_state_dict({k[len(prefix):]: v for k, v in tensors.items() if k.startswith(prefix)}, strict=True)
    for optim_name, optimizer in optimizers.items():
        _restore_optimizer(f"optim.{optim_name}", optimizer, meta["optimizers"][optim_name], tensors)
    if restore_rng:
        torch.set_rng_state(tensors["rng.torch"])
    if state is not None:
        state.update({k[len(STATE_PREFIX):]: v for k, v in tensors.items() if k.startswith(STATE_PREFIX)})
    return int(meta["step"]), meta["extra"]


def _write_json(path: str, data: Any) -> None:
    write_json_atomic(path, data, indent=None, fsync=True)
