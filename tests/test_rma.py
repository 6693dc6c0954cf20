"""RMA's defining trait: phase 2 regresses the adaptation module onto the phase-1 latent of the
privileged factors, and its factors are the member's condition (param) or its id (one-hot)."""

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("torchrl")

from learners.api import get_learner, load_policy, make_config  # noqa: E402
from learners.frozen import FrozenHumanVectorEnv  # noqa: E402
from learners.rl.logger import read_log  # noqa: E402
from learners.rma import RMAModel, RMANetConfig  # noqa: E402
from populations.archive import Population  # noqa: E402

TINY = {"iterations": 2, "num_envs": 4, "epochs": 1, "minibatches": 2, "checkpoint_every": 1}


def _gap(policy, population, seed):
    """Mean squared distance between phi(window) and mu(e) over one episode of the train members."""
    env = FrozenHumanVectorEnv(population, "train", 4, seed=seed)
    obs, _ = env.reset(seed=seed)
    policy.reset(4)
    gaps = []
    for _ in range(env.max_steps):
        action = policy.act(obs)
        with torch.no_grad():
            target = policy.model.factor_encoder(policy.model.factors(env.privileged()))
        gaps.append(float((torch.as_tensor(policy.latent()) - target).pow(2).sum(-1).mean()))
        obs, _, _, _, info = env.step(action)
        policy.observe(info["human_action"], action)
    env.close()
    return float(np.mean(gaps))


def test_phase_two_regresses_toward_the_phase_one_latent(mini_archive, tmp_path):
    population = Population.load(mini_archive)
    run_dir = str(tmp_path / "rma")
    config = make_config("rma-param", {**TINY, "adapter_iterations": 12, "adapter_lr": 3e-3})
    get_learner("rma-param")(config).train(population, run_dir)
    rows = read_log(f"{run_dir}/adapter_log.csv")
    assert [int(r["iteration"]) for r in rows] == list(range(12))
    assert float(rows[-1]["last"]) < 0.5 * float(rows[0]["first"])  # the regression loss falls
    adapted = load_policy(run_dir)
    untrained = load_policy(run_dir)
    untrained.model.adapter.load_state_dict(RMAModel(adapted.model.net_config).adapter.state_dict())
    assert _gap(adapted, population, seed=5) < 0.5 * _gap(untrained, population, seed=5)  # and the adapted z approaches mu(e)


def test_factors_are_the_condition_or_the_member_id():
    privileged = {"task": np.array([[0.1, 0.2], [0.3, 0.4]], dtype=np.float32),
                  "human_action_penalty": np.array([0.5, 3.0], dtype=np.float32), "member": np.array([2, 0])}
    param = RMAModel(RMANetConfig(6, 2, 3, factors="param", task_dim=2, members=3))
    np.testing.assert_allclose(param.factors(privileged).numpy(), [[0.1, 0.2, 0.5], [0.3, 0.4, 3.0]])
    onehot = RMAModel(RMANetConfig(6, 2, 3, factors="onehot", task_dim=2, members=3))
    np.testing.assert_array_equal(onehot.factors(privileged).numpy(), [[0, 0, 1], [1, 0, 0]])
    with pytest.raises(ValueError, match="factors: expected 'param' or 'onehot'"):
        RMAModel(RMANetConfig(6, 2, 3, factors="both", task_dim=2))


def test_the_deployed_policy_never_reads_the_factors(mini_archive, tmp_path):
    run_dir = str(tmp_path / "rma1")
    get_learner("rma-onehot")(make_config("rma-onehot", {**TINY, "adapter_iterations": 1})).train(Population.load(mini_archive), run_dir)
    policy = load_policy(run_dir)
    assert policy.model.in_keys == ("history", "observation")
    policy.reset(2)
    action = policy.act(np.zeros((2, 25), dtype=np.float32))
    # at an episode's start the window is 3 rows of padding and (o_0, 0, 0): with o_0 = 0, all zeros
    window, observation = torch.zeros(2, 4, 25 + 4 + 7), torch.zeros(2, 25)
    assert torch.equal(policy.inputs[0], window)
    with torch.no_grad():  # z = phi(window) and pi(o, z): nothing else reaches the student's action
        z = policy.model.adapter(window)
        features = torch.cat((observation, z), dim=-1)
        expected = torch.tanh(policy.model.actor_net.head(features)[0])
    torch.testing.assert_close(torch.as_tensor(policy.latent()), z)
    torch.testing.assert_close(torch.as_tensor(action), expected)
