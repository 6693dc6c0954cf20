"""Plain MLPs described by data: what archives and checkpoints store, loadable with torch alone.

Nothing here imports torchrl, so a frozen population human rebuilds from its config and weights
without the training code.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch
from torch import nn

__all__ = ["ACTIVATIONS", "MLPConfig", "build_mlp", "deterministic_action", "load_mlp", "safe_tanh", "sample_tanh_normal",
           "save_mlp"]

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



def save_mlp(mlp: nn.Sequential, config: MLPConfig, path: str) -> None:
    """Weights as safetensors, with the network's config in the file's metadata.

    One metadata key only: safetensors writes its metadata map in a per-process random order, so a
    second key made the same weights hash differently from one build to the next."""
    import json

    from safetensors.torch import save_file

    tensors = {name: tensor.detach().cpu().contiguous() for name, tensor in mlp.state_dict().items()}
    save_file(tensors, path, metadata={"config": json.dumps(config.as_dict(), sort_keys=True)})


def load_mlp(path: str) -> tuple[nn.Sequential, MLPConfig]:
    """A network :func:`save_mlp` wrote (in eval mode), and its config; a ValueError that names the file otherwise."""
    import json

    from safetensors import SafetensorError, safe_open
    from safetensors.torch import load_file

    try:
        with safe_open(path, framework="pt") as handle:
            metadata = handle.metadata() or {}
        tensors = load_file(path)
    except (SafetensorError, OSError, ValueError) as err:
        raise ValueError(f"{path}: not a readable safetensors file ({err})") from None
    try:
        config = MLPConfig.from_dict(json.loads(metadata["config"]))
    except (KeyError, ValueError, TypeError) as err:
        raise ValueError(f"{path}: no valid network config in its metadata ({err})") from None
    mlp = build_mlp(config)
    try:
        mlp.load_state_dict(tensors, strict=True)
    except RuntimeError as err:
        raise ValueError(f"{path}: weights do not fit the config {config.as_dict()}: {err}") from None
    return mlp.eval(), config


_HALF_LOG_2PI = 0.5 * math.log(2 * math.pi)
_LOG_2 = math.log(2.0)


def safe_tanh(x: torch.Tensor) -> torch.Tensor:
    """tanh kept strictly inside (-1, 1), as TorchRL's safe tanh, so atanh of an action is finite."""
    limit = 1.0 - torch.finfo(x.dtype).resolution
    return torch.tanh(x).clamp(-limit, limit)


def sample_tanh_normal(loc: torch.Tensor, scale: torch.Tensor, generator: torch.Generator | None = None,
                       noise: torch.Tensor | None = None):
    """An action of TorchRL's ``TanhNormal(loc, scale, low=-1, high=1)`` and its log-probability.

    The same distribution as the ProbabilisticActor's, scored on the pre-tanh value as its
    ``rsample_and_log_prob`` does, in a few tensor ops (the distribution objects cost ~0.3 ms a call).
    ``noise``: the standard normal draw to use (shaped as ``loc``), else one from ``generator``.
    """
    if noise is None:
        noise = torch.randn(loc.shape, generator=generator, dtype=loc.dtype)
    pre_tanh = loc + scale * noise
    action = safe_tanh(pre_tanh)
    normal_log_prob = -0.5 * noise.pow(2) - scale.log() - _HALF_LOG_2PI
    log_det_jacobian = 2.0 * (_LOG_2 - pre_tanh - torch.nn.functional.softplus(-2.0 * pre_tanh))
    return action, (normal_log_prob - log_det_jacobian).sum(-1)


@torch.no_grad()
def deterministic_action(mlp: nn.Sequential, observation: torch.Tensor) -> torch.Tensor:
    """An actor MLP's deterministic action: TanhNormal's deterministic sample, tanh of the Gaussian's mean."""
    loc, _ = mlp(observation).chunk(2, dim=-1)
    return safe_tanh(loc)
