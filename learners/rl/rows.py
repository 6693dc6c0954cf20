"""Row blocks keyed by scene: a policy's output for a scene must not depend on which other scenes share its batch.

A BLAS matrix product picks its kernel by the matrix's size and a SIMD loop gives its tail elements
to a scalar path, so a row's result can depend on how many rows are in the batch and where the row
sits (measured: under ``MKL_CBWR=AVX2`` a two-layer MLP's rows differ between batches of 3 and of
200; under the default AVX-512 path, rows of batches of 1 and 2 differ from the rest). A rollout
whose scenes play in chunks of any size must still give every scene the same bits, so the policies
of a rollout compute on fixed blocks of :data:`ROW_BLOCK` rows: scene key ``k`` is always row
``k % ROW_BLOCK`` of block ``k // ROW_BLOCK``, and rows of the block that this call does not have are zeros.
A row's result is then a function of its own inputs and its key alone.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

import numpy as np
import torch

__all__ = ["ROW_BLOCK", "by_blocks"]

#: rows per block: a chunk of scenes plays in whole blocks (the last one padded)
ROW_BLOCK = 32


def _zeros(like: Any, rows: int) -> Any:
    if isinstance(like, torch.Tensor):
        return like.new_zeros((rows, *like.shape[1:]))
    return np.zeros((rows, *np.shape(like)[1:]), dtype=np.asarray(like).dtype)


def _index(x: Any, rows: np.ndarray) -> Any:
    return x[torch.as_tensor(rows)] if isinstance(x, torch.Tensor) else np.asarray(x)[rows]


def by_blocks(fn: Callable[..., Any], inputs: Sequence[Any], keys: np.ndarray | Sequence[int]) -> Any:
    """``fn(*inputs)`` computed block by block, each row at its key's place in a block of ROW_BLOCK rows.

    ``inputs`` are tensors or arrays whose first dimension is the rows, ``keys`` the rows' scene keys
    (distinct, >= 0). ``fn`` returns one tensor / array or a tuple of them, each with the rows first.
    Returns the same structure for the given rows, in their order.
    """
    keys = np.asarray(keys, dtype=np.int64)
    blocks, places = np.divmod(keys, ROW_BLOCK)
    outputs: list[Any] | None = None
    single = False
    for block in np.unique(blocks):
        rows = np.flatnonzero(blocks == block)
        at = places[rows]
        whole = len(rows) == ROW_BLOCK and rows[-1] - rows[0] == ROW_BLOCK - 1 and (np.diff(at) == 1).all()
        if whole:  # the block is a contiguous slice in key order: no copy
            block_inputs = [x[rows[0] : rows[0] + ROW_BLOCK] for x in inputs]
        else:
            block_inputs = []
            for x in inputs:
                buffer = _zeros(x, ROW_BLOCK)
                buffer[torch.as_tensor(at) if isinstance(buffer, torch.Tensor) else at] = _index(x, rows)
                block_inputs.append(buffer)
        out = fn(*block_inputs)
        if outputs is None:
            single = not isinstance(out, tuple)
            outputs = [_zeros(o, len(keys)) for o in ((out,) if single else out)]
        for target, value in zip(outputs, (out,) if single else out):
            picked = value if whole else _index(value, at)
            if isinstance(target, torch.Tensor):
                target[torch.as_tensor(rows)] = picked
            else:
                target[rows] = picked
    assert outputs is not None, "by_blocks: no rows"
    return outputs[0] if single else tuple(outputs)
