"""The one training loop of the robot learners, against frozen population humans (Algorithm 1).

Each iteration rolls out B scenes for one episode (:func:`~learners.rollout.play_episode`), every
scene with a member of the train split drawn per episode
(:class:`~learners.frozen.FrozenHumanVectorEnv`); the robot samples from its actor and, when it
reads a history, a :class:`~learners.history.HistoryWindow` keeps each scene's last w steps. The
data are (o_t, window_t, a^R_t, log-prob, V(o_t), a^H_t, a^E_t, r_t); the expert action a^E_t is the
member's co-optimized robot queried on the state the learner visited (DAgger). GAE gives the
advantages (episodes end at the horizon; the value after the last step is taken as 0). Then
``epochs`` passes of shuffled mini-batches minimise the learner's loss module's ``loss_*`` terms
(:func:`~learners.rl.ppo.ppo_update`): lambda_PPO L_PPO + lambda_BC L_BC for every learner
(:class:`~learners.objectives.PPOBCLoss`), plus a learner's own terms (PALM's L_pred).

A learner that trains here is a :class:`TrainedLearner`: its config (a :class:`TrainerConfig`
subclass), a :class:`RobotModel` (its networks, built from a net config that the checkpoint
carries, so :meth:`TrainedLearner.load` needs nothing else) and its loss module. Checkpoints every
``checkpoint_every`` iterations (weights, Adam, the mini-batch generator, torch's RNG); a killed run
trained again in the same directory resumes from the last one, and its ``log.csv`` keeps each
iteration once.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import time
from typing import Any, ClassVar

import numpy as np
from tqdm import tqdm

from assistive_marl.extras import missing_extra

try:
    import torch
    from tensordict import TensorDict
    from tensordict.nn import NormalParamExtractor
    from torch import nn
    from torchrl.modules import ValueOperator
    from torchrl.objectives import LossModule
    from torchrl.objectives.value.functional import generalized_advantage_estimate
except ModuleNotFoundError as err:  # the env library alone was installed
    raise missing_extra(err, "learners (the shared trainer)") from err

from assistive_marl.randomness import derive_seed
from learners.api import HumanPopulation, Learner, LearnerConfig, write_run_info
from learners.frozen import FrozenHumanVectorEnv
from learners.history import HistoryWindow
from learners.knobs import knob
from learners.interactions import InteractionMemory
from learners.objectives import PPOBCLoss
from learners.rl.checkpoint import checkpoint_extra, load_checkpoint, save_checkpoint
from learners.rl.job_progress import run_bars_enabled
from learners.rl.logger import MetricLog
from learners.rl.mlp import MLPConfig, build_mlp, sample_tanh_normal
from learners.rl.networks import tanh_normal_actor
from learners.rl.ppo import ppo_update
from learners.rl.rows import by_blocks
from learners.rl.shared_passes import shared, shared_passes
from learners.rollout import ScenePool, Step, play_episode

__all__ = [
    "DetachedCritic", "FeatureActor", "RobotDims", "RobotModel", "TrainedLearner", "TrainedPolicy", "TrainerConfig",
    "SamplingRobot", "collect", "count_parameters", "train_robot", "training_setup", "update",
]

logger = logging.getLogger(__name__)


@dataclasses.dataclass
class TrainerConfig(LearnerConfig):
    iterations: int = knob(200, low=1)  #: training iterations (the paper: 200)
    num_envs: int = knob(32, low=1)  #: scenes per rollout; transitions per iteration = num_envs * horizon
    epochs: int = knob(10, low=1)  #: passes over each iteration's data (the paper: 30)
    minibatches: int = knob(20, low=1)  #: mini-batches per pass (the paper: 20)
    lr: float = knob(3e-4, low=0, low_open=True)  #: Adam learning rate (the paper: 5e-5)
    gamma: float = knob(0.99, low=0, high=1)  #: discount
    lmbda: float = knob(0.95, low=0, high=1)  #: GAE lambda
    clip_epsilon: float = knob(0.2, low=0, low_open=True)  #: PPO ratio clip
    entropy_coeff: float = knob(1e-3, low=0)  #: c_H, weight of the entropy bonus inside L_PPO
    critic_coeff: float = knob(0.5, low=0)  #: c_V, weight of the value loss inside L_PPO
    critic_loss: str = knob("smooth_l1", choices=("smooth_l1", "l2", "l1"))  #: value loss: "smooth_l1", "l2" or "l1"
    max_grad_norm: float = knob(1.0, low=0, low_open=True)  #: gradient-norm clip of each step
    lambda_ppo: float = knob(0.1, low=0)  #: weight of the PPO loss
    lambda_bc: float = knob(1.0, low=0)  #: weight of the behaviour-cloning loss
    checkpoint_every: int = knob(20, low=1)  #: iterations between checkpoints
    interactions: int = knob(1, low=1)  #: consecutive episodes each scene keeps its human (> 1 for learners with memory across episodes)


@dataclasses.dataclass(frozen=True)
class RobotDims:
    """Sizes a robot model is built for, read off the env."""

    obs_dim: int  #: robot observation size (without the task)
    human_act_dim: int
    robot_act_dim: int
    task_dim: int = 0  #: size of the privileged task vector
    members: int = 0  #: train members the learner meets (for one-hot member ids)


def count_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


class FeatureActor(nn.Module):
    """(inputs) -> (loc, scale): a learner's feature module, then a two-hidden-layer tanh MLP head."""

    def __init__(self, features: nn.Module, feature_dim: int, hidden: int, act_dim: int) -> None:
        super().__init__()
        self.features = features
        self.body = build_mlp(MLPConfig(feature_dim, 2 * act_dim, (hidden, hidden)))
        self.extract = NormalParamExtractor()

    def forward(self, *inputs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.extract(self.body(shared(self.features, *inputs)))


class DetachedCritic(nn.Module):
    """State value from the actor's features, detached: only the actor's loss (and a learner's own
    terms) shape the features."""

    def __init__(self, actor: FeatureActor, hidden: int) -> None:
        super().__init__()
        self.actor = [actor]  # a reference, not a submodule: the critic owns no feature weights
        self.body = build_mlp(MLPConfig(actor.body[0].in_features, 1, (hidden, hidden)))

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            features = shared(self.actor[0].features, *inputs)
        return self.body(features)


class RobotModel(nn.Module):
    """A trained learner's networks. Subclasses build ``actor_net`` (a :class:`FeatureActor`) and may
    override ``latent``; this base wraps it as TorchRL's actor and critic."""

    net_config_class: ClassVar[type]  #: the dataclass of ``net_config`` (saved in every checkpoint)

    def __init__(self, net_config: Any, window: int, memory: int = 0) -> None:
        super().__init__()
        self.net_config, self.window = net_config, window  #: window: history steps read (0: none)
        self.memory = memory  #: past interactions read (0: none; ``net_config.memory_steps`` steps each)

    @property
    def in_keys(self) -> list[str]:
        return ["history"] * bool(self.window) + ["memory"] * bool(self.memory) + ["observation"]

    def _finish(self, actor_net: FeatureActor, critic_hidden: int) -> None:
        """Wrap ``actor_net`` as the ProbabilisticActor (TanhNormal on [-1, 1]) and add the critic."""
        self.actor_net = actor_net
        self.actor = tanh_normal_actor(actor_net, self.in_keys)
        self.critic = ValueOperator(DetachedCritic(actor_net, critic_hidden), in_keys=self.in_keys)

    def latent(self, *inputs: torch.Tensor) -> torch.Tensor | None:
        """The latent the policy acts on, for the inputs of one step; None without one."""
        return None

    def privileged_inputs(self, privileged: dict[str, np.ndarray]) -> tuple[torch.Tensor, ...]:
        """Training-time inputs beyond (history, observation), from the env's privileged infos, in the
        order of ``in_keys`` after them (a model whose ``in_keys`` list more keys must override this)."""
        raise NotImplementedError(f"{type(self).__name__} reads {self.in_keys} but defines no privileged_inputs")

    def checkpoint_modules(self) -> dict[str, nn.Module]:
        """What a checkpoint stores (and ``load`` restores)."""
        return {"actor": self.actor, "critic": self.critic}


class TrainedPolicy:
    """A trained model as a :class:`~learners.api.RobotPolicy`: deterministic actions (tanh of the
    Gaussian's mean) from the observations and its own history window, and, for a model with
    memory across episodes, its :class:`~learners.interactions.InteractionMemory` (``start_episode``
    keeps it while the human stays, ``reset`` forgets it)."""

    def __init__(self, model: RobotModel) -> None:
        self.model = model
        self.env: FrozenHumanVectorEnv | None = None  #: the scenes it plays (their keys place its rows)
        self.window: HistoryWindow | None = None
        self.memory: InteractionMemory | None = None
        self.inputs: tuple[torch.Tensor, ...] = ()  #: the model's inputs at the last ``act``, in ``in_keys`` order
        self.num_envs = 0
        #: consecutive episodes with one human the policy is meant for (evaluation plays that many)
        self.interactions = int(getattr(model.net_config, "interactions", 1)) if model.memory else 1

    def attach(self, env: FrozenHumanVectorEnv) -> None:
        """The scenes it is about to play: the policy computes each scene's row at the scene's key."""
        self.env = env

    def keys(self, rows: int) -> np.ndarray:
        """The scene keys of ``rows`` rows: the attached env's, else 0..rows-1."""
        keys = getattr(self.env, "keys", None)
        return keys if keys is not None and len(keys) == rows else np.arange(rows)

    def reset(self, num_envs: int) -> None:
        c = self.model.net_config
        self.num_envs = num_envs
        self.window = HistoryWindow(num_envs, self.model.window, c.obs_dim, c.human_act_dim, c.robot_act_dim) if self.model.window else None
        self.memory = (InteractionMemory(num_envs, self.model.memory, c.memory_steps, c.obs_dim, c.human_act_dim, c.robot_act_dim)
                       if self.model.memory else None)

    def start_episode(self, new_human: np.ndarray) -> None:
        """A new episode in every scene; the memory of past episodes stays where the human did not change."""
        new_human = np.asarray(new_human, bool)
        if self.memory is None or new_human.shape[0] != self.num_envs:
            self.reset(new_human.shape[0])
            return
        self.memory.start_episode(new_human)
        if self.window is not None:
            self.window.reset()

    def _inputs(self, observation: np.ndarray) -> tuple[torch.Tensor, ...]:
        if observation.shape[0] != self.num_envs:
            self.reset(observation.shape[0])
        obs = torch.as_tensor(observation, dtype=torch.float32)
        inputs: list[torch.Tensor] = []
        if self.window is not None:
            inputs.append(self.window.push(obs))
        if self.memory is not None:
            self.memory.push(obs)
            inputs.append(self.memory.tensor())
        self.inputs = (*inputs, obs)
        return self.inputs

    @torch.no_grad()
    def act(self, observation: np.ndarray) -> np.ndarray:
        inputs = self._inputs(observation)
        return by_blocks(lambda *x: torch.tanh(self.model.actor_net(*x)[0]), inputs, self.keys(observation.shape[0])).numpy()

    def observe(self, human_action: np.ndarray, robot_action: np.ndarray) -> None:
        human, robot = torch.as_tensor(human_action, dtype=torch.float32), torch.as_tensor(robot_action, dtype=torch.float32)
        if self.window is not None:
            self.window.record(human, robot)
        if self.memory is not None:
            self.memory.record(human, robot)

    def observe_reward(self, reward: np.ndarray) -> None:
        """The step's reward (what a memory of interactions keeps beside the actions)."""
        if self.memory is not None:
            self.memory.record_reward(torch.as_tensor(reward, dtype=torch.float32))

    @torch.no_grad()
    def latent(self) -> np.ndarray | None:
        if not self.inputs or type(self.model).latent is RobotModel.latent:
            return None
        return by_blocks(self.model.latent, self.inputs, self.keys(self.inputs[0].shape[0])).numpy()


class SamplingRobot(TrainedPolicy):
    """The training rollout's robot: samples from the actor and keeps each step's TensorDict. A model
    that trains on privileged inputs (``RobotModel.privileged_inputs``) gets them from the env here.
    Its noise is keyed by scene (``policy-noise`` of :mod:`assistive_marl.randomness`): each scene draws
    its episode's standard normals from its own stream, so a chunked rollout samples the same actions."""

    def reset(self, num_envs: int) -> None:
        super().reset(num_envs)
        self.steps: list[TensorDict] = []
        self._draw_noise(num_envs)

    def start_episode(self, new_human: np.ndarray) -> None:
        super().start_episode(new_human)
        self.steps = []
        self._draw_noise(len(new_human))

    def _draw_noise(self, num_envs: int) -> None:
        """[B, T, act] standard normals for the episode, one stream per scene (none unattached)."""
        self.noise = None
        if self.env is not None and self.env.num_envs == num_envs:
            shape = (self.env.max_steps, self.model.net_config.robot_act_dim)
            self.noise = torch.as_tensor(np.stack([rng.standard_normal(shape) for rng in self.env.episode_generators("policy-noise")]),
                                         dtype=torch.float32)

    def _inputs(self, observation: np.ndarray) -> tuple[torch.Tensor, ...]:
        inputs = super()._inputs(observation)
        if len(self.model.in_keys) > len(inputs):  # the rest are privileged, training-time inputs
            inputs = inputs + tuple(self.model.privileged_inputs(self.env.privileged()))
            self.inputs = inputs
        return inputs

    @torch.no_grad()
    def act(self, observation: np.ndarray) -> np.ndarray:
        inputs = self._inputs(observation)
        rows = observation.shape[0]
        if self.noise is not None:
            noise = self.noise[:, len(self.steps)]
        else:  # not attached to a FrozenHumanVectorEnv: torch's global RNG
            noise = torch.randn(rows, self.model.net_config.robot_act_dim)

        def sample(*block: torch.Tensor) -> tuple[torch.Tensor, ...]:
            *x, eps = block
            with shared_passes(self.model):  # the critic reads the actor's feature pass
                loc, scale = self.model.actor_net(*x)
                value = self.model.critic.module(*x)
            return (loc, scale, *sample_tanh_normal(loc, scale, noise=eps), value)

        loc, scale, action, log_prob, value = by_blocks(sample, (*inputs, noise), self.keys(rows))
        td = TensorDict({**dict(zip(self.model.in_keys, inputs)), "loc": loc, "scale": scale, "action": action,
                         "action_log_prob": log_prob, "state_value": value}, batch_size=[rows])
        self.steps.append(td)
        return action.numpy()

    def record(self, step: Step) -> None:
        expert = step.info.get("expert_action")  # absent where the env was built without expert labels
        self.steps[-1].update({
            "expert_action": torch.zeros_like(self.steps[-1]["action"]) if expert is None else torch.as_tensor(expert, dtype=torch.float32),
            "human_action": torch.as_tensor(step.next_info["human_action"], dtype=torch.float32),
            "reward": torch.as_tensor(step.reward, dtype=torch.float32).unsqueeze(-1),
            "done": torch.as_tensor(step.truncated).unsqueeze(-1),
            "next_observation": torch.as_tensor(step.next_observation, dtype=torch.float32),
        })


def collect(pool: ScenePool, robot: SamplingRobot, seed: int | None, gamma: float, lmbda: float) -> TensorDict:
    """One episode of every scene of the pool's rollout, chunk after chunk, [B, T] in scene-key order,
    with GAE advantages and value targets."""
    chunks = []
    for env, _ in pool.chunks():
        play_episode(env, robot, seed=seed, on_step=robot.record)
        chunks.append(torch.stack(robot.steps, dim=1))
    batch = torch.cat(chunks) if len(chunks) > 1 else chunks[0]
    next_value = torch.cat((batch["state_value"][:, 1:], torch.zeros_like(batch["state_value"][:, :1])), dim=1)
    terminated = torch.zeros_like(batch["done"])
    advantage, value_target = generalized_advantage_estimate(
        gamma, lmbda, batch["state_value"], next_value, batch["reward"], batch["done"], terminated, time_dim=1
    )
    batch.set("advantage", advantage)
    batch.set("value_target", value_target)
    return batch


class TrainedLearner(Learner):
    """A learner trained by :func:`train_robot`: subclasses set ``config_class`` (a
    :class:`TrainerConfig`), ``model_class`` and, for terms beyond PPO + BC, ``loss_class``."""

    config_class: ClassVar[type[TrainerConfig]] = TrainerConfig
    model_class: ClassVar[type[RobotModel]]
    loss_class: ClassVar[type[LossModule]] = PPOBCLoss

    def net_config(self, dims: RobotDims) -> Any:
        """The model's net config: the env's sizes, and every field of the learner's config that the net
        config also has (the others keep the net config's defaults)."""
        fields = {f.name for f in dataclasses.fields(self.model_class.net_config_class)}
        values = {**dataclasses.asdict(dims), **{k: v for k, v in dataclasses.asdict(self.config).items() if k in fields}}
        return self.model_class.net_config_class(**{k: v for k, v in values.items() if k in fields})

    def build_model(self, dims: RobotDims) -> RobotModel:
        return self.model_class(self.net_config(dims))

    def loss_module(self, model: RobotModel) -> LossModule:
        return self.loss_class(model, self.config)

    def train(self, population: HumanPopulation, run_dir: str) -> TrainedPolicy:
        write_run_info(run_dir, self)
        return train_robot(self, population, run_dir)

    @classmethod
    def load(cls, run_dir: str) -> TrainedPolicy:
        directory = os.path.join(run_dir, "checkpoints")
        if not os.path.isfile(os.path.join(directory, "latest.json")):
            raise ValueError(f"{run_dir}: no checkpoints/latest.json: training has not saved a checkpoint yet")
        extra = checkpoint_extra(directory)
        model = cls.model_class(cls.model_class.net_config_class(**extra["net_config"]))
        load_checkpoint(directory, model.checkpoint_modules(), {}, restore_rng=False)
        model.eval()
        return TrainedPolicy(model)


def update(model: RobotModel, loss: LossModule, batch: TensorDict, optimizer: torch.optim.Optimizer, config: TrainerConfig,
           generator: torch.Generator | None = None) -> dict[str, float]:
    """One iteration's updates (:func:`~learners.rl.ppo.ppo_update`), each mini-batch's loss with the
    model's feature passes shared (:func:`~learners.rl.shared_passes.shared_passes`): the actor, the
    critic, BC and a learner's own terms read one encoder pass."""

    def loss_of(minibatch: TensorDict) -> TensorDict:
        with shared_passes(model):
            return loss(minibatch)

    return ppo_update(loss_of, batch, optimizer, epochs=config.epochs, minibatch_size=max(1, batch.shape[0] // config.minibatches),
                      max_grad_norm=config.max_grad_norm, loss_keys=loss.loss_keys, generator=generator)


def training_pool(population: HumanPopulation, config: TrainerConfig) -> ScenePool:
    """The train humans' scenes of a training rollout: ``config.num_envs`` of them, played in chunks under
    the scene budget (one chunk for learners with memory across episodes, whose scenes carry it). Expert
    labels only where the loss reads them (``lambda_bc`` > 0)."""
    budget = config.num_envs if config.interactions > 1 else None
    return ScenePool(population, "train", config.num_envs, budget=budget, seed=config.seed, episodes_per_member=config.interactions,
                     expert_labels=config.lambda_bc > 0)


def training_setup(learner: TrainedLearner, population: HumanPopulation
                   ) -> tuple[ScenePool, RobotModel, LossModule, torch.optim.Optimizer]:
    """What one training run steps and updates: torch seeded with the learner's seed (one thread), the
    train humans' scenes, the learner's model, its loss module and Adam over the loss's parameters."""
    config = learner.config
    torch.manual_seed(config.seed)
    torch.set_num_threads(1)
    pool = training_pool(population, config)
    env = pool.env
    model = learner.build_model(RobotDims(env.robot_obs_dim, env.human_action_dim, env.robot_action_dim,
                                          env.vector.envs[0].task_dim, len(env.members)))
    loss = learner.loss_module(model)
    # foreach: one multi-tensor step instead of a loop over parameters (the same arithmetic, ~10 % of Adam's time)
    return pool, model, loss, torch.optim.Adam(loss.parameters(), lr=config.lr, foreach=True)


def train_robot(learner: TrainedLearner, population: HumanPopulation, run_dir: str, progress: bool = True) -> TrainedPolicy:
    """Train (or resume) ``learner`` in ``run_dir``; returns the trained policy."""
    config = learner.config
    pool, model, loss, optimizer = training_setup(learner, population)
    modules = model.checkpoint_modules()
    checkpoints = os.path.join(run_dir, "checkpoints")
    restored = load_checkpoint(checkpoints, modules, {"adam": optimizer})
    start = 0 if restored is None else restored[0]
    generator = torch.Generator().manual_seed(config.seed)
    if restored is not None and "generator" in restored[1]:
        generator.set_state(torch.tensor(restored[1]["generator"], dtype=torch.uint8))
    log = MetricLog(os.path.join(run_dir, "log.csv"), resume_from=start)
    robot = SamplingRobot(model)
    bar = tqdm(total=config.iterations, initial=start, desc=f"train {learner.name}", disable=not (progress and run_bars_enabled()), unit="it")
    for iteration in range(start, config.iterations):
        t0 = time.perf_counter()
        batch = collect(pool, robot, derive_seed(config.seed, "train-rollout", iteration), config.gamma, config.lmbda).reshape(-1)
        means = update(model, loss, batch, optimizer, config, generator)
        episode_return = float(batch["reward"].sum()) / config.num_envs
        log.log(iteration, {"return": episode_return, **means, "seconds": time.perf_counter() - t0})
        bar.update(1)
        bar.set_postfix(ret=f"{episode_return:.1f}", bc=f"{means.get('bc', 0.0):.3f}")
        if (iteration + 1) % config.checkpoint_every == 0 or iteration + 1 == config.iterations:
            save_checkpoint(checkpoints, iteration + 1, modules, {"adam": optimizer},
                            {"learner": learner.name, "net_config": dataclasses.asdict(model.net_config),
                             "config": dataclasses.asdict(config), "generator": generator.get_state().tolist()})
    bar.close()
    log.close()
    pool.close()
    model.eval()
    return TrainedPolicy(model)
