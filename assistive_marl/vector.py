"""Batched stepping: B scenes of one env id per call, arrays shaped [B, ...], for training.

Each scene is its own env instance. Scenes of an env whose bodies never touch (``packs_bit_exact``: the
reachers) share PyBullet clients, 8 to a client by default (:mod:`assistive_marl.packing`: each built
at the origin, kept apart by collision filter bits, one ``stepSimulation`` a step for all), which takes
a reacher scene from 30 MB to about 4; they step to the same bits as alone. Scenes with contacts (itch
scratching, bed bathing) keep a client each unless ``scenes_per_client`` asks otherwise: packed, they
agree with lone scenes only statistically (Bullet orders a client's contact manifolds by the history of
all its scenes; measured: the first differences, about 1e-3 in a joint angle, within 15-60 steps), so
their numbers would depend on which scenes share a client. Either way scene ``i`` of
``VectorEnv(id, B).reset(seed=s)`` behaves exactly like ``make(id).reset(seed=s + i)`` followed by the
same actions by default (tested); ``reset(seed=[s_0, ..., s_{B-1}])`` seeds each scene itself, as
Gymnasium's vector envs take a list. A reacher scene's reset depends on its seed and condition alone,
not on what it played before (tested), so :meth:`VectorEnv.view` can lend the first n scenes to a
smaller batch without building new ones. A contact scene's (itch scratching, bed bathing) does so
only with ``reset_clears_contacts=True``: by default (v0 as released) Bullet keeps a touching pair's
contact manifold, and the impulses it warm-starts the solver with, across a reset that moves the
bodies without ``resetSimulation``, so an episode after one that ended in contact can differ from its
first step on (by about 1e-3 in an observation; both tested in ``tests/test_vector.py``). Seeded runs
repeat either way (the same scenes play the same episodes in the same order); by default a resumed
training run agrees with an uninterrupted one only statistically. Actions are checked once for the
whole batch (shape [B, dim], finite), then clipped to [-1, 1].

Auto-reset (``autoreset=True``, the default) is Gymnasium's *same-step* mode: when a scene's
episode ends, ``step`` returns the first observation of its next episode, and the last
observations of the ended episode under ``infos["final_observation"]`` (keyed by agent; rows of
scenes that did not end are zeros), with ``infos["_final"]`` the [B] mask of ended scenes.
Learners that reset scenes themselves (the TorchRL env in ``learners``) use ``autoreset=False``
and :meth:`VectorEnv.reset` with a ``mask``.

Conditions: ``reset(options={"condition": {...}})`` gives every scene that condition;
``options={"conditions": [c_0, ..., c_{B-1}]}`` one per scene (``None`` entries are drawn).
"""

from __future__ import annotations

from typing import Any, ClassVar, Mapping, Sequence

import numpy as np
import pybullet

from assistive_marl.core import AGENTS, HUMAN, ROBOT, AssistiveEnv, check_actions
from assistive_marl.packing import MAX_SCENES_PER_CLIENT, SharedWorld
from assistive_marl.physics import release_freed_memory
from assistive_marl.registration import make, spec

__all__ = ["DEFAULT_SCENE_BUDGET", "DEFAULT_SCENES_PER_CLIENT", "SCENE_BUDGET_VARIABLE", "VectorEnv"]

#: the environment variable that bounds the scenes a job keeps alive at once (``learners.rollout.scene_budget``)
SCENE_BUDGET_VARIABLE = "ASSISTIVE_MARL_MAX_SCENES"
#: scenes a job keeps alive at once unless told otherwise: 32 x 30-37 MB, about 1.1 GB of PyBullet worlds
DEFAULT_SCENE_BUDGET = 32
#: scenes of a bit-exactly packing env that share one PyBullet client unless told otherwise: 8 reacher
#: scenes a client step as fast as 8 clients (16 are ~8 % slower: their overlapping bounding boxes
#: make the broad phase test every pair) at 3.9 MB a scene (docs/performance.md)
DEFAULT_SCENES_PER_CLIENT = 8


class VectorEnv:
    """B scenes of ``env_id`` stepped together; keyword arguments go to every scene's constructor.

    ``scenes_per_client``: scenes packed into one PyBullet client (1 to 16; 1, a client each). Default:
    8 for envs that pack bit-exactly, else 1, and 1 with a ``render_mode`` (a packed scene does not render).
    """

    #: a vector of at least this many scenes gives their PyBullet heap (30-37 MB a scene) back to the OS
    #: when it closes; a smaller one leaves it for the next vector to reuse, since giving it back makes the
    #: next scenes' creation fault it in again (+12-15 ms a scene, measured), which adaptation's many
    #: 25-scene vectors would pay over and over. So a closed vector leaves at most ~2.4 GB held.
    release_memory_at: ClassVar[int] = 64

    def __init__(self, env_id: str, num_envs: int, *, autoreset: bool = True, scenes_per_client: int | None = None,
                 **env_kwargs: Any) -> None:
        if isinstance(num_envs, bool) or not (isinstance(num_envs, int) and num_envs > 0):
            raise ValueError(f"num_envs: expected a positive int, got {num_envs!r}")
        if scenes_per_client is None:
            exact = spec(env_id).load().packs_bit_exact and env_kwargs.get("render_mode") is None
            scenes_per_client = DEFAULT_SCENES_PER_CLIENT if exact else 1
        if isinstance(scenes_per_client, bool) or not isinstance(scenes_per_client, int) or not (
                1 <= scenes_per_client <= MAX_SCENES_PER_CLIENT):
            raise ValueError(f"scenes_per_client: expected an int in [1, {MAX_SCENES_PER_CLIENT}], got {scenes_per_client!r}")
        self.env_id = env_id
        self.num_envs = num_envs
        self.autoreset = bool(autoreset)
        self.scenes_per_client = scenes_per_client
        self.envs: list[AssistiveEnv] = []
        self._worlds: list[SharedWorld] = []
        self._owns_scenes = True
        try:
            for i in range(num_envs):
                if scenes_per_client == 1:
                    self.envs.append(make(env_id, **env_kwargs))
                    continue
                if not self._worlds or self._worlds[-1].full:
                    self._worlds.append(SharedWorld(min(scenes_per_client, num_envs - i)))
                self.envs.append(make(env_id, world=self._worlds[-1], **env_kwargs))
        except BaseException:
            self.close()
            raise
        self._setup()

    def view(self, num_envs: int) -> "VectorEnv":
        """A vector of this one's first ``num_envs`` scenes (the same PyBullet worlds, no new ones);
        closing the view leaves them open. Play one of the two at a time, and reset a scene before its
        parent plays it again: stepping a view steps whole clients, so packed scenes past the view's end
        move too (every rollout chunk resets first)."""
        if isinstance(num_envs, bool) or not (isinstance(num_envs, int) and 0 < num_envs <= self.num_envs):
            raise ValueError(f"num_envs: expected an int in [1, {self.num_envs}], got {num_envs!r}")
        view = object.__new__(VectorEnv)
        view.env_id, view.num_envs, view.autoreset = self.env_id, num_envs, self.autoreset
        view.scenes_per_client, view._worlds = self.scenes_per_client, []
        view.envs, view._owns_scenes = self.envs[:num_envs], False
        view._setup()
        return view

    def _setup(self) -> None:
        num_envs = self.num_envs
        first = self.envs[0]
        self.possible_agents = list(AGENTS)
        self.max_steps = first.max_steps
        self.single_observation_spaces = {a: first.observation_space(a) for a in AGENTS}
        self.single_action_spaces = {a: first.action_space(a) for a in AGENTS}
        self._action_dims = {a: first.action_space(a).shape[0] for a in AGENTS}
        self.info_keys: tuple[str, ...] = ()
        self._obs = {a: np.zeros((num_envs, *first.observation_space(a).shape), np.float32) for a in AGENTS}
        self._info: dict[str, np.ndarray] = {}
        self._started = False
        # the clients to step, each once a step: a packed client advances all its scenes (in a view, also
        # those past its end, which their owner resets before it plays them again)
        self._clients = list(dict.fromkeys(scene._client for scene in self.envs))

    # ------------------------------------------------------------------ API
    def reset(
        self,
        seed: int | Sequence[int] | None = None,
        options: Mapping[str, Any] | None = None,
        mask: Sequence[bool] | np.ndarray | None = None,
    ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """Reset every scene, or those where ``mask`` is true; scene ``i`` is seeded ``seed + i``, or
        ``seed[i]`` when ``seed`` is a list of B ints (entries of scenes not reset are ignored)."""
        conditions = self._conditions(options)
        which = self._mask(mask)
        if not self._started and not which.all():
            raise ValueError("mask: the first reset must reset every scene")
        seeds = self._seeds(seed)
        for i in np.flatnonzero(which):
            scene_seed = seeds[i]
            human_obs, robot_obs, info = self.envs[i].reset_arrays(scene_seed, conditions[i])
            self._store(i, human_obs, robot_obs, info)
        self._started = True
        return self._observations(), self._infos()

    def step(
        self, actions: Mapping[str, Any]
    ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step all scenes. Returns (observations, rewards [B], terminations [B], truncations [B], infos)."""
        if not self._started:
            raise RuntimeError("call reset() before step()")
        human_actions, robot_actions = check_actions(actions, self._action_dims, batch=self.num_envs)
        rewards = np.empty(self.num_envs)
        truncations = np.zeros(self.num_envs, dtype=bool)
        for i, scene in enumerate(self.envs):
            scene.act_arrays(human_actions[i], robot_actions[i])
        for client in self._clients:
            pybullet.stepSimulation(physicsClientId=client)
        for i, scene in enumerate(self.envs):
            human_obs, robot_obs, reward, truncated, info = scene.sense_arrays(human_actions[i], robot_actions[i])
            self._store(i, human_obs, robot_obs, info)
            rewards[i] = reward
            truncations[i] = truncated
        observations = self._observations()
        infos = self._infos()
        if self.autoreset and truncations.any():
            infos["final_observation"] = {a: np.where(truncations[:, None], o, 0.0) for a, o in observations.items()}
            infos["_final"] = truncations.copy()
            for i in np.flatnonzero(truncations):
                self._store(i, *self.envs[i].reset_arrays())
            observations = self._observations()
        return observations, rewards, np.zeros(self.num_envs, dtype=bool), truncations, infos

    def close(self) -> None:
        if not self._owns_scenes:  # a view: the scenes are its parent's
            self.envs = []
            return
        large = len(self.envs) >= self.release_memory_at
        for scene in self.envs:
            scene.close()
        for world in self._worlds:
            world.close()
        self.envs, self._worlds = [], []
        if large:
            release_freed_memory()

    def __enter__(self) -> "VectorEnv":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    @property
    def conditions(self) -> list[dict[str, Any]]:
        """The current condition of each scene."""
        return [scene.condition for scene in self.envs]

    # ------------------------------------------------------------------ helpers
    def _seeds(self, seed: int | Sequence[int] | None) -> list[int | None]:
        if seed is None:
            return [None] * self.num_envs
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            return [int(seed) + i for i in range(self.num_envs)]
        seeds = list(seed) if isinstance(seed, (list, tuple, np.ndarray)) else None
        if seeds is None or len(seeds) != self.num_envs or not all(
                isinstance(s, (int, np.integer)) and not isinstance(s, bool) for s in seeds):
            raise ValueError(f"seed: expected an int or a list of {self.num_envs} ints, got {seed!r}")
        return [int(s) for s in seeds]

    def _conditions(self, options: Mapping[str, Any] | None) -> list[Any]:
        if options is None:
            return [None] * self.num_envs
        if not isinstance(options, Mapping):
            raise ValueError(f"options: expected a dict with 'condition' or 'conditions', got {options!r}")
        if "conditions" in options:
            conditions = list(options["conditions"])
            if len(conditions) != self.num_envs:
                raise ValueError(f"options['conditions']: expected {self.num_envs} conditions, got {len(conditions)}")
            return conditions
        return [options.get("condition")] * self.num_envs

    def _mask(self, mask: Sequence[bool] | np.ndarray | None) -> np.ndarray:
        if mask is None:
            return np.ones(self.num_envs, dtype=bool)
        which = np.asarray(mask, dtype=bool).reshape(-1)
        if which.shape != (self.num_envs,):
            raise ValueError(f"mask: expected shape ({self.num_envs},), got {np.shape(mask)}")
        return which


    def _store(self, i: int, human_obs: np.ndarray, robot_obs: np.ndarray, info: dict[str, Any]) -> None:
        self._obs[HUMAN][i] = human_obs
        self._obs[ROBOT][i] = robot_obs
        if not self._info:
            self.info_keys = tuple(info)
            self._info = {
                k: np.zeros((self.num_envs, *np.shape(v)), np.float32 if np.ndim(v) else np.float64)
                for k, v in info.items()
            }
        for key, value in info.items():
            self._info[key][i] = value

    def _observations(self) -> dict[str, np.ndarray]:
        return {a: o.copy() for a, o in self._obs.items()}

    def _infos(self) -> dict[str, Any]:
        """One dict of [B, ...] arrays; the agents share it, as the per-agent infos of a scene are equal."""
        return {k: v.copy() for k, v in self._info.items()}
