"""One forward pass where a loss would make several: a module's output shared by its callers.

A robot learner's loss runs its feature module (PALM's encoder, a GRU) three or four times on the same
mini-batch: in the PPO actor, in the critic (on detached features), in the behaviour-cloning term
and in a learner's own term. Inside ``with shared_passes(model):`` every call ``shared(module, *x)``
of a submodule of ``model`` computes ``module(*x)`` once per distinct inputs (the same storage,
shape, strides and version) and hands the others the same output: the same graph under gradients
(their gradients add up in one backward, as separate passes' would), detached under ``no_grad``
(an output first computed without gradients is computed again when one is needed). Outside the
context, ``shared`` is a plain call. The cache is an attribute of the module, not a submodule, so
state dicts and checkpoints are unchanged.
"""

from __future__ import annotations

import contextlib
from typing import Any, Iterator

import torch
from torch import nn

__all__ = ["shared", "shared_passes"]

_CACHE = "_shared_pass_cache"


def _key(value: Any) -> Any:
    if isinstance(value, torch.Tensor):
        return ("tensor", value.data_ptr(), tuple(value.shape), tuple(value.stride()), value._version, value.dtype)
    return ("value", value)


def _detach(output: Any) -> Any:
    if isinstance(output, torch.Tensor):
        return output.detach()
    if isinstance(output, tuple):
        return tuple(_detach(o) for o in output)
    return output


def shared(module: nn.Module, *inputs: Any, **kwargs: Any) -> Any:
    """``module(*inputs, **kwargs)``, computed once per distinct inputs inside :func:`shared_passes`."""
    cache = getattr(module, _CACHE, None)
    if cache is None:
        return module(*inputs, **kwargs)
    key = (tuple(_key(x) for x in inputs), tuple((k, _key(v)) for k, v in sorted(kwargs.items())))
    grad = torch.is_grad_enabled()
    hit = cache.get(key)
    if hit is not None and (hit[1] or not grad):
        return hit[0] if grad else _detach(hit[0])
    output = module(*inputs, **kwargs)
    cache[key] = (output, grad, inputs)  # the inputs stay alive, so their storage is not reused for another key
    return output


@contextlib.contextmanager
def shared_passes(model: nn.Module) -> Iterator[None]:
    """Share the outputs of ``shared`` calls of ``model``'s submodules until the context closes."""
    modules = list(model.modules())
    for module in modules:
        object.__setattr__(module, _CACHE, {})
    try:
        yield
    finally:
        for module in modules:
            object.__setattr__(module, _CACHE, None)
