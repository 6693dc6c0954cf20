"""Evaluation of robot policies with population humans, per split (docs/learners.md, Evaluation).

The normalized reward of a robot policy pi with a member human h is
(R(pi, h) - R(zero, h)) / (R(expert_h, h) - R(zero, h)), R the mean episode return, zero a robot that
does nothing, expert_h the co-optimized robot of h's run (so the oracle scores 1 by construction).
Members whose expert is not better than the idle robot by at least ``min_gap`` are left out of the
mean (their ratio is undefined) and counted.

Beside the reward, every evaluation reports the env's own task metric (``task_metric`` of the env
class: together at the goal, scratches, cleaned fraction), so that a number means something. A
robot is any :class:`~learners.api.RobotPolicy`, or a reference by name (``zero``, ``scripted``,
``expert``: :mod:`learners.references`).

:func:`evaluate_learner` is the one evaluation protocol, of ``reproduce`` and of ``eval`` alike: the
policy on every member of both splits, then, for each adapter of the plan that applies to the
policy (:mod:`learners.adapters`): one that adapts between episodes prepared on train humans and the
policy adapted to each test human and evaluated with it; one that adapts within the episode, its
policy and the unadapted one on the same consecutive episodes with every member of both splits. The
adapters' names and row labels are stored with the evaluation (``adapters``), which the tables read.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

import assistive_marl
from assistive_marl.core import reduce_episode
from learners.adapters import Adapter, RunFacts
from learners.api import HumanPopulation, Learner, RobotPolicy
from learners.references import REFERENCES, reference_policy
from learners.rollout import Step, interactions_of, play_scenes

__all__ = ["MemberEvaluation", "PERSON_SPLITS", "applying_adapters", "evaluate_learner", "evaluate_online", "evaluate_people", "member_evaluation", "online_scores", "member_returns", "normalized_mean_return", "normalized_rewards", "scores"]


@dataclass
class MemberEvaluation:
    """Per-member means of one evaluation, and (with ``trace``) every scene's human side."""

    returns: np.ndarray  #: [members] mean episode return
    metric: np.ndarray  #: [members] mean of the env's task metric
    metric_name: str
    human_actions: np.ndarray | None = None  #: [scenes, T, human_act] (scene = member-major, episode-minor)
    human_observations: np.ndarray | None = None  #: [scenes, T, human_obs], the observation each action answered
    tasks: np.ndarray | None = None  #: [scenes, task_dim] privileged task vectors
    interaction_returns: np.ndarray | None = None  #: [members, K] mean return of each consecutive episode (K > 1 only)
    interaction_metric: np.ndarray | None = None  #: [members, K] the task metric of each (K > 1 only)


def member_evaluation(
    population: HumanPopulation, members: Sequence[Any], policy: RobotPolicy | str, episodes: int = 2, seed: int = 0,
    trace: bool = False, budget: int | None = None,
) -> MemberEvaluation:
    """``episodes`` episodes of ``policy`` (a RobotPolicy or a reference name) with each member. A policy
    with memory across episodes (``interactions`` K > 1: LILI, RILI) meets each member in each of those
    scenes for K consecutive episodes, from a first meeting on, and scores their mean. The scenes play
    in chunks of at most ``budget`` (the scene budget), which changes no number."""
    if isinstance(policy, str):
        policy = reference_policy(policy)
    scenes = np.array([i for i in range(len(members)) for _ in range(episodes)], dtype=np.int64)
    count = interactions_of(policy)
    totals = np.zeros((count, len(scenes)))
    name, key, how = assistive_marl.spec(population.env_id).load().task_metric or ("return", "", "sum")
    metric_steps: dict[tuple[int, int], np.ndarray] = {}  # (interaction, step) -> [scenes] the metric's info
    traced: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # step -> [scenes, ...] human actions, observations

    def record(step: Step, part: slice) -> None:
        totals[step.interaction, part] += step.reward
        values = np.asarray(step.next_info[key], dtype=float) if key else step.reward
        metric_steps.setdefault((step.interaction, step.t), np.zeros(len(scenes)))[part] = values
        if trace and step.interaction == count - 1:
            action, observation = step.next_info["human_action"], step.next_info["human_observation"]
            if step.t not in traced:
                traced[step.t] = (np.zeros((len(scenes), action.shape[-1])), np.zeros((len(scenes), observation.shape[-1]), observation.dtype))
            traced[step.t][0][part], traced[step.t][1][part] = action, observation

    last = play_scenes(population, members, policy, scenes, seed=seed, on_step=record, budget=budget)
    steps = sorted({t for _, t in metric_steps})
    metrics = np.stack([reduce_episode(np.stack([metric_steps[(k, t)] for t in steps]), how) for k in range(count)])
    per_member = lambda values: values.reshape(len(members), episodes).mean(axis=1)  # noqa: E731
    result = MemberEvaluation(per_member(totals.mean(axis=0)), per_member(metrics.mean(axis=0)), name)
    if count > 1:
        result.interaction_returns = np.stack([per_member(t) for t in totals], axis=1)
        result.interaction_metric = np.stack([per_member(m) for m in metrics], axis=1)
    if trace:
        result.human_actions = np.stack([traced[t][0] for t in steps], axis=1)
        result.human_observations = np.stack([traced[t][1] for t in steps], axis=1)
        result.tasks = np.concatenate([np.asarray(info["task"]) for info in last])
    return result


def member_returns(population: HumanPopulation, members: Sequence[Any], policy: RobotPolicy | str, episodes: int = 2,
                   seed: int = 0) -> np.ndarray:
    """Mean return per member of ``policy`` (a RobotPolicy or a reference name)."""
    return member_evaluation(population, members, policy, episodes, seed).returns


def normalized_rewards(
    learned: np.ndarray, zero: np.ndarray, expert: np.ndarray, min_gap: float = 1e-3
) -> tuple[float, int]:
    """Mean normalized reward over members with a defined ratio, and how many were left out."""
    gap = expert - zero
    keep = gap > min_gap
    if not keep.any():
        return float("nan"), int((~keep).sum())
    return float(np.mean((learned[keep] - zero[keep]) / gap[keep])), int((~keep).sum())


def normalized_mean_return(learned: np.ndarray, zero: np.ndarray, expert: np.ndarray) -> Any:
    """(mean learned - mean zero) / (mean expert - mean zero) over the members (the last axis): the
    pooled measure, not swayed by members whose expert barely beats the idle robot. A float for
    1-D returns; an array over any leading axes (the bootstrap's resamples) otherwise."""
    floor = np.mean(zero, axis=-1)
    score = (np.mean(learned, axis=-1) - floor) / (np.mean(expert, axis=-1) - floor)
    return float(score) if np.ndim(score) == 0 else score


def scores(evaluation: MemberEvaluation) -> dict[str, Any]:
    """An evaluation as JSON: per-member returns and task metric (and, for a policy with memory across
    episodes, each consecutive episode's returns)."""
    out = {"returns": evaluation.returns.tolist(), "metric": evaluation.metric.tolist(), "metric_name": evaluation.metric_name}
    if evaluation.interaction_returns is not None:
        out["interaction_returns"] = evaluation.interaction_returns.tolist()
    return out


def evaluate_reference(population: HumanPopulation, name: str, episodes: int,
                       splits: Sequence[str] = ("train", "test")) -> dict[str, Any]:
    """A reference robot (``zero``, ``scripted``, ``expert``) on every member of the splits (seed 0)."""
    if name not in REFERENCES:
        raise ValueError(f"reference robot: expected one of {list(REFERENCES)}, got {name!r}")
    return {split: scores(member_evaluation(population, population.members(split), name, episodes)) for split in splits}


def online_scores(evaluation: MemberEvaluation) -> dict[str, Any]:
    """An evaluation of K > 1 consecutive episodes per member as JSON: ``returns`` and ``metric`` are
    the means of episodes 1..K-1 (after at least one episode with the person), ``first_returns`` and
    ``first_metric`` episode 0's (adapting as it goes), and every episode's per member."""
    returns, metric = evaluation.interaction_returns, evaluation.interaction_metric
    if returns is None or returns.shape[1] < 2:
        raise ValueError("online_scores: expected an evaluation of at least 2 consecutive episodes per member")
    return {"returns": returns[:, 1:].mean(1).tolist(), "metric": metric[:, 1:].mean(1).tolist(),
            "first_returns": returns[:, 0].tolist(), "first_metric": metric[:, 0].tolist(), "metric_name": evaluation.metric_name,
            "interaction_returns": returns.tolist(), "interaction_metric": metric.tolist()}


def evaluate_online(adapter: Adapter, state: dict[str, Any], policy: RobotPolicy, population: HumanPopulation, seed: int,
                    splits: Sequence[str] = ("train", "test")) -> dict[str, Any]:
    """A ``"within"`` adapter's policy (prepared in ``state``) with each member of each split: one scene
    of its K consecutive episodes (what it learned of the person carried over), and the unadapted
    ``policy`` on the same episodes and scene seeds (``online_<split>`` and ``online_<split>_before``, as
    :func:`online_scores`), seeded by ``seed``; ``online``: the adapter's record."""
    online = adapter.adapt(policy, state, None)
    count = interactions_of(online)
    out: dict[str, Any] = {"online": dict(adapter.record(state), episodes=count)}
    plain_count = interactions_of(policy)
    try:
        policy.interactions = count  # the same consecutive episodes, without adapting
        for split in splits:
            members = population.members(split)
            out[f"online_{split}"] = online_scores(member_evaluation(population, members, online, 1, seed=seed))
            out[f"online_{split}_before"] = online_scores(member_evaluation(population, members, policy, 1, seed=seed))
    finally:
        policy.interactions = plain_count
    return out


#: the evaluations of a robot with another population draw's humans, by that draw's split
PERSON_SPLITS = {"person": "train", "person_test": "test"}


def evaluate_people(policy: RobotPolicy, people: HumanPopulation, episodes: int, seed: int, name: str) -> dict[str, Any]:
    """``policy`` with the humans of another population draw ``people``, networks no training scene
    played with: ``person`` on its train split (new people at trained task values), ``person_test`` on
    its test split (new people at held-out task values), and ``person_draw``, the draw's ``name`` (the
    zero robot and expert of that draw normalize these)."""
    out: dict[str, Any] = {key: scores(member_evaluation(people, people.members(split), policy, episodes, seed=seed))
                           for key, split in PERSON_SPLITS.items()}
    out["person_draw"] = name
    return out


def applying_adapters(adapters: Sequence[Adapter], policy: RobotPolicy) -> list[Adapter]:
    """The adapters of a plan that apply to ``policy``; two of one kind are refused (an evaluation has one
    place for each kind's results)."""
    kinds = [adapter.kind for adapter in adapters]
    for kind in set(kinds):
        if kinds.count(kind) > 1:
            names = [adapter.name for adapter in adapters if adapter.kind == kind]
            raise ValueError(f"adapters {names}: an evaluation runs at most one adapter of kind {kind!r}; expected one of them")
    return [adapter for adapter in adapters if adapter.applies_to(policy)]


def evaluate_learner(learner: Learner, policy: RobotPolicy, population: HumanPopulation, episodes: int, *,
                     adapters: Sequence[Adapter] = (), adapt_members: int | None = None,
                     splits: Sequence[str] = ("train", "test"), adapt_split: str = "test") -> dict[str, Any]:
    """The evaluation protocol: ``policy`` on both splits (seeded by the learner's seed; ``splits``
    may leave them out) and each of ``adapters`` that applies to it (:func:`applying_adapters`). One
    that adapts between episodes: prepared on train humans, then one adapted policy per test human
    (the first ``adapt_members``, or all) evaluated with that human, and the unadapted policy evaluated
    the same way on the same humans (``adapted_before``); ``adapt_split="train"`` adapts to train humans
    instead: a diagnostic of the adaptation itself, in distribution (the protocol's tables use the
    test humans). One that adapts within the episode: on ``splits`` (:func:`evaluate_online`)."""
    seed = learner.config.seed
    run = RunFacts(seed=seed, config=learner.config)
    out: dict[str, Any] = {split: scores(member_evaluation(population, population.members(split), policy, episodes, seed=seed))
                           for split in splits}
    applying = applying_adapters(adapters, policy)
    if applying:
        out["adapters"] = {a.kind: {"name": a.name, "label": a.label, "same_label": a.same_label} for a in applying}
    for adapter in (a for a in applying if a.kind == "between"):
        if adapt_split not in ("train", "test"):
            raise ValueError(f"adapt_split: expected 'train' or 'test', got {adapt_split!r}")
        state = adapter.prepare(policy, population, run)
        out["adaptation"] = adapter.record(state)
        members = population.members(adapt_split)
        members = members[:adapt_members] if adapt_members else members
        policies = [adapter.adapt(policy, state, m) for m in members]
        adapted = [member_evaluation(population, [m], p, episodes, seed=seed) for m, p in zip(members, policies)]
        # what each adaptation did (steps, losses, how far the latent moved): the diagnostics read these
        out["adaptation_records"] = [getattr(p, "adaptation", None) for p in policies]
        # the same members, episodes and seeds without adaptation: a one-member rollout starts its scenes
        # elsewhere than the whole split's does, so "before" must be measured the same way
        before = [member_evaluation(population, [m], policy, episodes, seed=seed) for m in members]
        for key, evaluations in (("adapted", adapted), ("adapted_before", before)):
            out[key] = {"returns": [float(a.returns[0]) for a in evaluations], "metric": [float(a.metric[0]) for a in evaluations],
                        "metric_name": evaluations[0].metric_name}
    for adapter in (a for a in applying if a.kind == "within" and splits):
        out.update(evaluate_online(adapter, adapter.prepare(policy, population, run), policy, population, seed, splits))
    return out
