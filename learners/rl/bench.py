"""Raw batched env steps/s against TorchRL collector frames/s with both policies acting.

For each B: (1) ``VectorEnv`` stepped with random numpy actions (no torch); (2) a TorchRL
``Collector`` over :class:`~learners.rl.torch_env.AssistiveTorchEnv` with both groups' MLP actors
sampling (a :class:`~learners.rl.networks.SamplingPolicy`), one process, one torch thread. The two
are measured in alternation, three rounds each, and the medians reported.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from typing import Callable, Iterable

import numpy as np
import torch
from torchrl.collectors import Collector

from assistive_marl.vector import VectorEnv
from learners.rl.torch_env import GROUPS, AssistiveTorchEnv
from learners.rl.networks import MLPConfig, SamplingPolicy, make_actor

__all__ = ["CollectorBench", "bench_collector", "format_collector_table"]


@dataclass
class CollectorBench:
    env_id: str
    num_envs: int
    raw_steps_per_s: float
    collector_frames_per_s: float

    @property
    def ratio(self) -> float:
        return self.collector_frames_per_s / self.raw_steps_per_s

    def as_dict(self) -> dict:
        return {**asdict(self), "ratio": self.ratio}


def policy_for(env: AssistiveTorchEnv) -> SamplingPolicy:
    actors = {
        group: make_actor(group, MLPConfig(env.observation_spec[group, "observation"].shape[-1],
                                           2 * env.action_spec[group, "action"].shape[-1]))
        for group in GROUPS
    }
    return SamplingPolicy(actors)


def _raw_rate(vector: VectorEnv, pool: list, frames: int) -> float:
    steps = max(20, frames // vector.num_envs)
    start = time.perf_counter()
    for i in range(steps):
        vector.step(pool[i % len(pool)])
    return steps * vector.num_envs / (time.perf_counter() - start)


def _collector_rate(batches, frames_per_batch: int, frames: int, progress: Callable[[int], None] | None) -> float:
    count = max(2, frames // frames_per_batch)
    start = time.perf_counter()
    for _ in range(count):
        next(batches)
        if progress:
            progress(frames_per_batch)
    return count * frames_per_batch / (time.perf_counter() - start)


def bench_collector(
    env_id: str, num_envs: int, frames: int = 20_000, rounds: int = 3, progress: Callable[[int], None] | None = None
) -> CollectorBench:
    """Medians over ``rounds`` of alternating raw and collector passes (this machine's speed drifts)."""
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    vector = VectorEnv(env_id, num_envs)
    vector.reset(seed=0)
    pool = [{a: rng.uniform(-1, 1, (num_envs, s.shape[0])) for a, s in vector.single_action_spaces.items()} for _ in range(16)]
    env = AssistiveTorchEnv(env_id, num_envs, seed=0)
    frames_per_batch = num_envs * 50
    collector = Collector(env, policy_for(env), frames_per_batch=frames_per_batch, total_frames=-1, auto_register_policy_transforms=False)
    batches = iter(collector)
    next(batches)  # warm-up
    raw, collected = [], []
    for _ in range(rounds):
        raw.append(_raw_rate(vector, pool, frames))
        collected.append(_collector_rate(batches, frames_per_batch, frames, progress))
    collector.shutdown()
    env.close()
    vector.close()
    return CollectorBench(env_id, num_envs, float(np.median(raw)), float(np.median(collected)))


def format_collector_table(results: Iterable[CollectorBench]) -> str:
    lines = ["| env | B | raw env steps/s | collector frames/s | collector / raw |", "|---|---|---|---|---|"]
    for r in results:
        lines.append(f"| {r.env_id} | {r.num_envs} | {r.raw_steps_per_s:,.0f} | {r.collector_frames_per_s:,.0f} | {r.ratio:.0%} |")
    return "\n".join(lines)
