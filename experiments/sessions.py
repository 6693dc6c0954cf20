"""A person's ``play`` session on disk: ``play --record FILE`` saves it, ``play --replay FILE`` shows
it again, :func:`load_session` returns it as arrays (what a human study keeps of each participant).

The file is a NumPy ``.npz`` archive without pickled objects (it loads with ``allow_pickle=False``),
written whole or not at all. Format version 1 holds, for N steps in the order played:

| array | shape | what |
|---|---|---|
| ``meta`` | [] (a JSON string) | ``format`` ("assistive-marl-session"), ``version`` (1), ``env_id``, ``condition`` (the member's, or null), ``seed`` (episode k reset with seed + k), ``robot`` (the run directory), ``adapters``, ``member``, ``package_version`` |
| ``episode``, ``t`` | [N] int | episode index and step within it |
| ``human_observation`` | [N, obs_h] | what the person's agent observed before its action |
| ``robot_observation`` | [N, obs_r] | what the robot acted on |
| ``human_action``, ``robot_action`` | [N, act_h], [N, act_r] | both agents' actions |
| ``reward`` | [N] | the robot's reward (the shared task reward) |
| ``latent``, ``latent_shift`` | [N, k] (absent for a robot without one) | the robot's latent or belief, and an online adapter's shift of it |
| ``keys`` | [N] str | the keys held, joined |

A newer version adds arrays and bumps ``version``; a reader refuses a version it does not know.
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

import assistive_marl
from assistive_marl.core import HUMAN, ROBOT
from assistive_marl.files import write_atomic

__all__ = ["SESSION_FORMAT", "SESSION_VERSION", "Session", "load_session", "replay", "save_session"]

SESSION_FORMAT = "assistive-marl-session"
SESSION_VERSION = 1
_REQUIRED = ("episode", "t", "human_observation", "robot_observation", "human_action", "robot_action", "reward", "keys")


@dataclass
class Session:
    """A recorded session: its facts (``meta``) and one array per recorded quantity (module docstring)."""

    meta: dict[str, Any]
    arrays: dict[str, np.ndarray]

    def __getattr__(self, name: str) -> np.ndarray:
        arrays = self.__dict__.get("arrays", {})
        if name in arrays:
            return arrays[name]
        raise AttributeError(name)

    @property
    def episodes(self) -> int:
        return int(self.arrays["episode"].max()) + 1 if len(self.arrays["episode"]) else 0


def save_session(path: str, steps: Sequence[Any], *, env_id: str, condition: dict[str, Any] | None, seed: int,
                 robot: str | None = None, adapters: Sequence[str] = (), member: str | None = None) -> None:
    """``play``'s steps (:class:`~experiments.play.PlayStep`) as a session file at ``path``."""
    if not steps:
        raise ValueError("save_session: no steps to save (the session ended before its first step)")
    meta = {"format": SESSION_FORMAT, "version": SESSION_VERSION, "env_id": env_id, "condition": condition, "seed": seed,
            "robot": robot, "adapters": list(adapters), "member": member, "package_version": assistive_marl.__version__}
    arrays: dict[str, np.ndarray] = {
        "meta": np.array(json.dumps(meta)),
        "episode": np.array([s.episode for s in steps], dtype=np.int64),
        "t": np.array([s.t for s in steps], dtype=np.int64),
        "human_observation": np.stack([s.human_acted_on for s in steps]).astype(np.float32),
        "robot_observation": np.stack([s.robot_observation for s in steps]).astype(np.float32),
        "human_action": np.stack([s.human_action for s in steps]).astype(np.float32),
        "robot_action": np.stack([s.robot_action for s in steps]).astype(np.float32),
        "reward": np.array([s.reward for s in steps], dtype=np.float64),
        "keys": np.array(["".join(sorted(s.keys)) for s in steps]),
    }
    for name in ("latent", "latent_shift"):
        values = [getattr(s, name) for s in steps]
        if all(v is not None for v in values):
            arrays[name] = np.stack(values).astype(np.float32)
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    write_atomic(path, buffer.getvalue())


def load_session(path: str) -> Session:
    """The session recorded at ``path``; a clear error for a file that is not one, is damaged, or is of
    an unknown version."""
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
    except (OSError, ValueError, EOFError) as err:
        raise ValueError(f"{path}: not a readable session file ({err}); expected one written by 'play --record'") from None
    try:
        meta = json.loads(str(arrays.pop("meta")))
    except (KeyError, ValueError):
        raise ValueError(f"{path}: no session header; expected a file written by 'play --record'") from None
    if meta.get("format") != SESSION_FORMAT or meta.get("version") != SESSION_VERSION:
        raise ValueError(f"{path}: format {meta.get('format')!r} version {meta.get('version')!r}; expected "
                         f"{SESSION_FORMAT!r} version {SESSION_VERSION}")
    missing = [name for name in _REQUIRED if name not in arrays]
    if missing or len({len(arrays[name]) for name in _REQUIRED if name in arrays}) > 1:
        raise ValueError(f"{path}: damaged session (missing {missing} or arrays of unequal length)")
    return Session(meta, arrays)


def replay(session: Session, *, render_mode: str | None = None, fps: float | None = None,
           on_step: Callable[[int, float], None] | None = None) -> list[float]:
    """Step the session's env again with both agents' recorded actions, episode by episode from the
    recorded seeds and condition (``render_mode="human"``: in the GUI, paced at ``fps``); the rewards
    of this replay, step by step (the physics is deterministic: they equal the recorded ones).
    ``on_step(i, reward)`` is called after step i."""
    import time

    env = assistive_marl.make(session.meta["env_id"], render_mode=render_mode)
    condition, seed = session.meta["condition"], int(session.meta["seed"])
    rewards: list[float] = []
    try:
        for episode in range(session.episodes):
            env.reset(seed=seed + episode, options={"condition": condition} if condition else None)
            for i in np.flatnonzero(session.episode == episode):
                started = time.perf_counter()
                _, reward, _, _, _ = env.step({HUMAN: session.human_action[i], ROBOT: session.robot_action[i]})
                rewards.append(float(reward[ROBOT]))
                if on_step is not None:
                    on_step(int(i), rewards[-1])
                if fps:
                    time.sleep(max(0.0, 1.0 / fps - (time.perf_counter() - started)))
    finally:
        env.close()
    return rewards
