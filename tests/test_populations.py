"""Populations: specs, co-optimization runs that resume, archives that verify, both backends."""

import json

import numpy as np
import pytest

pytest.importorskip("torchrl")

import assistive_marl  # noqa: E402
from conftest import kill_after_checkpoint  # noqa: E402
from populations.archive import ArchiveError, Population  # noqa: E402
from populations.build import build_population  # noqa: E402
from populations.builtin_specs import BUILTIN_SPECS, load_spec  # noqa: E402
from populations.specs import PopulationSpec  # noqa: E402



def test_builtin_spec_sizes():
    sizes = {}
    for name, make in BUILTIN_SPECS.items():
        spec = make()
        sizes[name] = tuple(sum(len(spec.run_condition_indices(r, split)) for r in spec.runs()) for split in ("train", "test"))
        assert PopulationSpec.from_dict(json.loads(json.dumps(spec.to_dict()))) == spec
    assert sizes["itch-d1"] == (36, 12) and sizes["itch-d2"] == (36, 12) and sizes["itch-d3"] == (216, 72)
    assert sizes["bathing"] == (18, 6)
    bathing = BUILTIN_SPECS["bathing"]()
    train = [c["patch"]["along"] for c, s in zip(bathing.conditions, bathing.splits) if s == "train"]
    test = [c["patch"]["along"] for c, s in zip(bathing.conditions, bathing.splits) if s == "test"]
    assert max(train) < 0.55 <= min(test) and max(test) - 0.55 <= 0.25  # a quarter of the forearm no train human has
    reacher = BUILTIN_SPECS["reacher"]()
    assert reacher.env_id == "AssistiveReacher-v1"
    held = [c["goal_angle"] for c, s in zip(reacher.conditions, reacher.splits) if s == "test"]
    kept = [c["goal_angle"] for c, s in zip(reacher.conditions, reacher.splits) if s == "train"]
    assert len(held) == 16 and all(np.pi <= a < 1.5 * np.pi for a in held)  # a quarter of the circle
    assert len(kept) == 48 and not any(np.pi <= a < 1.5 * np.pi for a in kept)
    assert sizes["reacher"] == (48 * 4, 16 * 4)  # 2 penalties x 2 co-optimization seeds
    old = BUILTIN_SPECS["reacher-v0"]()
    assert old.env_id == "AssistiveReacher-v0" and old.coopt_conditions is None
    for name in ("reacher", "itch-d1", "itch-d2", "itch-d3", "bathing"):  # co-optimized over the whole task range
        assert BUILTIN_SPECS[name]().coopt_conditions is not None
    d1 = BUILTIN_SPECS["itch-d1"]()  # one run per limb, each the expert of its limb's members
    assert [r.run_id for r in d1.runs()] == ["p3.5-s0-r0", "p3.5-s0-r1"]
    fore, upper = d1.runs()
    assert {d1.conditions[i]["itch"]["limb"] for i in d1.run_condition_indices(fore)} == {"fore"}
    assert len(d1.run_condition_indices(upper, "test")) == 12 and not d1.run_condition_indices(fore, "test")


def test_coopt_draws_from_the_whole_continuous_range():
    from populations.coopt import _Sampler
    from populations.specs import draw_condition

    rng = np.random.default_rng(0)
    ranges = {"itch": {"limb": ["fore", "upper"], "along": [0.1, 0.9], "around": 0.0}}
    draws = [draw_condition(ranges, rng) for _ in range(400)]
    alongs = np.array([d["itch"]["along"] for d in draws])
    assert alongs.min() >= 0.1 and alongs.max() <= 0.9 and len(set(alongs)) == 400  # continuous
    assert {d["itch"]["limb"] for d in draws} == {"fore", "upper"} and {d["itch"]["around"] for d in draws} == {0.0}
    spec = BUILTIN_SPECS["reacher"]()
    sampler = _Sampler(spec.conditions, 0.5, spec.coopt_conditions)
    angles = np.array([sampler(rng)["goal_angle"] for _ in range(2000)])
    member_angles = {c["goal_angle"] for c in spec.conditions}
    assert not member_angles & set(angles)  # not the members' list ...
    held = (angles >= np.pi) & (angles < 1.5 * np.pi)
    assert 0.2 < held.mean() < 0.3  # ... but the whole circle, held-out quarter included
    assert all(sampler(rng)["human_action_penalty"] == 0.5 for _ in range(3))
    with pytest.raises(ValueError, match="coopt_conditions"):
        PopulationSpec.from_dict(dict(spec.to_dict(), coopt_conditions={"goal_angle": [0, 99]}))
    with pytest.raises(ValueError, match=r"\[low, high\]"):
        draw_condition({"goal_angle": [0, 1, 2]}, rng)
    d1 = BUILTIN_SPECS["itch-d1"]().to_dict()
    overlapping = [{"itch": {"limb": ["fore", "upper"], "along": [0.1, 0.9], "around": 0.0}}] * 2
    with pytest.raises(ValueError, match=r"conditions\[0\].*lies in 2 of the co-optimization ranges"):
        PopulationSpec.from_dict(dict(d1, coopt_conditions=overlapping))


def test_spec_errors(tmp_path):
    data = BUILTIN_SPECS["itch-mini"]().to_dict()
    bad = dict(data, splits=["train", "train", "train", "val"])
    with pytest.raises(ValueError, match=r"splits\[3\].*'train' or 'test'"):
        PopulationSpec.from_dict(bad)
    bad = dict(data, conditions=[{"itch": {"limb": "leg"}}] * 4)
    with pytest.raises(ValueError, match=r"conditions\[0\].*itch\.limb"):
        PopulationSpec.from_dict(bad)
    with pytest.raises(ValueError, match=r"unknown keys \['colour'\]"):
        PopulationSpec.from_dict(dict(data, colour="red"))
    with pytest.raises(ValueError, match=r"coopt.iterations"):
        PopulationSpec.from_dict(dict(data, coopt={"iterations": 0}))
    with pytest.raises(ValueError, match="unknown population spec"):
        load_spec("itch-d9")
    path = tmp_path / "spec.json"
    path.write_text(json.dumps(data))
    assert load_spec(str(path)) == BUILTIN_SPECS["itch-mini"]()


def test_archive_loads_and_frozen_humans_drive_the_env(mini_archive):
    population = Population.load(mini_archive)
    assert population.env_id == "ItchScratching-v0"
    assert len(population.members("train")) == 3 and len(population.members("test")) == 1
    member, human, expert = population.sample("train", np.random.default_rng(0))
    env = assistive_marl.make(population.env_id, robot_observes_task=True)
    obs, _ = env.reset(seed=0, options={"condition": member.condition})
    moved = 0.0
    while env.agents:
        actions = {"human_0": human(obs["human_0"]), "robot_0": expert(obs["robot_0"])}
        assert np.all(np.abs(actions["human_0"]) <= 1) and np.all(np.isfinite(actions["robot_0"]))
        obs, *_ = env.step(actions)
        moved += float(np.abs(actions["human_0"]).sum())
    assert moved > 0
    env.close()
    stats = population.run_stats()[member.run]
    assert {"train", "test", "train_seconds"} <= set(stats)
    manifest = population.manifest
    assert manifest["format_version"] == 1 and manifest["package_version"] == assistive_marl.__version__
    assert manifest["runs"][0]["networks"]["human"]["in_dim"] == human.obs_dim


def copy_archive(source, tmp_path):
    import shutil

    target = tmp_path / "copy"
    shutil.copytree(source, target)
    return target


def test_tampered_weights_refused(mini_archive, tmp_path):
    archive = copy_archive(mini_archive, tmp_path)
    weights = archive / "runs" / "p3.5-s0" / "human.safetensors"
    data = bytearray(weights.read_bytes())
    data[-5] ^= 0xFF
    weights.write_bytes(bytes(data))
    with pytest.raises(ArchiveError, match=r"human\.safetensors: sha256 .* corrupt or tampered"):
        Population.load(str(archive))


def test_missing_newer_and_corrupt_archives_refused(mini_archive, tmp_path):
    archive = copy_archive(mini_archive, tmp_path)
    (archive / "runs" / "p3.5-s0" / "robot.safetensors").unlink()
    with pytest.raises(ArchiveError, match=r"robot\.safetensors: missing"):
        Population.load(str(archive))
    manifest_path = mini_archive + "/manifest.json"
    manifest = json.loads(open(manifest_path).read())
    for change, pattern in (
        ({"format_version": 99}, r"format version 99 is newer"),
        ({"env_id": "Juggling-v3"}, r"env 'Juggling-v3' is not available"),
    ):
        other = tmp_path / f"m{len(change)}-{pattern[:5]}"
        other.mkdir()
        (other / "manifest.json").write_text(json.dumps({**manifest, **change}))
        with pytest.raises(ArchiveError, match=pattern):
            Population.load(str(other))
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "manifest.json").write_text("{not json")
    with pytest.raises(ArchiveError, match=r"manifest\.json: corrupt"):
        Population.load(str(broken))
    with pytest.raises(ArchiveError, match=r"manifest\.json: missing"):
        Population.load(str(tmp_path / "nothing"))


def test_interrupted_write_leaves_nothing_that_loads(tmp_path, monkeypatch):
    import populations.archive as archive_module

    population = Population.load  # noqa: F841
    spec = load_spec("itch-mini")
    calls = {"n": 0}
    real = archive_module.shutil.copyfile

    def crash(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt("killed mid-write")
        return real(*args, **kwargs)

    runs_dir = tmp_path / "weights"
    runs_dir.mkdir()
    (runs_dir / "a.safetensors").write_bytes(b"x")
    result = archive_module.RunResult("p3.5-s0", 3.5, 0, str(runs_dir / "a.safetensors"), str(runs_dir / "a.safetensors"), {}, {}, {})
    monkeypatch.setattr(archive_module.shutil, "copyfile", crash)
    with pytest.raises(KeyboardInterrupt):
        archive_module.write_archive(str(tmp_path / "pop"), spec, [result])
    assert not (tmp_path / "pop").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["weights"]  # the staging directory is gone too


def test_killed_run_resumes_from_checkpoint(tmp_path, monkeypatch):
    spec = load_spec("itch-mini").to_dict()
    spec["coopt"] = dict(spec["coopt"], iterations=8, checkpoint_every=2)
    spec_path = tmp_path / "spec.json"
    spec_path.write_text(json.dumps(spec))
    run_dir = tmp_path / "run"
    code = (
        "import sys\n"
        "from populations.builtin_specs import load_spec\n"
        "from populations.coopt import run_coopt\n"
        "spec = load_spec(sys.argv[1]); run_coopt(spec, spec.runs()[0], sys.argv[2], progress=False)\n"
    )
    step = kill_after_checkpoint(code, [str(spec_path), str(run_dir)], run_dir)
    latest = run_dir / "checkpoints" / "latest.json"
    assert 2 <= step < 8, "the run should have been killed part-way"
    assert not (run_dir / "result.json").exists()

    import populations.coopt as coopt
    from populations.coopt import run_coopt

    batches = []  # what the resumed process collects: a restart from step 0 would collect all 8 batches
    real_collector = coopt.Collector

    def counting_collector(*args, **kwargs):
        batches.append(kwargs["total_frames"] // kwargs["frames_per_batch"])
        return real_collector(*args, **kwargs)

    monkeypatch.setattr(coopt, "Collector", counting_collector)
    loaded = load_spec(str(spec_path))
    result = run_coopt(loaded, loaded.runs()[0], str(run_dir), progress=False)
    assert batches == [8 - step]
    monkeypatch.setattr(coopt, "Collector", real_collector)
    assert result.stats["iterations"] == 8
    lines = (run_dir / "log.csv").read_text().splitlines()
    assert lines[0].startswith("iteration,episode_return")
    steps = [int(line.split(",")[0]) for line in lines[1:]]
    assert steps == list(range(8))  # each iteration once: the rows past the checkpoint were dropped and written again
    assert json.loads(latest.read_text())["step"] == 8
    # and it ends where an uninterrupted run ends: every weight file byte for byte
    straight = tmp_path / "straight"
    run_coopt(loaded, loaded.runs()[0], str(straight), progress=False)
    weights = sorted(p.name for p in run_dir.glob("*.safetensors"))
    assert weights and weights == sorted(p.name for p in straight.glob("*.safetensors"))
    for name in weights:
        assert (run_dir / name).read_bytes() == (straight / name).read_bytes(), name


@pytest.mark.slow  # CI runs it with the slow ones (the default suite's 6-minute budget)
def test_ray_backend_builds_the_same_archive(tmp_path, mini_archive, ray_cluster):
    path = build_population(load_spec("itch-mini"), str(tmp_path / "ray-pop"), backend="ray", workers=1, address=ray_cluster)
    population = Population.load(path)
    assert len(population.members()) == 4
    # the same weights as the session's local build of the spec: the cluster started without the pinned CPU paths,
    # its workers get them from the runtime_env
    assert population.manifest["files"] == Population.load(mini_archive).manifest["files"]
    member = population.members("test")[0]
    action = population.human(member)(np.zeros((2, population.human(member).obs_dim), np.float32))
    assert action.shape == (2, 4)


def test_build_errors(tmp_path):
    spec = load_spec("itch-mini")
    with pytest.raises(ValueError, match="backend"):
        build_population(spec, str(tmp_path / "x"), backend="slurm")
    with pytest.raises(ValueError, match="address"):
        build_population(spec, str(tmp_path / "x"), address="10.0.0.1:6379")


@pytest.mark.slow  # an equivalence; CI runs it with the slow ones (the default suite's 6-minute budget)
def test_several_populations_share_one_pool_and_equal_separate_builds(tmp_path, mini_archive, monkeypatch):
    """build_populations runs every run of every spec in one pool; seeded, each archive equals its
    own build (the session's itch-mini, built alone)."""
    import dataclasses

    from populations.build import build_populations

    mini = load_spec("itch-mini")
    other = dataclasses.replace(mini, name="itch-mini-2", seeds=(1,))
    paths = build_populations([(mini, str(tmp_path / "a")), (other, str(tmp_path / "b"))], workers=2)
    first, second = (Population.load(p) for p in paths)
    assert [r["id"] for r in second.manifest["runs"]] == ["p3.5-s1"]
    assert first.manifest["files"] == Population.load(mini_archive).manifest["files"]  # same weights, same hashes
    assert (tmp_path / "a" / "report.md").exists() and (tmp_path / "b" / "report.json").exists()

    import concurrent.futures

    def no_pool(*args, **kwargs):
        raise AssertionError("a finished run was handed to the pool")

    monkeypatch.setattr(concurrent.futures, "ProcessPoolExecutor", no_pool)  # every run finished: read here
    again = build_populations([(mini, str(tmp_path / "a"))], workers=2, overwrite=True)
    assert Population.load(again[0]).manifest["files"] == first.manifest["files"]


def test_one_run_per_region_makes_the_members_of_its_region(tmp_path):
    import dataclasses

    mini = load_spec("itch-mini")  # forearm itches along 0.3, 0.5, 0.7 (train) and 0.9 (test)
    regions = [{"itch": {"limb": "fore", "along": [0.0, 0.6], "around": 0.0}},
               {"itch": {"limb": "fore", "along": [0.6, 1.0], "around": 0.0}}]
    spec = dataclasses.replace(mini, name="itch-mini-regions", coopt_conditions=regions)
    population = Population.load(build_population(spec, str(tmp_path / "regions"), workers=2))
    by_run = {}
    for member in population.members():
        by_run.setdefault(member.run, []).append((member.condition["itch"]["along"], member.split))
    assert by_run == {"p3.5-s0-r0": [(0.3, "train"), (0.5, "train")], "p3.5-s0-r1": [(0.7, "train"), (0.9, "test")]}
    stats = population.run_stats()
    assert "test" not in stats["p3.5-s0-r0"] and "test" in stats["p3.5-s0-r1"]


def test_a_run_directory_of_another_spec_is_refused_or_rebuilt(tmp_path):
    from populations.build import RUN_SPEC_FILE, _claim_run_dir

    run_dir = tmp_path / "pop.runs" / "p3.5-s0"
    spec = {"name": "x", "coopt": {"iterations": 4}}
    _claim_run_dir(str(run_dir), spec, overwrite=False)
    (run_dir / "done.json").write_text("{}")
    _claim_run_dir(str(run_dir), spec, overwrite=False)  # the same spec: resumed, files kept
    assert (run_dir / "done.json").exists()
    longer = {"name": "x", "coopt": {"iterations": 12}}
    with pytest.raises(ValueError, match=r"another spec \(differs in \['coopt'\]\)"):
        _claim_run_dir(str(run_dir), longer, overwrite=False)
    _claim_run_dir(str(run_dir), longer, overwrite=True)  # rebuilt: the old run's files are gone
    assert not (run_dir / "done.json").exists()
    assert json.loads((run_dir / RUN_SPEC_FILE).read_text()) == longer
