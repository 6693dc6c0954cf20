"""The ``known-people-gate`` learner (docs/new-people-motion.md's candidate 18): the task read as a posterior
under the own draw's human networks themselves, and that posterior's fit telling its own people from strangers.

Shared autonomy's recipe (Javdani et al. 2015/2018) with the population's own humans as the model. The robot
trains with one co-optimization draw's people, whose frozen networks it is given; a person of that draw is one
of those networks at some task. So, at every step, for each hypothesis (network h, task value k on a grid over
the env's whole task range, :meth:`~assistive_marl.core.AssistiveEnv.task_hypotheses`), the person's action is
predicted as network h's on the person's observation at task k: the person's observation less its task block is
rebuilt from the robot's (:meth:`~assistive_marl.core.AssistiveEnv.human_core_from_robot`; the reacher's
velocity by finite differences), the task block is hypothesis k's. With Gaussian action noise of
``known_people_sigma`` and a uniform prior over (h, k), the posterior is

    p(h, k | a_1..t) proportional to exp(-sum_j ||a_j - pi_h(o_j, k)||^2 / (2 sigma^2)),

and the own member, RMA's phase-1 policy pi(o_t, mu(e)) of ``own/`` (trained with the own draw's people on the
true task), acts on the posterior's factors e: the posterior mean of the task vector and of the networks' C_H.
At held-out task values the networks still answer (co-optimization drew tasks from the whole range), so the own
people are read there as well as at trained ones.

A person of another draw is not one of these networks: no hypothesis predicts their actions. The best
hypothesis's root mean squared action error over the episode so far (per action entry) is the gate: at or
below ``familiar_error`` the own member acts, else the strangers' member (as ``rma-gate``'s: its knobs
``strangers_member``, ``strangers_window``). Before the person's first action both are unknown and the own
member acts. Both members see every step.

The members are trained as ``rma-gate`` trains them (``own/``, ``strangers/``, and with
``strangers_member="transferable"`` ``teachers/`` and ``transfer.json``); ``member_run`` copies them instead
from a finished ``rma-gate`` run with the same member knobs (the same networks: nothing trains). The own draw's
human networks and their C_H are saved in ``known-people/`` (safetensors and ``people.json``, written last), so
a loaded run needs no population. No classifier is fitted and no threshold picked from data: the error scale
comes from the populations' networks being deterministic (an own person is predicted to the reconstruction's
error, 4e-4 on the reacher; docs/new-people-motion.md gives the measured spread of both kinds of people).
``latent()`` is the posterior mean task vector and the best hypothesis's error, which ``play`` shows live.
"""

from __future__ import annotations

import dataclasses
import json
import os
from typing import Any

import numpy as np
import torch
from torch import nn

import assistive_marl
from assistive_marl.files import atomic_path, copy_entries, write_json_atomic
from learners.api import HumanPopulation, load_policy, matching_run, read_run_info, register_learner, write_run_info
from learners.gate import OWN, STRANGERS, RMAGateLearner, RMAMemberKnobs
from learners.gate.transfer import TEACHERS, TRANSFER
from learners.mixed_draws import union_draws
from learners.policy import TrainedPolicy
from learners.rl.knobs import knob
from learners.rl.mlp import MLPConfig, deterministic_action, load_mlp, save_mlp
from learners.rma import RMATeacher

__all__ = ["KNOWN_PEOPLE", "KnownPeople", "KnownPeopleGate", "KnownPeopleGateConfig", "KnownPeopleGateLearner",
           "KnownPeopleKnobs", "KnownPeoplePosterior", "KnownPeopleReaderKnobs", "PosteriorTeacher", "env_class_of",
           "known_people_gate", "saved_people"]

KNOWN_PEOPLE = "known-people"  #: the run directory's folder of the own draw's human networks
PEOPLE_FILE = "people.json"  #: in it: each network's file, run and C_H (written last)


@dataclasses.dataclass
class KnownPeople:
    """The own draw's human networks (one per co-optimization run), each one's C_H, and their env."""

    env_id: str
    networks: list[nn.Sequential]
    configs: list[MLPConfig]
    penalties: np.ndarray  #: [networks] each network's human action penalty
    runs: list[str]

    @classmethod
    def from_population(cls, population: HumanPopulation) -> "KnownPeople":
        """Every train run's human of ``population`` (a network exposing ``mlp`` and ``config``, as archives' do)."""
        networks, configs, penalties, runs = [], [], [], []
        for member in population.members("train"):
            if member.run in runs:
                continue
            human = population.human(member)
            if not isinstance(getattr(human, "mlp", None), nn.Module) or not isinstance(getattr(human, "config", None), MLPConfig):
                raise ValueError(f"known people: member {member.id!r}'s human is a {type(human).__name__}; expected a frozen "
                                 "network with its mlp and MLPConfig (a population archive's human)")
            networks.append(human.mlp)
            configs.append(human.config)
            penalties.append(float(member.condition["human_action_penalty"]))
            runs.append(member.run)
        if not networks:
            raise ValueError("known people: the population has no train members")
        return cls(population.env_id, networks, configs, np.asarray(penalties), runs)

    def save(self, directory: str) -> None:
        """Each network's weights (safetensors, its config in the metadata), then ``people.json``."""
        entries = []
        for i, (network, config) in enumerate(zip(self.networks, self.configs)):
            name = f"human-{i}.safetensors"
            with atomic_path(os.path.join(directory, name), fsync=True) as partial:
                save_mlp(network, config, partial)
            entries.append({"file": name, "run": self.runs[i], "human_action_penalty": float(self.penalties[i])})
        write_json_atomic(os.path.join(directory, PEOPLE_FILE), {"env_id": self.env_id, "networks": entries}, fsync=True)

    @classmethod
    def load(cls, directory: str) -> "KnownPeople | None":
        """The saved networks, or None where ``people.json`` is not written yet."""
        path = os.path.join(directory, PEOPLE_FILE)
        if not os.path.isfile(path):
            return None
        try:
            with open(path, encoding="utf-8") as handle:
                saved = json.load(handle)
            env_id, entries = str(saved["env_id"]), saved["networks"]
            networks, configs = zip(*(load_mlp(os.path.join(directory, entry["file"])) for entry in entries))
            penalties = np.asarray([e["human_action_penalty"] for e in entries], dtype=np.float64)
            runs = [e["run"] for e in entries]
        except (OSError, ValueError, KeyError, TypeError) as error:
            raise ValueError(f"{directory}: unreadable known people ({error}); expected {PEOPLE_FILE} and its networks' "
                             "safetensors as this learner writes them") from None
        return cls(env_id, list(networks), list(configs), penalties, runs)


class KnownPeoplePosterior:
    """Per scene, the squared action errors of every (network, task) hypothesis summed over the episode so far.

    ``observe_state`` takes the robot's observation the person is about to act on, ``update`` the person's
    action on it. Each scene's hypotheses are computed as one batch of the same size whatever the other
    scenes, so a scene's posterior does not depend on its batch."""

    def __init__(self, people: KnownPeople, env_class: type, hypotheses: int, sigma: float) -> None:
        self.people, self.env_class, self.sigma = people, env_class, float(sigma)
        tasks, blocks = env_class.task_hypotheses(hypotheses)
        self.tasks = np.asarray(tasks, dtype=np.float64)
        self.task_blocks = torch.as_tensor(np.asarray(blocks, dtype=np.float32))
        self.errors = np.zeros((0, len(people.networks), len(self.tasks)))  #: [B, networks, tasks] summed squared errors
        self.steps = np.zeros(0, dtype=np.int64)  #: [B] actions counted
        self._previous: np.ndarray | None = None
        self._state: np.ndarray | None = None

    def reset(self, num_envs: int) -> None:
        self.errors = np.zeros((num_envs, len(self.people.networks), len(self.tasks)))
        self.steps = np.zeros(num_envs, dtype=np.int64)
        self._previous = self._state = None

    def observe_state(self, robot_observation: np.ndarray) -> None:
        """The robot's observation of this step (before either acts): the person's, less the task, rebuilt."""
        core = np.asarray(robot_observation)[:, : self.env_class.robot_core_obs_dim]
        self._state = self.env_class.human_core_from_robot(core, self._previous).astype(np.float32)
        self._previous = core.copy()

    @torch.no_grad()
    def update(self, human_action: np.ndarray) -> None:
        """Add the errors of every hypothesis's predicted action at this step's state against the person's."""
        if self._state is None:
            raise ValueError("known-people posterior: an action to score before any observation (observe_state first)")
        action = torch.as_tensor(np.asarray(human_action, dtype=np.float32))
        expected = (len(self._state), self.people.configs[0].out_dim // 2)
        if tuple(action.shape) != expected or not torch.isfinite(action).all():
            raise ValueError(f"known-people posterior: expected the person's finite actions of shape {expected}, got "
                             f"shape {tuple(action.shape)}" + ("" if torch.isfinite(action).all() else " with non-finite values"))
        count = len(self.task_blocks)
        for scene, state in enumerate(torch.as_tensor(self._state)):
            inputs = torch.cat((state.expand(count, -1), self.task_blocks), dim=-1)
            for h, network in enumerate(self.people.networks):
                predicted = deterministic_action(network, inputs)
                self.errors[scene, h] += (predicted - action[scene]).pow(2).sum(-1).double().numpy()
        self.steps += 1

    def weights(self) -> np.ndarray:
        """[B, networks, tasks]: the posterior (uniform before any action)."""
        log = -self.errors / (2 * self.sigma ** 2)
        log = log - log.max(axis=(1, 2), keepdims=True)
        weights = np.exp(log)
        return weights / weights.sum(axis=(1, 2), keepdims=True)

    def factors(self) -> np.ndarray:
        """[B, task_dim + 1]: the posterior mean task vector and C_H (RMA's ``param`` factors)."""
        weights = self.weights()
        task = weights.sum(1) @ self.tasks
        penalty = weights.sum(2) @ self.people.penalties
        return np.concatenate((task, penalty[:, None]), axis=-1)

    def best_error(self) -> np.ndarray:
        """[B]: the root mean squared action error (per action entry) of the best hypothesis; 0 before any action."""
        act_dim = self.people.configs[0].out_dim // 2
        best = self.errors.reshape(len(self.errors), -1).min(axis=1)
        return np.sqrt(best / np.maximum(self.steps * act_dim, 1))


class PosteriorTeacher(TrainedPolicy):
    """RMA's phase-1 policy acting on a :class:`KnownPeoplePosterior`'s factors instead of the true ones."""

    def __init__(self, model: Any, posterior: KnownPeoplePosterior) -> None:
        super().__init__(model)
        if model.net_config.factors != "param":
            raise ValueError(f"known people: RMA's factors must be the task and C_H ('param'), got {model.net_config.factors!r}")
        self.posterior = posterior

    def _inputs(self, observation: np.ndarray) -> tuple[torch.Tensor, ...]:
        inputs = super()._inputs(observation)
        self.inputs = (*inputs, torch.as_tensor(self.posterior.factors(), dtype=torch.float32))
        return self.inputs


class KnownPeopleGate:
    """The own member on the posterior's factors while the best known person predicts this one's actions to
    ``familiar_error``, the strangers' member otherwise (per scene, from the episode's actions so far)."""

    latent_name = "task read, best fit error"

    def __init__(self, own: PosteriorTeacher, strangers: TrainedPolicy, familiar_error: float) -> None:
        self.members = [own, strangers]
        self.posterior, self.familiar_error = own.posterior, float(familiar_error)
        self.acted = False  #: whether a step was acted since the reset

    @property
    def own(self) -> PosteriorTeacher:
        return self.members[0]

    @property
    def strangers(self) -> TrainedPolicy:
        return self.members[1]

    def attach(self, env: Any) -> None:
        for member in self.members:
            member.attach(env)

    def reset(self, num_envs: int) -> None:
        self.posterior.reset(num_envs)
        self.acted = False
        for member in self.members:
            member.reset(num_envs)

    def familiar(self) -> np.ndarray:
        """[B]: whether the own member acts (no action seen yet, or the best hypothesis within ``familiar_error``)."""
        return (self.posterior.steps == 0) | (self.posterior.best_error() <= self.familiar_error)

    @torch.no_grad()
    def act(self, observation: np.ndarray) -> np.ndarray:
        if self.posterior.steps.shape[0] != observation.shape[0]:
            self.reset(observation.shape[0])
        self.posterior.observe_state(observation)
        self.acted = True
        own, strangers = (member.act(observation) for member in self.members)
        return np.where(self.familiar()[:, None], own, strangers)

    def observe(self, human_action: np.ndarray, robot_action: np.ndarray) -> None:
        self.posterior.update(human_action)
        for member in self.members:
            member.observe(human_action, robot_action)

    def observe_reward(self, reward: np.ndarray) -> None:
        """The step's shared reward, to every member (a member that reads the task from it needs it)."""
        for member in self.members:
            member.observe_reward(reward)

    def latent(self) -> np.ndarray | None:
        """[B, task_dim + 1]: the posterior mean task vector and the best hypothesis's error (None before the first step)."""
        if not self.acted:
            return None
        task = self.posterior.factors()[:, :-1]
        return np.concatenate((task, self.posterior.best_error()[:, None]), axis=-1).astype(np.float32)


@dataclasses.dataclass
class KnownPeopleReaderKnobs:
    """The posterior's and the gate's knobs."""

    known_people_sigma: float = knob(0.1, low=0, low_open=True)  #: the human model's action noise (the likelihood's std)
    known_people_tasks: int = knob(360, low=2)  #: task values the posterior weighs, evenly over the env's task range
    #: RMS action error (per entry) of the best known person at or below which the person is one of the own draw's
    familiar_error: float = knob(0.02, low=0, low_open=True)


@dataclasses.dataclass
class KnownPeopleKnobs(KnownPeopleReaderKnobs):
    """The posterior's and the gate's knobs, and where the members come from."""

    #: a finished ``rma-gate`` run with these member knobs whose members are copied, not trained (``{seed}``: this
    #: config's; relative to the run directory); empty: train them
    member_run: str = ""


@dataclasses.dataclass
class KnownPeopleGateConfig(KnownPeopleKnobs, RMAMemberKnobs):
    """RMA's and the strangers' member's knobs (as ``rma-gate``'s), the posterior's and the gate's."""

    strangers_member: str = knob("transferable", choices=("rma", "gru", "transferable"))  #: as rma-gate's, transferable by default


#: what a ``member_run`` copy brings: the members and what picked the strangers' one
_MEMBER_PARTS = (OWN, STRANGERS, TEACHERS, TRANSFER)


def copy_members(config: KnownPeopleGateConfig, source: str, run_dir: str) -> None:
    """``run_dir`` given the finished members of the ``rma-gate`` run ``source`` (refused unless its member knobs
    are this config's); each part not yet in ``run_dir`` arrives whole (one rename)."""
    matching_run(source, who="known-people-gate", role="member_run", name=RMAGateLearner.name, config=config,
                 knobs=[f.name for f in dataclasses.fields(RMAMemberKnobs)],
                 expected=" with this config's member knobs")
    load_policy(os.path.join(source, OWN)), load_policy(os.path.join(source, STRANGERS))  # refuses unfinished members
    copy_entries(source, run_dir, [part for part in _MEMBER_PARTS if os.path.exists(os.path.join(source, part))])


def env_class_of(env_id: str, learner: str = "known-people-gate") -> type:
    """The env class of ``env_id``, refused (naming ``learner``) unless it lists its task values and rebuilds the
    person's observation."""
    env_class = assistive_marl.spec(env_id).load()
    try:
        env_class.task_hypotheses(2)
        env_class.human_core_from_robot(np.zeros((1, env_class.robot_core_obs_dim)), None)
    except NotImplementedError as error:
        raise ValueError(f"learner {learner!r}: {error}; it needs an env whose task values it can list and whose "
                         "robot observes all the person observes but the task") from None
    return env_class


def saved_people(run_dir: str, draw: HumanPopulation) -> KnownPeople:
    """The own draw's networks saved in ``run_dir``'s ``known-people/``, saved there from ``draw`` if not yet."""
    directory = os.path.join(run_dir, KNOWN_PEOPLE)
    people = KnownPeople.load(directory)
    if people is None:
        people = KnownPeople.from_population(draw)
        people.save(directory)
    return people


def known_people_gate(run_dir: str, config: KnownPeopleReaderKnobs, people: KnownPeople | None = None) -> KnownPeopleGate:
    """The deployed gate of ``run_dir``: its ``own/`` RMA phase-1 policy on the saved networks' posterior, its
    ``strangers/`` member as saved (``people``: the networks, already read)."""
    people = people or KnownPeople.load(os.path.join(run_dir, KNOWN_PEOPLE))
    if people is None:
        raise ValueError(f"{run_dir}: the own draw's networks ({KNOWN_PEOPLE}/) have not been saved yet; train the run to the end")
    posterior = KnownPeoplePosterior(people, env_class_of(people.env_id), config.known_people_tasks, config.known_people_sigma)
    own = PosteriorTeacher(RMATeacher.load(os.path.join(run_dir, OWN)).model, posterior)
    return KnownPeopleGate(own, load_policy(os.path.join(run_dir, STRANGERS)), config.familiar_error)


@register_learner
class KnownPeopleGateLearner(RMAGateLearner):
    """``rma-gate``'s members; the own one reading the task under the own draw's networks, which also gate it."""

    name = "known-people-gate"
    config_class = KnownPeopleGateConfig
    member_name = "posterior"

    @classmethod
    def env_refusal(cls, env_id: str) -> str | None:
        try:
            env_class_of(env_id)
        except ValueError as error:
            return str(error)
        return None

    def train(self, population: HumanPopulation, run_dir: str) -> KnownPeopleGate:
        draws = union_draws(self.name, population)
        env_class_of(draws[0].env_id)
        if self.config.member_run:
            copy_members(self.config, self.other_run("member_run", run_dir), run_dir)
        write_run_info(run_dir, self)
        self.train_members(population, run_dir)
        return known_people_gate(run_dir, self.config, saved_people(run_dir, draws[0]))

    @classmethod
    def load(cls, run_dir: str) -> KnownPeopleGate:
        learner, _ = read_run_info(run_dir)
        return known_people_gate(run_dir, learner.config)
