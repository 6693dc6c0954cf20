"""Speed and memory benchmark of the envs: one process, random actions for both agents.

``assistive-marl bench`` prints these figures; the performance page in ``docs/`` records them.
Three passes per env, each on a fresh instance seeded alike:

1. throughput: ``steps`` steps with auto-reset, through the public ParallelEnv API;
2. physics share: the same steps again with ``pybullet.stepSimulation`` timed, as a share of the
   step time (measured separately so the timer does not slow the throughput pass);
3. resets: ``resets`` resets with conditions drawn by the env; median and p99 in ms, and the growth
   of the process's resident memory over them;
4. memory per scene: the growth of resident memory when a :class:`~assistive_marl.vector.VectorEnv` of
   ``scenes`` scenes is built, reset and stepped 20 times, divided by ``scenes`` (the freed heap of the
   passes before is given back to the OS first, so the new scenes cannot hide in it). This is what
   the scene budget of a job multiplies.

``bench --packing`` (:func:`packing_figures`) measures instead, per env, a :class:`VectorEnv` of 16 scenes
with a PyBullet client each against the same scenes packed into one client (``assistive_marl.packing``):
memory per scene as in pass 4 and vector steps/s, the two layouts alternated over rounds in one process.
"""

from __future__ import annotations

import gc
import os
import resource
import time
from dataclasses import asdict, dataclass
from typing import Callable, Iterable

import numpy as np
import pybullet

from assistive_marl.core import AGENTS
from assistive_marl.physics import release_freed_memory
from assistive_marl.registration import make
from assistive_marl.vector import VectorEnv

__all__ = ["BenchResult", "bench_env", "format_table", "format_packing_table", "packing_figures", "rss_mb"]


@dataclass
class BenchResult:
    env_id: str
    steps_per_s: float
    physics_share: float
    reset_median_ms: float
    reset_p99_ms: float
    peak_rss_mb: float
    reset_memory_growth_mb: float
    steps: int
    resets: int
    rss_per_scene_mb: float = float("nan")
    scenes: int = 0

    def as_dict(self) -> dict[str, float | int | str]:
        return asdict(self)


def rss_mb() -> float:
    """Resident memory of this process now, MB."""
    with open("/proc/self/statm", encoding="ascii") as handle:
        pages = int(handle.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 1e6


def _action_pool(env, rng: np.random.Generator, size: int = 512) -> list[dict[str, np.ndarray]]:
    return [
        {a: rng.uniform(-1, 1, env.action_space(a).shape).astype(np.float32) for a in AGENTS} for _ in range(size)
    ]


def _run_steps(env, actions: list[dict[str, np.ndarray]], steps: int, tick: Callable[[int], None]) -> float:
    env.reset(seed=0)
    start = time.perf_counter()
    for i in range(steps):
        _, _, _, truncations, _ = env.step(actions[i % len(actions)])
        if truncations[AGENTS[0]]:
            env.reset()
        if i % 1000 == 999:
            tick(1000)
    return time.perf_counter() - start


def scene_memory_mb(env_id: str, scenes: int = 16, scenes_per_client: int | None = None) -> float:
    """Resident memory one more scene of ``env_id`` costs, MB (pass 4 of the module docstring)."""
    gc.collect()
    release_freed_memory()
    before = rss_mb()
    vector = VectorEnv(env_id, scenes, scenes_per_client=scenes_per_client)
    vector.reset(seed=0)
    zeros = {a: np.zeros((scenes, vector.single_action_spaces[a].shape[0])) for a in AGENTS}
    for _ in range(20):
        vector.step(zeros)
    grown = rss_mb() - before
    vector.close()
    return grown / scenes


def bench_env(
    env_id: str, steps: int = 20_000, resets: int = 2_000, progress: Callable[[int], None] | None = None, scenes: int = 16
) -> BenchResult:
    """Measure one env; ``progress(n)`` is called as work is done (steps and resets)."""
    tick = progress or (lambda n: None)
    rng = np.random.default_rng(0)

    env = make(env_id)
    actions = _action_pool(env, rng)
    _run_steps(env, actions, min(steps, 500), lambda n: None)  # warm caches
    elapsed = _run_steps(env, actions, steps, tick)
    env.close()

    env = make(env_id)
    physics = [0.0]
    real_step = pybullet.stepSimulation

    def timed_step(*args, **kwargs):
        t0 = time.perf_counter()
        out = real_step(*args, **kwargs)
        physics[0] += time.perf_counter() - t0
        return out

    pybullet.stepSimulation = timed_step
    try:
        timed_elapsed = _run_steps(env, actions, steps, lambda n: None)
    finally:
        pybullet.stepSimulation = real_step
    env.close()

    env = make(env_id)
    env.reset(seed=0)
    gc.collect()
    before = rss_mb()
    durations = np.empty(resets)
    for i in range(resets):
        t0 = time.perf_counter()
        env.reset()
        durations[i] = time.perf_counter() - t0
        if i % 100 == 99:
            tick(100)
    gc.collect()
    growth = rss_mb() - before
    env.close()
    per_scene = scene_memory_mb(env_id, scenes) if scenes > 0 else float("nan")

    return BenchResult(
        env_id=env_id,
        steps_per_s=steps / elapsed,
        physics_share=physics[0] / timed_elapsed,
        reset_median_ms=float(np.median(durations) * 1e3),
        reset_p99_ms=float(np.percentile(durations, 99) * 1e3),
        peak_rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3,
        reset_memory_growth_mb=growth,
        steps=steps,
        resets=resets,
        rss_per_scene_mb=per_scene,
        scenes=scenes,
    )


def _vector_steps_per_s(env_id: str, scenes: int, scenes_per_client: int, steps: int) -> float:
    """Scene-steps per second of a VectorEnv under random actions (auto-reset included)."""
    vector = VectorEnv(env_id, scenes, scenes_per_client=scenes_per_client)
    vector.reset(seed=0)
    rng = np.random.default_rng(0)
    pool = [{a: rng.uniform(-1, 1, (scenes, vector.single_action_spaces[a].shape[0])) for a in AGENTS} for _ in range(64)]
    for i in range(20):  # warm caches
        vector.step(pool[i % 64])
    start = time.perf_counter()
    batches = max(1, steps // scenes)
    for i in range(batches):
        vector.step(pool[i % 64])
    elapsed = time.perf_counter() - start
    vector.close()
    return batches * scenes / elapsed


def packing_figures(env_id: str, scenes: int = 16, steps: int = 20_000, rounds: int = 3) -> dict[str, float | str]:
    """A client per scene against ``scenes`` packed in one client, side by side: medians over ``rounds``
    alternated rounds of memory per scene (MB) and vector steps/s (``steps`` scene-steps timed a round)."""
    figures: dict[str, list[float]] = {k: [] for k in ("mb_alone", "mb_packed", "sps_alone", "sps_packed")}
    for _ in range(rounds):
        for layout, per_client in (("alone", 1), ("packed", scenes)):
            figures[f"mb_{layout}"].append(scene_memory_mb(env_id, scenes, per_client))
            figures[f"sps_{layout}"].append(_vector_steps_per_s(env_id, scenes, per_client, steps))
    result: dict[str, float | str] = {"env_id": env_id, "scenes": scenes, "rounds": rounds}
    result.update({k: float(np.median(v)) for k, v in figures.items()})
    result["speed_ratio"] = float(np.median(np.array(figures["sps_packed"]) / np.array(figures["sps_alone"])))
    return result


def format_packing_table(rows: Iterable[dict[str, float | str]]) -> str:
    """A Markdown table of :func:`packing_figures` results."""
    lines = ["| env | MB a scene, a client each | MB a scene, packed | vector steps/s, a client each | "
             "vector steps/s, packed | packed / alone speed |", "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['env_id']} | {r['mb_alone']:.1f} | {r['mb_packed']:.1f} | {r['sps_alone']:,.0f} | "
                     f"{r['sps_packed']:,.0f} | {r['speed_ratio']:.2f} |")
    return "\n".join(lines)


def format_table(results: Iterable[BenchResult]) -> str:
    """A Markdown table of results."""
    lines = [
        "| env | steps/s | stepSimulation share | reset median ms | reset p99 ms | peak RSS MB | RSS growth over resets MB | RSS per scene MB |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        lines.append(
            f"| {r.env_id} | {r.steps_per_s:,.0f} | {r.physics_share:.0%} | {r.reset_median_ms:.3f} | "
            f"{r.reset_p99_ms:.3f} | {r.peak_rss_mb:.0f} | {r.reset_memory_growth_mb:+.1f} (over {r.resets:,}) | "
            f"{r.rss_per_scene_mb:.1f} (of {r.scenes}) |"
        )
    return "\n".join(lines)
