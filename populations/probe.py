"""How informative a population's humans are: can a robot read the task from what the human does?

A robot that never sees the task can only generalize to new humans if their actions carry it
(docs/populations.md). :func:`probe_population` rolls every member with its own co-optimized
expert (deterministic policies, ``episodes`` episodes each) and reports, per run and split:

- ``human_action_norm``: the mean norm of the human's action per step (how active the human is);
- ``task_cosine``: for envs with a task direction in the human's action frame
  (``human_task_direction``, e.g. the reacher's human-to-goal vector), the mean cosine between the
  action and that direction over the steps where both are non-zero (1: always pushes toward it; the
  reacher's direction is zero once the human is on the goal disc, where nothing is left to signal);
- ``decoding_r2``: how well the task vector can be decoded from the human's first ``window``
  actions by a ridge regression (standardized features, ``ridge`` penalty) fitted on the
  run's train members and scored on its test members: R^2 per task component that varies among
  the test members, averaged (1: perfect, 0: no better than the test mean, < 0: worse).

A pooled row fits the regression on every run's train members. And beside it, the experts: their
return and the zero robot's per split, and the share of the train margin the test margin keeps
(``test_margin_share``): a population whose experts fail on the held-out region flatters every
normalized reward divided by that margin.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from learners.evaluation import member_evaluation
from learners.references import EXPERT, ZERO

__all__ = ["probe_population", "decoding_r2", "probe_table"]


def decoding_r2(train_x: np.ndarray, train_y: np.ndarray, test_x: np.ndarray, test_y: np.ndarray, ridge: float = 1.0) -> float:
    """Ridge regression fit on train, R^2 on test averaged over the test targets that vary (nan if none)."""
    mean, std = train_x.mean(axis=0), train_x.std(axis=0) + 1e-8
    a = (train_x - mean) / std
    b = (test_x - mean) / std
    y_mean = train_y.mean(axis=0)
    weights = np.linalg.solve(a.T @ a + ridge * np.eye(a.shape[1]), a.T @ (train_y - y_mean))
    predicted = b @ weights + y_mean
    scores = []
    for k in range(test_y.shape[1]):
        total = float(np.sum((test_y[:, k] - test_y[:, k].mean()) ** 2))
        if total > 1e-9 * len(test_y):
            scores.append(1.0 - float(np.sum((test_y[:, k] - predicted[:, k]) ** 2)) / total)
    return float(np.mean(scores)) if scores else float("nan")


def _cosine(actions: np.ndarray, directions: np.ndarray) -> float:
    a = np.linalg.norm(actions, axis=-1)
    d = np.linalg.norm(directions, axis=-1)
    keep = (a > 1e-6) & (d > 1e-6)
    if not keep.any():
        return float("nan")
    return float(np.mean(np.sum(actions * directions, axis=-1)[keep] / (a[keep] * d[keep])))


def probe_population(population: Any, episodes: int = 2, window: int = 20, seed: int = 0, ridge: float = 1.0) -> dict[str, Any]:
    """The informativeness figures of ``population`` (see the module doc) as a JSON-ready dict."""
    import assistive_marl

    env_class = assistive_marl.spec(population.env_id).load()
    members = population.members()
    traced = member_evaluation(population, members, EXPERT, episodes, seed, trace=True)
    zero = member_evaluation(population, members, ZERO, episodes, seed)
    scene_member = np.repeat(np.arange(len(members)), episodes)
    actions = traced.human_actions
    if not 1 <= window <= actions.shape[1]:  # a longer window would be cut to the episode without a word
        raise ValueError(f"window: expected 1 to {actions.shape[1]} (the episode's steps), got {window}")
    directions = env_class.human_task_direction(traced.human_observations)
    features = actions[:, :window].reshape(len(actions), -1)
    split = np.array([members[i].split for i in scene_member])
    run = np.array([members[i].run for i in scene_member])
    member_split = np.array([m.split for m in members])
    member_run = np.array([m.run for m in members])

    def block(scene_mask: np.ndarray, member_mask: np.ndarray) -> dict[str, float]:
        out = {"human_action_norm": float(np.linalg.norm(actions[scene_mask], axis=-1).mean()),
               "expert_return": float(traced.returns[member_mask].mean()),
               "zero_return": float(zero.returns[member_mask].mean()),
               f"expert_{traced.metric_name}": float(traced.metric[member_mask].mean()),
               f"zero_{traced.metric_name}": float(zero.metric[member_mask].mean())}
        if directions is not None:
            out["task_cosine"] = _cosine(actions[scene_mask], directions[scene_mask])
        return out

    def decode(scene_mask: np.ndarray) -> float:
        train, test = scene_mask & (split == "train"), scene_mask & (split == "test")
        if not train.any() or not test.any():
            return float("nan")
        return decoding_r2(features[train], traced.tasks[train], features[test], traced.tasks[test], ridge)

    rows: dict[str, Any] = {}
    for run_id in [r["id"] for r in population.manifest["runs"]] + ["all"]:
        scenes = np.ones(len(run), bool) if run_id == "all" else run == run_id
        member_mask = np.ones(len(members), bool) if run_id == "all" else member_run == run_id
        entry: dict[str, Any] = {"decoding_r2": decode(scenes)}
        for name in ("train", "test"):
            if (member_mask & (member_split == name)).any():
                entry[name] = block(scenes & (split == name), member_mask & (member_split == name))
        if "train" in entry and "test" in entry:
            margins = [entry[s]["expert_return"] - entry[s]["zero_return"] for s in ("train", "test")]
            entry["test_margin_share"] = margins[1] / margins[0] if margins[0] > 1e-9 else float("nan")
        rows[run_id] = entry
    return {"env_id": population.env_id, "population": population.spec.name, "episodes": episodes, "window": window,
            "metric": traced.metric_name, "runs": rows}


def probe_table(report: dict[str, Any]) -> str:
    """The probe report as a Markdown table, a row per run and split."""
    metric = report["metric"]
    lines = [f"| run | split | mean norm a_H | cosine a_H / task | decoding R^2 (test) | expert return | zero return | "
             f"expert {metric} | zero {metric} | test margin / train margin |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    fmt = lambda v: "-" if v is None or (isinstance(v, float) and np.isnan(v)) else f"{v:.2f}"  # noqa: E731
    for run_id, entry in report["runs"].items():
        for name in ("train", "test"):
            if name not in entry:
                continue
            b = entry[name]
            lines.append(f"| {run_id} | {name} | {fmt(b['human_action_norm'])} | {fmt(b.get('task_cosine'))} | "
                         f"{fmt(entry['decoding_r2']) if name == 'test' else ''} | {fmt(b['expert_return'])} | "
                         f"{fmt(b['zero_return'])} | {fmt(b['expert_' + metric])} | {fmt(b['zero_' + metric])} | "
                         f"{fmt(entry.get('test_margin_share')) if name == 'test' else ''} |")
    return "\n".join(lines)
