"""The shared core of every assistive env: a PettingZoo ParallelEnv over one PyBullet client.

An env subclass builds its scene once (no URDF reloads on reset), places it for a condition, applies
both agents' actions and says what each agent sees and which reward terms it earned. This class does
everything that must be the same across envs: seeding, condition handling, action checking, the
cooperative reward with the two action-cost terms, infos, the fixed horizon, rendering and cleanup.

Conventions (see ``docs/envs``):

- agents ``human_0`` and ``robot_0``; both receive the same cooperative reward;
- actions are float Boxes in [-1, 1]; values outside are clipped, a wrong shape, NaN or inf is
  refused with a ``ValueError`` before anything changes, so the env stays usable;
- the human observes the task block of its condition; the robot does not unless
  ``robot_observes_task=True`` (co-optimized experts, oracles);
- every ``reward_<term>`` in infos is a summand of the reward; ``task_reward`` is their task part
  (all but the two action costs); ``task`` is the privileged task vector;
- the episode ends by truncation after ``max_steps`` steps; there is no termination;
- a copy (pickle, ``copy.deepcopy``, the vector copies of SuperSuit) is a new env built from the
  constructor's arguments in a PyBullet world of its own, not reset and without the episode in
  progress.
"""

from __future__ import annotations

import copy
import functools
import logging
import math
import os
import sys
from typing import Any, ClassVar, Mapping

import numpy as np
import pybullet as p
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from assistive_marl.conditions import Schema, resolve_condition
from assistive_marl.packing import SharedWorld, confine_collisions
from assistive_marl.physics import clip, configure_world, disable_collisions, norm

__all__ = ["AssistiveEnv", "HUMAN", "ROBOT", "AGENTS", "EPISODE_REDUCTIONS", "check_actions", "env_functions", "reduce_episode"]

#: How an episode reduces a per-step info to one number per scene (``task_metric``, ``episode_metrics``).
EPISODE_REDUCTIONS = ("final", "any", "sum")


def reduce_episode(values: np.ndarray, how: str) -> np.ndarray:
    """[T, scenes] per-step values -> [scenes]: the last step's ("final"), 1.0 where any step was
    non-zero ("any"), or the sum over steps ("sum")."""
    values = np.asarray(values)
    if how == "final":
        return values[-1]
    if how == "any":
        return (values != 0).any(axis=0).astype(float)
    if how == "sum":
        return values.sum(axis=0)
    raise ValueError(f"episode reduction: expected one of {list(EPISODE_REDUCTIONS)}, got {how!r}")

logger = logging.getLogger(__name__)

HUMAN = "human_0"
ROBOT = "robot_0"
AGENTS = (HUMAN, ROBOT)
RENDER_MODES = ("human", "rgb_array")
OBS_BOUND = 10.0


def _records_arguments(init: Any) -> Any:
    """Wrap an env class's ``__init__`` so the outermost constructor call's arguments are kept (what a
    copy is rebuilt from; see ``AssistiveEnv.__getstate__``)."""

    @functools.wraps(init)
    def recording_init(self: "AssistiveEnv", *args: Any, **kwargs: Any) -> None:
        if "_constructor_arguments" not in self.__dict__:  # a subclass's __init__ ran first: keep its call
            self.__dict__["_constructor_arguments"] = (args, dict(kwargs))
        init(self, *args, **kwargs)

    return recording_init


def _connect_gui() -> int:
    """PyBullet's GUI client, with a clear error for the two ways it fails: no display (PyBullet would
    end the whole process with "cannot connect to X server", so this checks first) and a second GUI in
    one process (PyBullet allows one: another env, or a copy of one, has it)."""
    if sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
        raise RuntimeError("render_mode='human' needs a display and DISPLAY is not set (PyBullet would end the process): "
                           "run under a desktop or xvfb-run, or use render_mode='rgb_array'")
    try:
        return p.connect(p.GUI)
    except p.error as err:
        raise RuntimeError("render_mode='human': PyBullet opens one GUI per process and one is open already (another env "
                           "with render_mode='human', or a copy of one); use render_mode='rgb_array' or None for the "
                           "others") from err


class AssistiveEnv(ParallelEnv):
    """Base class; subclasses set the class attributes below and implement the ``_scene_*`` hooks.

    Arguments every env takes (subclasses forward them as ``**common``):

    - ``max_steps`` (100): episode horizon, ended by truncation;
    - ``action_cost_scale`` (0.05): multiplies both action costs, C_H * scale * |a_H| and C_R * scale * |a_R|;
    - ``robot_action_penalty`` (1.0): C_R;
    - ``robot_observes_task`` (False): append the task block to the robot's observation (experts, oracles);
    - ``render_mode`` (None, "rgb_array" or "human"), ``render_width`` (320), ``render_height`` (240);
      "human" opens PyBullet's GUI: it needs a display (without ``DISPLAY`` the constructor refuses, where
      PyBullet would end the process) and PyBullet allows one per process (a second, or a copy of a GUI
      env in the same process, is refused with a RuntimeError);
    - ``world`` (None): a :class:`~assistive_marl.packing.SharedWorld` to build the scene in, beside other
      scenes of the same id (what :class:`~assistive_marl.vector.VectorEnv` packs); None, a client of the
      env's own. A packed scene steps only with its vector (``step`` refuses) and does not render; a
      copy of one gets a client of its own.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "name": "assistive_env",
        "render_modes": list(RENDER_MODES),
        "render_fps": 10,
        "is_parallelizable": True,
    }
    #: Registered id, e.g. "ItchScratching-v0".
    env_id: ClassVar[str] = ""
    condition_schema: ClassVar[Schema] = {}
    #: Action sizes of the two agents.
    human_action_dim: ClassVar[int] = 0
    robot_action_dim: ClassVar[int] = 0
    #: Size of the privileged task vector (infos["task"]), and of the task block that the human
    #: (and an oracle robot) observes.
    task_dim: ClassVar[int] = 0
    task_obs_dim: ClassVar[int] = 0
    human_core_obs_dim: ClassVar[int] = 0
    robot_core_obs_dim: ClassVar[int] = 0
    #: Names of the task reward terms the subclass reports (without the "reward_" prefix).
    task_terms: ClassVar[tuple[str, ...]] = ()
    #: Extra scalar infos the subclass reports every step (and at reset).
    info_extras: ClassVar[tuple[str, ...]] = ()
    #: The task's own metric, beside the reward: (name, info key, how an episode reduces it:
    #: "final" = the value at the last step, "any" = 1 if it was ever non-zero, "sum" = summed).
    task_metric: ClassVar[tuple[str, str, str] | None] = None
    #: What a rollout summary reports of an episode: {name: (info key, reduction)}, reductions as
    #: ``task_metric``'s (see :func:`reduce_episode`). Co-optimization logs and pair evaluations read it.
    episode_metrics: ClassVar[dict[str, tuple[str, str]]] = {}

    #: Whether a scene steps to the same bits packed into a shared client as alone (``assistive_marl.packing``):
    #: true only where no two bodies ever touch, since Bullet orders a world's contact manifolds by the
    #: history of all its scenes. :class:`~assistive_marl.vector.VectorEnv` packs such envs by default. A
    #: packed scene's links get its collision bits, so links taken out of collision must go through
    #: ``_disable_collisions`` (a direct ``setCollisionFilterGroupMask`` would be undone by packing).
    packs_bit_exact: ClassVar[bool] = False

    #: What the env's goal-blind scripted robot does ("" for none); see :meth:`goal_blind_robot`.
    goal_blind_reference: ClassVar[str] = ""

    def goal_blind_robot(self) -> np.ndarray:
        """The action of a scripted robot that reads only what the robot observes (never the task): a
        floor that a learner must beat to show it reads the human. Envs with one set ``goal_blind_reference``."""
        raise NotImplementedError(f"{self.env_id} has no goal-blind scripted robot")

    #: The name of :meth:`task_scalar`'s value, for plot legends.
    task_scalar_name: ClassVar[str] = "task[0]"

    @classmethod
    def task_scalar(cls, task: np.ndarray) -> np.ndarray:
        """One number per task vector ([..., task_dim] -> [...]) that orders the tasks, for colouring
        plots (the reacher's goal angle, the itch's place along the arm); by default the first entry."""
        return np.asarray(task)[..., 0]

    @classmethod
    def human_task_direction(cls, human_observation: np.ndarray) -> np.ndarray | None:
        """Where the task lies from the human, in the human's action frame ([..., human_action_dim]),
        or None for envs without one (a joint-space human). Used to judge how informative humans are."""
        return None

    @classmethod
    def task_hypotheses(cls, count: int) -> tuple[np.ndarray, np.ndarray]:
        """``count`` task values spread over the env's whole task range, for a reader that weighs every task
        a person could have: (task vectors [count, task_dim], the person's task blocks [count, task_obs_dim])."""
        raise NotImplementedError(f"{cls.env_id or cls.__name__} does not list its task values (task_hypotheses)")

    @classmethod
    def human_core_from_robot(cls, robot_core: np.ndarray, previous_robot_core: np.ndarray | None) -> np.ndarray:
        """The person's observation less its task block ([B, human_core_obs_dim]), rebuilt from the robot's
        observations of this step and the last ([B, robot_core_obs_dim]; None at an episode's first step), for
        envs where the robot observes all of it (what a reader needs to run the population's humans)."""
        raise NotImplementedError(f"{cls.env_id or cls.__name__}: the robot's observation does not give the person's "
                                  "(human_core_from_robot)")

    @classmethod
    def constructor_parameters(cls, **env_kwargs: Any) -> dict[str, Any]:
        """The keyword parameters a scene built with ``env_kwargs`` holds: every constructor default along the class
        chain, updated by ``env_kwargs`` (an unknown keyword refused with what the env takes)."""
        import inspect

        defaults: dict[str, Any] = {}
        for klass in reversed(cls.__mro__):
            init = klass.__dict__.get("__init__")
            if init is None or not issubclass(klass, AssistiveEnv):
                continue
            defaults.update({name: param.default for name, param in inspect.signature(init).parameters.items()
                             if param.kind is param.KEYWORD_ONLY and param.default is not param.empty})
        unknown = sorted(set(env_kwargs) - set(defaults))
        if unknown:
            raise ValueError(f"{cls.env_id or cls.__name__}: unknown env arguments {unknown}; accepted arguments: {sorted(defaults)}")
        return {**defaults, **env_kwargs}

    @classmethod
    def task_rewards_of_hypotheses(cls, robot_core: np.ndarray, task_blocks: np.ndarray,
                                   parameters: Mapping[str, Any]) -> np.ndarray:
        """[B, K]: the task reward (the sum of the ``task_terms``) a step that ended in the state the robot observes
        ([B, robot_core_obs_dim], after the step) would have earned under each hypothesized task block ([K,
        task_obs_dim]), with the scene's ``parameters`` (:meth:`constructor_parameters`); for envs where the robot
        observes all the task reward depends on but the task (a reader of the task from the shared reward: the
        reward less both action costs, ``C * action_cost_scale * |a|``, is this term at the true task)."""
        raise NotImplementedError(f"{cls.env_id or cls.__name__}: the robot's observation does not give its task reward "
                                  "under a hypothesized task (task_rewards_of_hypotheses)")

    @classmethod
    def task_bonus_of_hypotheses(cls, robot_core: np.ndarray, task_blocks: np.ndarray,
                                 parameters: Mapping[str, Any]) -> tuple[float, np.ndarray] | None:
        """A task term the robot's observation does not settle, left out of :meth:`task_rewards_of_hypotheses`: (its
        value when earned, [B, K] bool: where the step may have earned it under each hypothesized task block); None
        (the default) where the observation settles every task term."""
        return None

    def __init__(
        self,
        *,
        max_steps: int = 100,
        action_cost_scale: float = 0.05,
        robot_action_penalty: float = 1.0,
        robot_observes_task: bool = False,
        render_mode: str | None = None,
        render_width: int = 320,
        render_height: int = 240,
        world: SharedWorld | None = None,
    ) -> None:
        if world is not None and not isinstance(world, SharedWorld):
            raise ValueError(f"world: expected an assistive_marl.packing.SharedWorld or None, got {world!r}")
        if world is not None and render_mode is not None:
            raise ValueError(f"render_mode: a scene packed in a shared world does not render, got {render_mode!r}")
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode: expected one of {list(RENDER_MODES)} or None, got {render_mode!r}")
        if isinstance(max_steps, bool) or not (isinstance(max_steps, int) and max_steps > 0):
            raise ValueError(f"max_steps: expected a positive int, got {max_steps!r}")
        self.max_steps = max_steps
        self._store_parameters(action_cost_scale=action_cost_scale, robot_action_penalty=robot_action_penalty)
        self.robot_observes_task = bool(robot_observes_task)
        self.render_mode = render_mode
        self.render_width, self.render_height = int(render_width), int(render_height)

        self.possible_agents = list(AGENTS)
        self.agents: list[str] = []
        self._np_random, self._np_random_seed = seeding.np_random(None)
        self._action_dims = {HUMAN: self.human_action_dim, ROBOT: self.robot_action_dim}
        robot_obs_dim = self.robot_core_obs_dim + (self.task_obs_dim if self.robot_observes_task else 0)
        obs_dims = {HUMAN: self.human_core_obs_dim + self.task_obs_dim, ROBOT: robot_obs_dim}
        # Every entry is a position (m), angle (rad), velocity (m/s), flag or time fraction of a scene
        # a metre or two across: +-10 bounds them all with room to spare (tests check ``contains``).
        self._observation_spaces = {
            a: spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(obs_dims[a],), dtype=np.float32) for a in AGENTS
        }
        self._action_spaces = {
            a: spaces.Box(-1.0, 1.0, shape=(self._action_dims[a],), dtype=np.float32) for a in AGENTS
        }
        self.condition: dict[str, Any] = {}
        self.task = np.zeros(self.task_dim, dtype=np.float32)
        self.step_count = 0

        self._world = world
        self._no_collision: set[tuple[int, int]] = set()
        if world is None:
            self._client = _connect_gui() if render_mode == "human" else p.connect(p.DIRECT)
            if self._client < 0:
                raise RuntimeError("could not connect to a PyBullet physics server")
            if render_mode == "human":
                p.configureDebugVisualizer(p.COV_ENABLE_GUI, 0, physicsClientId=self._client)
            self._scene_build()
        else:
            slot = world.claim_slot()
            self._client = world.client
            first = p.getNumBodies(physicsClientId=self._client)
            self._scene_build()
            confine_collisions(self._client, range(first, p.getNumBodies(physicsClientId=self._client)), slot,
                               self._no_collision)

    def _configure_world(self, **configuration: float) -> None:
        """``physics.configure_world`` for this scene's client (or its shared world's first scene)."""
        if self._world is None:
            configure_world(self._client, **configuration)
        else:
            self._world.configure(**configuration)

    def _disable_collisions(self, body: int, links: list[int]) -> None:
        """Take links out of collision entirely (kept out when the scene is packed)."""
        disable_collisions(self._client, body, links)
        self._no_collision.update((body, link) for link in links)

    def _store_parameters(self, **parameters: float) -> None:
        """Check that each physical or reward parameter is a finite number >= 0 and keep it as a float."""
        for name, value in parameters.items():
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) or not (
                math.isfinite(value) and value >= 0
            ):
                raise ValueError(f"{name}: expected a finite number >= 0, got {value!r}")
            setattr(self, name, float(value))

    # ------------------------------------------------------------------ hooks for subclasses
    def _scene_build(self) -> None:
        """Create every body once, after ``self._configure_world(...)``; bodies taken out of collision
        go through ``self._disable_collisions`` (so that packing keeps them out)."""
        raise NotImplementedError

    def _scene_task_vector(self, condition: dict[str, Any]) -> np.ndarray:
        """The privileged task vector of a condition (float32, shape [task_dim])."""
        raise NotImplementedError

    def _scene_reset(self, condition: dict[str, Any], rng: np.random.Generator) -> None:
        """Place the scene for ``condition``; may draw start noise from ``rng``."""
        raise NotImplementedError

    def _scene_act(self, human_action: np.ndarray, robot_action: np.ndarray) -> None:
        """Apply the two clipped actions (motor targets, forces) for the physics step that follows."""
        raise NotImplementedError

    def _scene_sense(self) -> None:
        """Read the state the physics step left (called after ``stepSimulation``)."""
        raise NotImplementedError

    def _scene_observe(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(human core obs, robot core obs, task obs block), float32."""
        raise NotImplementedError

    def _scene_rewards(self) -> dict[str, float]:
        """Task reward terms of the step just taken, keyed by ``task_terms``; extras may be read after."""
        raise NotImplementedError

    def _scene_infos(self) -> dict[str, float]:
        """Scalars named by ``info_extras``, valid after reset and after every step."""
        raise NotImplementedError

    def _scene_camera(self) -> tuple[list[float], float, float, float]:
        """(target position, distance, yaw, pitch) of the render camera."""
        raise NotImplementedError

    def _scene_before_render(self) -> None:
        """Move markers that only a picture needs (kept off the step's hot path)."""

    # ------------------------------------------------------------------ PettingZoo API
    def observation_space(self, agent: str) -> spaces.Box:
        return self._observation_spaces[self._known(agent)]

    def action_space(self, agent: str) -> spaces.Box:
        return self._action_spaces[self._known(agent)]

    def reset(
        self, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Start an episode. ``options={"condition": {...}}`` sets (part of) who the human is.

        Keys of ``options`` other than ``"condition"`` are ignored (PettingZoo's API test passes some).
        """
        given = None
        if options is not None:
            if not isinstance(options, Mapping):
                raise ValueError(f"options: expected a dict such as {{'condition': {{...}}}}, got {options!r}")
            given = options.get("condition")
        human_obs, robot_obs, info = self.reset_arrays(seed, given)
        return {HUMAN: human_obs, ROBOT: robot_obs}, self._agent_infos(info)

    def step(self, actions: Mapping[str, Any]):
        human_action, robot_action = self._check_actions(actions)
        human_obs, robot_obs, reward, truncated, info = self.step_arrays(human_action, robot_action)
        observations = {HUMAN: human_obs, ROBOT: robot_obs}
        rewards = {HUMAN: reward, ROBOT: reward}
        terminations = {HUMAN: False, ROBOT: False}
        truncations = {HUMAN: truncated, ROBOT: truncated}
        return observations, rewards, terminations, truncations, self._agent_infos(info)

    # ------------------------------------------------------------------ array API (used by assistive_marl.vector)
    def reset_arrays(
        self, seed: int | None = None, condition: Mapping[str, Any] | None = None
    ) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
        """Reset; returns (human observation, robot observation, shared info dict)."""
        # Draw into a copy of the RNG so that a refused condition leaves the env exactly as it was.
        if seed is not None:
            rng, rng_seed = seeding.np_random(seed)
        else:
            rng, rng_seed = copy.deepcopy(self._np_random), self._np_random_seed
        resolved = resolve_condition(self.condition_schema, condition, rng)
        self._np_random, self._np_random_seed = rng, rng_seed
        self.condition = resolved
        self.task = np.asarray(self._scene_task_vector(resolved), dtype=np.float32)
        self._scene_reset(resolved, self._np_random)
        self.step_count = 0
        self.agents = list(AGENTS)
        zero = {f"reward_{t}": 0.0 for t in (*self.task_terms, "human_action", "robot_action")}
        zero["task_reward"] = 0.0
        return (*self._observations(), self._info(zero))

    def step_arrays(
        self, human_action: np.ndarray, robot_action: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, float, bool, dict[str, Any]]:
        """Step with actions already checked and clipped to [-1, 1] (float64 arrays of the right shapes).

        Returns (human observation, robot observation, reward, truncated, shared info dict).
        """
        if self._world is not None:
            raise RuntimeError("a scene packed in a shared world steps with its vector (VectorEnv.step), not alone")
        self.act_arrays(human_action, robot_action)
        p.stepSimulation(physicsClientId=self._client)
        return self.sense_arrays(human_action, robot_action)

    def act_arrays(self, human_action: np.ndarray, robot_action: np.ndarray) -> None:
        """The first half of :meth:`step_arrays`: apply the actions; the caller then steps the physics
        (this scene's client, or its shared world once for all its scenes) and calls :meth:`sense_arrays`."""
        if not self.agents:
            raise RuntimeError("the episode is over (or reset() was never called): call reset() first")
        self._scene_act(human_action, robot_action)

    def sense_arrays(
        self, human_action: np.ndarray, robot_action: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, float, bool, dict[str, Any]]:
        """The second half of :meth:`step_arrays`, after the physics step: what :meth:`step_arrays` returns."""
        self._scene_sense()
        self.step_count += 1

        terms = {f"reward_{k}": float(v) for k, v in self._scene_rewards().items()}
        task_reward = sum(terms.values())
        penalty = float(self.condition["human_action_penalty"])
        terms["reward_human_action"] = -penalty * self.action_cost_scale * norm(human_action)
        terms["reward_robot_action"] = -self.robot_action_penalty * self.action_cost_scale * norm(robot_action)
        reward = task_reward + terms["reward_human_action"] + terms["reward_robot_action"]
        terms["task_reward"] = task_reward

        truncated = self.step_count >= self.max_steps
        human_obs, robot_obs = self._observations()
        info = self._info(terms)
        if truncated:
            self.agents = []
        return human_obs, robot_obs, reward, truncated, info

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            logger.warning("render() called with render_mode=None; pass render_mode='rgb_array' or 'human'")
            return None
        if self.render_mode == "human":
            return None
        self._scene_before_render()
        target, distance, yaw, pitch = self._scene_camera()
        cid = self._client
        view = p.computeViewMatrixFromYawPitchRoll(target, distance, yaw, pitch, 0.0, 2, physicsClientId=cid)
        aspect = self.render_width / self.render_height
        proj = p.computeProjectionMatrixFOV(50.0, aspect, 0.05, 10.0, physicsClientId=cid)
        _, _, rgba, _, _ = p.getCameraImage(
            self.render_width, self.render_height, view, proj, renderer=p.ER_TINY_RENDERER, physicsClientId=cid
        )
        image = np.asarray(rgba, dtype=np.uint8).reshape(self.render_height, self.render_width, 4)
        return image[:, :, :3].copy()

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "__init__" in cls.__dict__:
            cls.__init__ = _records_arguments(cls.__dict__["__init__"])

    def __getstate__(self) -> dict[str, Any]:
        """A PyBullet world cannot be copied: pickling, ``copy.deepcopy`` and the vector copies that
        SuperSuit and others make keep only the constructor's arguments, and the copy is a new env built
        from them in a world of its own, to be reset before use (as Gymnasium's ``EzPickle`` envs).
        Copying the attributes instead would leave every copy driving the one world of the original."""
        args, kwargs = self.__dict__["_constructor_arguments"]
        return {"constructor_arguments": (args, {k: v for k, v in kwargs.items() if k != "world"})}

    def __setstate__(self, state: dict[str, Any]) -> None:
        args, kwargs = state["constructor_arguments"]
        fresh = type(self)(*args, **kwargs)
        self.__dict__.update(fresh.__dict__)
        fresh.__dict__["_client"] = -1  # the world is this env's now: the builder's __del__ must not close it

    def close(self) -> None:
        """End the env's client; a packed scene only lets go of its shared world (the vector closes that)."""
        if getattr(self, "_world", None) is not None:
            self._client = -1
            return
        if getattr(self, "_client", -1) >= 0:
            try:
                p.disconnect(physicsClientId=self._client)
            except p.error:  # already gone
                pass
            self._client = -1

    def __del__(self) -> None:  # leaked clients stall long runs; free them even without close()
        try:
            self.close()
        except Exception:  # interpreter shutdown
            pass

    # ------------------------------------------------------------------ helpers
    def _known(self, agent: str) -> str:
        if agent not in self._action_dims:
            raise ValueError(f"unknown agent {agent!r}: expected one of {list(AGENTS)}")
        return agent

    def _check_actions(self, actions: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray]:
        return check_actions(actions, self._action_dims)

    def _observations(self) -> tuple[np.ndarray, np.ndarray]:
        human_core, robot_core, task_obs = self._scene_observe()
        human = np.concatenate((human_core, task_obs)).astype(np.float32, copy=False)
        robot = np.concatenate((robot_core, task_obs)) if self.robot_observes_task else robot_core
        return human, robot.astype(np.float32, copy=False)

    def _info(self, terms: dict[str, float]) -> dict[str, Any]:
        return {"task": self.task, **terms, **self._scene_infos()}

    def _agent_infos(self, info: dict[str, Any]) -> dict[str, dict[str, Any]]:
        # each agent gets its own dict and task array, so a consumer writing into one leaves the other
        return {HUMAN: dict(info, task=self.task.copy()), ROBOT: dict(info, task=self.task.copy())}


# The base's own constructor records too, for a subclass that defines no __init__ of its own.
AssistiveEnv.__init__ = _records_arguments(AssistiveEnv.__init__)  # type: ignore[method-assign]


def check_actions(
    actions: Mapping[str, Any], dims: Mapping[str, int], batch: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Check ``{agent: action}`` for both agents and clip to [-1, 1]; returns (human, robot) float64.

    Each action must have shape ``(dim,)``, or ``(batch, dim)`` when ``batch`` is given (the
    vector env). Anything else raises a ``ValueError`` naming the agent and what was expected.
    """
    if not isinstance(actions, Mapping):
        raise ValueError(f"actions: expected a dict {{agent: array}} for agents {list(AGENTS)}, got {type(actions).__name__}")
    for agent in actions:
        if agent not in dims:
            raise ValueError(f"unknown agent {agent!r} in actions: expected agents {list(AGENTS)}")
    checked = []
    for agent in AGENTS:
        if agent not in actions:
            raise ValueError(f"missing action for agent {agent!r}: expected actions for {list(AGENTS)}")
        expected = (dims[agent],) if batch is None else (batch, dims[agent])
        try:
            action = np.asarray(actions[agent], dtype=np.float64)
        except (TypeError, ValueError) as err:
            raise ValueError(f"action for agent {agent!r}: expected numbers of shape {expected}, got {actions[agent]!r}") from err
        if action.shape != expected:
            raise ValueError(f"action for agent {agent!r}: expected shape {expected}, got {action.shape}")
        if not np.isfinite(action).all():
            if batch is None:
                raise ValueError(f"action for agent {agent!r}: expected finite values in [-1, 1], got {action.tolist()}")
            scenes = sorted({int(i) for i in np.argwhere(~np.isfinite(action))[:, 0]})
            raise ValueError(f"action for agent {agent!r}: NaN or inf in scenes {scenes}; expected finite values")
        checked.append(clip(action, -1.0, 1.0))
    return checked[0], checked[1]


def env_functions(cls: type[AssistiveEnv]):
    """PettingZoo's per-module ``parallel_env(**kwargs)`` and ``env(**kwargs)`` (AEC) for an env class."""

    def parallel_env(**kwargs: Any) -> AssistiveEnv:
        return cls(**kwargs)

    def env(**kwargs: Any):
        from pettingzoo.utils.conversions import parallel_to_aec

        return parallel_to_aec(cls(**kwargs))

    parallel_env.__doc__ = f"The PettingZoo ParallelEnv {cls.env_id}; keyword arguments as for :class:`{cls.__name__}`."
    env.__doc__ = f"The PettingZoo AEC env {cls.env_id}, through ``parallel_to_aec``."
    return parallel_env, env
