"""Released env ids keep their behaviour (fingerprints in tests/data, see tests/frozen_envs.py), and
archives load without unpickling anything."""

import json
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import assistive_marl  # noqa: E402
from frozen_envs import PATH, fingerprint  # noqa: E402

with open(PATH, encoding="utf-8") as _handle:
    STORED = json.load(_handle)


def _same(a: dict, b: dict) -> bool:
    if a["steps"] != b["steps"] or set(a["observations"]) != set(b["observations"]):
        return False
    for t, agents in a["observations"].items():
        for agent, obs in agents.items():
            if not np.allclose(obs, b["observations"][t][agent], rtol=0, atol=1e-6):
                return False
    return all(abs(a["returns"][k] - b["returns"][k]) <= 1e-6 for k in a["returns"])


@pytest.mark.parametrize("env_id", assistive_marl.list_envs())
def test_a_released_id_behaves_as_it_did(env_id):
    assert env_id in STORED, f"{env_id}: no stored fingerprint; a new id adds one with `python tests/frozen_envs.py --write`"
    assert _same(fingerprint(env_id), STORED[env_id]), f"{env_id} changed behaviour: a released id is frozen, make a new version"


def test_the_fingerprint_sees_a_change():
    """Another seed's episode differs from the stored one: the comparison is not blind."""
    assert not _same(fingerprint("AssistiveReacher-v1", seed=1), STORED["AssistiveReacher-v1"])


def test_an_archive_loads_and_acts_without_pickle(monkeypatch):
    """Nothing is unpickled while a population loads or its humans and experts act: every unpickling
    entry point (pickle's and torch.load) raises here."""
    pytest.importorskip("torch")
    import pickle

    import torch

    def refuse(*args, **kwargs):
        raise AssertionError("something unpickled during Population.load")

    class Refused(pickle.Unpickler):
        def __init__(self, *args, **kwargs):
            refuse()

    for name in ("load", "loads"):
        monkeypatch.setattr(pickle, name, refuse)
    monkeypatch.setattr(pickle, "Unpickler", Refused)
    monkeypatch.setattr(torch, "load", refuse)
    from populations.archive import Population

    population = Population.load("zoo:reacher")
    member = population.members("test")[0]
    human, expert = population.human(member), population.expert(member)
    rng = np.random.default_rng(0)
    for policy in (human, expert):
        action = policy(rng.normal(size=(3, policy.obs_dim)).astype(np.float32))
        assert action.shape[0] == 3 and np.all(np.isfinite(action)) and np.all(np.abs(action) <= 1)


def test_an_archive_loads_without_torchrl_or_tensordict():
    """A frozen human needs torch and safetensors only: with torchrl and tensordict blocked, a zoo
    population loads and its humans act."""
    pytest.importorskip("torch")
    code = ("import sys\n"
            "for name in ('torchrl', 'tensordict'):\n    sys.modules[name] = None\n"
            "import numpy as np\n"
            "from populations.archive import Population\n"
            "population = Population.load('zoo:itch-d1')\n"
            "human = population.human(population.members('test')[0])\n"
            "print(human(np.zeros((2, human.obs_dim), np.float32)).shape)\n")
    import subprocess

    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip().splitlines()[-1] == "(2, 4)"  # two observations in, two 4-dim arm actions out
