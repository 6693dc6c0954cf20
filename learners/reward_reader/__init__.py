"""The ``reward-posterior`` learner (docs/new-people-reward.md's candidate 19): the task read from the shared reward,
which depends on the task and not on whose convention the person follows, and RMA's phase-1 policy acting on it.

Both agents earn the same reward, and at deployment the robot receives it (the rollout's ``observe_reward``, as
LILI's and RILI's robots do; VariBAD's belief reads it too). Less the two action costs it is the task reward, a
known function of the state and the task: for each hypothesis (task value k on a grid over the env's whole task
range, :meth:`~assistive_marl.core.AssistiveEnv.task_hypotheses`; the person's C_H value j on a grid over
``[0, reward_penalty_max]``) the env gives the task reward the step would have earned in the state the robot
observes after it (:meth:`~assistive_marl.core.AssistiveEnv.task_rewards_of_hypotheses`), and the step's residual is

    e_t(k, j) = r_t - T_k(s_t+1) + C_j * scale * |a^H_t| + C_R * scale * |a^R_t|

(``scale`` the env's ``action_cost_scale``, C_R its ``robot_action_penalty``; the person's action as the robot
observes it, clipped as the env clips it): zero at the true task and C_H. With Gaussian noise ``reward_sigma`` on
the reward and a uniform prior, each step adds ``max(-e^2 / (2 sigma^2), -reward_outlier)`` to a hypothesis's log
weight: the floor keeps one step that no grid point fits (a goal bonus at a disc's edge, where the nearest grid
goal and the true one disagree) from ruling the true neighbourhood out. A task term the robot's observation does not
settle (the itch's scratch bonus, which depends on where the tool touches the skin:
:meth:`~assistive_marl.core.AssistiveEnv.task_bonus_of_hypotheses`) is weighed as earned or not, whichever fits,
where the env says it was possible. The policy, RMA's phase 1 trained with the
own draw's people on the true task and C_H (as ``rma-teacher`` trains it), acts on the posterior mean task vector
and C_H (``reward_estimate="mode"``: the task value of the largest marginal weight, always one the policy trained on;
``reward_in_training``: phase 1 trains on the posterior's factors too, fed by the training rollout's rewards as at
deployment). Before the first reward (the episode's first step) the posterior is uniform.

Nothing of the person's convention enters, so a person of another draw is read as the own people are, at held-out
task values too. What it assumes: the deployment reports the shared reward, and the robot knows the reward's form
and the env's parameters (saved with the run in ``reward-model.json``, so a loaded run needs no population). The reacher
and the itch give their task reward under a hypothesis (the itch placed on the arm by the joint angles, elbow and
wrist the robot observes); bathing, whose reward depends on the patches washed so far, refuses it. ``latent()`` is
the posterior mean task vector and its spread (the circular standard deviation of the task's angle: the reacher's
goal, the itch's place about the limb), which ``play`` shows live.
"""

from __future__ import annotations

import dataclasses
import json
import os
from typing import Any

import numpy as np
import torch

import assistive_marl
from assistive_marl.files import write_json_atomic
from learners.api import HumanPopulation, read_run_info, register_learner
from learners.policy import SamplingRobot, TrainedPolicy
from learners.rl.knobs import knob
from learners.rma import RMAConfig, RMATeacher

__all__ = ["REWARD_MODEL", "PosteriorEvidence", "PosteriorSamplingRobot", "RewardPosterior", "RewardPosteriorConfig",
           "RewardPosteriorLearner", "RewardPosteriorTeacher", "reward_env_class"]

REWARD_MODEL = "reward-model.json"  #: in the run directory: the env id and its parameters, written before the policy's last file


@dataclasses.dataclass
class RewardPosteriorKnobs:
    """The posterior's knobs."""

    reward_tasks: int = knob(360, low=2)  #: task values the posterior weighs, evenly over the env's task range
    reward_penalties: int = knob(101, low=2)  #: C_H values it weighs, evenly over [0, reward_penalty_max]
    reward_penalty_max: float = knob(10.0, low=0, low_open=True)  #: the largest C_H it weighs
    #: the reward's noise (std) in the likelihood: covers the grids' spacing (1 degree of goal: 2.6 mm of distance)
    reward_sigma: float = knob(0.005, low=0, low_open=True)
    reward_outlier: float = knob(8.0, low=0, low_open=True)  #: the most log weight one step can take from a hypothesis
    #: phase 1 acts on the posterior's factors, read from the training rollout's rewards as at deployment, instead of
    #: the true task and C_H (the policy learns to act while it reads; each training step pays for the posterior)
    reward_in_training: bool = False
    #: the task the policy acts on: the posterior's ``mean`` task vector, or its ``mode`` (the task value of the largest
    #: marginal weight: always a task the policy trained on, where a spread posterior's mean may be none, e.g. an itch
    #: inside the arm); C_H is the posterior mean either way
    reward_estimate: str = knob("mean", choices=("mean", "mode"))


@dataclasses.dataclass
class RewardPosteriorConfig(RewardPosteriorKnobs, RMAConfig):
    """RMA's knobs (phase 1 alone is trained) and the posterior's."""


def reward_env_class(env_id: str, learner: str = "reward-posterior") -> type:
    """The env class of ``env_id``, refused (naming ``learner``) unless it lists its task values and gives its task
    reward under each."""
    env_class = assistive_marl.spec(env_id).load()
    try:
        tasks, blocks = env_class.task_hypotheses(2)
        env_class.task_rewards_of_hypotheses(np.zeros((1, env_class.robot_core_obs_dim)), blocks,
                                             env_class.constructor_parameters())
    except NotImplementedError as error:
        raise ValueError(f"learner {learner!r}: {error}; it needs an env whose task values it can list and whose robot "
                         "observes all its task reward depends on but the task") from None
    return env_class


class RewardPosterior:
    """Per scene, the log weights of every (task, C_H) hypothesis from the episode's rewards so far.

    ``update`` takes one step's evidence: the robot's observation after the step, both agents' actions and the
    reward. Every scene's hypotheses are computed on their own (elementwise), so a scene's posterior does not
    depend on its batch."""

    def __init__(self, env_class: type, parameters: dict[str, Any], *, tasks: int = 360, penalties: int = 101,
                 penalty_max: float = 10.0, sigma: float = 0.005, outlier: float = 8.0, estimate: str = "mean") -> None:
        if estimate not in ("mean", "mode"):
            raise ValueError(f"reward posterior: estimate expected 'mean' or 'mode', got {estimate!r}")
        self.env_class, self.parameters, self.estimate = env_class, dict(parameters), estimate
        task_vectors, blocks = env_class.task_hypotheses(tasks)
        self.tasks = np.asarray(task_vectors, dtype=np.float64)  #: [K, task_dim]
        self.blocks = np.asarray(blocks, dtype=np.float64)  #: [K, task_obs_dim]
        self.penalties = np.linspace(0.0, float(penalty_max), penalties)  #: [J]
        self.sigma, self.outlier = float(sigma), float(outlier)
        self.log_weights = np.zeros((0, len(self.tasks), len(self.penalties)))  #: [B, K, J]
        self.steps = np.zeros(0, dtype=np.int64)  #: [B] rewards counted

    def reset(self, num_envs: int) -> None:
        self.log_weights = np.zeros((num_envs, len(self.tasks), len(self.penalties)))
        self.steps = np.zeros(num_envs, dtype=np.int64)

    def update(self, robot_observation: np.ndarray, human_action: np.ndarray, robot_action: np.ndarray,
               reward: np.ndarray) -> None:
        """Add one step's evidence: ``robot_observation`` [B, obs] after the step, the actions [B, act] it answered and
        the reward [B] it earned."""
        batch = len(self.steps)
        core = np.asarray(robot_observation, dtype=np.float64)[:, : self.env_class.robot_core_obs_dim]
        human, robot = np.asarray(human_action, dtype=np.float64), np.asarray(robot_action, dtype=np.float64)
        reward = np.asarray(reward, dtype=np.float64)
        for name, value, shape in (("robot observation", core, (batch, self.env_class.robot_core_obs_dim)),
                                   ("human action", human, (batch, self.env_class.human_action_dim)),
                                   ("robot action", robot, (batch, self.env_class.robot_action_dim)), ("reward", reward, (batch,))):
            if value.shape != shape or not np.isfinite(value).all():
                raise ValueError(f"reward posterior: expected a finite {name} of shape {shape}, got shape {value.shape}"
                                 + ("" if np.isfinite(value).all() else " with non-finite values"))
        scale = self.parameters["action_cost_scale"]
        human_cost = scale * np.linalg.norm(np.clip(human, -1.0, 1.0), axis=-1)  # [B], per unit of C_H
        robot_cost = self.parameters["robot_action_penalty"] * scale * np.linalg.norm(np.clip(robot, -1.0, 1.0), axis=-1)
        task_reward = self.env_class.task_rewards_of_hypotheses(core, self.blocks, self.parameters)  # [B, K]
        residual = (reward + robot_cost)[:, None, None] - task_reward[:, :, None] + human_cost[:, None, None] * self.penalties
        fit = -residual ** 2 / (2 * self.sigma ** 2)
        bonus = self.env_class.task_bonus_of_hypotheses(core, self.blocks, self.parameters)
        if bonus is not None:  # a term the observation does not settle: earned or not, where it is possible
            value, possible = bonus
            fit = np.where(possible[:, :, None], np.maximum(fit, -(residual - value) ** 2 / (2 * self.sigma ** 2)), fit)
        self.log_weights += np.maximum(fit, -self.outlier)
        self.steps += 1

    def weights(self) -> np.ndarray:
        """[B, K, J]: the posterior (uniform before any reward)."""
        log = self.log_weights - self.log_weights.max(axis=(1, 2), keepdims=True)
        weights = np.exp(log)
        return weights / weights.sum(axis=(1, 2), keepdims=True)

    def factors(self) -> np.ndarray:
        """[B, task_dim + 1]: the posterior's task vector (its mean, or with ``estimate="mode"`` the task value of the
        largest marginal weight, the first on a tie) and C_H's mean (RMA's ``param`` factors)."""
        weights = self.weights()
        marginal = weights.sum(2)  # [B, K]
        task = marginal @ self.tasks if self.estimate == "mean" else self.tasks[marginal.argmax(1)]
        return np.concatenate((task, (weights.sum(1) @ self.penalties)[:, None]), axis=-1)


class PosteriorEvidence:
    """A :class:`RewardPosterior` fed as a rollout hands a step over: the actions at ``observe``, the reward at
    ``observe_reward``, added at the next ``act``, which brings the observation the reward was earned in."""

    def __init__(self, posterior: RewardPosterior) -> None:
        self.posterior = posterior
        self._actions: tuple[np.ndarray, np.ndarray] | None = None  #: the last step's (human, robot) actions
        self._reward: np.ndarray | None = None  #: the last step's reward

    def reset(self, num_envs: int) -> None:
        self.posterior.reset(num_envs)
        self._actions = self._reward = None

    def actions(self, human_action: np.ndarray, robot_action: np.ndarray) -> None:
        self._actions, self._reward = (np.asarray(human_action), np.asarray(robot_action)), None

    def reward(self, reward: np.ndarray) -> None:
        self._reward = np.asarray(reward)

    def factors(self, observation: np.ndarray) -> torch.Tensor:
        """[B, task_dim + 1] float32: the posterior's factors (:meth:`RewardPosterior.factors`), once the last step's
        evidence is in (a step without its reward adds nothing)."""
        if self._actions is not None and self._reward is not None:
            self.posterior.update(observation, *self._actions, self._reward)
        self._actions = self._reward = None
        return torch.as_tensor(self.posterior.factors(), dtype=torch.float32)


class _PosteriorFed:
    """What both robots acting on the posterior share (placed before their policy class): each step's evidence to a
    :class:`PosteriorEvidence`, and the model's inputs (history window, observation) with the posterior's factors in
    place of the env's privileged ones. A new episode is a new task and person: everything is reset."""

    def __init__(self, model: Any, posterior: RewardPosterior) -> None:
        if model.net_config.factors != "param":
            raise ValueError(f"reward-posterior: RMA's factors must be the task and C_H ('param'), got {model.net_config.factors!r}")
        self.posterior = posterior
        self.evidence = PosteriorEvidence(posterior)
        self._factors: np.ndarray | None = None  #: the factors of the last ``act``
        super().__init__(model)  # type: ignore[call-arg]

    def reset(self, num_envs: int) -> None:
        super().reset(num_envs)  # type: ignore[misc]
        self.evidence.reset(num_envs)
        self._factors = None

    def start_episode(self, new_human: np.ndarray) -> None:
        self.reset(len(new_human))

    def observe(self, human_action: np.ndarray, robot_action: np.ndarray) -> None:
        super().observe(human_action, robot_action)  # type: ignore[misc]
        self.evidence.actions(human_action, robot_action)

    def observe_reward(self, reward: np.ndarray) -> None:
        super().observe_reward(reward)  # type: ignore[misc]
        self.evidence.reward(reward)

    def _inputs(self, observation: np.ndarray) -> tuple[torch.Tensor, ...]:
        if observation.shape[0] != len(self.posterior.steps):
            self.reset(observation.shape[0])
        factors = self.evidence.factors(observation)
        self._factors = factors.numpy()
        self.inputs = (*TrainedPolicy._inputs(self, observation), factors)  # type: ignore[arg-type]
        return self.inputs


class RewardPosteriorTeacher(_PosteriorFed, TrainedPolicy):
    """RMA's phase-1 policy acting on a :class:`RewardPosterior`'s factors (fed by :class:`PosteriorEvidence`)."""

    latent_name = "task read from the reward, its spread"

    def latent(self) -> np.ndarray | None:
        """[B, task_dim + 1]: the posterior mean task vector and the circular spread of its angle (rad; sqrt(-2 ln R),
        R the length of the mean of the task's last two entries, its angle's (cos, sin): 0 when sure, large before any
        reward); None before the first ``act``."""
        if self._factors is None:
            return None
        task = self._factors[:, :-1]
        length = np.clip(np.linalg.norm(task[:, -2:], axis=-1, keepdims=True), 1e-6, 1.0)  # the task's (cos, sin)
        return np.concatenate((task, np.sqrt(-2.0 * np.log(length))), axis=-1).astype(np.float32)


class PosteriorSamplingRobot(_PosteriorFed, SamplingRobot):
    """The training rollout's robot with ``reward_in_training``: it samples as every learner's does, acting on the
    posterior's factors of each step, which its batch keeps as ``factors`` (not the env's privileged ones)."""


@register_learner
class RewardPosteriorLearner(RMATeacher):
    """RMA's phase 1 (as ``rma-teacher``), deployed on the task and C_H read from the shared reward."""

    name = "reward-posterior"
    config_class = RewardPosteriorConfig
    privileged = False  # it reads the reward every robot receives, not the task

    @classmethod
    def env_refusal(cls, env_id: str) -> str | None:
        try:
            reward_env_class(env_id)
        except ValueError as error:
            return str(error)
        return None

    def train(self, population: HumanPopulation, run_dir: str) -> RewardPosteriorTeacher:
        env_class = reward_env_class(population.env_id)
        parameters = env_class.constructor_parameters(**dict(getattr(population.spec, "env_kwargs", {}) or {}))
        model_file = os.path.join(run_dir, REWARD_MODEL)
        os.makedirs(run_dir, exist_ok=True)
        write_json_atomic(model_file, {"env_id": population.env_id, "parameters": _json_parameters(parameters)})
        self._training_run_dir = run_dir  # where sampling_robot finds the reward model
        try:
            teacher = super().train(population, run_dir)
        finally:
            self._training_run_dir = None
        return self._policy(teacher.model, run_dir)

    _training_run_dir: str | None = None  #: the run being trained (its reward model feeds the training robot)

    def sampling_robot(self, model: Any, run_dir: str | None = None) -> SamplingRobot:
        """With ``reward_in_training``, a robot acting on the posterior of ``run_dir``'s reward model (the run being
        trained by default)."""
        if not self.config.reward_in_training:
            return super().sampling_robot(model)
        run_dir = run_dir or self._training_run_dir
        if run_dir is None:
            raise ValueError("reward-posterior: reward_in_training reads the run's reward model; name the run directory "
                             "(sampling_robot(model, run_dir)) or train the learner")
        return PosteriorSamplingRobot(model, self._posterior(run_dir))

    def _posterior(self, run_dir: str) -> RewardPosterior:
        """The posterior of the env's reward model saved in ``run_dir``."""
        model_file = os.path.join(run_dir, REWARD_MODEL)
        if not os.path.exists(model_file):
            raise ValueError(f"{run_dir}: the env's reward model ({REWARD_MODEL}) has not been saved; train the run to the end")
        try:
            with open(model_file, encoding="utf-8") as handle:
                saved = json.load(handle)
            env_id, parameters = saved["env_id"], dict(saved["parameters"])
        except (OSError, ValueError, KeyError, TypeError) as err:
            raise ValueError(f"{model_file}: unreadable reward model ({err}); expected {{'env_id': ..., 'parameters': {{...}}}}") from None
        c = self.config
        return RewardPosterior(reward_env_class(env_id), parameters, tasks=c.reward_tasks, penalties=c.reward_penalties,
                               penalty_max=c.reward_penalty_max, sigma=c.reward_sigma, outlier=c.reward_outlier,
                               estimate=c.reward_estimate)

    def _policy(self, model: Any, run_dir: str) -> RewardPosteriorTeacher:
        return RewardPosteriorTeacher(model, self._posterior(run_dir))

    @classmethod
    def load(cls, run_dir: str) -> RewardPosteriorTeacher:
        learner, _ = read_run_info(run_dir)
        return learner._policy(RMATeacher.load(run_dir).model, run_dir)


def _json_parameters(parameters: dict[str, Any]) -> dict[str, Any]:
    """The numeric and plain parameters (what the reward may depend on); objects such as a shared world left out."""
    return {k: v for k, v in parameters.items() if v is None or isinstance(v, (bool, int, float, str))}
