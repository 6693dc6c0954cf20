"""RMA (Kumar et al., 2021) as the paper's comparator (section D), two variants: ``rma-param`` and
``rma-onehot``.

Phase 1 trains the policy pi(o_t, z) with z = mu(e), e the member's privileged factors: its
condition (the task vector and the human's action penalty C_H) for ``rma-param``, a one-hot id of
the train member for ``rma-onehot``; the shared trainer runs it with PPO + BC like every learner
(the factors reach the rollout through ``FrozenHumanVectorEnv.privileged``). Phase 2 freezes the
policy and the factor encoder and regresses an adaptation module phi(window) (a GRU over the same
history window as PALM's, then a linear head) onto z = mu(e), by mean squared error on data rolled
out with the student itself (its own z and actions: on-policy, as RMA does), ``adapter_iterations``
times. The deployed policy, the one ``load`` returns, is pi(o_t, phi(window)); its ``latent()`` is
phi's output. Phase 2 checkpoints in ``adapter/`` and resumes like phase 1; its losses go to
``adapter_log.csv``.

With ``adapter_people="partners"`` (``rma-param`` only; docs/new-people.md's candidate 7) the two
phases meet different people: given the humans of several population draws (a
:class:`~learners.mixed_draws.PopulationUnion`, the own draw first), phase 1 trains the policy with
the own draw's people alone, so it keeps what it knows of acting at a known task with them, and
phase 2 fits phi with every draw's people, so that reading the task from a person's actions is not
learned from one draw's conventions. The factors (the task and C_H) mean the same in every draw of a
spec; a one-hot member id does not, so ``rma-onehot`` refuses it.

``rma-teacher`` is ``rma-param``'s phase 1 alone, deployed as trained: pi(o_t, mu(e)) with the scene's
true factors (:class:`TeacherPolicy`). It reads what a deployed robot never sees, so it is a bound, not
a robot: what ``rma-param``'s policy scores with a reader that makes no error (docs/new-people.md's
candidate 8). With the same seed and people its network is ``rma-param``'s before phase 2.

With ``policy_memory`` > 0 the policy also reads a GRU's final state over the history window, pi(o_t, z,
GRU(window)): the task from z, and from the window how this person acts (docs/new-people-reward.md: a policy
trained with several draws' people that tells their conventions apart as it plays). 0 is RMA's policy, whose runs
load as before.
"""

from __future__ import annotations

import dataclasses
import os
import time
from typing import Any, ClassVar

import numpy as np
import torch
from tensordict import TensorDict
from torch import nn

from learners.api import HumanPopulation, register_learner
from assistive_marl.randomness import derive_seed
from learners.rl.checkpoint import load_checkpoint, save_checkpoint
from learners.rl.logger import MetricLog
from learners.rl.mlp import MLPConfig, build_mlp
from learners.rl.rows import by_blocks
from learners.rollout import ScenePool, Step, play_episode
from learners.rl.knobs import knob
from learners.model import FeatureActor, RobotModel, with_dims
from learners.policy import TrainedPolicy
from learners.trainer import TrainedLearner, TrainerConfig, training_seed

__all__ = ["RMAArch", "RMAConfig", "RMAModel", "RMANetConfig", "RMAOneHot", "RMAParam", "RMATeacher", "TeacherPolicy",
           "train_adapter"]


@dataclasses.dataclass
class RMAArch:
    window: int = knob(4, low=1)  #: history steps the adaptation module reads (PALM's window)
    latent_dim: int = knob(4, low=1)  #: size of z (PALM's)
    factor_hidden: int = knob(64, low=1)  #: hidden size of the factor encoder mu (two layers)
    adapter_hidden: int = knob(64, low=1)  #: GRU hidden size of the adaptation module phi
    policy_hidden: int = knob(100, low=1)  #: policy and critic hidden size (PALM's)
    #: hidden size of a GRU over the history window that the policy reads beside o_t and z (0: RMA's pi(o_t, z))
    policy_memory: int = knob(0, low=0)


@dataclasses.dataclass
class RMAConfig(RMAArch, TrainerConfig):
    adapter_iterations: int = knob(50, low=1)  #: phase-2 iterations, each one on-policy episode of num_envs scenes
    adapter_epochs: int = knob(4, low=1)  #: passes over each phase-2 iteration's data
    adapter_minibatches: int = knob(8, low=1)  #: mini-batches per pass
    adapter_lr: float = knob(1e-3, low=0, low_open=True)  #: Adam learning rate of phi
    #: whose people phase 2 fits phi with: the same as phase 1's ("own"), or, given several draws' people, every
    #: draw's while phase 1 trains with the own draw's alone ("partners")
    adapter_people: str = knob("own", choices=("own", "partners"))


@dataclasses.dataclass
class RMANetConfig(with_dims(RMAArch)):
    """The env's sizes, RMAArch's fields, and which privileged factors the teacher reads (set by the learner)."""

    factors: str = "param"  #: "param" (task vector and C_H) or "onehot" (train member id)

    @property
    def factor_dim(self) -> int:
        return self.task_dim + 1 if self.factors == "param" else self.members


class WindowAdapter(nn.Module):
    """phi: window [N, w, entry] -> z [N, latent], a GRU then a linear head."""

    def __init__(self, config: RMANetConfig) -> None:
        super().__init__()
        self.gru = nn.GRU(config.obs_dim + config.human_act_dim + config.robot_act_dim, config.adapter_hidden, batch_first=True)
        self.head = build_mlp(MLPConfig(config.adapter_hidden, config.latent_dim, ()))

    def forward(self, window: torch.Tensor) -> torch.Tensor:
        _, hidden = self.gru(window)
        return self.head(hidden[-1])


class RMAFeatures(nn.Module):
    """concat(o_t, z): z = mu(factors) for the teacher (phase 1), phi(window) for the student; with a ``memory`` GRU,
    its final hidden state over the history window as well (what the person did, beside the task z gives)."""

    def __init__(self, factor_encoder: nn.Module, adapter: WindowAdapter, memory: nn.GRU | None = None) -> None:
        super().__init__()
        self.factor_encoder, self.adapter, self.memory = factor_encoder, adapter, memory
        self.student = False

    def forward(self, history: torch.Tensor, observation: torch.Tensor, factors: torch.Tensor | None = None) -> torch.Tensor:
        z = self.adapter(history) if self.student else self.factor_encoder(factors)
        if self.memory is None:
            return torch.cat((observation, z), dim=-1)
        _, hidden = self.memory(history)
        return torch.cat((observation, z, hidden[-1]), dim=-1)


class RMAModel(RobotModel):
    arch_class = RMAArch
    net_config_class = RMANetConfig

    def __init__(self, config: RMANetConfig) -> None:
        super().__init__(config)
        if config.factors not in ("param", "onehot"):
            raise ValueError(f"RMA factors: expected 'param' or 'onehot', got {config.factors!r}")
        if config.factor_dim <= 0:
            raise ValueError(f"RMA factors {config.factors!r}: the factor size is 0 (task_dim {config.task_dim}, members {config.members})")
        self.factor_encoder = build_mlp(MLPConfig(config.factor_dim, config.latent_dim, (config.factor_hidden, config.factor_hidden)))
        self.adapter = WindowAdapter(config)
        memory = nn.GRU(config.entry_dim, config.policy_memory, batch_first=True) if config.policy_memory else None
        self.features = RMAFeatures(self.factor_encoder, self.adapter, memory)
        self._teacher_keys = ("history", "observation", "factors")
        feature_dim = config.obs_dim + config.latent_dim + config.policy_memory
        self._finish(FeatureActor(self.features, feature_dim, config.policy_hidden, config.robot_act_dim), config.policy_hidden)

    @property
    def in_keys(self) -> tuple[str, ...]:
        return ("history", "observation") if getattr(self, "features", None) is not None and self.features.student else self._teacher_keys

    def set_student(self, student: bool) -> None:
        """Act through phi(window) (True) or the factor encoder (False). The TensorDict modules keep the
        teacher's keys: only phase 1 trains through them; the student acts through ``actor_net``'s plain
        calls, which take (history, observation) (``factors`` left out reaches RMAFeatures as None)."""
        self.features.student = student

    def factors(self, privileged: dict[str, np.ndarray]) -> torch.Tensor:
        """The privileged factors e [B, factor_dim] of the scenes."""
        if self.net_config.factors == "param":
            values = np.concatenate([privileged["task"], privileged["human_action_penalty"][:, None]], axis=-1)
            return torch.as_tensor(values, dtype=torch.float32)
        return torch.nn.functional.one_hot(torch.as_tensor(privileged["member"]), self.net_config.members).float()

    def training_inputs(self, env: Any) -> tuple[torch.Tensor, ...]:
        """The teacher's factors, from the training env's privileged infos."""
        return (self.factors(env.privileged()),)

    def latent(self, history: torch.Tensor, observation: torch.Tensor, factors: torch.Tensor | None = None) -> torch.Tensor:
        return self.adapter(history) if self.features.student else self.factor_encoder(factors)


class _StudentRollout(TrainedPolicy):
    """The student acting (deterministic, its own z) while phase 2 keeps (window, teacher z) pairs."""

    def keep(self, step: Step) -> None:
        with torch.no_grad():
            self.windows.append(self.inputs[0])
            factors = self.model.factors(self.env.privileged())
            self.targets.append(by_blocks(self.model.factor_encoder, (factors,), self.keys(factors.shape[0])))


class TeacherPolicy(TrainedPolicy):
    """RMA's teacher deployed: it acts on pi(o_t, mu(e)), e the privileged factors of the scenes it is
    attached to (:meth:`FrozenHumanVectorEnv.privileged`); its latent is the true z = mu(e)."""

    reads_scenes = True  #: acts only inside a rollout, on the scenes it is attached to (their true factors)
    _factors: torch.Tensor | None = None  #: the episode's factors, read at its first step (the task and C_H hold)

    def reset(self, num_envs: int) -> None:
        super().reset(num_envs)
        self._factors = None

    def start_episode(self, new_human: np.ndarray) -> None:
        super().start_episode(new_human)
        self._factors = None

    def _inputs(self, observation: np.ndarray) -> tuple[torch.Tensor, ...]:
        inputs = super()._inputs(observation)
        if self._factors is None:
            privileged = getattr(self.env, "privileged", None)
            if privileged is None:
                raise ValueError(f"rma-teacher acts on the scenes' privileged factors (the task and C_H), so it needs the scenes it "
                                 f"plays attached (a FrozenHumanVectorEnv); got {type(self.env).__name__}")
            self._factors = self.model.factors(privileged())
        if self._factors.shape[0] != observation.shape[0]:
            raise ValueError(f"rma-teacher: {observation.shape[0]} observations for {self._factors.shape[0]} attached scenes")
        self.inputs = (*inputs, self._factors)
        return self.inputs


def train_adapter(learner: "RMALearner", model: RMAModel, population: HumanPopulation, run_dir: str) -> None:
    """Phase 2: regress phi(window) onto the frozen teacher's z on the student's own rollouts (resumable)."""
    config = learner.config
    model.set_student(True)
    optimizer = torch.optim.Adam(model.adapter.parameters(), lr=config.adapter_lr)
    directory = os.path.join(run_dir, "adapter")
    restored = load_checkpoint(directory, {"adapter": model.adapter}, {"adam": optimizer})
    start = 0 if restored is None else restored[0]
    generator = torch.Generator().manual_seed(derive_seed(training_seed(config), "adapter-batches"))
    if restored is not None:
        generator.set_state(torch.tensor(restored[1]["generator"], dtype=torch.uint8))
    log = MetricLog(os.path.join(run_dir, "adapter_log.csv"), resume_from=start)
    pool = ScenePool(population, "train", config.num_envs, expert_labels=False)
    student = _StudentRollout(model)
    try:
        for iteration in range(start, config.adapter_iterations):
            t0 = time.perf_counter()
            windows, targets = [], []
            for env, _ in pool.chunks():  # each chunk's steps, scene-major within it: [scenes x steps] in key order
                student.windows, student.targets = [], []
                play_episode(env, student, seed=derive_seed(training_seed(config), "adapter-rollout", iteration), on_step=student.keep)
                windows.append(torch.stack(student.windows, dim=1).flatten(0, 1))
                targets.append(torch.stack(student.targets, dim=1).flatten(0, 1))
            data = TensorDict({"history": torch.cat(windows), "z": torch.cat(targets)}, [sum(len(w) for w in windows)])
            size = max(1, data.shape[0] // config.adapter_minibatches)
            losses = []
            for _ in range(config.adapter_epochs):
                order = torch.randperm(data.shape[0], generator=generator)
                for first in range(0, data.shape[0] - size + 1, size):
                    batch = data[order[first : first + size]]
                    loss = (model.adapter(batch["history"]) - batch["z"]).pow(2).sum(-1).mean()
                    optimizer.zero_grad()
                    loss.backward()
                    optimizer.step()
                    losses.append(float(loss.detach()))
            log.log(iteration, {"loss_regression": float(np.mean(losses)), "first": losses[0], "last": losses[-1],
                                "seconds": time.perf_counter() - t0})
            if (iteration + 1) % config.checkpoint_every == 0 or iteration + 1 == config.adapter_iterations:
                save_checkpoint(directory, iteration + 1, {"adapter": model.adapter}, {"adam": optimizer},
                                {"generator": generator.get_state().tolist()})
    finally:
        log.close()
        pool.close()
    model.eval()


class RMALearner(TrainedLearner):
    """Phase 1 by the shared trainer (teacher, privileged factors), then phase 2 (:func:`train_adapter`)."""

    config_class = RMAConfig
    model_class = RMAModel
    factors: ClassVar[str] = "param"

    def net_config(self, dims) -> RMANetConfig:
        return dataclasses.replace(super().net_config(dims), factors=self.factors)

    def train(self, population: HumanPopulation, run_dir: str) -> TrainedPolicy:
        teacher = super().train(self._phase_one_people(population), run_dir)
        train_adapter(self, teacher.model, population, run_dir)
        return TrainedPolicy(teacher.model)

    def _phase_one_people(self, population: HumanPopulation) -> HumanPopulation:
        """Phase 1's people: ``population``, or with ``adapter_people="partners"`` its own draw's alone."""
        if self.config.adapter_people == "own":
            return population
        if self.factors != "param":
            raise ValueError(f"learner {self.name!r}: adapter_people 'partners' needs factors that mean the same in every draw "
                             f"(rma-param's task and C_H); a member id does not")
        populations = getattr(population, "populations", None)
        if populations is None or getattr(population, "is_partner", None) is None or len(populations) < 2:
            raise ValueError(f"learner {self.name!r}: adapter_people 'partners' expects the humans of several population draws "
                             f"(a PopulationUnion: the own draw first, then partner draws; a preset's partner_draws row), "
                             f"got {type(population).__name__}")
        return populations[0]

    @classmethod
    def load(cls, run_dir: str) -> TrainedPolicy:
        policy = super().load(run_dir)
        if load_checkpoint(os.path.join(run_dir, "adapter"), {"adapter": policy.model.adapter}, {}, restore_rng=False) is None:
            raise ValueError(f"{run_dir}: RMA's phase 2 (the adaptation module, adapter/) has not saved a checkpoint yet")
        policy.model.set_student(True)
        policy.model.eval()
        return policy


@register_learner
class RMAParam(RMALearner):
    name = "rma-param"
    factors = "param"


@register_learner
class RMATeacher(RMALearner):
    """Phase 1 alone, deployed with the true factors: a bound on any reader of this policy, not a robot."""

    name = "rma-teacher"
    factors = "param"
    privileged = True

    def train(self, population: HumanPopulation, run_dir: str) -> TrainedPolicy:
        teacher = super(RMALearner, self).train(self._phase_one_people(population), run_dir)  # the trainer's, no phase 2
        return TeacherPolicy(teacher.model)

    @classmethod
    def load(cls, run_dir: str) -> TrainedPolicy:
        return TeacherPolicy(super(RMALearner, cls).load(run_dir).model)


@register_learner
class RMAOneHot(RMALearner):
    name = "rma-onehot"
    factors = "onehot"
