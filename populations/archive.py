"""Population archives on disk: safe to share, verified on load, written atomically.

Layout of an archive directory::

    manifest.json                     format version, env id and version, package version, the spec,
                                      runs (penalty, seed, training statistics, files), members
                                      (id, run, split, condition), and the sha256 of every file
    runs/<run_id>/human.safetensors   the run's human actor (a plain MLP; its config is in the
    runs/<run_id>/robot.safetensors   file's metadata and in the manifest), and its robot: the expert

Loading reads only JSON and safetensors: nothing is unpickled, so an archive from someone else can
never run code. Every file's hash is checked; a missing, corrupt or tampered file, an unknown or
newer format, or an env that this install does not have raises :class:`ArchiveError` naming the
file and the problem. Writing goes to a sibling temporary directory that is renamed into place
after the manifest is written, so an interrupted write never leaves a directory that loads.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from dataclasses import dataclass
from typing import Any, Iterable, Mapping

import numpy as np

import assistive_marl
from assistive_marl.extras import missing_extra
from assistive_marl.files import STAGING_MARK, fsync_directory, write_json_atomic

try:
    import safetensors  # noqa: F401  (its networks' files: learners.rl.mlp reads and writes them)
    import torch
except ModuleNotFoundError as err:  # the env library alone was installed
    raise missing_extra(err, "populations (a population archive)") from err
from learners.rl.mlp import MLPConfig, deterministic_action, load_mlp, save_mlp
from populations.manifest import ManifestError, validate_manifest
from populations.specs import PopulationSpec
from populations.zoo import resolve_population

__all__ = [
    "ArchiveError", "DONE_FILE", "FORMAT_VERSION", "Member", "FrozenPolicy", "Population", "RunResult",
    "write_archive", "save_policy", "load_policy", "sha256_file",
]

FORMAT_VERSION = 1
MANIFEST = "manifest.json"
DONE_FILE = "result.json"  #: a finished co-optimization run's RunResult, in its run directory


class ArchiveError(ValueError):
    """A population archive that cannot be trusted or read; the message names the file."""


def sha256_file(path: str) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


# ---------------------------------------------------------------------------------------------- policies
class FrozenPolicy:
    """A frozen actor: numpy observations [..., obs] in, deterministic actions [..., act] in [-1, 1] out."""

    def __init__(self, mlp: torch.nn.Sequential, config: MLPConfig) -> None:
        self.mlp = mlp.eval()
        for parameter in self.mlp.parameters():
            parameter.requires_grad_(False)
        self.config = config

    @property
    def obs_dim(self) -> int:
        return self.config.in_dim

    @property
    def act_dim(self) -> int:
        return self.config.out_dim // 2

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        obs = np.asarray(observation, dtype=np.float32)
        if obs.shape[-1] != self.obs_dim:
            raise ValueError(f"FrozenPolicy: expected observations with last dim {self.obs_dim}, got shape {obs.shape}")
        return deterministic_action(self.mlp, torch.from_numpy(obs)).numpy()


def save_policy(mlp: torch.nn.Sequential, config: MLPConfig, path: str) -> None:
    """Weights as safetensors, with the network's config in the file's metadata (:func:`~learners.rl.mlp.save_mlp`)."""
    save_mlp(mlp, config, path)


def load_policy(path: str, expected_config: Mapping[str, Any] | None = None) -> FrozenPolicy:
    try:
        mlp, config = load_mlp(path)
    except ValueError as err:
        raise ArchiveError(str(err)) from None
    if expected_config is not None and config.as_dict() != MLPConfig.from_dict(dict(expected_config)).as_dict():
        raise ArchiveError(f"{path}: network config {config.as_dict()} differs from the manifest's {dict(expected_config)}")
    return FrozenPolicy(mlp, config)


# ---------------------------------------------------------------------------------------------- writing
@dataclass
class RunResult:
    """What a finished co-optimization run hands to the archive."""

    run_id: str
    human_action_penalty: float
    seed: int
    human_file: str  #: path of the human actor's safetensors
    robot_file: str  #: path of the robot (expert) actor's safetensors
    human_config: dict[str, Any]
    robot_config: dict[str, Any]
    stats: dict[str, Any]


def write_archive(directory: str, spec: PopulationSpec, runs: Iterable[RunResult], overwrite: bool = False) -> str:
    """Assemble the archive at ``directory`` atomically; returns its path."""
    directory = os.path.abspath(directory)
    if os.path.exists(directory) and not overwrite:
        raise ArchiveError(f"{directory}: already exists (pass overwrite=True to replace it)")
    parent = os.path.dirname(directory)
    os.makedirs(parent, exist_ok=True)
    staging = tempfile.mkdtemp(prefix=os.path.basename(directory) + STAGING_MARK, dir=parent)
    try:
        files: dict[str, str] = {}
        run_entries, members = [], []
        planned = {r.run_id: r for r in spec.runs()}
        for run in runs:
            run_dir = os.path.join(staging, "runs", run.run_id)
            os.makedirs(run_dir)
            entry_files = {}
            for role, source in (("human", run.human_file), ("robot", run.robot_file)):
                relative = f"runs/{run.run_id}/{role}.safetensors"
                shutil.copyfile(source, os.path.join(staging, relative))
                files[relative] = sha256_file(os.path.join(staging, relative))
                entry_files[role] = relative
            run_entries.append({
                "id": run.run_id, "human_action_penalty": run.human_action_penalty, "seed": run.seed,
                "files": entry_files, "networks": {"human": run.human_config, "robot": run.robot_config},
                "stats": run.stats,
            })
            for index in spec.run_condition_indices(planned[run.run_id]):
                condition, split = spec.conditions[index], spec.splits[index]
                members.append({
                    "id": f"{run.run_id}/c{index:03d}", "run": run.run_id, "split": split,
                    "condition": {**condition, "human_action_penalty": run.human_action_penalty},
                })
        env_id = spec.env_id
        manifest = {
            "format_version": FORMAT_VERSION,
            "env_id": env_id,
            "env_version": env_id.rsplit("-", 1)[-1],
            "package_version": assistive_marl.__version__,
            "spec": spec.to_dict(),
            "runs": run_entries,
            "members": members,
            "files": files,
        }
        _write_json_atomic(os.path.join(staging, MANIFEST), manifest)
        old = None
        if os.path.exists(directory):  # moved aside, not removed: the new tree is in place before the old one goes
            old = tempfile.mkdtemp(prefix=os.path.basename(directory) + STAGING_MARK + "old-", dir=parent)
            os.replace(directory, os.path.join(old, "archive"))
        os.replace(staging, directory)
        fsync_directory(parent)
        if old is not None:
            shutil.rmtree(old)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return directory


def _write_json_atomic(path: str, data: Any) -> None:
    write_json_atomic(path, data, sort_keys=True, fsync=True)


# ---------------------------------------------------------------------------------------------- reading
@dataclass(frozen=True)
class Member:
    id: str
    run: str
    split: str
    condition: dict[str, Any]


class Population:
    """A loaded, verified archive: members by split, their frozen humans and experts."""

    def __init__(self, directory: str, manifest: dict[str, Any], policies: dict[tuple[str, str], FrozenPolicy]) -> None:
        self.directory = directory
        self.manifest = manifest
        self.env_id: str = manifest["env_id"]
        self.spec = PopulationSpec.from_dict(manifest["spec"])
        self._policies = policies
        self._members = [Member(m["id"], m["run"], m["split"], dict(m["condition"])) for m in manifest["members"]]

    @classmethod
    def load(cls, directory: str) -> "Population":
        """Load and verify the archive at ``directory`` (or ``zoo:NAME``, a shipped one: :mod:`populations.zoo`)."""
        directory = os.path.abspath(resolve_population(directory))
        manifest_path = os.path.join(directory, MANIFEST)
        if not os.path.isfile(manifest_path):
            raise ArchiveError(f"{manifest_path}: missing: not a population archive, or its writing was interrupted")
        try:
            with open(manifest_path, encoding="utf-8") as handle:
                manifest = json.load(handle)
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise ArchiveError(f"{manifest_path}: corrupt (not valid JSON: {err})") from None
        if not isinstance(manifest, dict):
            raise ArchiveError(f"{manifest_path}: corrupt (expected a JSON object)")
        version = manifest.get("format_version")
        if not isinstance(version, int):
            raise ArchiveError(f"{manifest_path}: no format_version")
        if version > FORMAT_VERSION:
            raise ArchiveError(
                f"{manifest_path}: format version {version} is newer than this install reads ({FORMAT_VERSION}); "
                "upgrade assistive-marl"
            )
        for key in ("env_id", "env_version", "spec", "runs", "members", "files"):
            if key not in manifest:
                raise ArchiveError(f"{manifest_path}: corrupt (missing {key!r})")
        env_id = manifest["env_id"]
        if env_id not in assistive_marl.list_envs():
            raise ArchiveError(f"{manifest_path}: env {env_id!r} is not available here (have {assistive_marl.list_envs()})")
        if env_id.rsplit("-", 1)[-1] != manifest["env_version"]:
            raise ArchiveError(f"{manifest_path}: env_version {manifest['env_version']!r} does not match {env_id!r}")
        try:
            validate_manifest(manifest)
        except ManifestError as err:
            raise ArchiveError(f"{manifest_path}: {err}") from None
        for relative, expected in manifest["files"].items():
            path = os.path.join(directory, relative)
            if os.path.isabs(relative) or os.path.normpath(relative).startswith(".."):
                raise ArchiveError(f"{manifest_path}: file path {relative!r} points outside the archive")
            if not os.path.isfile(path):
                raise ArchiveError(f"{path}: missing from the archive")
            actual = sha256_file(path)
            if actual != expected:
                raise ArchiveError(f"{path}: sha256 {actual[:12]}... does not match the manifest's {expected[:12]}...: corrupt or tampered")
        policies: dict[tuple[str, str], FrozenPolicy] = {}
        for run in manifest["runs"]:
            for role in ("human", "robot"):
                relative = run["files"][role]
                if relative not in manifest["files"]:
                    raise ArchiveError(f"{manifest_path}: run {run['id']!r} names {relative!r}, which has no hash")
                policies[(run["id"], role)] = load_policy(os.path.join(directory, relative), run["networks"][role])
        try:
            return cls(directory, manifest, policies)
        except (KeyError, TypeError, ValueError) as err:
            raise ArchiveError(f"{manifest_path}: corrupt ({err})") from None

    def members(self, split: str | None = None) -> list[Member]:
        if split not in (None, "train", "test"):
            raise ValueError(f"split: expected 'train', 'test' or None, got {split!r}")
        return [m for m in self._members if split is None or m.split == split]

    def human(self, member: Member) -> FrozenPolicy:
        return self._policies[(member.run, "human")]

    def expert(self, member: Member) -> FrozenPolicy:
        """The member's co-optimized robot; it observes the task (``robot_observes_task=True``)."""
        return self._policies[(member.run, "robot")]

    def sample(self, split: str, rng: np.random.Generator) -> tuple[Member, FrozenPolicy, FrozenPolicy]:
        """A member of ``split`` drawn uniformly, with its frozen human and its expert."""
        pool = self.members(split)
        if not pool:
            raise ValueError(f"population {self.spec.name!r} has no {split!r} members")
        member = pool[int(rng.integers(len(pool)))]
        return member, self.human(member), self.expert(member)

    def run_stats(self) -> dict[str, dict[str, Any]]:
        return {run["id"]: run["stats"] for run in self.manifest["runs"]}
