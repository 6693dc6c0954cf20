"""Robot-only views of an env whose human is a frozen population member.

:class:`FrozenHumanVectorEnv` steps B scenes; at every episode start each scene draws a member of
the chosen split (uniformly, or by ``member_weight``, with the env's own RNG), resets with that member's condition, and the
member's frozen human acts inside ``step``. Only the robot's side shows: its observation (without
the task, as a deployed robot would see), the shared reward, dones, and infos with the privileged
extras a learner may use in training: the task vector, the member index, and the member's expert
action on the current state (``infos["expert_action"]``, the DAgger label, computed from the
task-observing observation that only the expert gets).

With ``episodes_per_member=K`` a scene keeps its member for K consecutive episodes (an
"interaction" is an episode, as LILI and RILI count them) before drawing again; the scenes' first
draws are staggered (scene j keeps its first member K - j mod K episodes), so a batch mixes first and
later interactions. ``infos["new_member"]`` [B] is true at a reset where a scene's human changed
(drawn anew, or assigned a different member), and false on steps: a learner with memory across
episodes clears it there.

Randomness is keyed by scene (:mod:`assistive_marl.randomness`): each scene has a key (its index in
the whole rollout: ``keys``, by default 0..B-1) and counts its episodes since the last seeded reset;
its member draw and its reset seed come from ``generator(seed, "scene", key, episode)``. So a scene
plays the same whether it shares its batch with 6 others or 199, and :meth:`set_keys` lets one set of
scenes play the chunks of a larger rollout in turn. The frozen humans and experts compute on row
blocks keyed the same way (:func:`learners.rl.rows.by_blocks`).

The expert's action is computed only where it is asked for: ``expert_labels=True`` puts it in every
step's infos (the DAgger label of training); otherwise :meth:`expert_actions` computes it on demand
(the expert reference robot), and evaluations of other robots never query the experts. With a
``label_weight`` (member -> weight), each step's infos carry ``expert_weight`` [B] beside the labels:
how much each scene's label counts in the BC loss (the trainer's ``partner_bc``). With a
``member_weight`` (member -> weight), a scene draws its member in proportion to it (the trainer's
``partner_scenes``); without one, uniformly (the same draws as ever). With ``human_action_bias`` sigma > 0
each scene's human acts with a constant added to its action for the episode (one N(0, sigma^2) per action
dimension, drawn at the reset from the scene's keyed generator for that purpose, the sum clipped to [-1, 1]):
a person who holds or moves the arm otherwise than the population's networks (the trainer's
``human_action_bias``); the member draws and reset seeds are the same as without it. With ``biased_share`` p < 1
only a share p of the episodes is biased (drawn from the same keyed generator after the constant, so p = 1 gives
the same constants), and ``biased_label_weight`` w scales the expert labels' weight in a biased episode
(``expert_weight``; the trainer's ``biased_bc``): the experts were co-optimized with unbiased people, so their
label for a biased person may be a poor one.

:class:`RobotGymEnv` is the same with B = 1 as a single-agent Gymnasium env
(``gymnasium.utils.env_checker.check_env`` passes), so any single-agent library can train a robot.

The population is a :class:`~learners.api.HumanPopulation` (``env_id``, ``members(split)``,
``human(member)``, ``expert(member)``, ``spec.env_kwargs``); ``populations`` is a layer above and is
never imported here. The TorchRL view of the same env is :mod:`learners.frozen_torch`.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

import gymnasium
import numpy as np
from gymnasium import spaces

from assistive_marl.core import HUMAN, ROBOT
from assistive_marl.randomness import check_seed, generator
from assistive_marl.vector import VectorEnv
from learners.rl.knobs import Range
from learners.rl.rows import by_blocks

_BIAS_RANGE = Range(low=0)  #: ``human_action_bias`` and ``biased_label_weight``: a finite number >= 0
_SHARE_RANGE = Range(low=0, high=1)  #: ``biased_share``: a number in [0, 1]

__all__ = ["FrozenHumanVectorEnv", "RobotGymEnv"]


class FrozenHumanVectorEnv:
    """B scenes driven by frozen humans of ``population``'s ``split``; the robot acts from outside."""

    #: infos this view adds to the env's own
    extra_infos = ("member", "new_member", "expert_action", "expert_weight", "human_action", "human_observation")

    def __init__(self, population: Any, split: str = "train", num_envs: int = 1, *, seed: int | None = None,
                 members: Sequence[Any] | None = None, episodes_per_member: int = 1, expert_labels: bool = True,
                 label_weight: Callable[[Any], float] | None = None, member_weight: Callable[[Any], float] | None = None,
                 human_action_bias: float = 0.0, biased_share: float = 1.0, biased_label_weight: float = 1.0,
                 vector: VectorEnv | None = None) -> None:
        if isinstance(episodes_per_member, bool) or not isinstance(episodes_per_member, int) or episodes_per_member < 1:
            raise ValueError(f"episodes_per_member: expected a positive int, got {episodes_per_member!r}")
        self.episodes_per_member = episodes_per_member
        self.population = population
        self.members = list(members) if members is not None else population.members(split)
        if not self.members:
            raise ValueError(f"population has no {split!r} members")
        #: each member's chance of being drawn at a scene's reset; None: uniform (``rng.integers``, as before the knob)
        self.member_probabilities = None if member_weight is None else _probabilities(member_weight, self.members)
        for name, value, valid in (("human_action_bias", human_action_bias, _BIAS_RANGE), ("biased_share", biased_share, _SHARE_RANGE),
                                   ("biased_label_weight", biased_label_weight, _BIAS_RANGE)):
            if not valid.accepts(value):  # the ranges the trainer's knobs declare
                raise ValueError(f"{name}: expected {valid.describe()}, got {value!r}")
        self.human_action_bias = float(human_action_bias)  #: sigma of each episode's constant in the human's action
        self.biased_share = float(biased_share)  #: the share of episodes whose human is biased
        self.biased_label_weight = float(biased_label_weight)  #: an expert label's weight in a biased episode
        env_kwargs = dict(getattr(population.spec, "env_kwargs", {}) or {})
        # The scenes run with the task in the robot's observation, for the expert; the robot's view drops it.
        # ``vector``: scenes lent by another view (a chunk of a larger rollout), not closed here.
        self._owns_vector = vector is None
        self.vector = VectorEnv(population.env_id, num_envs, autoreset=False, robot_observes_task=True, **env_kwargs) \
            if vector is None else vector
        if self.vector.num_envs != num_envs:
            raise ValueError(f"vector: expected {num_envs} scenes, got {self.vector.num_envs}")
        self.expert_labels = bool(expert_labels)
        # each member's weight of its expert label (infos["expert_weight"] beside the label); None: not reported
        self._label_weights = None if label_weight is None else np.array([float(label_weight(m)) for m in self.members], np.float32)
        first = self.vector.envs[0]
        self.num_envs = num_envs
        self.max_steps = self.vector.max_steps
        self.robot_obs_dim = first.robot_core_obs_dim
        self.robot_action_dim = first.robot_action_dim
        self.human_action_dim = first.human_action_dim
        self._bias = np.zeros((num_envs, self.human_action_dim))  # each scene's constant in its human's action this episode
        self._seed = seed
        self._base = check_seed(seed) if seed is not None else None  # the seed the scenes draw under
        self._episodes = np.zeros(num_envs, dtype=np.int64)  # each scene's resets since the last seeded one
        self.keys = np.arange(num_envs, dtype=np.int64)  #: each scene's key in the whole rollout (set_keys)
        self._expert_action: np.ndarray | None = None
        self._assigned = np.zeros(num_envs, dtype=np.int64)
        self._episodes_left = np.full(num_envs, -1, dtype=np.int64)  # further episodes a scene keeps its member (-1: never reset)
        self._new_member = np.ones(num_envs, bool)
        self._obs: dict[str, np.ndarray] = {}

    # ------------------------------------------------------------------ API
    def reset(
        self, seed: int | None = None, mask: np.ndarray | None = None, assign: Sequence[int] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """New episodes (all scenes, or where ``mask``); ``assign`` fixes each scene's member index.
        A seeded reset restarts every scene's episode count (a mask then only says which scenes start)."""
        if seed is not None:
            self._base, self._seed = check_seed(seed), seed
            self._episodes[:] = 0
        elif self._base is None:  # never seeded: fresh entropy, once
            self._base = int(np.random.SeedSequence().generate_state(1)[0] >> 1)
        which = np.ones(self.num_envs, bool) if mask is None else np.asarray(mask, bool)
        draws = np.zeros(self.num_envs, dtype=np.int64)
        scene_seeds = [0] * self.num_envs
        p = self.member_probabilities
        for j in np.flatnonzero(which):  # member first, then the reset seed: both always drawn
            rng = generator(self._base, "scene", int(self.keys[j]), int(self._episodes[j]))
            draws[j] = rng.integers(len(self.members)) if p is None else rng.choice(len(self.members), p=p)
            scene_seeds[j] = int(rng.integers(2**31))
            if self.human_action_bias > 0:  # its own stream: the member draws and seeds stay those without a bias
                bias_rng = generator(self._base, "human-bias", int(self.keys[j]), int(self._episodes[j]))
                constant = self.human_action_bias * bias_rng.standard_normal(self.human_action_dim)
                biased = self.biased_share >= 1 or bias_rng.random() < self.biased_share
                self._bias[j] = constant if biased else 0.0  # an unbiased episode's constant is 0 (a drawn one never is)
        self._episodes = np.where(which, self._episodes + 1, self._episodes)
        first = self._episodes_left < 0  # never reset yet
        if assign is not None:
            draws = np.asarray(assign, dtype=np.int64)
            if draws.shape != (self.num_envs,) or draws.min() < 0 or draws.max() >= len(self.members):
                raise ValueError(f"assign: expected {self.num_envs} member indices in [0, {len(self.members)})")
            new = which & ((draws != self._assigned) | first)
            self._episodes_left = np.where(which, 1, self._episodes_left)  # assigned: the caller decides
        else:
            new = which & (self._episodes_left <= 0)
            k = self.episodes_per_member
            stagger = np.where(first, k - self.keys % k, k)
            self._episodes_left = np.where(new, stagger, self._episodes_left)
        self._episodes_left = np.where(which, self._episodes_left - 1, self._episodes_left)
        self._new_member = new
        self._assigned = np.where(new, draws, self._assigned)
        conditions = [self.members[i].condition if w else None for i, w in zip(self._assigned, which)]
        obs, info = self.vector.reset(seed=scene_seeds, options={"conditions": conditions}, mask=None if mask is None else which)
        self._obs = obs
        return self._robot_view(obs), self._infos(info)

    def schedule_state(self) -> dict[str, np.ndarray]:
        """What carries each scene's member from one rollout to the next (``episodes_per_member`` > 1):
        the member it holds and how many more episodes it keeps it; a resumed training run puts it back
        with :meth:`restore_schedule`, so it meets the humans the uninterrupted run would."""
        return {"assigned": self._assigned.copy(), "episodes_left": self._episodes_left.copy()}

    def restore_schedule(self, state: dict[str, np.ndarray]) -> None:
        """Put back a :meth:`schedule_state` of an env of the same size and population split."""
        for key in ("assigned", "episodes_left"):
            value = np.asarray(state.get(key))
            if value.shape != (self.num_envs,):
                raise ValueError(f"schedule state {key!r}: expected shape ({self.num_envs},), got {value.shape}")
        if state["assigned"].min() < 0 or state["assigned"].max() >= len(self.members):
            raise ValueError(f"schedule state 'assigned': expected member indices in [0, {len(self.members)})")
        self._assigned = np.asarray(state["assigned"], dtype=np.int64).copy()
        self._episodes_left = np.asarray(state["episodes_left"], dtype=np.int64).copy()

    def step(self, robot_action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        robot_action = np.asarray(robot_action, dtype=np.float64)
        expected = (self.num_envs, self.robot_action_dim)
        if robot_action.shape != expected:
            raise ValueError(f"robot action: expected shape {expected}, got {robot_action.shape}")
        human_observation = self._obs[HUMAN]  # VectorEnv hands out fresh arrays each step
        human_action = self._human_actions(human_observation)
        if self.human_action_bias > 0:
            human_action = np.clip(human_action + self._bias, -1.0, 1.0)
        obs, rewards, terminations, truncations, info = self.vector.step({HUMAN: human_action, ROBOT: robot_action})
        self._obs = obs
        self._new_member = np.zeros(self.num_envs, bool)
        infos = self._infos(info)
        infos["human_action"] = human_action
        infos["human_observation"] = human_observation  # what the human's action answered
        return self._robot_view(obs), rewards, terminations, truncations, infos

    def privileged(self) -> dict[str, np.ndarray]:
        """What a deployed robot never sees, for learners that train on it (RMA's factors): each scene's
        task vector [B, task_dim], its human's action penalty C_H [B] and its member index [B]."""
        if len(self.vector.envs) != self.num_envs:
            raise ValueError(f"privileged: this env holds {len(self.vector.envs)} of its {self.num_envs} scenes (closed?); "
                             "the factors are read from open scenes")
        return {
            "task": np.stack([scene.task for scene in self.vector.envs]).astype(np.float32),
            "human_action_penalty": np.array([float(self.members[i].condition["human_action_penalty"]) for i in self._assigned],
                                             dtype=np.float32),
            "member": self._assigned.copy(),
        }

    def expert_actions(self) -> np.ndarray:
        """Each scene's member expert on the current state (it sees the task); computed at most once per
        reset and step (a copy)."""
        if self._expert_action is None:
            self._expert_action = self._by_member(lambda m: self.population.expert(m), self._obs[ROBOT], self.robot_action_dim)
        return self._expert_action.copy()

    def set_keys(self, keys: Sequence[int]) -> None:
        """The scenes' keys from the next reset on: which scenes of a larger rollout these scenes play."""
        keys = np.asarray(keys)
        if keys.shape != (self.num_envs,) or not np.issubdtype(keys.dtype, np.integer) or keys.min() < 0 \
                or len(np.unique(keys)) != self.num_envs:
            raise ValueError(f"keys: expected {self.num_envs} distinct ints >= 0, got {keys.tolist()!r}")
        self.keys = keys.astype(np.int64)

    def episode_generators(self, purpose: str) -> list[np.random.Generator]:
        """One generator per scene for ``purpose`` in its current episode (a sampling robot's noise)."""
        if self._base is None:
            raise RuntimeError("call reset() before episode_generators()")
        return [generator(self._base, purpose, int(k), int(e) - 1) for k, e in zip(self.keys, self._episodes)]

    def close(self) -> None:
        if self._owns_vector:
            self.vector.close()

    # ------------------------------------------------------------------ helpers
    def _robot_view(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return obs[ROBOT][:, : self.robot_obs_dim].copy()

    def _infos(self, info: dict[str, Any]) -> dict[str, Any]:
        out = dict(info)
        out["member"] = self._assigned.copy()
        out["new_member"] = self._new_member.copy()
        self._expert_action = None
        if self.expert_labels:
            out["expert_action"] = self.expert_actions()
            weight = None if self._label_weights is None else self._label_weights[self._assigned]
            if self.human_action_bias > 0 and self.biased_label_weight != 1:  # a biased episode's labels reweighed
                biased = np.where(self._bias.any(axis=1), self.biased_label_weight, 1.0).astype(np.float32)
                weight = biased if weight is None else weight * biased
            if weight is not None:
                out["expert_weight"] = weight
        return out

    def _human_actions(self, human_obs: np.ndarray) -> np.ndarray:
        return self._by_member(lambda m: self.population.human(m), human_obs, self.human_action_dim)

    def _by_member(self, policy_of, obs: np.ndarray, act_dim: int) -> np.ndarray:
        """Each distinct policy among the scenes (members of one run share theirs) on its scenes, in
        row blocks keyed by scene, so that a scene's action does not depend on its batch."""
        actions = np.zeros((self.num_envs, act_dim))
        groups: dict[int, tuple[Any, list[int]]] = {}
        for scene, member_index in enumerate(self._assigned):
            policy = policy_of(self.members[member_index])
            groups.setdefault(id(policy), (policy, []))[1].append(scene)
        for policy, scenes in groups.values():
            actions[scenes] = by_blocks(policy, (obs[scenes],), self.keys[scenes])
        return actions


class RobotGymEnv(gymnasium.Env):
    """Single-agent Gymnasium env: the robot, against one frozen member per episode."""

    metadata = {"render_modes": []}

    def __init__(self, population: Any, split: str = "train", members: Sequence[Any] | None = None) -> None:
        self._inner = FrozenHumanVectorEnv(population, split, 1, members=members)
        bound = np.float32(10.0)
        self.observation_space = spaces.Box(-bound, bound, shape=(self._inner.robot_obs_dim,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self._inner.robot_action_dim,), dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is None and self._inner._seed is None:
            seed = int(self.np_random.integers(2**31))
        obs, info = self._inner.reset(seed=seed)
        return obs[0].astype(np.float32), _first(info)

    def step(self, action):
        action = np.asarray(action, dtype=np.float64).reshape(1, -1)
        if not np.isfinite(action).all():
            raise ValueError(f"robot action: expected finite values, got {action.tolist()}")
        obs, rewards, terminations, truncations, info = self._inner.step(np.clip(action, -1.0, 1.0))
        return obs[0].astype(np.float32), float(rewards[0]), bool(terminations[0]), bool(truncations[0]), _first(info)

    def close(self) -> None:
        self._inner.close()


def _first(info: dict[str, Any]) -> dict[str, Any]:
    return {k: v[0] for k, v in info.items()}


def _probabilities(member_weight: Callable[[Any], float], members: Sequence[Any]) -> np.ndarray:
    """Each member's weight over their sum; a weight that is not finite and >= 0, or a sum of 0, is refused."""
    weights = np.array([float(member_weight(m)) for m in members], np.float64)
    bad = np.flatnonzero(~np.isfinite(weights) | (weights < 0))
    if bad.size:
        raise ValueError(f"member_weight: expected a finite weight >= 0 for every member, got {weights[bad[0]]} for "
                         f"member {getattr(members[bad[0]], 'id', bad[0])!r}")
    if weights.sum() <= 0:
        raise ValueError(f"member_weight: expected a positive weight for at least one of the {len(members)} members, got all 0")
    return weights / weights.sum()
