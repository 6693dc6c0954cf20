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



def test_an_adapter_fitted_with_partners_meets_every_draw_while_the_policy_trains_with_the_own(mini_archive, tmp_path, monkeypatch):
    import learners.rma as rma
    from learners.mixed_draws import PopulationUnion
    from partner_draws import RenamedDraw, log_rows, other_people

    population = Population.load(mini_archive)
    union = PopulationUnion([population, RenamedDraw(population, "stranger", human=other_people)])
    met, pool = [], rma.ScenePool
    monkeypatch.setattr(rma, "ScenePool", lambda people, *args, **kwargs: met.append(people) or pool(people, *args, **kwargs))
    knobs = {**TINY, "adapter_iterations": 2}
    get_learner("rma-param")(make_config("rma-param", {**knobs, "adapter_people": "partners"})).train(union, str(tmp_path / "partners"))
    assert met == [union]  # phase 2's rollouts: every draw's people
    get_learner("rma-param")(make_config("rma-param", knobs)).train(population, str(tmp_path / "own"))
    assert met == [union, population]

    # phase 1 is the rma-param run on the own draw alone, step for step; phase 2 fits phi on other data
    assert log_rows(tmp_path / "partners" / "log.csv") == log_rows(tmp_path / "own" / "log.csv")
    partners, own = log_rows(tmp_path / "partners" / "adapter_log.csv"), log_rows(tmp_path / "own" / "adapter_log.csv")
    assert len(partners) == len(own) == 2 and partners != own
    assert load_policy(str(tmp_path / "partners")).model.in_keys == ("history", "observation")


def test_an_adapter_with_partners_is_refused_without_draws_or_with_member_ids(mini_archive, tmp_path):
    population = Population.load(mini_archive)
    with pytest.raises(ValueError, match="expects the humans of several population draws"):
        get_learner("rma-param")(make_config("rma-param", {**TINY, "adapter_people": "partners"})).train(population, str(tmp_path / "a"))
    with pytest.raises(ValueError, match="a member id does not"):
        get_learner("rma-onehot")(make_config("rma-onehot", {**TINY, "adapter_people": "partners"})).train(population, str(tmp_path / "b"))
    with pytest.raises(ValueError, match="adapter_people"):
        make_config("rma-param", {**TINY, "adapter_people": "everyone"})


def test_the_teacher_is_phase_one_acting_on_the_true_factors(mini_archive, tmp_path):
    from partner_draws import log_rows

    population = Population.load(mini_archive)
    get_learner("rma-teacher")(make_config("rma-teacher", TINY)).train(population, str(tmp_path / "teacher"))
    get_learner("rma-param")(make_config("rma-param", {**TINY, "adapter_iterations": 1})).train(population, str(tmp_path / "param"))
    assert log_rows(tmp_path / "teacher" / "log.csv") == log_rows(tmp_path / "param" / "log.csv")  # rma-param's phase 1
    assert not (tmp_path / "teacher" / "adapter").exists()  # and no phase 2

    teacher = load_policy(str(tmp_path / "teacher"))
    env = FrozenHumanVectorEnv(population, "test", 3, seed=2)  # held-out task values: the factors come from the scenes
    obs, _ = env.reset(seed=2)
    teacher.attach(env)
    teacher.reset(3)
    action = teacher.act(obs)
    with torch.no_grad():
        z = teacher.model.factor_encoder(teacher.model.factors(env.privileged()))
        expected = torch.tanh(teacher.model.actor_net.head(torch.cat((torch.as_tensor(obs), z), dim=-1))[0])
    torch.testing.assert_close(torch.as_tensor(teacher.latent()), z)  # its latent is the true z
    torch.testing.assert_close(torch.as_tensor(action), expected)
    env.close()

    unattached = load_policy(str(tmp_path / "teacher"))
    with pytest.raises(ValueError, match="needs the scenes it plays attached"):
        unattached.act(obs)


def test_a_policy_memory_reads_the_history_window_and_none_is_rmas_policy():
    config = dict(obs_dim=6, human_act_dim=2, robot_act_dim=3, task_dim=2, window=8)
    plain, remembering = RMAModel(RMANetConfig(**config)), RMAModel(RMANetConfig(**config, policy_memory=5))
    assert plain.features.memory is None and plain.actor_net.feature_dim == 6 + 4  # pi(o_t, z): RMA's, as before
    assert remembering.actor_net.feature_dim == 6 + 4 + 5  # beside them the GRU's final state
    generator = torch.Generator().manual_seed(0)
    history, other = (torch.randn(3, 8, 11, generator=generator) for _ in range(2))
    observation, factors = torch.randn(3, 6, generator=generator), torch.randn(3, 3, generator=generator)
    with torch.no_grad():
        assert torch.equal(plain.actor_net(history, observation, factors)[0], plain.actor_net(other, observation, factors)[0])
        assert not torch.allclose(remembering.actor_net(history, observation, factors)[0],
                                  remembering.actor_net(other, observation, factors)[0])
        _, hidden = remembering.features.memory(history)  # the features are (o_t, z, the memory's last state)
        z = remembering.factor_encoder(factors)
        torch.testing.assert_close(remembering.features(history, observation, factors), torch.cat((observation, z, hidden[-1]), -1))


def test_a_teacher_with_memory_trains_saves_and_loads(mini_archive, tmp_path):
    population = Population.load(mini_archive)
    run_dir = str(tmp_path / "teacher")
    trained = get_learner("rma-teacher")(make_config("rma-teacher", {**TINY, "window": 6, "policy_memory": 8})).train(population, run_dir)
    loaded = load_policy(run_dir)
    assert loaded.model.net_config.policy_memory == 8 and loaded.model.features.memory.hidden_size == 8
    for name, value in trained.model.state_dict().items():
        torch.testing.assert_close(loaded.model.state_dict()[name], value)
