"""A person in the loop: ``assistive-marl play ENV --robot RUN``.

The PyBullet GUI opens on the env; the person drives the human agent with the keyboard while the
trained robot of ``RUN`` assists. Keys, held down (each pair moves one dimension of the human's
action, in the env's action space, to +1 / -1; released, 0):

| action dimension | + | - |
|---|---|---|
| 0 | d | a |
| 1 | w | s |
| 2 | l | j |
| 3 | i | k |
| 4 | o | u |
| 5 | m | n |

``t`` adapts the robot to this person from the episodes played so far (PALM and its ablations:
Algorithm 2's encoder steps on L_pred, with the ``algorithm2`` adapter's rate, steps and rule, on the
person's recorded windows and actions), ``q`` ends the session. For a learner with a latent, the
latent and, for PALM, its decoder's prediction of the person's next action are shown live as debug
text. With ``--adapter online-offset`` the robot adapts to the person at every step, across the
session's episodes, and shows how far it has moved its latent (``shift``).

The loop is :func:`play`; it takes its keys from any callable, so a test drives it headless with
scripted key presses (:class:`ScriptedKeys`) and the GUI with :func:`pybullet_keys`.
"""

from __future__ import annotations

import functools
import logging
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

import assistive_marl
from assistive_marl.core import HUMAN, ROBOT

__all__ = ["ADAPT_KEY", "KEY_PAIRS", "QUIT_KEY", "PlayStep", "ScriptedKeys", "describe", "find_member", "human_action_from_keys",
           "play", "pybullet_keys", "with_adapters"]

logger = logging.getLogger(__name__)

#: (increase, decrease) keys per human action dimension
KEY_PAIRS = (("d", "a"), ("w", "s"), ("l", "j"), ("i", "k"), ("o", "u"), ("m", "n"))
ADAPT_KEY, QUIT_KEY = "t", "q"


@dataclass
class PlayStep:
    episode: int
    t: int
    keys: frozenset[str]
    human_action: np.ndarray
    robot_action: np.ndarray
    reward: float
    latent: np.ndarray | None = None
    predicted_human_action: np.ndarray | None = None
    latent_shift: np.ndarray | None = None  #: a robot adapting within the episode: its latent minus the window's
    human_observation: np.ndarray | None = None  #: the human's observation after the step
    info: dict[str, Any] = field(default_factory=dict)
    human_acted_on: np.ndarray | None = None  #: the human's observation before the step (what the person's action answered)
    robot_observation: np.ndarray | None = None  #: the robot's observation it acted on
    latent_name: str = "z"  #: the robot model's name for its latent (``RobotModel.latent_name``)
    latent_is_task: bool = False  #: whether the latent estimates the task vector (``RobotModel.latent_is_task``)

    @property
    def task(self) -> np.ndarray | None:
        """The scene's true task vector (from the step's infos), where the latent estimates it; else None."""
        return np.asarray(self.info["task"]) if self.latent_is_task and "task" in self.info else None


def human_action_from_keys(keys: set[str] | frozenset[str], act_dim: int) -> np.ndarray:
    """The human's action from the keys held down (see :data:`KEY_PAIRS`)."""
    if act_dim > len(KEY_PAIRS):
        raise ValueError(f"play: the human has {act_dim} action dimensions, the keyboard map {len(KEY_PAIRS)}")
    return np.array([float(up in keys) - float(down in keys) for up, down in KEY_PAIRS[:act_dim]], dtype=np.float32)


class ScriptedKeys:
    """Key presses from a list, one set per step (then none): a headless person."""

    def __init__(self, presses: Sequence[set[str] | str]) -> None:
        self.presses = [frozenset(p) if not isinstance(p, str) else frozenset({p}) for p in presses]
        self.step = 0

    def __call__(self) -> frozenset[str]:
        keys = self.presses[self.step] if self.step < len(self.presses) else frozenset()
        self.step += 1
        return keys


def pybullet_keys(client: int) -> Callable[[], frozenset[str]]:
    """The keys held down in the PyBullet GUI of ``client``."""
    import pybullet as p

    def keys() -> frozenset[str]:
        events = p.getKeyboardEvents(physicsClientId=client)
        return frozenset(chr(code) for code, state in events.items() if state & p.KEY_IS_DOWN and 0 <= code < 256)
    return keys


def _predicted_human_action(policy: Any) -> np.ndarray | None:
    """PALM's decoder on the current latent: what the robot expects the person to do next."""
    model = getattr(policy, "model", None)
    decoder, latent = getattr(model, "decoder", None), policy.latent() if hasattr(policy, "latent") else None
    if decoder is None or latent is None or not hasattr(model, "encoder"):
        return None
    import torch

    with torch.no_grad():
        return decoder(torch.as_tensor(latent)).numpy()[0]


def find_member(population: Any, member_id: str | None) -> Any:
    """The population's member ``member_id`` (None: its first test member), or a ValueError naming some."""
    members = {m.id: m for m in population.members()}
    if member_id is None:
        return population.members("test")[0]
    if member_id not in members:
        raise ValueError(f"member {member_id!r}: not in the population (e.g. {sorted(members)[:3]})")
    return members[member_id]


def with_adapters(policy: Any, learner: Any, plan: Sequence[Any], population: Any | None) -> tuple[Any, Any]:
    """The policy a person plays with and the adapter the ``t`` key runs: a ``"within"`` adapter of
    ``plan`` makes the policy (prepared on ``population``'s train humans; an error names what is missing
    when there is none); the ``t`` key runs the plan's ``"between"`` adapter, else the default
    ``algorithm2`` where it applies, else nothing. Seeds and the KL weight are the run's."""
    from learners.adapters import RunFacts, make_adapter

    run = RunFacts(seed=learner.config.seed, config=learner.config)
    for adapter in (a for a in plan if a.kind == "within"):
        policy = adapter.adapt(policy, adapter.prepare(policy, population, run), None)
        logger.info("adapting to you within the episode: %s", getattr(policy, "settings", {}))
    between = next((a for a in plan if a.kind == "between"), None)
    if between is None:
        default = make_adapter("algorithm2")
        between = default if default.applies_to(policy) else None
    return policy, (None if between is None else functools.partial(_adapt, adapter=between, run=run))


def _adapt(policy: Any, windows: list, actions: list, *, adapter: Any, run: Any) -> Any:
    """Algorithm 2 (``adapter``'s settings, ``run``'s KL weight) on the person's recorded windows and actions."""
    if not windows:
        logger.info("adaptation: not available for this robot (or nothing recorded yet)")
        return policy
    if hasattr(policy, "latent_shift"):  # its bias was measured for the unadapted encoder
        logger.info("adaptation: this robot already adapts within the episode; t (Algorithm 2) is for one that does not")
        return policy
    import torch
    from tensordict import TensorDict

    from learners.palm.adaptation import kept_step, optimize_encoder

    data = TensorDict({"history": torch.cat(windows), "human_action": torch.cat(actions)}, batch_size=[len(windows)])
    settings = adapter.config
    adapted = optimize_encoder(policy, data, settings.lr, settings.steps, settings.kl_weight(run), optimizer=settings.optimizer,
                               parameters=settings.parameters, keep=kept_step(settings))
    logger.info("adapted to the person on %d steps: L_pred %.4f -> %.4f", len(windows), adapted.adaptation["loss_before"],
                adapted.adaptation["loss_after"])
    return adapted


def play(env_id: str, policy: Any, keys: Callable[[], frozenset[str]] | None, *, episodes: int = 3,
         adapt: Callable[[Any, list, list], Any] | None = None,
         condition: dict[str, Any] | None = None, seed: int = 0, render_mode: str | None = None,
         env_kwargs: dict[str, Any] | None = None, on_step: Callable[[PlayStep], None] | None = None,
         fps: float | None = None, frames: list | None = None) -> list[PlayStep]:
    """Play ``episodes`` episodes, the human's action from ``keys`` each step (None: the env's GUI
    keyboard, with ``render_mode="human"``), the robot ``policy`` assisting; ``fps`` paces the steps
    for a person (None: as fast as they run); with ``render_mode="rgb_array"``, ``frames`` collects
    a picture of each step (for a GIF); ``adapt(policy, windows, actions)`` is what the ``t`` key runs
    (:func:`with_adapters`; None: the key does nothing)."""
    import time

    import torch

    env = assistive_marl.make(env_id, render_mode=render_mode, **(env_kwargs or {}))
    if keys is None:
        keys = pybullet_keys(env.unwrapped._client)
    human_agent, robot_agent = HUMAN, ROBOT
    act_dim = env.action_space(human_agent).shape[0]
    model = getattr(policy, "model", None)
    # the name of what the latent shows: the policy's own (a composite robot's), else its model's
    latent_name = getattr(policy, "latent_name", None) or getattr(model, "latent_name", "z")
    latent_is_task = getattr(model, "latent_is_task", False)
    steps: list[PlayStep] = []
    windows, actions = [], []
    text_id = -1
    try:
        for episode in range(episodes):
            obs, _ = env.reset(seed=seed + episode, options={"condition": condition} if condition else None)
            if render_mode == "human":
                _frame_camera(env)
            start = getattr(policy, "start_episode", None)
            if start is not None:  # a memory of earlier episodes stays: the person is the same
                start(np.array([episode == 0]))
            else:
                policy.reset(1)
            t, quit_now = 0, False
            while env.agents:
                started = time.perf_counter()
                pressed = keys()
                if QUIT_KEY in pressed:
                    quit_now = True
                    break
                if ADAPT_KEY in pressed:
                    if adapt is None:
                        logger.info("adaptation: not available for this robot")
                    else:
                        policy = adapt(policy, windows, actions)
                    policy.reset(1)
                human_action = human_action_from_keys(pressed, act_dim)
                seen = {agent: np.asarray(obs[agent]).copy() for agent in (human_agent, robot_agent)}
                robot_action = policy.act(seen[robot_agent][None].astype(np.float32))[0]
                latent = policy.latent() if hasattr(policy, "latent") else None
                predicted = _predicted_human_action(policy)
                if getattr(policy, "inputs", None) and getattr(policy, "window_steps", 0):  # a robot that reads a history window
                    windows.append(policy.inputs[0].clone())
                    actions.append(torch.as_tensor(human_action[None]))
                obs, rewards, _, _, infos = env.step({human_agent: human_action, robot_agent: robot_action})
                policy.observe(human_action[None], robot_action[None])
                if hasattr(policy, "observe_reward"):
                    policy.observe_reward(np.array([rewards[robot_agent]]))
                shift = policy.latent_shift() if hasattr(policy, "latent_shift") else None
                step = PlayStep(episode, t, pressed, human_action, robot_action, float(rewards[robot_agent]),
                                None if latent is None else latent[0], predicted, None if shift is None else shift[0],
                                np.asarray(obs[human_agent]).copy(), infos.get(robot_agent, {}), seen[human_agent],
                                seen[robot_agent], latent_name, latent_is_task)
                steps.append(step)
                if render_mode == "human":
                    if t == 0:
                        _frame_camera(env)  # again once the window has drawn (the first call may come before it)
                    text_id = _show(env, step, text_id)
                if frames is not None and render_mode == "rgb_array":
                    frames.append(env.render())
                if on_step is not None:
                    on_step(step)
                t += 1
                if fps:
                    time.sleep(max(0.0, 1.0 / fps - (time.perf_counter() - started)))
            if quit_now:
                break
    finally:
        env.close()
    return steps


def _frame_camera(env: Any) -> None:
    """Point the GUI's camera as the env's own renders do (and draw what its renders draw, e.g. the goal)."""
    import pybullet as p

    scene = env.unwrapped
    scene._scene_before_render()
    target, distance, yaw, pitch = scene._scene_camera()
    p.resetDebugVisualizerCamera(distance, yaw, max(pitch, -70.0), target, physicsClientId=scene._client)  # straight down shows nothing in the GUI


def describe(step: PlayStep) -> str:
    """A step as one line: episode, step, reward, the latent (with the true task beside a task belief), its
    online shift, the predicted action."""
    parts = [f"episode {step.episode} step {step.t} reward {step.reward:+.2f}"]
    if step.latent is not None:
        parts.append(f"{step.latent_name} " + " ".join(f"{v:+.2f}" for v in step.latent))
    if step.task is not None:
        parts.append("task " + " ".join(f"{v:+.2f}" for v in step.task))
    if step.latent_shift is not None:
        parts.append(f"shift {float(np.linalg.norm(step.latent_shift)):.3f}")
    if step.predicted_human_action is not None:
        parts.append("predicted a_H " + " ".join(f"{v:+.2f}" for v in step.predicted_human_action))
    return "   ".join(parts)


def _show(env: Any, step: PlayStep, text_id: int) -> int:
    """:func:`describe` as debug text in the GUI."""
    import pybullet as p

    scene = env.unwrapped
    target = list(scene._scene_camera()[0])
    return p.addUserDebugText(describe(step), [target[0] - 0.6, target[1] + 0.55, target[2] + 0.05], textColorRGB=[0, 0, 0],
                              textSize=1.1, replaceItemUniqueId=text_id, physicsClientId=scene._client)
