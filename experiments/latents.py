"""Latent-space figures: does a learner's latent organise the humans by their task?

For a trained policy whose ``latent()`` is not None (PALM, its ablations, RMA's adapter, VRNN), roll
it out with every member of both splits (``episodes`` each, the evaluation rollout) and keep, per
episode, its latent averaged over the steps after the first history window has filled (for a
policy with memory across episodes, LILI and RILI, in the last of its consecutive episodes with the
member, when the memory holds the earlier ones). The figure is
a 2-D projection (the first two principal components of all points) coloured by the member's task
(the env's ``task_scalar``: the reacher's goal angle, the itch's place along the arm), circles for
train members, crosses for test ones. The number beside it is a linear decoding R^2 of the task
vector from the latent: a ridge regression fit on the train members' points and scored on the test
members' (``populations.probe.decoding_r2``, the build report's measure for the humans' actions),
so it says how well the latent carries the task of humans the learner never met.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

import assistive_marl
from learners.api import RobotPolicy
from learners.rollout import Step, interactions_of, play_scenes
from populations.probe import decoding_r2

__all__ = ["has_latent", "latent_points", "latent_report", "plot_latents"]


def has_latent(policy: RobotPolicy, population: Any) -> bool:
    """Whether the policy shows a latent (it acts once on a zero observation to find out, then forgets it;
    a robot that reads the scenes themselves, as the references do, cannot act unattached and has none)."""
    obs_dim = assistive_marl.spec(population.env_id).load().robot_core_obs_dim
    policy.reset(1)
    try:
        policy.act(np.zeros((1, obs_dim), dtype=np.float32))
    except ValueError:
        return False
    found = policy.latent() is not None
    policy.reset(1)
    return found


def latent_points(population: Any, policy: RobotPolicy, episodes: int = 2, seed: int = 0, skip: int = 4) -> dict[str, dict[str, np.ndarray]]:
    """Per split: ``latents`` [scenes, k] (mean over the steps after ``skip``), ``tasks`` [scenes, task_dim]."""
    out = {}
    for split in ("train", "test"):
        members = population.members(split)
        scenes = np.array([i for i in range(len(members)) for _ in range(episodes)], dtype=np.int64)
        last_interaction = interactions_of(policy) - 1
        sums: np.ndarray | None = None
        counts = np.zeros(len(scenes))

        def keep(step: Step, part: slice) -> None:
            nonlocal sums
            if step.t >= skip and step.interaction == last_interaction:
                z = policy.latent()
                if sums is None:
                    sums = np.zeros((len(scenes), z.shape[-1]))
                sums[part] += z
                counts[part] += 1

        last = play_scenes(population, members, policy, scenes, seed=seed, on_step=keep)
        tasks = np.concatenate([np.asarray(info["task"], dtype=np.float64) for info in last])
        out[split] = {"latents": sums / counts[:, None], "tasks": tasks}
    return out


def latent_report(points: dict[str, dict[str, np.ndarray]]) -> dict[str, float]:
    """The test members' decoding R^2 of the task from the latent (fit on train members), and the
    train members' own fit for comparison."""
    train, test = points["train"], points["test"]
    return {"decoding_r2_test": decoding_r2(train["latents"], train["tasks"], test["latents"], test["tasks"]),
            "decoding_r2_train": decoding_r2(train["latents"], train["tasks"], train["latents"], train["tasks"]),
            "points_train": int(len(train["latents"])), "points_test": int(len(test["latents"]))}


def plot_latents(points: dict[str, dict[str, np.ndarray]], env_id: str, path: str, title: str) -> None:
    """The 2-D projection, coloured by the env's task scalar, marked by split."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    env_class = assistive_marl.spec(env_id).load()
    everything = np.concatenate([points[s]["latents"] for s in ("train", "test")])
    centre = everything.mean(axis=0)
    _, _, axes = np.linalg.svd(everything - centre, full_matrices=False)
    basis = axes[:2].T if axes.shape[0] >= 2 else np.eye(everything.shape[1], 2)
    colours = np.concatenate([env_class.task_scalar(points[s]["tasks"]) for s in ("train", "test")])
    fig, ax = plt.subplots(figsize=(5, 4))
    for split, marker in (("train", "o"), ("test", "x")):
        xy = (points[split]["latents"] - centre) @ basis
        scatter = ax.scatter(xy[:, 0], xy[:, 1] if xy.shape[1] > 1 else np.zeros(len(xy)), c=env_class.task_scalar(points[split]["tasks"]),
                             marker=marker, cmap="viridis", vmin=colours.min(), vmax=colours.max(), label=f"{split} members")
    fig.colorbar(scatter, ax=ax, label=env_class.task_scalar_name)
    ax.set_xlabel("latent PC 1")
    ax.set_ylabel("latent PC 2")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    from experiments.charts import save_figure

    save_figure(fig, path)
    plt.close(fig)
