"""The shipped population zoo: every archive loads as zoo:NAME (from an installed wheel too), a
tampered copy is refused, a learner trains on one from the command line, and the rebuild check
compares weight hashes."""

import json
import os
import shutil
import subprocess
import sys

import pytest

pytest.importorskip("torch")

from populations.archive import ArchiveError, Population  # noqa: E402
from populations.zoo import ZOO, ZOO_DRAWS, resolve_population, zoo_path, zoo_spec_path  # noqa: E402
from populations.zoo_build import compare_hashes  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_every_zoo_archive_loads():
    import populations

    counts = {name: len(Population.load(f"zoo:{name}").members()) for name in ZOO}
    assert counts == {"reacher": 128, "reacher-far": 128, "itch-d1": 48, "itch-d2": 48, "itch-d3": 288, "bathing": 24}
    assert populations.load("zoo:bathing").env_id == "BedBathing-v0"
    assert resolve_population("some/dir") == "some/dir"
    with pytest.raises(ValueError, match=r"unknown zoo population 'itch-d9': expected one of"):
        Population.load("zoo:itch-d9")


def test_the_protocols_draws_ship_as_the_protocol_would_build_them():
    """Each shipped draw ``itch-d2@i`` is the protocol preset's draw i: the spec the preset derives for it
    (itch-d2 with co-optimization seed i), one run, its spec file beside the zoo's; the preset takes it
    from the zoo instead of building it."""
    from experiments.presets import PRESETS, population_spec, preset_populations
    from populations.builtin_specs import load_spec

    protocol = PRESETS["protocol"]
    archives = preset_populations(protocol, ("itch-d2",), "/nonexistent")
    assert ZOO_DRAWS == tuple(f"itch-d2@{i}" for i in range(1, 10))
    for index, name in enumerate(ZOO_DRAWS, start=1):
        population = Population.load(f"zoo:{name}")
        wanted = population_spec(protocol, name).to_dict()
        assert population.spec.to_dict() == wanted
        assert load_spec(zoo_spec_path(name)).to_dict() == wanted
        assert [run["seed"] for run in population.manifest["runs"]] == [index]
        counts = [len(population.members(split)) for split in ("train", "test")]
        assert counts == [len(Population.load("zoo:itch-d2").members(split)) for split in ("train", "test")]
        assert archives[name] == zoo_path(name)
    assert archives["itch-d2@0"] == zoo_path("itch-d2")


def test_a_tampered_zoo_copy_is_refused_and_its_hashes_differ(tmp_path):
    copy = tmp_path / "bathing"
    shutil.copytree(zoo_path("bathing"), copy)
    assert compare_hashes(zoo_path("bathing"), str(copy)) == []
    weights = copy / "runs" / "p3.5-s0" / "human.safetensors"
    data = bytearray(weights.read_bytes())
    data[-1] ^= 0xFF
    weights.write_bytes(bytes(data))
    with pytest.raises(ArchiveError, match=r"human\.safetensors: sha256 .* corrupt or tampered"):
        Population.load(str(copy))
    manifest = json.loads((copy / "manifest.json").read_text())
    manifest["files"]["runs/p3.5-s0/human.safetensors"] = "0" * 64
    (copy / "manifest.json").write_text(json.dumps(manifest))
    assert compare_hashes(zoo_path("bathing"), str(copy)) == ["runs/p3.5-s0/human.safetensors"]


def test_train_on_a_zoo_population_from_the_command_line(tmp_path):
    from assistive_marl.cli import main

    run = str(tmp_path / "palm")
    assert main(["train", "palm", "--population", "zoo:itch-d1", "--out", run, "--set", "iterations=1", "--set", "num_envs=2",
                 "--set", "epochs=1", "--set", "minibatches=1", "--set", "checkpoint_every=1"]) == 0
    # iterations=1, checkpoint_every=1: one logged iteration (0) and the checkpoint after it (step 1)
    with open(os.path.join(run, "checkpoints", "latest.json"), encoding="utf-8") as handle:
        assert json.load(handle)["step"] == 1
    with open(os.path.join(run, "log.csv"), encoding="utf-8") as handle:
        assert [line.split(",")[0] for line in handle.read().splitlines()[1:]] == ["0"]


def test_the_installed_wheel_carries_the_zoo(tmp_path):
    wheels, site = tmp_path / "wheels", tmp_path / "site"
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(wheels), ROOT],  # offline
                           capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stderr[-2000:]
    (wheel,) = wheels.glob("assistive_marl-*.whl")
    install = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site), str(wheel)],
                             capture_output=True, text=True, timeout=300)
    assert install.returncode == 0, install.stderr[-2000:]
    code = ("import populations, sys\n"
            "from populations.zoo import ZOO\n"
            "assert populations.__file__.startswith(sys.argv[1]), populations.__file__\n"
            "print(sum(len(populations.load('zoo:' + n).members()) for n in ZOO), len(populations.load('zoo:itch-d2@9').members()))\n")
    env = {**os.environ, "PYTHONPATH": str(site)}
    out = subprocess.run([sys.executable, "-c", code, str(site)], capture_output=True, text=True, timeout=300, cwd=str(tmp_path), env=env)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == f"{128 + 128 + 48 + 48 + 288 + 24} 48"  # the six, and a draw
