# The suite runs as the command line does, on the pinned CPU paths (set before anything loads torch),
# so archives built here hash as the shipped zoo's on any x86-64 machine.
from assistive_marl.determinism import pin_cpu_paths

pin_cpu_paths()

import os

# Ray 2.61 asks for an authentication token by default, of `ray start` and of every client; the suite's
# clusters run on this one machine without one. Set before anything imports Ray, which reads it once.
os.environ.setdefault("RAY_AUTH_MODE", "disabled")

import numpy as np
import pytest

import assistive_marl

ENV_IDS = assistive_marl.list_envs()


@pytest.fixture(params=ENV_IDS)
def env_id(request) -> str:
    return request.param


@pytest.fixture
def env(env_id):
    instance = assistive_marl.make(env_id)
    yield instance
    instance.close()


def zero_actions(env) -> dict:
    return {a: np.zeros(env.action_space(a).shape, dtype=np.float32) for a in env.possible_agents}


def random_actions(env, rng: np.random.Generator) -> dict:
    return {a: rng.uniform(-1, 1, env.action_space(a).shape).astype(np.float32) for a in env.possible_agents}


@pytest.fixture(scope="session")
def mini_archive(tmp_path_factory):
    """The small itch population, built once per test session (local backend, a few seconds)."""
    pytest.importorskip("torchrl")
    from populations.build import build_population
    from populations.builtin_specs import load_spec

    out = tmp_path_factory.mktemp("pop") / "itch-mini"
    return build_population(load_spec("itch-mini"), str(out), backend="local", workers=1)


@pytest.fixture(scope="module")
def trained_palm(mini_archive, tmp_path_factory):
    """(population, learner, run directory) of PALM trained 2 tiny iterations on itch-mini, once per test module
    (a module's tests may resume it)."""
    from learners.api import get_learner, make_config
    from populations.archive import Population

    run_dir = str(tmp_path_factory.mktemp("palm") / "run")
    population = Population.load(mini_archive)
    tiny = {"iterations": 2, "num_envs": 4, "epochs": 1, "minibatches": 2, "checkpoint_every": 1}
    learner = get_learner("palm")(make_config("palm", tiny))
    learner.train(population, run_dir)
    return population, learner, run_dir


@pytest.fixture(scope="session")
def smoke_run(mini_archive, tmp_path_factory):
    """The smoke preset run once for the suite (one worker, the session's population): (results
    directory, report). Tests read it; one that writes there only reruns the finished preset."""
    import shutil

    from experiments.pipeline import run_preset

    out = tmp_path_factory.mktemp("smoke") / "results"
    (out / "populations").mkdir(parents=True)
    shutil.copytree(mini_archive, out / "populations" / "itch-mini")
    return out, run_preset("smoke", str(out), workers=1)


def kill_after_checkpoint(code: str, args: list[str], run_dir, min_step: int = 2, timeout: float = 120.0) -> int:
    """Run ``python -c code *args`` until its checkpoint reaches ``min_step``, SIGKILL it, return the step."""
    import json
    import os
    import signal
    import subprocess
    import sys
    import time

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    proc = subprocess.Popen([sys.executable, "-c", code, *args], cwd=root)
    latest = run_dir / "checkpoints" / "latest.json"
    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None:
        if latest.exists() and json.loads(latest.read_text())["step"] >= min_step:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    return json.loads(latest.read_text())["step"]


ACME_LEARNER = """
import dataclasses

from torch import nn

from learners.model import FeatureActor, RobotModel
from learners.trainer import TrainedLearner, TrainerConfig


@dataclasses.dataclass
class AcmeArch:
    window: int = 2  #: history steps the policy reads, flattened
    hidden: int = 16  #: policy and critic hidden size


@dataclasses.dataclass
class AcmeConfig(AcmeArch, TrainerConfig):
    pass


class FlatWindow(nn.Module):
    def forward(self, history, observation):
        return history.flatten(1)


class AcmeModel(RobotModel):
    arch_class = AcmeArch
    in_keys = ("history", "observation")

    def __init__(self, config):
        super().__init__(config)
        features = FeatureActor(FlatWindow(), config.window * config.entry_dim, config.hidden, config.robot_act_dim)
        self._finish(features, config.hidden)


class AcmeLearner(TrainedLearner):
    name = "acme"
    config_class = AcmeConfig
    model_class = AcmeModel
"""


@pytest.fixture
def third_party(tmp_path, monkeypatch):
    """A package installed beside ours that declares a learner in the entry-point group: a small
    history-reading learner on the shared trainer, written without touching this project's files."""
    import sys

    root = tmp_path / "site"
    package = root / "acme_learners"
    package.mkdir(parents=True)
    (package / "__init__.py").write_text(ACME_LEARNER)
    dist = root / "acme_learners-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: acme-learners\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[assistive_marl.learners]\nacme = acme_learners:AcmeLearner\n")
    monkeypatch.syspath_prepend(str(root))
    monkeypatch.setenv("PYTHONPATH", str(root))  # for subprocesses
    yield str(root)
    sys.modules.pop("acme_learners", None)


@pytest.fixture(scope="session")
def ray_cluster(tmp_path_factory):
    """One local Ray cluster for the suite, started from a clean environment (none of the pinned CPU
    paths, no scene budget), so that what its workers get comes through ``ray_session``'s runtime_env
    alone. Yields its address (HEAD:PORT)."""
    import os
    import socket
    import subprocess
    import sys

    pytest.importorskip("ray")
    from assistive_marl.determinism import NATIVE_VARIABLE, PINNED_CPU_PATHS
    from assistive_marl.vector import SCENE_BUDGET_VARIABLE

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    clean = {k: v for k, v in os.environ.items() if k not in (*PINNED_CPU_PATHS, NATIVE_VARIABLE, SCENE_BUDGET_VARIABLE)}
    ray = os.path.join(os.path.dirname(sys.executable), "ray")
    temp = str(tmp_path_factory.mktemp("ray"))
    subprocess.run([ray, "start", "--head", "--port", str(port), "--num-cpus", "2", "--include-dashboard", "false",
                    "--temp-dir", temp, "--disable-usage-stats"], env=clean, check=True, capture_output=True, timeout=120)
    try:
        yield f"127.0.0.1:{port}"
    finally:
        subprocess.run([ray, "stop", "--force"], env=clean, capture_output=True, timeout=120)
