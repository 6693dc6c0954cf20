"""The built-in learners: ``palm``, ``rnn``, ``mlp`` and ``oracle``, and PALM's test-time adaptation.

``palm``, ``rnn`` and ``mlp`` train with :func:`learners.robot_learning.train_robot` (PPO + BC with
DAgger labels; L_pred for palm). ``oracle`` trains nothing: it is each member's co-optimized expert,
which observes the task; its normalized reward is 1 by construction.

Test-time adaptation (Algorithm 2, :func:`adapt_encoder`): roll out the trained robot with the new
human for ``adapt_episodes`` episodes (25, i.e. 2,500 steps), then take 1 to ``adapt_steps`` (5)
full-batch Adam steps on L_pred (with its KL) at ``adapt_lr`` (1e-4) on the encoder alone, and keep
the encoder after the step with the lowest L_pred on that data (evaluated with z = mu).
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

__all__ = ["PALMConfig", "PALMLearner", "RNNLearner", "MLPLearner", "OracleLearner", "adapt_encoder", "load_trained"]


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


def adapt_encoder(policy: RobotPolicyModel, population: Any, member: Any, config: PALMConfig) -> RobotPolicyModel:
    """Algorithm 2 on a copy of ``policy``: the original is left as it was."""
    adapted = RobotPolicyModel(copy.deepcopy(policy.nets), policy.net_config, policy.mode)
    # the copied actor net holds the copied encoder; point the dict's entry at the same module
    encoder = adapted.nets["net"].encoder
    decoder = adapted.nets["decoder"]
    episodes = config.adapt_episodes
    env = FrozenHumanVectorEnv(population, members=[member], num_envs=episodes, seed=config.seed + 7)
    windows, targets = [], []
    try:
        obs, info = env.reset(seed=config.seed + 7, assign=[0] * episodes)
        adapted.reset(episodes)
        for _ in range(env.max_steps):
            action = adapted.act(obs)
            windows.append(adapted.window.buffer.clone())
            obs, _, _, _, info = env.step(action)
            targets.append(torch.as_tensor(info["human_action"], dtype=torch.float32))
            adapted.record(info["human_action"], action)
    finally:
        env.close()
    data = TensorDict({"history": torch.cat(windows), "human_action": torch.cat(targets)}, batch_size=[len(windows) * episodes])
    loss = PredictionLoss(encoder, decoder, config.kl_coeff, history_key="history", target_key="human_action")
    optimizer = torch.optim.Adam(encoder.parameters(), lr=config.adapt_lr)

    def evaluate() -> float:
        encoder.eval()
        with torch.no_grad():
            out = loss(data)
        encoder.train()
        return float(out["loss_pred"] + out["loss_kl"])

    before = evaluate()
    best, best_state, best_step = None, None, 0
    for step in range(1, config.adapt_steps + 1):
        out = loss(data)
        optimizer.zero_grad()
        (out["loss_pred"] + out["loss_kl"]).backward()
        optimizer.step()
        value = evaluate()
        if best is None or value < best:
            best, best_state, best_step = value, copy.deepcopy(encoder.state_dict()), step
    encoder.load_state_dict(best_state)
    encoder.eval()
    adapted.adaptation = {"loss_before": before, "loss_after": best, "steps": best_step}
    adapted.reset(1)
    return adapted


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


def as_numpy_policy(policy: Any) -> Any:
    """What evaluation calls: the trained model, or the string marker for the expert."""
    return "expert" if isinstance(policy, ExpertPolicy) else policy


def mean_over(values: list[float]) -> tuple[float, float]:
    return float(np.mean(values)), float(np.std(values))
