"""torch.compile against eager for the two parts of a PALM update step at the paper's mini-batch (960
windows of 4 x 12): the encoder GRU (ATen's, and the same cell written as ops, eager and compiled) and
the policy head (12 -> 100 -> 100 -> 4, tanh), forward + backward, one thread. Prints one JSON line.

    python tools/compile_bench.py
"""

import json
import time
from typing import Callable

import torch

BATCH, WINDOW, ENTRY, HIDDEN = 960, 4, 12, 64  # PALM's mini-batch at the paper's budget; its GRU's sizes


def gru_as_ops(gru: torch.nn.GRU, x: torch.Tensor) -> torch.Tensor:
    """The final hidden state of ``gru`` over ``x`` [N, w, entry], from its cell's ops (ATen's gate order)."""
    gates_in = torch.nn.functional.linear(x, gru.weight_ih_l0, gru.bias_ih_l0)
    h = x.new_zeros(x.shape[0], HIDDEN)
    for t in range(x.shape[1]):
        gates_h = torch.nn.functional.linear(h, gru.weight_hh_l0, gru.bias_hh_l0)
        in_r, in_z, in_n = gates_in[:, t].chunk(3, 1)
        h_r, h_z, h_n = gates_h.chunk(3, 1)
        reset, update = torch.sigmoid(in_r + h_r), torch.sigmoid(in_z + h_z)
        candidate = torch.tanh(in_n + reset * h_n)
        h = (h - candidate) * update + candidate
    return h


def milliseconds(function: Callable[[torch.Tensor], torch.Tensor], inputs: torch.Tensor, repetitions: int = 200) -> float:
    """Mean forward + backward time, after 10 warm-up calls."""
    for _ in range(10):
        function(inputs).pow(2).sum().backward()
    start = time.perf_counter()
    for _ in range(repetitions):
        function(inputs).pow(2).sum().backward()
    return (time.perf_counter() - start) / repetitions * 1e3


def compiled(function: Callable[[torch.Tensor], torch.Tensor], inputs: torch.Tensor) -> tuple[Callable, float]:
    """``torch.compile(function)`` and the seconds its first call (the compilation) took."""
    start = time.perf_counter()
    fast = torch.compile(function)
    fast(inputs).sum().backward()
    return fast, time.perf_counter() - start


def main() -> None:
    torch.set_num_threads(1)
    torch.manual_seed(0)
    gru = torch.nn.GRU(ENTRY, HIDDEN, batch_first=True)
    windows = torch.randn(BATCH, WINDOW, ENTRY)
    head = torch.nn.Sequential(torch.nn.Linear(8 + 4, 100), torch.nn.Tanh(), torch.nn.Linear(100, 100), torch.nn.Tanh(),
                               torch.nn.Linear(100, 4))
    features = torch.randn(BATCH, 12)

    def aten(x: torch.Tensor) -> torch.Tensor:
        return gru(x)[1][-1]

    def as_ops(x: torch.Tensor) -> torch.Tensor:
        return gru_as_ops(gru, x)

    out: dict = {"same_forward": bool(torch.equal(as_ops(windows), aten(windows)))}
    out["gru_aten_ms"] = milliseconds(aten, windows)
    out["gru_manual_eager_ms"] = milliseconds(as_ops, windows)
    fast_gru, out["gru_compile_s"] = compiled(as_ops, windows)
    out["gru_manual_compiled_ms"] = milliseconds(fast_gru, windows)
    out["head_eager_ms"] = milliseconds(head, features)
    fast_head, out["head_compile_s"] = compiled(head, features)
    out["head_compiled_ms"] = milliseconds(fast_head, features)
    print(json.dumps({k: round(v, 3) if isinstance(v, float) else v for k, v in out.items()}))


if __name__ == "__main__":
    main()
