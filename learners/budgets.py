"""Training budgets named once (numbers only, no torch: the command line reads them at start-up)."""

from __future__ import annotations

from typing import Any

__all__ = ["PAPER_BUDGET"]

#: the paper's training budget (its D.2): 200 iterations of 19,200 transitions (192 scenes of 100
#: steps), each fed 30 times in 20 mini-batches, at a learning rate of 5e-5; the paper presets and
#: ``assistive-marl bench --learner`` use it
PAPER_BUDGET: dict[str, Any] = {"iterations": 200, "num_envs": 192, "epochs": 30, "minibatches": 20, "lr": 5e-5}
