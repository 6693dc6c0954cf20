"""Co-optimization of one run: a human and a robot trained by PPO in alternation, on TorchRL.

One run is (spec, penalty C_H, seed). Both agents observe the task (the robot through
``robot_observes_task=True``), both are rewarded with the env's cooperative reward
r_task - C_H |a_H| - C_R |a_R|, and each scene's condition is drawn from the spec's conditions at
every reset. Iterations alternate in phases of ``phase_iterations``: the robot trains while the
human is frozen, then the other way round (the robot first, so the human learns against a robot that
already helps). The collector gathers one episode of every scene per iteration with both policies
sampling. The run's robot is kept as the members' expert (and oracle).

Checkpoints every ``checkpoint_every`` iterations (weights, optimizers, iteration, RNG states); a
killed run started again with the same ``run_dir`` resumes from its last checkpoint. Metrics (the
env's ``episode_metrics`` and the phase's PPO losses) go to ``run_dir/log.csv`` (each iteration
once, resumed or not) and TensorBoard under ``run_dir/logs``. A resumed run continues the same
schedule and RNG streams, but not the interrupted episodes (the collector starts new ones).
"""

from __future__ import annotations

import json
import logging
import os
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torchrl.collectors import Collector
from tqdm import tqdm

import assistive_marl
from assistive_marl.core import reduce_episode
from assistive_marl.files import atomic_path, write_json_atomic
from assistive_marl.randomness import derive_seed
from learners.rl.torch_env import AssistiveTorchEnv
from learners.rl.checkpoint import load_checkpoint, save_checkpoint
from learners.rl.logger import MetricLog
from learners.rl.networks import SamplingPolicy, actor_mlp
from learners.rl.ppo import GroupPPO
from learners.rl.resources import peak_rss_mb, reset_peak_rss
from populations.archive import DONE_FILE, FrozenPolicy, RunResult, save_policy
from populations.pairs import evaluate_pair, zero_policy
from populations.specs import PopulationSpec, RunSpec, draw_condition

__all__ = ["run_coopt", "evaluate_run", "DONE_FILE"]

logger = logging.getLogger(__name__)
GROUPS = ("human", "robot")


@dataclass
class _Sampler:
    """Draws a scene's condition from the spec's co-optimization range (or its list of conditions);
    its RNG is checkpointed."""

    conditions: tuple[dict[str, Any], ...]
    penalty: float
    ranges: dict[str, Any] | None = None

    def __call__(self, rng: np.random.Generator) -> dict[str, Any]:
        if self.ranges is not None:
            task = draw_condition(self.ranges, rng)
        else:
            task = self.conditions[int(rng.integers(len(self.conditions)))]
        return {**task, "human_action_penalty": self.penalty}


def _batch_metrics(batch, episode_metrics: dict[str, tuple[str, str]], num_envs: int) -> dict[str, float]:
    """Returns, action sizes and the env's ``episode_metrics`` of one collected batch (one episode per scene)."""
    info = batch["next", "robot", "info"]
    metrics = {
        "episode_return": float(batch["next", "robot", "reward"].sum()) / num_envs,
        "task_return": float(info["task_reward"].sum()) / num_envs,
        "human_action_abs": float(batch["human", "action"].abs().mean()),
        "robot_action_abs": float(batch["robot", "action"].abs().mean()),
    }
    for name, (key, how) in episode_metrics.items():
        per_step = info[key].reshape(num_envs, -1).float().numpy().T  # [T, scenes]
        metrics[name] = float(reduce_episode(per_step, how).mean())
    return metrics


def run_coopt(spec: PopulationSpec, run: RunSpec, run_dir: str, *, progress: bool = True) -> RunResult:
    """Train (or resume) one run in ``run_dir``; returns its result once finished."""
    os.makedirs(run_dir, exist_ok=True)
    done_path = os.path.join(run_dir, DONE_FILE)
    if os.path.isfile(done_path):
        with open(done_path, encoding="utf-8") as handle:
            return RunResult(**json.load(handle))
    budget = spec.coopt
    reset_peak_rss()  # the run's own peak (a pool worker runs several)
    torch.manual_seed(run.seed)
    torch.set_num_threads(1)
    sampler = _Sampler(tuple(spec.conditions[i] for i in spec.run_condition_indices(run)), run.human_action_penalty,
                       spec.run_ranges(run))
    env = AssistiveTorchEnv(
        spec.env_id, budget.num_envs, seed=run.seed, condition_sampler=sampler, robot_observes_task=True, **spec.env_kwargs
    )
    agents = {
        g: GroupPPO(g, env.observation_spec[g, "observation"].shape[-1], env.action_spec[g, "action"].shape[-1], budget,
                    hidden=budget.hidden, minibatch_size=budget.minibatch_size)
        for g in GROUPS
    }
    modules = {f"{g}.{k}": m for g, a in agents.items() for k, m in a.modules().items()}
    optimizers = {g: a.optimizer for g, a in agents.items()}
    generator = torch.Generator().manual_seed(run.seed)

    checkpoint_dir = os.path.join(run_dir, "checkpoints")
    start = 0
    restored = load_checkpoint(checkpoint_dir, modules, optimizers)
    if restored is not None:
        start, extra = restored
        if "env_random_state" in extra:  # the state before the reset of the first episode still to play
            env.restore_random_state(extra["env_random_state"])
        else:  # a checkpoint from before this was saved: conditions as then, the scenes' own RNGs afresh
            env._rng.bit_generator.state = extra["sampler_rng"]
        generator.set_state(torch.tensor(extra["generator"], dtype=torch.uint8))
        logger.info("resuming %s from iteration %d", run.run_id, start)
    elapsed_before = 0.0 if restored is None else float(restored[1].get("elapsed_s", 0.0))

    frames_per_batch = budget.num_envs * env.vector.max_steps
    remaining = budget.iterations - start
    episode_metrics = assistive_marl.spec(spec.env_id).load().episode_metrics
    log = MetricLog(os.path.join(run_dir, "log.csv"), resume_from=start, tensorboard_dir=os.path.join(run_dir, "logs"))
    policy = SamplingPolicy({g: agents[g].actor for g in GROUPS})
    t0 = time.perf_counter()
    if remaining > 0:
        # TorchRL's collector calls the policy once when it is made (to learn its outputs), which draws
        # sampling noise: a fresh run keeps that draw (its numbers stay what they were), a resumed one
        # must not, or its first batch would start one draw later than the run it continues
        with torch.random.fork_rng(devices=[], enabled=start > 0):
            collector = Collector(
                env, policy, frames_per_batch=frames_per_batch, total_frames=remaining * frames_per_batch,
                auto_register_policy_transforms=False,
            )
        bar = tqdm(total=budget.iterations, initial=start, desc=f"coopt {spec.name}/{run.run_id}", disable=not progress, unit="it")
        for iteration, batch in enumerate(collector, start=start):
            phase = GROUPS[1] if (iteration // budget.phase_iterations) % 2 == 0 else GROUPS[0]
            losses = agents[phase].update(batch, generator=generator)
            # (one process: the collector's policy shares these parameters; no weight sync needed)
            metrics = {**_batch_metrics(batch, episode_metrics, budget.num_envs), **losses,
                       "training_human": float(phase == "human")}
            log.log(iteration, metrics)
            bar.update(1)
            bar.set_postfix(ret=f"{metrics['episode_return']:.1f}", phase=phase)
            done = iteration + 1
            if done % budget.checkpoint_every == 0 or done == budget.iterations:
                extra = {
                    "env_random_state": env.random_state_before_last_reset(),  # holds the condition sampler's too
                    "generator": generator.get_state().tolist(),
                    "elapsed_s": elapsed_before + time.perf_counter() - t0,
                    "run": run.run_id,
                }
                save_checkpoint(checkpoint_dir, done, modules, optimizers, extra)
        bar.close()
        collector.shutdown()
    log.close()
    env.close()
    train_seconds = elapsed_before + time.perf_counter() - t0

    files = {}
    configs = {}
    for g in GROUPS:
        mlp = actor_mlp(agents[g].actor)
        config = agents[g].net_config.actor()
        path = os.path.join(run_dir, f"{g}.safetensors")
        with atomic_path(path, fsync=True) as partial:  # on the disk before the done file that names it
            save_policy(mlp, config, partial)
        files[g], configs[g] = path, config.as_dict()
    stats = evaluate_run(
        spec, run, FrozenPolicy(actor_mlp(agents["human"].actor), agents["human"].net_config.actor()),
        FrozenPolicy(actor_mlp(agents["robot"].actor), agents["robot"].net_config.actor()),
    )
    stats.update({"train_seconds": train_seconds, "peak_rss_mb": round(peak_rss_mb(), 1), "iterations": budget.iterations,
                  "frames": budget.iterations * frames_per_batch})
    result = RunResult(run.run_id, run.human_action_penalty, run.seed, files["human"], files["robot"],
                       configs["human"], configs["robot"], stats)
    write_json_atomic(done_path, result.__dict__, fsync=True)
    return result


def evaluate_run(spec: PopulationSpec, run: RunSpec, human: FrozenPolicy, robot: FrozenPolicy, episodes: int = 2) -> dict[str, Any]:
    """The deterministic pair on each split's conditions, and the same human with a robot that does nothing."""
    metrics = assistive_marl.spec(spec.env_id).load().episode_metrics
    summed = tuple(dict.fromkeys(key for key, how in metrics.values() if how != "final"))
    kwargs = dict(episodes_per_condition=episodes, seed=derive_seed(run.seed, "pair-evaluation"), summed_keys=summed, **spec.env_kwargs)
    stats: dict[str, Any] = {}
    for split in ("train", "test"):
        conditions = [{**spec.conditions[i], "human_action_penalty": run.human_action_penalty}
                      for i in spec.run_condition_indices(run, split)]
        if not conditions:
            continue
        stats[split] = {
            "pair": evaluate_pair(spec.env_id, human, robot, conditions, **kwargs).summary(),
            "zero_robot": evaluate_pair(spec.env_id, human, zero_policy(robot.act_dim), conditions, **kwargs).summary(),
        }
    return stats
