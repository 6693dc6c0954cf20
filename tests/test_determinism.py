"""The pinned CPU paths: a co-optimization run gives the same weights whatever kernels the CPU offers."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys

import pytest

from assistive_marl.determinism import NATIVE_VARIABLE, PINNED_CPU_PATHS, pin_cpu_paths

#: what an AVX2-only CPU (an AMD EPYC before Zen 4, say) offers each library, emulated on this one
AVX2_ONLY_CPU = {"MKL_ENABLE_INSTRUCTIONS": "AVX2", "NPY_DISABLE_CPU_FEATURES": "X86_V4,AVX512_ICL,AVX512_SPR",
                 "ONEDNN_MAX_CPU_ISA": "AVX2"}

BUILD = """
import hashlib, json, sys
from populations.build import build_population
from populations.builtin_specs import load_spec
if __name__ == "__main__":
    path = build_population(load_spec(sys.argv[1]), sys.argv[2], backend="local", workers=1)
    manifest = json.load(open(path + "/manifest.json"))
    print(json.dumps(manifest["files"]))
"""


def test_pinning_sets_what_is_unset_and_can_be_skipped():
    env = {"MKL_CBWR": "COMPATIBLE"}
    assert pin_cpu_paths(env) == {"MKL_CBWR": "COMPATIBLE", "ATEN_CPU_CAPABILITY": "avx2"}  # the user's own value wins
    assert pin_cpu_paths({NATIVE_VARIABLE: "1"}) == {}


def _has_avx512() -> bool:
    """Whether this CPU offers what torch's AVX-512 kernels need (this process runs pinned to AVX2: ask the CPU)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as handle:
            flags = next((line.split(":", 1)[1].split() for line in handle if line.startswith("flags")), [])
    except OSError:
        return False
    return {"avx512f", "avx512bw", "avx512vl", "avx512dq"} <= set(flags)


def _builds(tmp_path, variants: dict[str, tuple[dict[str, str], bool]]) -> dict[str, dict[str, str]]:
    """Each variant (name: (extra environment, pinned)) built in its own process, all at once; their file hashes."""
    from populations.builtin_specs import load_spec

    spec = dataclasses.asdict(load_spec("itch-mini"))
    spec["coopt"].update(iterations=4, num_envs=8, phase_iterations=2, checkpoint_every=4)  # enough steps to move the bits
    spec_path = tmp_path / "spec.json"
    spec_path.write_text(json.dumps({k: v for k, v in spec.items() if v is not None}))
    (tmp_path / "build.py").write_text(BUILD)
    processes = {}
    for name, (extra, pinned) in variants.items():
        env = {k: v for k, v in os.environ.items() if k not in PINNED_CPU_PATHS and k != NATIVE_VARIABLE}
        env.update(PINNED_CPU_PATHS if pinned else {NATIVE_VARIABLE: "1"})
        env.update(extra)
        processes[name] = subprocess.Popen([sys.executable, str(tmp_path / "build.py"), str(spec_path), str(tmp_path / name)],
                                           env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    hashes = {}
    for name, process in processes.items():
        out, err = process.communicate(timeout=300)
        assert process.returncode == 0, err[-2000:]
        hashes[name] = json.loads(out.strip().splitlines()[-1])
    return hashes


@pytest.mark.slow  # CI runs it with the slow ones (the default suite's 6-minute budget)
def test_pinned_paths_give_the_same_weights_on_an_avx2_only_cpu(tmp_path):
    pytest.importorskip("torchrl")
    if not _has_avx512():
        pytest.skip("a CPU without AVX-512 runs the AVX2 kernels natively: pinned and emulated builds cannot differ here")
    hashes = _builds(tmp_path, {"pinned": ({}, True), "pinned-avx2": (AVX2_ONLY_CPU, True), "native": ({}, False)})
    assert hashes["pinned"] == hashes["pinned-avx2"]
    assert hashes["native"] != hashes["pinned"]  # the native kernels are others: the pinning shows


CHILD_PATHS = """
import multiprocessing, os, sys


def report(queue):
    import torch

    queue.put([os.environ.get("ATEN_CPU_CAPABILITY"), os.environ.get("MKL_CBWR"), torch.backends.cpu.get_cpu_capability()])


if __name__ == "__main__":
    from assistive_marl.cli import main

    assert main(["envs", "--json"]) == 0  # pins first thing, as every command does
    context = multiprocessing.get_context("spawn")  # as the pool's workers start
    queue = context.Queue()
    child = context.Process(target=report, args=(queue,))
    child.start()
    print(queue.get(timeout=120))
    child.join()
"""


def _clean_environment() -> dict[str, str]:
    from assistive_marl.vector import SCENE_BUDGET_VARIABLE

    return {k: v for k, v in os.environ.items() if k not in (*PINNED_CPU_PATHS, NATIVE_VARIABLE, SCENE_BUDGET_VARIABLE)}


def test_the_command_line_pins_the_paths_for_the_workers_it_spawns(tmp_path):
    """From an environment without the variables: a spawned child of the command runs the pinned kernels
    (without the command's own pin_cpu_paths() call it would run the CPU's own: this fails)."""
    pytest.importorskip("torch")
    script = tmp_path / "child.py"
    script.write_text(CHILD_PATHS)
    out = subprocess.run([sys.executable, str(script)], env=_clean_environment(), capture_output=True, text=True,
                         timeout=300, check=True)
    assert json.loads(out.stdout.strip().splitlines()[-1].replace("'", '"')) == ["avx2", "AVX2,STRICT", "AVX2"]


def test_ray_workers_of_a_clean_cluster_get_the_pinned_paths(ray_cluster):
    """The cluster was started without the variables: its workers have them only through ray_session's runtime_env."""
    from assistive_marl.determinism import cpu_paths
    from learners.rl.ray_session import ray_session

    with ray_session(1, ray_cluster) as ray:
        paths = ray.get(ray.remote(num_cpus=1)(cpu_paths).remote())
    assert {k: paths[k] for k in PINNED_CPU_PATHS} == PINNED_CPU_PATHS
