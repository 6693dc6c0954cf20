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
from populations.zoo import ZOO, resolve_population, zoo_path  # noqa: E402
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
    assert os.path.isfile(os.path.join(run, "checkpoints", "latest.json"))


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
            "print(sum(len(populations.load('zoo:' + n).members()) for n in ZOO))\n")
    env = {**os.environ, "PYTHONPATH": str(site)}
    out = subprocess.run([sys.executable, "-c", code, str(site)], capture_output=True, text=True, timeout=300, cwd=str(tmp_path), env=env)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == str(128 + 128 + 48 + 48 + 288 + 24)
