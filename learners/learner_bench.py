"""``assistive-marl bench --learner NAME``: where one training iteration's time goes.

One iteration of the shared trainer (:mod:`learners.trainer`) at the paper's budget by default
(192 scenes x 100 steps = 19,200 transitions, 30 passes x 20 mini-batches, the paper's section E): the
rollout, split into the env's physics (``VectorEnv.step``), the frozen humans' and the member
experts' forward passes, the learner's own forward passes, and the rest (infos, GAE, stacking); then
the PPO (+ the learner's terms) updates. Prints seconds of each and transitions per second of the
whole. The humans and experts are timed through a proxy of the population that wraps their policy
functions (one wrapper per policy, so scenes that share a policy are still batched together).
"""

from __future__ import annotations

import tempfile
import time
from collections import defaultdict
from dataclasses import asdict, dataclass
from typing import Any, Callable

from learners.api import HumanPopulation, get_learner, make_config
from learners.budgets import PAPER_BUDGET
from learners.policy import SamplingRobot
from learners.rl.resources import peak_rss_mb, reset_peak_rss
from learners.rollout import ScenePool
from learners.trainer import TrainedLearner, TrainingHooks, train_robot

__all__ = ["PAPER_BUDGET", "LearnerBench", "bench_learner", "format_learner_table"]


@dataclass
class LearnerBench:
    learner: str
    env_id: str
    transitions: int  #: per iteration
    physics_s: float  #: seconds per iteration in ``VectorEnv.step``
    humans_s: float  #: in the frozen humans' forward passes
    experts_s: float  #: in the member experts' forward passes (the DAgger labels)
    policy_s: float  #: in the learner's forward passes during the rollout
    rollout_s: float  #: the whole rollout (the four above and the rest)
    update_s: float  #: the PPO (+ the learner's terms) updates
    peak_rss_mb: float = float("nan")  #: the process's peak resident memory over setup and the timed iterations
    scene_budget: int = 0  #: scenes alive at once (the rollout plays num_envs / scene_budget chunks)

    @property
    def transitions_per_s(self) -> float:
        return self.transitions / (self.rollout_s + self.update_s)

    def as_dict(self) -> dict[str, Any]:
        return {**asdict(self), "transitions_per_s": self.transitions_per_s}


class _TimedPopulation:
    """``population`` with its humans' and experts' policy functions timed into ``timers``."""

    def __init__(self, population: HumanPopulation, timers: dict[str, float]) -> None:
        self._population, self._timers = population, timers
        self._wrapped: dict[int, Callable] = {}

    def __getattr__(self, name: str) -> Any:
        return getattr(self._population, name)

    def _timed(self, policy: Callable, key: str) -> Callable:
        if id(policy) not in self._wrapped:
            def timed(obs):
                t0 = time.perf_counter()
                try:
                    return policy(obs)
                finally:
                    self._timers[key] += time.perf_counter() - t0
            self._wrapped[id(policy)] = timed
        return self._wrapped[id(policy)]

    def human(self, member: Any) -> Callable:
        return self._timed(self._population.human(member), "humans")

    def expert(self, member: Any) -> Callable:
        return self._timed(self._population.expert(member), "experts")


def _timed_method(owner: Any, name: str, timers: dict[str, float], key: str) -> None:
    method = getattr(owner, name)

    def timed(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return method(*args, **kwargs)
        finally:
            timers[key] += time.perf_counter() - t0
    setattr(owner, name, timed)


def bench_learner(name: str, population: HumanPopulation, overrides: dict[str, Any] | None = None, iterations: int = 1,
                  seed: int = 0) -> LearnerBench:
    """Mean times of ``iterations`` training iterations of learner ``name`` (the paper's budget, with
    ``overrides``) against ``population``'s train humans: the trainer's own loop
    (:func:`~learners.trainer.train_robot`, timed through its hooks) in a temporary run directory."""
    learner = get_learner(name)(make_config(name, {**PAPER_BUDGET, **(overrides or {}), "iterations": iterations, "seed": seed}))
    if not isinstance(learner, TrainedLearner):
        raise ValueError(f"bench --learner: {name!r} is not trained by the shared trainer (learners.trainer); nothing to time")
    timers: dict[str, float] = defaultdict(float)
    scenes: dict[str, int] = {}

    def on_setup(pool: ScenePool, robot: SamplingRobot) -> None:
        _timed_method(pool.env.vector, "step", timers, "physics")  # a smaller last chunk's view is not timed
        _timed_method(robot, "act", timers, "policy")
        scenes.update(transitions=learner.config.num_envs * pool.env.max_steps, budget=pool.env.num_envs)

    def on_iteration(iteration: int, seconds: dict[str, float]) -> None:
        for part, value in seconds.items():
            timers[part] += value

    reset_peak_rss()
    with tempfile.TemporaryDirectory(prefix="assistive-marl-bench-") as run_dir:  # the real loop; its files thrown away
        train_robot(learner, _TimedPopulation(population, timers), run_dir, progress=False,
                    hooks=TrainingHooks(on_setup=on_setup, on_iteration=on_iteration))
    per = {k: v / iterations for k, v in timers.items()}
    return LearnerBench(name, population.env_id, scenes["transitions"], per["physics"], per["humans"], per["experts"],
                        per["policy"], per["rollout"], per["update"], peak_rss_mb(), scenes["budget"])


def format_learner_table(results: list[LearnerBench]) -> str:
    lines = ["| learner | env | transitions | physics s | humans s | experts s | policy s | rollout s | update s | transitions/s | peak RSS MB (scenes alive) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        lines.append(f"| {r.learner} | {r.env_id} | {r.transitions} | {r.physics_s:.2f} | {r.humans_s:.2f} | {r.experts_s:.2f} | "
                     f"{r.policy_s:.2f} | {r.rollout_s:.2f} | {r.update_s:.2f} | {r.transitions_per_s:.0f} | "
                     f"{r.peak_rss_mb:.0f} ({r.scene_budget}) |")
    return "\n".join(lines)
