"""The whole manifest of a population archive, checked at load before anything is used.

Archives are files people send each other, so a manifest edited by hand must be refused where it is
wrong, with the member, run or field named, not fail later at sampling. :func:`validate_manifest`
checks every field against the env the archive names:

- ``files``: relative paths inside the archive, each with a 64-hex-digit sha256;
- ``runs``: a non-empty list; each run has a unique string ``id``, a non-negative
  ``human_action_penalty``, an integer ``seed``, ``files`` naming a hashed human and robot file, and
  ``networks`` whose MLP configs fit the env (the human reads its observation with the task, the
  expert robot its observation with the task; each outputs a Gaussian's loc and scale per action
  dimension of its agent);
- ``members``: a non-empty list; each member has a unique string ``id``, a ``run`` that exists, a
  ``split`` of ``train`` or ``test``, and a ``condition`` that the env's condition schema accepts in
  full (no key missing, none unknown, every value in range), whose ``human_action_penalty`` is its
  run's;
- ``spec``: a population spec (:class:`~populations.specs.PopulationSpec`) of the same env.
"""

from __future__ import annotations

import math
import os
import re
from typing import Any

import numpy as np

import assistive_marl
from assistive_marl.conditions import resolve_condition
from learners.rl.mlp import MLPConfig
from populations.specs import PopulationSpec

__all__ = ["ManifestError", "validate_manifest"]

SPLITS = ("train", "test")
_SHA256 = re.compile(r"^[0-9a-f]{64}$")


class ManifestError(ValueError):
    """A manifest field is wrong; the message names it."""


def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _check_files(files: Any) -> None:
    if not isinstance(files, dict):
        raise ManifestError(f"files: expected an object of path -> sha256, got {type(files).__name__}")
    for relative, digest in files.items():
        if not isinstance(relative, str) or os.path.isabs(relative) or os.path.normpath(relative).startswith(".."):
            raise ManifestError(f"files: path {relative!r} points outside the archive")
        if not isinstance(digest, str) or not _SHA256.match(digest):
            raise ManifestError(f"files[{relative!r}]: expected a sha256 of 64 hex digits, got {digest!r}")


def _check_networks(run_id: str, networks: Any, env_class: type) -> None:
    # each actor outputs a Gaussian's loc and scale per action dimension
    expected = {
        "human": (env_class.human_core_obs_dim + env_class.task_obs_dim, 2 * env_class.human_action_dim),
        "robot": (env_class.robot_core_obs_dim + env_class.task_obs_dim, 2 * env_class.robot_action_dim),
    }
    if not isinstance(networks, dict) or set(networks) != set(expected):
        raise ManifestError(f"run {run_id!r}: networks: expected 'human' and 'robot' MLP configs, got {networks!r}")
    for role, (in_dim, out_dim) in expected.items():
        try:
            config = MLPConfig.from_dict(networks[role])
        except (TypeError, ValueError, KeyError) as err:
            raise ManifestError(f"run {run_id!r}: networks.{role}: not an MLP config ({err})") from None
        if (config.in_dim, config.out_dim) != (in_dim, out_dim):
            raise ManifestError(f"run {run_id!r}: networks.{role}: in/out {config.in_dim}/{config.out_dim} do not fit "
                                f"{env_class.__name__} (expected {in_dim}/{out_dim})")


def _check_runs(runs: Any, files: dict[str, str], env_class: type) -> dict[str, float]:
    if not isinstance(runs, list) or not runs:
        raise ManifestError("runs: expected a non-empty list")
    penalties: dict[str, float] = {}
    for index, run in enumerate(runs):
        if not isinstance(run, dict) or not isinstance(run.get("id"), str) or not run["id"]:
            raise ManifestError(f"runs[{index}]: expected an object with a string id")
        run_id = run["id"]
        if run_id in penalties:
            raise ManifestError(f"run {run_id!r}: listed twice")
        penalty = run.get("human_action_penalty")
        if not _number(penalty) or penalty < 0:
            raise ManifestError(f"run {run_id!r}: human_action_penalty: expected a number >= 0, got {penalty!r}")
        if isinstance(run.get("seed"), bool) or not isinstance(run.get("seed"), int):
            raise ManifestError(f"run {run_id!r}: seed: expected an int, got {run.get('seed')!r}")
        run_files = run.get("files")
        if not isinstance(run_files, dict) or set(run_files) != {"human", "robot"}:
            raise ManifestError(f"run {run_id!r}: files: expected 'human' and 'robot' paths, got {run_files!r}")
        for role, relative in run_files.items():
            if relative not in files:
                raise ManifestError(f"run {run_id!r}: files.{role} {relative!r} has no hash in the manifest's files")
        _check_networks(run_id, run.get("networks"), env_class)
        penalties[run_id] = float(penalty)
    return penalties


def _check_members(members: Any, penalties: dict[str, float], env_class: type) -> None:
    if not isinstance(members, list) or not members:
        raise ManifestError("members: expected a non-empty list")
    seen: set[str] = set()
    rng = np.random.default_rng(0)
    for index, member in enumerate(members):
        if not isinstance(member, dict) or not isinstance(member.get("id"), str) or not member["id"]:
            raise ManifestError(f"members[{index}]: expected an object with a string id")
        member_id = member["id"]
        if member_id in seen:
            raise ManifestError(f"member {member_id!r}: listed twice")
        seen.add(member_id)
        if member.get("run") not in penalties:
            raise ManifestError(f"member {member_id!r}: run {member.get('run')!r} is not one of the archive's runs "
                                f"{sorted(penalties)}")
        if member.get("split") not in SPLITS:
            raise ManifestError(f"member {member_id!r}: split {member.get('split')!r}: expected one of {list(SPLITS)}")
        condition = member.get("condition")
        try:
            resolved = resolve_condition(env_class.condition_schema, condition, rng)
        except ValueError as err:
            raise ManifestError(f"member {member_id!r}: condition: {err}") from None
        if resolved != condition:
            missing = sorted(set(resolved) - set(condition)) or "a nested key"
            raise ManifestError(f"member {member_id!r}: condition: incomplete (missing {missing}); "
                                f"expected every key of {env_class.__name__}'s condition schema")
        if float(condition["human_action_penalty"]) != penalties[member["run"]]:
            raise ManifestError(f"member {member_id!r}: condition.human_action_penalty {condition['human_action_penalty']!r} "
                                f"is not its run's ({penalties[member['run']]})")


def validate_manifest(manifest: dict[str, Any]) -> None:
    """Raise :class:`ManifestError` naming the first wrong field; return None for a sound manifest."""
    env_class = assistive_marl.spec(manifest["env_id"]).load()
    _check_files(manifest["files"])
    penalties = _check_runs(manifest["runs"], manifest["files"], env_class)
    _check_members(manifest["members"], penalties, env_class)
    try:
        spec = PopulationSpec.from_dict(manifest["spec"])
    except (TypeError, ValueError, KeyError) as err:
        raise ManifestError(f"spec: not a population spec ({err})") from None
    if spec.env_id != manifest["env_id"]:
        raise ManifestError(f"spec: env_id {spec.env_id!r} is not the archive's {manifest['env_id']!r}")
