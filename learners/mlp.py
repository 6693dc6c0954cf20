"""Plain MLPs described by data: what archives and checkpoints store, loadable with torch alone.

Nothing here imports torchrl, so a frozen population human rebuilds from its config and weights
without the training code.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn

__all__ = ["ACTIVATIONS", "MLPConfig", "build_mlp", "deterministic_action"]

ACTIVATIONS = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU}


@dataclass(frozen=True)
class MLPConfig:
    """An MLP: ``in_dim`` -> hidden layers -> ``out_dim``."""

    in_dim: int
    out_dim: int
    hidden: tuple[int, ...] = (64, 64)
    activation: str = "tanh"

    def as_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "MLPConfig":
        unknown = set(data) - {"in_dim", "out_dim", "hidden", "activation"}
        if unknown:
            raise ValueError(f"MLPConfig: unknown keys {sorted(unknown)}")
        if data.get("activation", "tanh") not in ACTIVATIONS:
            raise ValueError(f"MLPConfig.activation: expected one of {sorted(ACTIVATIONS)}, got {data['activation']!r}")
        return cls(int(data["in_dim"]), int(data["out_dim"]), tuple(int(h) for h in data.get("hidden", (64, 64))),
                   data.get("activation", "tanh"))


def build_mlp(config: MLPConfig) -> nn.Sequential:
    layers: list[nn.Module] = []
    width = config.in_dim
    for hidden in config.hidden:
        layers += [nn.Linear(width, hidden), ACTIVATIONS[config.activation]()]
        width = hidden
    layers.append(nn.Linear(width, config.out_dim))
    return nn.Sequential(*layers)



@torch.no_grad()
def deterministic_action(mlp: nn.Sequential, observation: torch.Tensor) -> torch.Tensor:
    """An actor MLP's mode-like action: tanh of the Gaussian's mean (the first half of its output)."""
    loc, _ = mlp(observation).chunk(2, dim=-1)
    return torch.tanh(loc)
