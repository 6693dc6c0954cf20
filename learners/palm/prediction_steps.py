"""The gradient steps of PALM's test-time adaptation (:mod:`learners.palm.adaptation`): a copy of a
policy whose prediction network descends L_pred (+ its KL) on given windows, the loss it is scored by, and how far it moved the latent.

- :class:`PredictionAdapter`: the copy and its optimizer (``"sgd"``: exactly theta - delta * grad, the
  paper's Algorithm 2; ``"adam"``: a fresh Adam), one full-batch step at a time, each seeded;
- :func:`optimize_encoder`: ``steps`` steps, keeping the last or the lowest-loss one;
- :func:`loss_value`, :func:`latent_shift`: the adaptation loss (z = mu) and the latent's drift.
"""

from __future__ import annotations

import copy
from typing import Any, Callable

import torch
from tensordict import TensorDict

from assistive_marl.randomness import derive_seed
from learners.palm.losses import PredictionLoss
from learners.policy import TrainedPolicy

__all__ = ["OPTIMIZERS", "PARAMETERS", "PredictionAdapter", "copy_policy", "descend", "latent_shift", "loss_value", "optimize_encoder"]

OPTIMIZERS = ("sgd", "adam")  #: "sgd": theta - delta * grad (Algorithm 2); "adam": a fresh Adam per adaptation
PARAMETERS = ("encoder", "decoder", "both")  #: what the steps change


def loss_value(model: Any, data: TensorDict, kl_coeff: float) -> float:
    """The adaptation loss of ``model``'s prediction network on ``data``, with z = mu (no sampling):
    L_pred + its KL."""
    was_training = model.encoder.training
    model.encoder.eval()
    with torch.no_grad():
        value = float(_objective(_prediction_loss(model, kl_coeff), data))
    model.encoder.train(was_training)
    return value


def latent_shift(base: torch.nn.Module, encoder: torch.nn.Module, data: TensorDict) -> dict[str, float]:
    """How far ``encoder``'s latent mean is from ``base``'s on ``data``'s windows (mean Euclidean norm),
    and ``base``'s posterior sigma (its mean over windows and dims)."""
    with torch.no_grad():
        mu_0, log_sigma_0, _ = base(data["history"], sample=False)
        mu, _, _ = encoder(data["history"], sample=False)
    return {"latent_shift": float((mu - mu_0).norm(dim=-1).mean()), "sigma": float(log_sigma_0.exp().mean())}


def _prediction_loss(model: Any, kl_coeff: float) -> PredictionLoss:
    loss = PredictionLoss(model.encoder, model.decoder, kl_coeff)
    loss.set_keys(history="history", human_action="human_action")  # the robot rollout's flat keys
    return loss


def _objective(loss: PredictionLoss, data: TensorDict) -> torch.Tensor:
    out = loss(data)
    return out["loss_pred"] + out["loss_kl"]


def copy_policy(policy: TrainedPolicy, record: dict[str, Any] | None = None) -> TrainedPolicy:
    """A copy of ``policy`` ready to play (its ``adaptation`` = ``record`` when given)."""
    out = TrainedPolicy(copy.deepcopy(policy.model))
    out.model.eval()
    out.reset(1)
    if record is not None:
        out.adaptation = record
    return out


class PredictionAdapter:
    """A copy of a policy whose prediction network takes gradient steps on L_pred (+ its KL); the
    original policy is left as it was.

    Step k's latent samples come from torch seeded ``derive_seed(seed, "adaptation-steps", k)`` (the
    global RNG is restored after), so an adaptation does not depend on what the process ran before."""

    def __init__(self, policy: TrainedPolicy, *, lr: float, kl_coeff: float, optimizer: str = "sgd",
                 parameters: str = "encoder", seed: int = 0) -> None:
        self.policy = copy_policy(policy)
        self.loss = _prediction_loss(self.policy.model, kl_coeff)
        chosen = {"encoder": [self.loss.encoder], "decoder": [self.loss.decoder], "both": [self.loss.encoder, self.loss.decoder]}
        if parameters not in chosen:
            raise ValueError(f"algorithm2 parameters: expected one of {PARAMETERS}, got {parameters!r}")
        params = [p for module in chosen[parameters] for p in module.parameters()]
        if optimizer == "sgd":  # no momentum, no weight decay: exactly theta - lr * grad
            self.optimizer: torch.optim.Optimizer = torch.optim.SGD(params, lr=lr)
        elif optimizer == "adam":
            self.optimizer = torch.optim.Adam(params, lr=lr)
        else:
            raise ValueError(f"algorithm2 optimizer: expected one of {OPTIMIZERS}, got {optimizer!r}")
        self.lr, self.kl_coeff, self.seed = lr, kl_coeff, seed
        self.steps = 0
        self.base = copy.deepcopy(policy.model.encoder).eval()  # the unadapted encoder: the shift's reference

    def value(self, data: TensorDict) -> float:
        """The adaptation loss on ``data`` with z = mu (no sampling)."""
        return loss_value(self.policy.model, data, self.kl_coeff)

    def step(self, data: TensorDict) -> None:
        """One full-batch step on ``data``."""
        if self.lr <= 0:
            return
        self.loss.encoder.train()
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(derive_seed(self.seed, "adaptation-steps", self.steps))
            self.optimizer.zero_grad()
            _objective(self.loss, data).backward()
            self.optimizer.step()
        self.steps += 1
        self.loss.encoder.eval()

    def latent_shift(self, data: TensorDict) -> dict[str, float]:
        """:func:`latent_shift` of the adapted encoder from the unadapted one."""
        return latent_shift(self.base, self.loss.encoder, data)

    def snapshot(self) -> TrainedPolicy:
        """A copy of the adapted policy as it is now, ready to play."""
        return copy_policy(self.policy)


def optimize_encoder(policy: TrainedPolicy, data: TensorDict, lr: float, steps: int, kl_coeff: float,
                     seed: int = 0, *, optimizer: str = "sgd", parameters: str = "encoder", keep: str = "lowest") -> TrainedPolicy:
    """A copy of ``policy`` after ``steps`` full-batch steps on ``data``: the one after the last step
    (``keep="last"``) or after the step with the lowest loss on ``data`` (``"lowest"``). ``lr`` 0
    returns the copy unadapted. Its ``adaptation`` records the losses, the step kept and the shift."""
    return descend(policy, data, lr, steps, kl_coeff, seed, optimizer, parameters, keep)


def descend(policy: TrainedPolicy, data: TensorDict, lr: float, steps: int, kl_coeff: float,
             seed: int, optimizer: str, parameters: str, keep: str,
             each: Callable[[int, TrainedPolicy], None] | None = None) -> TrainedPolicy:
    """:func:`optimize_encoder`, and ``each(k, policy after step k)`` for k = 1..steps."""
    adapter = PredictionAdapter(policy, lr=lr, kl_coeff=kl_coeff, optimizer=optimizer, parameters=parameters, seed=seed)
    before = adapter.value(data)
    best, best_step, best_policy = before, 0, adapter.snapshot()
    last = steps if lr > 0 else 0
    for k in range(1, last + 1):
        adapter.step(data)
        value = adapter.value(data)
        kept = keep == "last" or k == 1 or value < best
        if each is None and not kept:
            continue  # a copy only of what is scored or kept
        current = adapter.snapshot()
        current.adaptation = {"lr": lr, "steps": k, "loss_after": value}
        if each is not None:
            each(k, current)
        if kept:
            best, best_step, best_policy = value, k, current
    best_policy.adaptation = {"loss_before": before, "loss_after": best, "steps": best_step, "lr": lr,
                              **latent_shift(adapter.base, best_policy.model.encoder, data)}
    return best_policy
