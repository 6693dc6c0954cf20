"""Offscreen rendering of episodes to GIF (PyBullet's TinyRenderer: no display, no GPU)."""

from __future__ import annotations

from typing import Callable

import numpy as np
from PIL import Image

from assistive_marl.core import AGENTS
from assistive_marl.files import atomic_path
from assistive_marl.registration import make
from assistive_marl.scripted import demo_controller

__all__ = ["render_episode", "save_gif"]


def render_episode(
    env_id: str,
    *,
    steps: int = 100,
    seed: int = 0,
    policy: str = "demo",
    width: int = 320,
    height: int = 240,
    every: int = 1,
    progress: Callable[[int], None] | None = None,
) -> list[np.ndarray]:
    """Frames (H, W, 3 uint8) of one episode. ``policy``: "demo" (scripted, privileged), "random" or "zero"."""
    if policy not in ("demo", "random", "zero"):
        raise ValueError(f"policy: expected 'demo', 'random' or 'zero', got {policy!r}")
    env = make(env_id, render_mode="rgb_array", render_width=width, render_height=height)
    try:
        env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        controller = demo_controller(env) if policy == "demo" else None
        frames = [env.render()]
        for t in range(min(steps, env.max_steps)):
            if controller is not None:
                actions = controller(env)
            else:
                actions = {a: (rng.uniform(-1, 1, env.action_space(a).shape) if policy == "random"
                               else np.zeros(env.action_space(a).shape)) for a in AGENTS}
            env.step(actions)
            if (t + 1) % every == 0:
                frames.append(env.render())
            if progress:
                progress(1)
        return frames
    finally:
        env.close()


def save_gif(frames: list[np.ndarray], path: str, fps: int = 10) -> None:
    """Write frames as a looping GIF, atomically (a crash never leaves a truncated file at ``path``)."""
    if not frames:
        raise ValueError("save_gif: expected at least one frame")
    images = [Image.fromarray(f) for f in frames]
    with atomic_path(path) as partial:
        images[0].save(partial, format="GIF", save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
