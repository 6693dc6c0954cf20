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
subclass), a :class:`~learners.model.RobotModel` (its networks, built from a net config that the
checkpoint carries, so :meth:`TrainedLearner.load` needs nothing else) and its loss module; it acts
as a :class:`~learners.policy.TrainedPolicy`. :class:`TrainingHooks` let a caller see inside the
loop (the learner bench times the real loop through them, not a copy of it). Checkpoints every
``checkpoint_every`` iterations (weights, Adam, the mini-batch generator, torch's RNG, and for
learners with memory across episodes what a rollout carries to the next: :func:`rollout_state`); a
killed run trained again in the same directory resumes from the last one, bit for bit the run it
would have been, and its ``log.csv`` keeps each iteration once.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
import shutil
import time
from dataclasses import dataclass
from typing import Any, Callable, ClassVar, Iterator

from tqdm import tqdm

from assistive_marl.extras import missing_extra

try:
    import torch
    from tensordict import TensorDict
    from torchrl.objectives import LossModule
    from torchrl.objectives.value.functional import generalized_advantage_estimate
except ModuleNotFoundError as err:  # the env library alone was installed
    raise missing_extra(err, "learners (the shared trainer)") from err

from assistive_marl.files import atomic_path, copy_folder, remove_orphans
from assistive_marl.locks import directory_lock
from assistive_marl.randomness import derive_seed
from learners.api import HumanPopulation, Learner, LearnerConfig, write_run_info
from learners.rl.knobs import knob, knob_defaults
from learners.model import RobotDims, RobotModel
from learners.objectives import PPOBCLoss
from learners.policy import SamplingRobot, TrainedPolicy
from learners.rl.checkpoint import CHECKPOINT_DIR, checkpoint_extra, latest_pointer, load_checkpoint, save_checkpoint
from learners.rl.job_progress import run_bars_enabled
from learners.rl.logger import MetricLog
from learners.rl.ppo import ppo_update
from learners.rl.ppo_config import PPOConfig
from learners.rollout import ScenePool, play_episode

__all__ = ["TrainedLearner", "TrainerConfig", "TrainingHooks", "collect", "copy_training", "partner_weight", "train_robot",
           "training_seed", "training_setup", "update"]

logger = logging.getLogger(__name__)


@dataclasses.dataclass
@knob_defaults(epochs=10, max_grad_norm=1.0)
class TrainerConfig(LearnerConfig, PPOConfig):
    """Every trained learner's settings: PPO's knobs (:class:`~learners.rl.ppo_config.PPOConfig`; the
    paper: lr 5e-5, 30 epochs) and the loop's."""

    iterations: int = knob(200, low=1)  #: training iterations (the paper: 200)
    num_envs: int = knob(32, low=1)  #: scenes per rollout; transitions per iteration = num_envs * horizon
    minibatches: int = knob(20, low=1)  #: mini-batches per pass (the paper: 20)
    lambda_ppo: float = knob(0.1, low=0)  #: weight of the PPO loss
    lambda_bc: float = knob(1.0, low=0)  #: weight of the behaviour-cloning loss
    #: weight of a partner draw's scenes in the BC loss (a population union's people beyond the learner's own
    #: population); 0: partners teach by reward only, the own draw's experts stay the only labels
    partner_bc: float = knob(1.0, low=0)
    #: weight of a partner draw's member when a training rollout draws each scene's person, against 1 for an own
    #: member; 1: every member alike (the default), below 1 the own draw's people get more of the scenes (the
    #: training rollouts only: RMA's adapter fitting still draws every member alike, the gates' data assign theirs)
    partner_scenes: float = knob(1.0, low=0)
    #: sigma of a constant added to each training human's action for an episode (per action dimension, drawn anew
    #: each episode; actions in [-1, 1]): people who hold or move otherwise than the population's networks; 0: the
    #: networks as they are (the default; training rollouts only, as ``partner_scenes``)
    human_action_bias: float = knob(0.0, low=0)
    #: the share of training episodes whose human is biased (with ``human_action_bias`` > 0; 1: every episode)
    biased_share: float = knob(1.0, low=0, high=1)
    #: weight of a biased episode's expert labels in the BC loss (the experts were co-optimized with unbiased
    #: people); 0: biased people teach by reward only
    biased_bc: float = knob(1.0, low=0)
    #: salts the training's random streams (initial weights, scene draws, rollouts, gate data) but not its evaluation's:
    #: rows that differ only in it are an A/A control of one training's noise; 0: the streams of ``seed`` unsalted
    stream: int = knob(0, low=0)
    checkpoint_every: int = knob(20, low=1)  #: iterations between checkpoints


def training_seed(config: TrainerConfig) -> int:
    """The seed a training's random streams start from: the learner's seed, salted by ``config.stream``."""
    return config.seed if config.stream == 0 else derive_seed(config.seed, "training-stream", config.stream)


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
        """The model's net config: the env's sizes and the architecture's knobs as the config has them
        (the config inherits the model's ``arch_class``)."""
        arch = self.model_class.arch_class
        if not isinstance(self.config, arch):
            raise TypeError(f"learner {self.name!r}: its config {type(self.config).__name__} must inherit {arch.__name__}")
        return self.model_class.net_config_class(**dataclasses.asdict(dims),
                                                 **{f.name: getattr(self.config, f.name) for f in dataclasses.fields(arch)})

    def build_model(self, dims: RobotDims) -> RobotModel:
        return self.model_class(self.net_config(dims))

    def loss_module(self, model: RobotModel) -> LossModule:
        return self.loss_class(model, self.config)

    def sampling_robot(self, model: RobotModel) -> SamplingRobot:
        """The training rollout's robot (a learner whose inputs are read as the episode goes gives its own)."""
        return SamplingRobot(model)

    def train(self, population: HumanPopulation, run_dir: str) -> TrainedPolicy:
        # the run info once the config is known to fit the population (inside the run directory's lock)
        return train_robot(self, population, run_dir, hooks=TrainingHooks(on_setup=lambda pool, robot: write_run_info(run_dir, self)))

    @classmethod
    def load(cls, run_dir: str) -> TrainedPolicy:
        directory = os.path.join(run_dir, CHECKPOINT_DIR)
        if latest_pointer(directory) is None:
            raise ValueError(f"{run_dir}: no checkpoints/latest.json: training has not saved a checkpoint yet")
        extra = checkpoint_extra(directory)
        model = cls.model_class(cls.model_class.net_config_class(**extra["net_config"]))
        load_checkpoint(directory, model.checkpoint_modules(), {}, restore_rng=False)
        model.eval()
        return TrainedPolicy(model)


def update(loss: LossModule, batch: TensorDict, optimizer: torch.optim.Optimizer, config: TrainerConfig,
           generator: torch.Generator | None = None) -> dict[str, float]:
    """One iteration's updates (:func:`~learners.rl.ppo.ppo_update`) of the learner's loss module (which
    runs the model's feature pass once per mini-batch: :class:`~learners.objectives.PPOBCLoss`)."""
    return ppo_update(loss, batch, optimizer, epochs=config.epochs, minibatch_size=max(1, batch.shape[0] // config.minibatches),
                      max_grad_norm=config.max_grad_norm, loss_keys=loss.loss_keys, generator=generator)


def training_pool(population: HumanPopulation, config: TrainerConfig) -> ScenePool:
    """The train humans' scenes of a training rollout: ``config.num_envs`` of them, played in chunks under
    the scene budget (one chunk for learners with memory across episodes, whose scenes carry it). Expert
    labels only where the loss reads them (``lambda_bc`` > 0); the labels weighted and the people drawn by
    :func:`partner_weight` (``partner_bc``, ``partner_scenes``), each episode's human acting with its bias
    (``human_action_bias``) in a share of the episodes (``biased_share``), its labels weighted ``biased_bc``."""
    interactions = getattr(config, "interactions", 1)  # declared by the learners with memory across episodes
    budget = config.num_envs if interactions > 1 else None
    return ScenePool(population, "train", config.num_envs, budget=budget, seed=training_seed(config), episodes_per_member=interactions,
                     expert_labels=config.lambda_bc > 0, label_weight=partner_weight(population, config.partner_bc),
                     member_weight=partner_weight(population, config.partner_scenes), human_action_bias=config.human_action_bias,
                     biased_share=config.biased_share, biased_label_weight=config.biased_bc)


def partner_weight(population: HumanPopulation, weight: float) -> Callable[[Any], float] | None:
    """Each member's weight (in the BC loss, or in a rollout's draw of people): ``weight`` for a partner
    draw's person, 1 for the own draw's; None (every member alike) at 1 or without partners."""
    is_partner = getattr(population, "is_partner", None)
    if weight == 1 or is_partner is None:
        return None
    return lambda member: weight if is_partner(member) else 1.0


def training_setup(learner: TrainedLearner, population: HumanPopulation
                   ) -> tuple[ScenePool, RobotModel, LossModule, torch.optim.Optimizer]:
    """What one training run steps and updates: torch seeded with the learner's seed (one thread), the
    train humans' scenes, the learner's model, its loss module and Adam over the loss's parameters."""
    config = learner.config
    torch.manual_seed(training_seed(config))
    torch.set_num_threads(1)
    pool = training_pool(population, config)
    env = pool.env
    horizon = env.vector.envs[0].max_steps
    transitions = config.num_envs * horizon  # an iteration's batch: an episode of every scene
    if config.minibatches > transitions:
        pool.close()
        raise ValueError(f"minibatches: expected at most the {transitions} transitions of an iteration "
                         f"(num_envs {config.num_envs} x {horizon} steps), got {config.minibatches}")
    model = learner.build_model(RobotDims(env.robot_obs_dim, env.human_action_dim, env.robot_action_dim,
                                          env.vector.envs[0].task_dim, len(env.members),
                                          len({member.run for member in env.members if hasattr(member, "run")})))
    loss = learner.loss_module(model)
    # foreach: one multi-tensor step instead of a loop over parameters (the same arithmetic, ~10 % of Adam's time)
    return pool, model, loss, torch.optim.Adam(loss.parameters(), lr=config.lr, foreach=True)


def rollout_state(pool: ScenePool, robot: SamplingRobot) -> dict[str, torch.Tensor]:
    """What a training rollout carries to the next iteration beyond the weights and RNGs, for a
    checkpoint: for a learner with memory across episodes (LILI, RILI: ``interactions`` > 1, one chunk
    of scenes), each scene's member schedule and the robot's memory of its interactions with it; {} for
    every other learner, whose rollouts start afresh each iteration."""
    if robot.memory is None:
        return {}
    if pool.total > pool.env.num_envs:  # the schedule read is one env's: more chunks would need one each
        raise ValueError(f"rollout_state: a learner with memory across episodes needs its {pool.total} scenes in one "
                         f"chunk (as training_pool builds it), got chunks of {pool.env.num_envs}")
    schedule = pool.env.schedule_state()
    return {**{f"schedule.{k}": torch.from_numpy(v) for k, v in schedule.items()},
            **{f"memory.{k}": v for k, v in robot.memory.state().items()}}


def restore_rollout_state(pool: ScenePool, robot: SamplingRobot, state: dict[str, torch.Tensor]) -> None:
    """Put back a :func:`rollout_state` read from a checkpoint (nothing if it is empty)."""
    if not state:
        return
    pool.env.restore_schedule({k[len("schedule."):]: v.numpy() for k, v in state.items() if k.startswith("schedule.")})
    robot.reset(pool.env.num_envs)
    if robot.memory is None:
        raise ValueError("checkpoint: it carries a memory of interactions, but this learner's robot has none")
    robot.memory.restore({k[len("memory."):]: v for k, v in state.items() if k.startswith("memory.")})


@dataclass
class TrainingHooks:
    """Callbacks into :func:`train_robot`'s loop (each optional)."""

    #: once set up, before the first iteration: the scenes and the sampling robot (to wrap or inspect)
    on_setup: Callable[[ScenePool, SamplingRobot], None] | None = None
    #: after each iteration: its index and its seconds of ``rollout`` and of ``update``
    on_iteration: Callable[[int, dict[str, float]], None] | None = None


def train_robot(learner: TrainedLearner, population: HumanPopulation, run_dir: str, progress: bool = True,
                hooks: TrainingHooks | None = None) -> TrainedPolicy:
    """Train (or resume) ``learner`` in ``run_dir``; returns the trained policy. Holds ``run_dir``'s lock
    (:mod:`assistive_marl.locks`): a second training run on it is refused while this one lives."""
    with claimed_run_dir(run_dir, f"train {learner.name}"):
        return _train_locked(learner, population, run_dir, progress, hooks or TrainingHooks())


@contextlib.contextmanager
def claimed_run_dir(run_dir: str, command: str) -> Iterator[None]:
    """Hold ``run_dir``'s lock, and remove what interrupted writes left in it."""
    with directory_lock(run_dir, command):
        if os.path.isdir(run_dir):
            for orphan in remove_orphans(run_dir):
                logger.info("removed %s, left by an interrupted write", orphan)
        yield


def copy_training(source: str, target: str) -> bool:
    """Give ``target`` the finished training of the run in ``source`` (its ``checkpoints/`` and ``log.csv``),
    where ``target`` has no checkpoint yet: training there then resumes at the last iteration, as if it had
    run, so a run that would train the same network (the same learner config, seed and people) need not.
    Returns whether it copied. Holds ``target``'s lock; the checkpoints arrive in one rename (a killed copy
    leaves a staging folder, which the next claim of ``target`` removes)."""
    if latest_pointer(os.path.join(source, CHECKPOINT_DIR)) is None:
        raise ValueError(f"{source}: no checkpoint to copy (expected a finished training's {CHECKPOINT_DIR}/)")
    with claimed_run_dir(target, "copy training"):
        if os.path.isdir(os.path.join(target, CHECKPOINT_DIR)):
            return False
        with atomic_path(os.path.join(target, "log.csv"), fsync=True) as partial:
            shutil.copyfile(os.path.join(source, "log.csv"), partial)
        copy_folder(os.path.join(source, CHECKPOINT_DIR), os.path.join(target, CHECKPOINT_DIR))
    return True


def _train_locked(learner: TrainedLearner, population: HumanPopulation, run_dir: str, progress: bool,
                  hooks: TrainingHooks) -> TrainedPolicy:
    config = learner.config
    pool, model, loss, optimizer = training_setup(learner, population)
    modules = model.checkpoint_modules()
    checkpoints = os.path.join(run_dir, CHECKPOINT_DIR)
    state: dict[str, torch.Tensor] = {}  # what the rollouts carried between iterations (LILI, RILI)
    restored = load_checkpoint(checkpoints, modules, {"adam": optimizer}, state=state)
    start = 0 if restored is None else restored[0]
    generator = torch.Generator().manual_seed(training_seed(config))
    if restored is not None and "generator" in restored[1]:
        generator.set_state(torch.tensor(restored[1]["generator"], dtype=torch.uint8))
    log = MetricLog(os.path.join(run_dir, "log.csv"), resume_from=start)
    robot = learner.sampling_robot(model)
    if restored is not None:
        if robot.memory_interactions and not state:  # a checkpoint written before the rollout state was kept
            logger.warning("%s: the checkpoint holds no rollout state; resuming with fresh member schedules and memories", run_dir)
        restore_rollout_state(pool, robot, state)
    if hooks.on_setup is not None:
        hooks.on_setup(pool, robot)
    bar = tqdm(total=config.iterations, initial=start, desc=f"train {learner.name}", disable=not (progress and run_bars_enabled()), unit="it")
    for iteration in range(start, config.iterations):
        t0 = time.perf_counter()
        batch = collect(pool, robot, derive_seed(training_seed(config), "train-rollout", iteration), config.gamma, config.lmbda).reshape(-1)
        t1 = time.perf_counter()
        means = update(loss, batch, optimizer, config, generator)
        t2 = time.perf_counter()
        episode_return = float(batch["reward"].sum()) / config.num_envs
        log.log(iteration, {"return": episode_return, **means, "seconds": t2 - t0})
        if hooks.on_iteration is not None:
            hooks.on_iteration(iteration, {"rollout": t1 - t0, "update": t2 - t1})
        bar.update(1)
        bar.set_postfix(ret=f"{episode_return:.1f}", bc=f"{means.get('bc', 0.0):.3f}")
        if (iteration + 1) % config.checkpoint_every == 0 or iteration + 1 == config.iterations:
            save_checkpoint(checkpoints, iteration + 1, modules, {"adam": optimizer},
                            {"learner": learner.name, "net_config": dataclasses.asdict(model.net_config),
                             "config": dataclasses.asdict(config), "generator": generator.get_state().tolist()},
                            state=rollout_state(pool, robot))
    bar.close()
    log.close()
    pool.close()
    model.eval()
    return TrainedPolicy(model)
