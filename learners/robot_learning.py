"""Training a robot against frozen population humans (Algorithm 1), for PALM and its baselines.

Each iteration rolls out B scenes for one episode, every scene with a member of the train split
drawn per episode (:class:`~learners.frozen.FrozenHumanVectorEnv`), while a
:class:`~learners.palm.history.HistoryWindow` keeps each scene's last w steps. The data are
(o_t, window_t, a^R_t, log-prob, a^H_t, a^E_t, r_t); the expert action a^E_t is the member's
co-optimized robot queried on the state the learner visited (DAgger). Then ``epochs`` passes of
shuffled mini-batches minimise

    lambda_PPO (L_clip + c_V L_V - c_H H) + lambda_pred (L_pred + c_KL KL) + lambda_BC L_BC

with TorchRL's ``ClipPPOLoss`` and GAE (``torchrl.objectives.value.functional``), and PALM's
prediction and behaviour-cloning losses (``learners.palm.losses``). ``mode`` picks the network
(``learners.robot_nets``); the prediction term applies to ``palm`` only.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import time
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value.functional import generalized_advantage_estimate
from tqdm import tqdm

from learners.base import LearnerConfig
from learners.checkpoint import load_checkpoint, save_checkpoint
from learners.frozen import FrozenHumanVectorEnv
from learners.palm.history import HistoryWindow
from learners.palm.losses import BehaviourCloningLoss, PredictionLoss
from learners.palm.modules import PALMNetConfig
from learners.robot_nets import build_robot_nets

__all__ = ["RobotLearnerConfig", "RobotPolicyModel", "train_robot"]

logger = logging.getLogger(__name__)


@dataclasses.dataclass
class RobotLearnerConfig(LearnerConfig):
    iterations: int = 200  #: training iterations (the paper: 200)
    num_envs: int = 32  #: scenes per rollout; transitions per iteration = num_envs * horizon
    epochs: int = 10  #: passes over each iteration's data (the paper: 30)
    minibatches: int = 20  #: mini-batches per pass (the paper: 20)
    lr: float = 3e-4  #: Adam learning rate (the paper: 5e-5)
    gamma: float = 0.99  #: discount
    lmbda: float = 0.95  #: GAE lambda
    clip_epsilon: float = 0.2  #: PPO ratio clip
    lambda_ppo: float = 0.1  #: weight of the PPO loss
    lambda_pred: float = 0.1  #: weight of the prediction loss (palm only)
    lambda_bc: float = 1.0  #: weight of the behaviour-cloning loss
    kl_coeff: float = 0.1  #: c_KL, weight of the KL in L_pred
    window: int = 4  #: history steps the encoder reads
    latent_dim: int = 4  #: size of z
    encoder_hidden: int = 64  #: GRU hidden size
    policy_hidden: int = 100  #: policy and critic hidden size
    checkpoint_every: int = 20  #: iterations between checkpoints


class RobotPolicyModel:
    """A trained robot policy: deterministic actions from observations and the model's own history."""

    def __init__(self, nets: dict[str, Any], net_config: PALMNetConfig, mode: str) -> None:
        self.nets, self.net_config, self.mode = nets, net_config, mode
        self.window: HistoryWindow | None = None

    def reset(self, num_envs: int) -> None:
        c = self.net_config
        self.window = HistoryWindow(num_envs, c.window, c.obs_dim, c.human_act_dim, c.robot_act_dim)

    @torch.no_grad()
    def act(self, observation: np.ndarray, done: np.ndarray | None = None) -> np.ndarray:
        if self.window is None or self.window.buffer.shape[0] != observation.shape[0]:
            self.reset(observation.shape[0])
        if done is not None:
            self.window.reset(torch.as_tensor(done))
        obs = torch.as_tensor(observation, dtype=torch.float32)
        history = self.window.push(obs)
        loc, _ = self.nets["net"](history, obs)
        return torch.tanh(loc).numpy()

    def record(self, human_action: np.ndarray, robot_action: np.ndarray) -> None:
        """Tell the policy what both agents did this step (its window needs them)."""
        self.window.record(torch.as_tensor(human_action, dtype=torch.float32), torch.as_tensor(robot_action, dtype=torch.float32))


def _rollout(env: FrozenHumanVectorEnv, nets: dict[str, Any], window: HistoryWindow, seed: int | None, gamma: float, lmbda: float) -> TensorDict:
    obs, info = env.reset(seed=seed)
    window.reset()
    steps = []
    for _ in range(env.max_steps):
        observation = torch.as_tensor(obs, dtype=torch.float32)
        history = window.push(observation)
        td = TensorDict({"observation": observation, "history": history}, batch_size=[env.num_envs])
        with torch.no_grad():
            nets["actor"](td)
            nets["critic"](td)
        expert = torch.as_tensor(info["expert_action"], dtype=torch.float32)
        obs, rewards, _, truncations, info = env.step(td["action"].numpy())
        human = torch.as_tensor(info["human_action"], dtype=torch.float32)
        window.record(human, td["action"])
        td.update({"expert_action": expert, "human_action": human,
                   "reward": torch.as_tensor(rewards, dtype=torch.float32).unsqueeze(-1),
                   "done": torch.as_tensor(truncations).unsqueeze(-1)})
        steps.append(td)
    batch = torch.stack(steps, dim=1)  # [B, T]
    next_value = torch.cat((batch["state_value"][:, 1:], torch.zeros_like(batch["state_value"][:, :1])), dim=1)
    terminated = torch.zeros_like(batch["done"])
    advantage, value_target = generalized_advantage_estimate(
        gamma, lmbda, batch["state_value"], next_value, batch["reward"], batch["done"], terminated, time_dim=1
    )
    batch.set("advantage", advantage)
    batch.set("value_target", value_target)
    return batch


def train_robot(
    population: Any, run_dir: str, mode: str, config: RobotLearnerConfig, progress: bool = True
) -> RobotPolicyModel:
    """Train (or resume) a robot in ``run_dir``; returns the trained policy."""
    torch.manual_seed(config.seed)
    torch.set_num_threads(1)
    env = FrozenHumanVectorEnv(population, "train", config.num_envs, seed=config.seed)
    net_config = PALMNetConfig(
        obs_dim=env.robot_obs_dim, human_act_dim=env.human_action_dim, robot_act_dim=env.robot_action_dim,
        window=config.window, latent_dim=config.latent_dim, encoder_hidden=config.encoder_hidden,
        policy_hidden=config.policy_hidden,
    )
    nets = build_robot_nets(net_config, mode)
    ppo = ClipPPOLoss(nets["actor"], nets["critic"], clip_epsilon=config.clip_epsilon, entropy_coeff=1e-3,
                      critic_coeff=0.5, normalize_advantage=True)
    ppo.set_keys(sample_log_prob="action_log_prob", action="action", value="state_value")
    bc = BehaviourCloningLoss(action_key="loc", expert_key="expert_action")
    pred = PredictionLoss(nets["encoder"], nets["decoder"], config.kl_coeff, history_key="history",
                          target_key="human_action") if mode == "palm" else None
    parameters = list(ppo.parameters()) + ([] if pred is None else list(nets["decoder"].parameters()))
    optimizer = torch.optim.Adam(parameters, lr=config.lr)
    modules = {k: v for k, v in nets.items() if k in ("actor", "critic", "decoder") and v is not None}
    checkpoints = os.path.join(run_dir, "checkpoints")
    restored = load_checkpoint(checkpoints, modules, {"adam": optimizer})
    start = 0 if restored is None else restored[0]
    window = HistoryWindow(config.num_envs, config.window, net_config.obs_dim, net_config.human_act_dim, net_config.robot_act_dim)
    generator = torch.Generator().manual_seed(config.seed)
    if restored is not None and "generator" in restored[1]:
        generator.set_state(torch.tensor(restored[1]["generator"], dtype=torch.uint8))
    log_path = os.path.join(run_dir, "log.csv")
    os.makedirs(run_dir, exist_ok=True)
    bar = tqdm(total=config.iterations, initial=start, desc=f"train {mode}", disable=not progress, unit="it")
    for iteration in range(start, config.iterations):
        t0 = time.perf_counter()
        batch = _rollout(env, nets, window, config.seed * 100_003 + iteration, config.gamma, config.lmbda).reshape(-1)
        totals: dict[str, float] = {}
        size = max(1, batch.shape[0] // config.minibatches)
        for _ in range(config.epochs):
            order = torch.randperm(batch.shape[0], generator=generator)
            for start_index in range(0, batch.shape[0] - size + 1, size):
                minibatch = batch[order[start_index : start_index + size]]
                terms = ppo(minibatch)
                loss = config.lambda_ppo * (terms["loss_objective"] + terms["loss_critic"] + terms["loss_entropy"])
                loc, _ = nets["net"](minibatch["history"], minibatch["observation"])
                minibatch.set("loc", loc)
                loss_bc = bc(minibatch)["loss_bc"]
                loss = loss + config.lambda_bc * loss_bc
                values = {"loss_objective": terms["loss_objective"], "loss_critic": terms["loss_critic"], "loss_bc": loss_bc}
                if pred is not None:
                    prediction = pred(minibatch)
                    loss = loss + config.lambda_pred * (prediction["loss_pred"] + prediction["loss_kl"])
                    values.update(loss_pred=prediction["loss_pred"], kl=prediction["kl"])
                optimizer.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(parameters, 1.0)
                optimizer.step()
                for key, value in values.items():
                    totals[key] = totals.get(key, 0.0) + float(value.detach()) / (config.epochs * config.minibatches)
        episode_return = float(batch["reward"].sum()) / config.num_envs
        _append_csv(log_path, {"iteration": iteration, "return": episode_return, **totals, "seconds": time.perf_counter() - t0})
        bar.update(1)
        bar.set_postfix(ret=f"{episode_return:.1f}", bc=f"{totals.get('loss_bc', 0):.3f}")
        if (iteration + 1) % config.checkpoint_every == 0 or iteration + 1 == config.iterations:
            save_checkpoint(checkpoints, iteration + 1, modules, {"adam": optimizer},
                            {"mode": mode, "net_config": net_config.as_dict(), "config": dataclasses.asdict(config),
                             "generator": generator.get_state().tolist()})
    bar.close()
    env.close()
    return RobotPolicyModel(nets, net_config, mode)


def _append_csv(path: str, row: dict[str, float]) -> None:
    new = not os.path.exists(path)
    with open(path, "a", encoding="utf-8") as handle:
        if new:
            handle.write(",".join(row) + "\n")
        handle.write(",".join(f"{v:.6g}" if isinstance(v, float) else str(v) for v in row.values()) + "\n")
