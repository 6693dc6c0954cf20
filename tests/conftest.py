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
