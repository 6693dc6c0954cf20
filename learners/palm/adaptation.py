"""PALM's test-time adaptation (Algorithm 2): fit the encoder to one new human from a few episodes.

Roll out the trained robot with the new human for ``adapt_episodes`` episodes (25, i.e. 2,500
steps), then take 1 to ``adapt_steps`` (5) full-batch Adam steps on L_pred (with its KL) at
``adapt_lr`` (1e-4) on the encoder alone, and keep the encoder after the step with the lowest L_pred
on that data (evaluated with z = mu). The learning rate is chosen on D_train humans only
(:func:`select_adaptation_lr`: mini train and mini eval sets of ``adapt_episodes`` episodes each, for
``adapt_select_members`` members), never on D_test; every evaluation protocol (``reproduce``,
``eval --adapt``) does so before adapting to the OOD humans.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict

from learners.api import HumanPopulation
from learners.frozen import FrozenHumanVectorEnv
from learners.palm.losses import PredictionLoss
from learners.rollout import Step, play_episode
from learners.trainer import TrainedPolicy

__all__ = ["adapt_encoder", "collect_prediction_data", "select_adaptation_lr"]


def collect_prediction_data(policy: TrainedPolicy, population: HumanPopulation, member: Any, episodes: int, seed: int) -> TensorDict:
    """Windows and the human's actions from ``episodes`` episodes of ``policy`` with one member."""
    env = FrozenHumanVectorEnv(population, members=[member], num_envs=episodes, seed=seed)
    windows, targets = [], []

    def keep(step: Step) -> None:
        windows.append(policy.inputs[0])  # the window the policy read at this step
        targets.append(torch.as_tensor(step.next_info["human_action"], dtype=torch.float32))

    try:
        play_episode(env, policy, seed=seed, assign=[0] * episodes, on_step=keep)
    finally:
        env.close()
    return TensorDict({"history": torch.cat(windows), "human_action": torch.cat(targets)}, batch_size=[len(windows) * episodes])


def _prediction_value(loss: PredictionLoss, data: TensorDict) -> float:
    encoder = loss.encoder
    encoder.eval()
    with torch.no_grad():
        out = loss(data)
    encoder.train()
    return float(out["loss_pred"] + out["loss_kl"])


def _prediction_loss(policy: TrainedPolicy, kl_coeff: float) -> PredictionLoss:
    return PredictionLoss(policy.model.encoder, policy.model.decoder, kl_coeff, history_key="history", target_key="human_action")


def optimize_encoder(policy: TrainedPolicy, data: TensorDict, lr: float, steps: int, kl_coeff: float) -> TrainedPolicy:
    """A copy of ``policy`` whose encoder took 1..steps Adam steps on L_pred; the lowest-loss one is kept."""
    adapted = TrainedPolicy(copy.deepcopy(policy.model))
    loss = _prediction_loss(adapted, kl_coeff)
    encoder = loss.encoder
    optimizer = torch.optim.Adam(encoder.parameters(), lr=lr)
    before = _prediction_value(loss, data)
    best, best_state, best_step = None, None, 0
    for step in range(1, steps + 1):
        out = loss(data)
        optimizer.zero_grad()
        (out["loss_pred"] + out["loss_kl"]).backward()
        optimizer.step()
        value = _prediction_value(loss, data)
        if best is None or value < best:
            best, best_state, best_step = value, copy.deepcopy(encoder.state_dict()), step
    encoder.load_state_dict(best_state)
    encoder.eval()
    adapted.adaptation = {"loss_before": before, "loss_after": best, "steps": best_step, "lr": lr}
    adapted.reset(1)
    return adapted


def adapt_encoder(policy: TrainedPolicy, population: HumanPopulation, member: Any, config: Any) -> TrainedPolicy:
    """Algorithm 2 on a copy of ``policy``: the original is left as it was."""
    data = collect_prediction_data(policy, population, member, config.adapt_episodes, config.seed + 7)
    return optimize_encoder(policy, data, config.adapt_lr, config.adapt_steps, config.kl_coeff)


def select_adaptation_lr(policy: TrainedPolicy, population: HumanPopulation, config: Any) -> dict[str, Any]:
    """Choose the adaptation learning rate among ``config.adapt_lr_candidates`` on D_train humans only
    (never D_test), as the seed does: for the first ``config.adapt_select_members`` train members,
    adapt on a mini train set of ``adapt_episodes`` episodes and score L_pred on a separate mini eval
    set of as many; the rate with the lowest mean eval loss wins."""
    chosen = population.members("train")[: config.adapt_select_members]
    scores: dict[float, list[float]] = {lr: [] for lr in config.adapt_lr_candidates}
    for index, member in enumerate(chosen):
        mini_train = collect_prediction_data(policy, population, member, config.adapt_episodes, 1_000 + index)
        mini_eval = collect_prediction_data(policy, population, member, config.adapt_episodes, 2_000 + index)
        for lr in scores:
            adapted = optimize_encoder(policy, mini_train, lr, config.adapt_steps, config.kl_coeff)
            scores[lr].append(_prediction_value(_prediction_loss(adapted, config.kl_coeff), mini_eval))
    means = {lr: float(np.mean(v)) for lr, v in scores.items()}
    return {"lr": min(means, key=means.get), "eval_loss": means}
