"""The built-in learners: ``palm``, ``rnn``, ``mlp`` and ``oracle``, and PALM's test-time adaptation.

``palm``, ``rnn`` and ``mlp`` train with :func:`learners.robot_learning.train_robot` (PPO + BC with
DAgger labels; L_pred for palm). ``oracle`` trains nothing: it is each member's co-optimized expert,
which observes the task; its normalized reward is 1 by construction.

Test-time adaptation (Algorithm 2, :func:`adapt_encoder`): roll out the trained robot with the new
human for ``adapt_episodes`` episodes (25, i.e. 2,500 steps), then take 1 to ``adapt_steps`` (5)
full-batch Adam steps on L_pred (with its KL) at ``adapt_lr`` (1e-4) on the encoder alone, and keep
the encoder after the step with the lowest L_pred on that data (evaluated with z = mu). The learning
rate is chosen on D_train humans only (:func:`select_adaptation_lr`: mini train and mini eval sets
of 25 episodes each), never on D_test; ``reproduce`` does so before adapting to the OOD humans.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import os
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict

from learners.base import Learner, register_learner
from learners.checkpoint import load_checkpoint
from learners.frozen import FrozenHumanVectorEnv
from learners.palm.losses import PredictionLoss
from learners.palm.modules import PALMNetConfig
from learners.robot_learning import RobotLearnerConfig, RobotPolicyModel, train_robot
from learners.robot_nets import build_robot_nets

__all__ = [
    "PALMConfig", "PALMLearner", "RNNLearner", "MLPLearner", "OracleLearner", "adapt_encoder", "load_trained",
    "select_adaptation_lr", "collect_prediction_data",
]


@dataclasses.dataclass
class PALMConfig(RobotLearnerConfig):
    adapt_episodes: int = 25  #: episodes with the new human before adapting (the paper: 25)
    adapt_lr: float = 1e-4  #: learning rate of the encoder's test-time steps (the paper: 1e-4)
    adapt_steps: int = 5  #: at most this many steps; the lowest-loss one is kept (the paper: 1 to 5)


class _TrainedLearner(Learner):
    mode = ""

    def train(self, population: Any, run_dir: str) -> RobotPolicyModel:
        os.makedirs(run_dir, exist_ok=True)
        with open(os.path.join(run_dir, "learner.json"), "w", encoding="utf-8") as handle:
            json.dump({"learner": self.name, "config": dataclasses.asdict(self.config)}, handle, indent=2)
        return train_robot(population, run_dir, self.mode, self.config)


@register_learner
class PALMLearner(_TrainedLearner):
    name = "palm"
    mode = "palm"
    config_class = PALMConfig

    def adapt(self, policy: RobotPolicyModel, population: Any, member: Any) -> RobotPolicyModel:
        return adapt_encoder(policy, population, member, self.config)


@register_learner
class RNNLearner(_TrainedLearner):
    name = "rnn"
    mode = "rnn"
    config_class = RobotLearnerConfig


@register_learner
class MLPLearner(_TrainedLearner):
    name = "mlp"
    mode = "mlp"
    config_class = RobotLearnerConfig


class ExpertPolicy:
    """Marker for evaluation: act as each scene's member expert (it sees the task)."""


@register_learner
class OracleLearner(Learner):
    name = "oracle"

    def train(self, population: Any, run_dir: str) -> ExpertPolicy:
        return ExpertPolicy()


def collect_prediction_data(policy: RobotPolicyModel, population: Any, member: Any, episodes: int, seed: int) -> TensorDict:
    """Windows and the human's actions from ``episodes`` episodes of ``policy`` with one member."""
    env = FrozenHumanVectorEnv(population, members=[member], num_envs=episodes, seed=seed)
    windows, targets = [], []
    try:
        obs, info = env.reset(seed=seed, assign=[0] * episodes)
        policy.reset(episodes)
        for _ in range(env.max_steps):
            action = policy.act(obs)
            windows.append(policy.window.buffer.clone())
            obs, _, _, _, info = env.step(action)
            targets.append(torch.as_tensor(info["human_action"], dtype=torch.float32))
            policy.record(info["human_action"], action)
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


def _optimize_encoder(policy: RobotPolicyModel, data: TensorDict, lr: float, steps: int, kl_coeff: float) -> RobotPolicyModel:
    """A copy of ``policy`` whose encoder took 1..steps Adam steps on L_pred; the lowest-loss one is kept."""
    adapted = RobotPolicyModel(copy.deepcopy(policy.nets), policy.net_config, policy.mode)
    encoder = adapted.nets["net"].encoder  # the copied actor's encoder
    loss = PredictionLoss(encoder, adapted.nets["decoder"], kl_coeff, history_key="history", target_key="human_action")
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


def adapt_encoder(policy: RobotPolicyModel, population: Any, member: Any, config: PALMConfig) -> RobotPolicyModel:
    """Algorithm 2 on a copy of ``policy``: the original is left as it was."""
    data = collect_prediction_data(policy, population, member, config.adapt_episodes, config.seed + 7)
    return _optimize_encoder(policy, data, config.adapt_lr, config.adapt_steps, config.kl_coeff)


def select_adaptation_lr(
    policy: RobotPolicyModel, population: Any, config: PALMConfig, candidates: tuple[float, ...] = (1e-4, 3e-4, 1e-3),
    members: int = 3,
) -> dict[str, Any]:
    """Choose the adaptation learning rate on D_train humans only (never D_test), as the seed does:
    for a few train members, adapt on a mini train set of ``adapt_episodes`` episodes and score
    L_pred on a separate mini eval set of as many; the rate with the lowest mean eval loss wins."""
    chosen = population.members("train")[:members]
    scores = {lr: [] for lr in candidates}
    for index, member in enumerate(chosen):
        mini_train = collect_prediction_data(policy, population, member, config.adapt_episodes, 1_000 + index)
        mini_eval = collect_prediction_data(policy, population, member, config.adapt_episodes, 2_000 + index)
        for lr in candidates:
            adapted = _optimize_encoder(policy, mini_train, lr, config.adapt_steps, config.kl_coeff)
            loss = PredictionLoss(adapted.nets["net"].encoder, adapted.nets["decoder"], config.kl_coeff,
                                  history_key="history", target_key="human_action")
            scores[lr].append(_prediction_value(loss, mini_eval))
    means = {lr: float(np.mean(v)) for lr, v in scores.items()}
    return {"lr": min(means, key=means.get), "eval_loss": means}


def load_trained(run_dir: str) -> RobotPolicyModel:
    """Rebuild a trained policy from its run directory (the checkpoint carries the network config)."""
    pointer = os.path.join(run_dir, "checkpoints", "latest.json")
    if not os.path.isfile(pointer):
        raise ValueError(f"{run_dir}: no checkpoints/latest.json: not a trained run, or not finished")
    with open(pointer, encoding="utf-8") as handle:
        name = json.load(handle)["name"]
    with open(os.path.join(run_dir, "checkpoints", name + ".json"), encoding="utf-8") as handle:
        extra = json.load(handle)["extra"]
    net_config = PALMNetConfig(**extra["net_config"])
    nets = build_robot_nets(net_config, extra["mode"])
    modules = {k: v for k, v in nets.items() if k in ("actor", "critic", "decoder") and v is not None}
    load_checkpoint(os.path.join(run_dir, "checkpoints"), modules, {}, restore_rng=False)
    for module in modules.values():
        module.eval()
    return RobotPolicyModel(nets, net_config, extra["mode"])
