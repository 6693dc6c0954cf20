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
    from populations.specs import load_spec

    out = tmp_path_factory.mktemp("pop") / "itch-mini"
    return build_population(load_spec("itch-mini"), str(out), backend="local", workers=1)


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
