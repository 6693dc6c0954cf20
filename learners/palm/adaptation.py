"""PALM's test-time adaptation (Algorithm 2): fit the encoder to one new human from a few episodes.

Roll out the trained robot with the new human for ``adapt_episodes`` episodes (25, i.e. 2,500
steps), then take 1 to ``adapt_steps`` (5) full-batch Adam steps on L_pred (with its KL) at
``adapt_lr`` (1e-4) on the encoder alone, and keep the encoder after the step with the lowest L_pred
on that data (evaluated with z = mu). The learning rate is chosen on D_train humans only
(:func:`select_adaptation_lr`: mini train and mini eval sets of ``adapt_episodes`` episodes each, for
``adapt_select_members`` members), never on D_test; every evaluation protocol (``reproduce``,
``eval --adapt``) does so before adapting to the OOD humans.

Three safeguards beyond the paper, all off by default (measured in docs/results.md, section 5):

- ``adapt_select_by="return"`` chooses the rate by the adapted policy's mean return on the mini eval
  episodes instead of by L_pred, with 0 (no adaptation) among the candidates, so a rate that lowers
  L_pred but moves the latent off what the policy head reads loses to leaving the encoder alone.
- ``adapt_accept`` keeps the adapted encoder for a human only if the robot's mean return over
  ``adapt_episodes`` further episodes with it is at least that of the adaptation episodes: it reads
  the task's reward at test time, which Algorithm 2 does not, and doubles the episodes with the human.
- ``adapt_anchor_coeff`` > 0 adds ``coeff * mean ||mu - mu_0||^2`` to the adaptation loss, mu_0 the
  unadapted encoder's latent mean on the same windows: a trust region around the latent the policy
  was trained on.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict

from learners.api import HumanPopulation
from assistive_marl.randomness import derive_seed
from learners.palm.losses import PredictionLoss
from learners.rollout import Step, play_scenes
from learners.trainer import TrainedPolicy

__all__ = ["adapt_encoder", "collect_prediction_data", "play_with_member", "select_adaptation_lr"]


def collect_prediction_data(policy: TrainedPolicy, population: HumanPopulation, member: Any, episodes: int, seed: int) -> TensorDict:
    """Windows and the human's actions from ``episodes`` episodes of ``policy`` with one member."""
    return play_with_member(policy, population, member, episodes, seed)[0]


def play_with_member(policy: TrainedPolicy, population: HumanPopulation, member: Any, episodes: int,
                     seed: int) -> tuple[TensorDict, float]:
    """:func:`collect_prediction_data`'s windows and human actions (step-major: every scene's step 0,
    then step 1, ...), and the episodes' mean return; the episodes play under the scene budget."""
    windows: dict[int, torch.Tensor] = {}
    targets: dict[int, torch.Tensor] = {}
    returns = np.zeros(episodes)

    def keep(step: Step, part: slice) -> None:
        window = policy.inputs[0]  # the window the policy read at this step
        if step.t not in windows:
            windows[step.t] = window.new_zeros((episodes, *window.shape[1:]))
            targets[step.t] = torch.zeros((episodes, step.next_info["human_action"].shape[-1]))
        windows[step.t][part] = window
        targets[step.t][part] = torch.as_tensor(step.next_info["human_action"], dtype=torch.float32)
        returns[part] += step.reward

    play_scenes(population, [member], policy, np.zeros(episodes, dtype=np.int64), seed=seed, on_step=keep)
    steps = sorted(windows)
    data = TensorDict({"history": torch.cat([windows[t] for t in steps]), "human_action": torch.cat([targets[t] for t in steps])},
                      batch_size=[len(steps) * episodes])
    return data, float(returns.sum()) / episodes


def _adaptation_loss(loss: PredictionLoss, data: TensorDict, anchor: torch.Tensor | None, anchor_coeff: float) -> torch.Tensor:
    """L_pred + its KL, plus ``anchor_coeff`` times the latent mean's squared drift from ``anchor``."""
    out = loss(data)
    total = out["loss_pred"] + out["loss_kl"]
    if anchor is not None and anchor_coeff > 0:
        mu, _, _ = loss.encoder(data["history"], sample=False)
        total = total + anchor_coeff * (mu - anchor).pow(2).sum(-1).mean()
    return total


def _prediction_value(loss: PredictionLoss, data: TensorDict, anchor: torch.Tensor | None = None, anchor_coeff: float = 0.0) -> float:
    encoder = loss.encoder
    encoder.eval()
    with torch.no_grad():
        value = _adaptation_loss(loss, data, anchor, anchor_coeff)
    encoder.train()
    return float(value)


def _prediction_loss(policy: TrainedPolicy, kl_coeff: float) -> PredictionLoss:
    return PredictionLoss(policy.model.encoder, policy.model.decoder, kl_coeff, history_key="history", target_key="human_action")


def _descend(loss: PredictionLoss, data: TensorDict, optimizer: torch.optim.Optimizer, steps: int,
             anchor: torch.Tensor | None, anchor_coeff: float) -> tuple[float, dict[str, torch.Tensor], int]:
    """``steps`` full-batch steps; the lowest loss after a step, the encoder's state then, and which step."""
    best, best_state, best_step = float("inf"), None, 0
    for step in range(1, steps + 1):
        optimizer.zero_grad()
        _adaptation_loss(loss, data, anchor, anchor_coeff).backward()
        optimizer.step()
        value = _prediction_value(loss, data, anchor, anchor_coeff)
        if best_state is None or value < best:
            best, best_state, best_step = value, copy.deepcopy(loss.encoder.state_dict()), step
    return best, best_state, best_step


def optimize_encoder(policy: TrainedPolicy, data: TensorDict, lr: float, steps: int, kl_coeff: float,
                     anchor_coeff: float = 0.0, seed: int = 0) -> TrainedPolicy:
    """A copy of ``policy`` whose encoder took 1..steps Adam steps on L_pred (plus the latent anchor
    when ``anchor_coeff`` > 0); the lowest-loss one is kept. ``lr`` 0 returns the copy unadapted.
    The steps' latent samples come from ``seed`` (the global torch RNG is left as it was), so an
    adaptation does not depend on what the process ran before it."""
    adapted = TrainedPolicy(copy.deepcopy(policy.model))
    loss = _prediction_loss(adapted, kl_coeff)
    encoder = loss.encoder
    anchor = None
    if anchor_coeff > 0:
        encoder.eval()
        with torch.no_grad():
            anchor, _, _ = encoder(data["history"], sample=False)
        encoder.train()
    before = _prediction_value(loss, data, anchor, anchor_coeff)
    best, best_step = before, 0
    if lr > 0:
        optimizer = torch.optim.Adam(encoder.parameters(), lr=lr)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            best, best_state, best_step = _descend(loss, data, optimizer, steps, anchor, anchor_coeff)
        encoder.load_state_dict(best_state)
    encoder.eval()
    adapted.adaptation = {"loss_before": before, "loss_after": best, "steps": best_step, "lr": lr}
    adapted.reset(1)
    return adapted


def adapt_encoder(policy: TrainedPolicy, population: HumanPopulation, member: Any, config: Any) -> TrainedPolicy:
    """Algorithm 2 on a copy of ``policy``: the original is left as it was. With ``adapt_accept``, the
    adapted copy then plays ``adapt_episodes`` more episodes with the human and is kept only if their
    mean return is at least that of the adaptation episodes (else an unadapted copy is returned)."""
    data, before = play_with_member(policy, population, member, config.adapt_episodes, derive_seed(config.seed, "adaptation-data"))
    adapted = optimize_encoder(policy, data, config.adapt_lr, config.adapt_steps, config.kl_coeff, config.adapt_anchor_coeff,
                               seed=derive_seed(config.seed, "adaptation-steps"))
    if config.adapt_accept and adapted.adaptation["steps"] > 0:
        _, after = play_with_member(adapted, population, member, config.adapt_episodes, derive_seed(config.seed, "adaptation-check"))
        adapted.adaptation.update(return_before=before, return_after=after, accepted=after >= before)
        if after < before:  # the unadapted copy, with the record of the rejected adaptation
            kept = optimize_encoder(policy, data, 0.0, 0, config.kl_coeff)
            kept.adaptation.update(rejected=adapted.adaptation)
            return kept
    return adapted


SELECTION_CRITERIA = ("pred_loss", "return")


def select_adaptation_lr(policy: TrainedPolicy, population: HumanPopulation, config: Any) -> dict[str, Any]:
    """Choose the adaptation learning rate among ``config.adapt_lr_candidates`` on D_train humans only
    (never D_test), as the paper does: for the first ``config.adapt_select_members`` train members,
    adapt on a mini train set of ``adapt_episodes`` episodes and score the result on a separate mini
    eval set of as many. ``adapt_select_by="pred_loss"`` (the paper's): the lowest mean L_pred on the
    mini eval windows wins. ``"return"``: 0 (no adaptation) joins the candidates, each adapted policy
    plays the mini eval episodes itself, and the highest mean return wins."""
    by_return = config.adapt_select_by == "return"
    chosen = population.members("train")[: config.adapt_select_members]
    candidates = ((0.0,) if by_return else ()) + tuple(lr for lr in config.adapt_lr_candidates if not (by_return and lr == 0))
    scores: dict[float, list[float]] = {lr: [] for lr in candidates}
    for index, member in enumerate(chosen):
        train_seed, eval_seed = derive_seed(config.seed, "selection-train", index), derive_seed(config.seed, "selection-eval", index)
        mini_train = collect_prediction_data(policy, population, member, config.adapt_episodes, train_seed)
        mini_eval = None if by_return else collect_prediction_data(policy, population, member, config.adapt_episodes, eval_seed)
        for lr in scores:
            adapted = optimize_encoder(policy, mini_train, lr, config.adapt_steps, config.kl_coeff, config.adapt_anchor_coeff,
                                       seed=derive_seed(config.seed, "selection-steps", index))
            if by_return:
                scores[lr].append(play_with_member(adapted, population, member, config.adapt_episodes, eval_seed)[1])
            else:
                scores[lr].append(_prediction_value(_prediction_loss(adapted, config.kl_coeff), mini_eval))
    means = {lr: float(np.mean(v)) for lr, v in scores.items()}
    best = (max if by_return else min)(means, key=means.get)
    return {"lr": best, "by": config.adapt_select_by, ("eval_return" if by_return else "eval_loss"): means}
