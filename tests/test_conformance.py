"""One conformance test over every registered learner, and over the plug-in of the entry-point test:
train a few iterations on itch-mini, load in a fresh process, act, evaluate, adapt, read the latent,
and forget the history between humans."""

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("torchrl")

from learners.api import RobotPolicy, get_learner, list_learners, load_policy, make_config  # noqa: E402
from learners.evaluation import member_evaluation  # noqa: E402
from learners.frozen import FrozenHumanVectorEnv  # noqa: E402
from learners.mixed_draws import PopulationUnion  # noqa: E402
from partner_draws import RenamedDraw  # noqa: E402
from populations.archive import Population  # noqa: E402

TINY = {"iterations": 2, "num_envs": 4, "epochs": 1, "minibatches": 2, "checkpoint_every": 1, "adapter_iterations": 2,
        "gate_iterations": 3, "gate_own_scenes": 4, "gate_stranger_scenes": 4,
        # rma-gate's default: a gate's strangers' member without the teachers of "transferable"; a coarse task grid
        "strangers_member": "rma", "known_people_tasks": 12}

MEMBERS = 4  #: the members the save / load check plays: all of itch-mini's, the first of the reacher's 64

FRESH_PROCESS = (  # one process loads every run: the returns of each policy, as it plays from its files alone
    "import json, sys\n"
    "from learners.api import load_policy\n"
    "from learners.evaluation import member_evaluation\n"
    "from populations.archive import Population\n"
    "population = Population.load(sys.argv[1])\n"
    "members = population.members()[:int(sys.argv[2])]\n"
    "print(json.dumps({run: member_evaluation(population, members, load_policy(run), episodes=1).returns.tolist()\n"
    "                  for run in sys.argv[3:]}))\n"
)


def _fresh_returns(archive: str, run_dirs: list[str]) -> dict[str, np.ndarray]:
    out = subprocess.run([sys.executable, "-c", FRESH_PROCESS, archive, str(MEMBERS), *run_dirs], capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    return {run: np.array(returns) for run, returns in json.loads(out.stdout.strip().splitlines()[-1]).items()}


def _config(name: str) -> dict:
    accepted = {f.name for f in dataclasses.fields(get_learner(name).config_class)}
    return {k: v for k, v in TINY.items() if k in accepted}


def _privileged(policy) -> bool:
    return getattr(policy, "reads_scenes", False)  # the references read the scenes: they act only inside a rollout


def _train(name: str, archive: str, run_dir: str):
    learner = get_learner(name)(make_config(name, {**_config(name), "seed": 1}))
    population = Population.load(archive)
    if learner.needs_partners:  # a learner that trains only with partner draws: the draw beside itself renamed
        population = PopulationUnion([population, RenamedDraw(population, "partner")])
    assert isinstance(learner.train(population, run_dir), RobotPolicy)
    return learner


def conformance(name: str, archive: str, run_dir: str, learner=None, fresh: np.ndarray | None = None) -> None:
    """``learner`` / ``fresh``: the learner already trained in ``run_dir`` and its returns from a fresh process."""
    population = Population.load(archive)
    learner = learner or _train(name, archive, run_dir)

    # save / load: the run directory alone rebuilds the policy, in a process that never trained it
    policy = load_policy(run_dir)
    assert isinstance(policy, RobotPolicy)
    fresh = _fresh_returns(archive, [run_dir])[run_dir] if fresh is None else fresh
    here = member_evaluation(population, population.members()[:MEMBERS], policy, episodes=1).returns
    np.testing.assert_allclose(fresh, here, rtol=1e-6, atol=1e-6)
    assert np.isfinite(here).all()

    # act / observe / latent, and a reset forgets the history: the first action after reset(B) is a fresh policy's
    if not _privileged(policy):
        env = FrozenHumanVectorEnv(population, "train", 1)
        obs_dim, human_dim, robot_dim = env.robot_obs_dim, env.human_action_dim, env.robot_action_dim
        env.close()
        rng = np.random.default_rng(0)
        observations = rng.normal(size=(5, 3, obs_dim)).astype(np.float32)
        policy.reset(3)
        first = policy.act(observations[0])
        assert first.shape == (3, robot_dim) and np.isfinite(first).all() and np.abs(first).max() <= 1.0
        latent = policy.latent()
        assert latent is None or (latent.shape[0] == 3 and np.isfinite(latent).all())
        for obs in observations[1:]:
            action = policy.act(obs)
            policy.observe(rng.uniform(-1, 1, (3, human_dim)), action)
        policy.reset(3)
        np.testing.assert_array_equal(policy.act(observations[0]), first)

    # evaluate, adapt (every adapter that applies gives a new policy and leaves the trained one as it was)
    from learners.adapters import RunFacts, make_adapter

    member = population.members("test")[0]
    before = member_evaluation(population, [member], policy, episodes=1).returns
    run = RunFacts(seed=learner.config.seed, config=learner.config)
    for adapter in (make_adapter("algorithm2", {"episodes": 2, "select_members": 1}), make_adapter("online-offset")):
        if not adapter.applies_to(policy):
            continue
        state = adapter.prepare(policy, population, run)
        assert isinstance(adapter.record(state), dict)
        adapted = adapter.adapt(policy, state, None if adapter.kind == "within" else member)
        assert isinstance(adapted, RobotPolicy) and adapted is not policy
        assert np.isfinite(member_evaluation(population, [member], adapted, episodes=1).returns).all()
    np.testing.assert_array_equal(member_evaluation(population, [member], policy, episodes=1).returns, before)


def _archive_for(name: str, mini_archive: str) -> str:
    """itch-mini, or for a learner that refuses the itch env's people the shipped reacher-far population."""
    if get_learner(name).env_refusal(Population.load(mini_archive).env_id) is None:
        return mini_archive
    from populations.zoo import zoo_path

    return zoo_path("reacher-far")


@pytest.fixture(scope="module")
def registered_runs(mini_archive, tmp_path_factory):
    """Every registered learner trained once, and the runs of each archive loaded in one fresh process."""
    root = tmp_path_factory.mktemp("conformance")
    archives = {name: _archive_for(name, mini_archive) for name in list_learners()}
    learners = {name: _train(name, archives[name], str(root / name)) for name in list_learners()}
    fresh = {}
    for archive in set(archives.values()):
        fresh.update(_fresh_returns(archive, [str(root / name) for name in learners if archives[name] == archive]))
    return {name: (learner, str(root / name), fresh[str(root / name)], archives[name]) for name, learner in learners.items()}


@pytest.mark.parametrize("name", list_learners())
def test_registered_learner_conforms(name, registered_runs):
    learner, run_dir, fresh, archive = registered_runs[name]
    conformance(name, archive, run_dir, learner, fresh)


def test_a_learner_that_refuses_an_env_says_why(mini_archive):
    env_id = Population.load(mini_archive).env_id
    assert get_learner("palm").env_refusal(env_id) is None
    assert "human_core_from_robot" in get_learner("known-people-gate").env_refusal(env_id)
    assert get_learner("known-people-gate").env_refusal("AssistiveReacher-v1") is None


def test_plugin_learner_conforms(third_party, mini_archive, tmp_path):
    conformance("acme", mini_archive, str(tmp_path / "acme"))


def test_palm_latent_is_the_encoder_mean(mini_archive, tmp_path):
    import torch

    run_dir = str(tmp_path / "palm")
    get_learner("palm")(make_config("palm", _config("palm"))).train(Population.load(mini_archive), run_dir)
    policy = load_policy(run_dir)
    policy.reset(2)
    policy.act(np.ones((2, 25), dtype=np.float32))
    with torch.no_grad():
        mu = policy.model.encoder(policy.inputs[0], sample=False)[0].numpy()
    assert policy.latent().shape == (2, 4)
    # the latent is computed on a block of 32 rows placed by scene key (learners.rl.rows), this mu on 2 rows:
    # the same function, up to the matrix kernels' rounding for another batch size
    np.testing.assert_allclose(policy.latent(), mu, rtol=1e-6, atol=1e-7)
