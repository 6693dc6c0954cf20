"""Memory across episodes (LILI, RILI): a scene keeps its human for K episodes, the memory files each
interaction and clears where the human changed, the losses by hand, and the defining trait: the
latent of the previous interaction predicts this one's reward better than a constant."""

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("torchrl")

from tensordict import TensorDict  # noqa: E402

from learners.api import get_learner, make_config  # noqa: E402
from learners.evaluation import member_evaluation  # noqa: E402
from learners.frozen import FrozenHumanVectorEnv  # noqa: E402
from learners.interactions import InteractionMemory, memory_entry_dim  # noqa: E402
from learners.lili import LILIConfig, LILILoss, LILIModel, LILINetConfig  # noqa: E402
from learners.rili import RILIConfig, RILILoss, RILIModel, RILINetConfig  # noqa: E402
from learners.rollout import play_interactions  # noqa: E402
from learners.policy import TrainedPolicy  # noqa: E402
from populations.archive import Population  # noqa: E402

OBS, HUMAN, ROBOT = 3, 2, 2


def test_scenes_keep_their_member_for_k_episodes(mini_archive):
    env = FrozenHumanVectorEnv(Population.load(mini_archive), "train", 3, seed=0, episodes_per_member=3)
    news = []
    for episode in range(7):
        _, info = env.reset(seed=episode)
        news.append(info["new_member"].copy())
        if episode:
            kept = ~info["new_member"]
            np.testing.assert_array_equal(info["member"][kept], members[kept])
        members = info["member"].copy()
        _, _, _, _, step_info = env.step(np.zeros((3, env.robot_action_dim)))
        assert not step_info["new_member"].any()
    env.close()
    news = np.array(news)
    # staggered: scene j keeps its first member 3 - j episodes, then every 3
    np.testing.assert_array_equal(news[:, 0], [1, 0, 0, 1, 0, 0, 1])
    np.testing.assert_array_equal(news[:, 1], [1, 0, 1, 0, 0, 1, 0])
    np.testing.assert_array_equal(news[:, 2], [1, 1, 0, 0, 1, 0, 0])


def test_assigned_members_are_new_only_when_they_change(mini_archive):
    env = FrozenHumanVectorEnv(Population.load(mini_archive), "train", 2, seed=0)
    assert env.reset(assign=[0, 1])[1]["new_member"].tolist() == [True, True]
    assert env.reset(assign=[0, 1])[1]["new_member"].tolist() == [False, False]
    assert env.reset(assign=[0, 2])[1]["new_member"].tolist() == [False, True]
    assert env.reset()[1]["new_member"].tolist() == [True, True]  # back to drawing (K = 1): always new
    env.close()
    with pytest.raises(ValueError, match="episodes_per_member"):
        FrozenHumanVectorEnv(Population.load(mini_archive), "train", 1, episodes_per_member=0)


def test_memory_files_interactions_and_clears_new_humans():
    memory = InteractionMemory(2, interactions=2, steps=3, obs_dim=OBS, human_act_dim=HUMAN, robot_act_dim=ROBOT)
    for t in range(5):  # steps 0..4: the summary keeps 0, 2, 4
        memory.push(torch.full((2, OBS), float(t)))
        memory.record(torch.full((2, HUMAN), 10.0 + t), torch.full((2, ROBOT), 20.0 + t))
        memory.record_reward(torch.tensor([100.0 + t, 200.0 + t]))
    assert memory.tensor().abs().sum() == 0  # nothing filed during the episode
    memory.start_episode(np.array([False, False]))
    m = memory.tensor()
    assert m.shape == (2, 2, 3, OBS + HUMAN + ROBOT + 2)
    assert m[:, 0].abs().sum() == 0  # the older slot is still empty
    np.testing.assert_array_equal(m[0, 1, :, 0], [0.0, 2.0, 4.0])
    np.testing.assert_array_equal(m[0, 1, :, OBS], [10.0, 12.0, 14.0])
    np.testing.assert_array_equal(m[0, 1, :, OBS + HUMAN], [20.0, 22.0, 24.0])
    np.testing.assert_array_equal(m[1, 1, :, -2], [200.0, 202.0, 204.0])
    np.testing.assert_array_equal(m[:, 1, :, -1], np.ones((2, 3)))
    memory.push(torch.zeros(2, OBS))
    memory.start_episode(np.array([True, False]))  # scene 0's human changed: forgotten; scene 1 keeps both
    m = memory.tensor()
    assert m[0].abs().sum() == 0
    np.testing.assert_array_equal(m[1, 0, :, -2], [200.0, 202.0, 204.0])
    np.testing.assert_array_equal(m[1, 1, :, -1], np.ones(3))


def test_a_memory_restored_mid_way_files_the_same_interactions():
    """A checkpoint between two episodes: the restored memory files the pending episode as the
    original does (the state is a copy: recording on after it changes neither)."""
    def played(memory, t0):
        for t in range(t0, t0 + 3):
            memory.push(torch.full((2, OBS), float(t)))
            memory.record(torch.full((2, HUMAN), 10.0 + t), torch.full((2, ROBOT), 20.0 + t))
            memory.record_reward(torch.tensor([100.0 + t, 200.0 + t]))

    sizes = dict(interactions=2, steps=3, obs_dim=OBS, human_act_dim=HUMAN, robot_act_dim=ROBOT)
    original = InteractionMemory(2, **sizes)
    played(original, 0)
    original.start_episode(np.array([False, False]))
    played(original, 3)  # pending, not yet filed
    restored = InteractionMemory(2, **sizes)
    restored.restore(original.state())
    assert restored.state()["episode"].shape == (2, 3, OBS + HUMAN + ROBOT + 1)
    for memory in (original, restored):
        memory.start_episode(np.array([True, False]))
    assert torch.equal(original.tensor(), restored.tensor())
    with pytest.raises(ValueError, match="expected a memory of shape"):
        InteractionMemory(3, **sizes).restore(original.state())


def test_a_restored_schedule_meets_the_same_members(mini_archive):
    population = Population.load(mini_archive)
    straight = FrozenHumanVectorEnv(population, "train", 3, episodes_per_member=3)
    for episode in range(2):
        straight.reset(seed=episode)
    resumed = FrozenHumanVectorEnv(population, "train", 3, episodes_per_member=3, vector=straight.vector)
    resumed.restore_schedule(straight.schedule_state())
    for episode in range(2, 6):  # the scenes keep (and then change) their members as the uninterrupted env's do
        a, b = straight.reset(seed=episode)[1], resumed.reset(seed=episode)[1]
        np.testing.assert_array_equal(a["member"], b["member"])
        np.testing.assert_array_equal(a["new_member"], b["new_member"])
    fresh = FrozenHumanVectorEnv(population, "train", 3, episodes_per_member=3, vector=straight.vector)
    assert fresh.reset(seed=2)[1]["new_member"].all()  # without it: every scene starts on a new member
    with pytest.raises(ValueError, match="expected shape \\(3,\\)"):
        resumed.restore_schedule({"assigned": np.zeros(2, np.int64), "episodes_left": np.zeros(2, np.int64)})
    straight.close()


def test_rollout_state_refuses_a_memory_rollout_in_several_chunks(mini_archive):
    """The schedule a checkpoint carries is one env's: a memory learner's rollout split into chunks
    (not what training_pool builds) is an error, not a checkpoint that resumes elsewhere."""
    from types import SimpleNamespace
    from learners.rollout import ScenePool
    from learners.trainer import rollout_state
    pool = ScenePool(Population.load(mini_archive), "train", 4, budget=2, episodes_per_member=3)
    with pytest.raises(ValueError, match="needs its 4 scenes in one chunk"):
        rollout_state(pool, SimpleNamespace(memory=InteractionMemory(4, 3, 5, OBS, HUMAN, ROBOT)))
    assert rollout_state(pool, SimpleNamespace(memory=None)) == {}
    pool.env.close()


def _batch(n, net, memory, reward, seed=0):
    g = torch.Generator().manual_seed(seed)
    return TensorDict({
        "memory": memory, "observation": torch.randn(n, net.obs_dim, generator=g),
        "action": torch.rand(n, net.robot_act_dim, generator=g) * 2 - 1,
        "reward": reward.reshape(n, 1), "next_observation": torch.randn(n, net.obs_dim, generator=g),
    }, batch_size=[n])


def _memory(n, net, interactions, reward, present=True, seed=1, noise=1.0):
    entry = memory_entry_dim(net.obs_dim, net.human_act_dim, net.robot_act_dim)
    m = torch.zeros(n, interactions, net.memory_steps, entry)
    m[..., :-2] = noise * torch.randn(n, interactions, net.memory_steps, entry - 2, generator=torch.Generator().manual_seed(seed))
    m[..., -2] = reward.reshape(n, 1, 1)
    m[..., -1] = float(present)
    return m


def _zero_last_layer(mlp):
    last = [m for m in mlp if isinstance(m, torch.nn.Linear)][-1]
    torch.nn.init.zeros_(last.weight)
    torch.nn.init.zeros_(last.bias)


def test_lili_loss_by_hand():
    net = LILINetConfig(OBS, HUMAN, ROBOT, memory_steps=2, latent_dim=2, encoder_hidden=8, policy_hidden=8)
    model = LILIModel(net)
    loss = LILILoss(model, LILIConfig(lambda_pred=0.5))
    _zero_last_layer(model.decoder)  # the decoder predicts 0: the loss is lambda * the mean square of the targets
    reward = torch.tensor([1.0, -2.0])
    batch = _batch(2, net, _memory(2, net, 1, reward), reward)
    target = torch.cat((reward.reshape(2, 1), batch["next_observation"]), dim=-1)
    expected = 0.5 * float(target.pow(2).mean())
    out = _own_terms(loss, batch)
    assert out["loss_lili"].item() == pytest.approx(expected, rel=1e-6)
    assert out["reward_error"].item() == pytest.approx((1.0 + 4.0) / 2, rel=1e-6)


def test_rili_loss_by_hand():
    net = RILINetConfig(OBS, HUMAN, ROBOT, memory_interactions=2, memory_steps=2, latent_dim=2, encoder_hidden=8, policy_hidden=8)
    model = RILIModel(net)
    loss = RILILoss(model, RILIConfig(lambda_pred=0.5, kl_coeff=0.5))
    _zero_last_layer(model.decoder)
    _zero_last_layer(model.parts.partner)  # p = N(0, I): its KL is 0
    reward = torch.tensor([1.0, 3.0])
    memory = _memory(2, net, 2, torch.tensor([2.0, -1.0]))
    memory[1, -1, 1, -1] = 0.0  # one remembered step absent: left out of the reconstruction
    batch = _batch(2, net, memory, reward)
    out = _own_terms(loss, batch)
    recon = (4.0 + 4.0 + 1.0) / 3  # the present memory rewards 2, 2, -1 (decoded as 0)
    pred = (1.0 + 9.0) / 2
    assert out["recon"].item() == pytest.approx(recon, rel=1e-6)
    assert out["pred"].item() == pytest.approx(pred, rel=1e-6)
    assert out["kl"].item() == pytest.approx(0.0, abs=1e-6)
    assert out["loss_rili"].item() == pytest.approx(0.5 * (recon + pred), rel=1e-6)


def _own_terms(loss, batch):
    """A loss module's own terms on a batch without PPO's keys: its forward with the PPO + BC part
    (the base class's forward) skipped."""
    base = type(loss).__mro__[1]
    saved = base.forward
    try:
        base.forward = lambda self, td: TensorDict({}, batch_size=[])
        return loss(batch)
    finally:
        base.forward = saved


@pytest.mark.parametrize("which", ["lili", "rili"])
def test_the_previous_interaction_predicts_the_reward(which):
    """Each sample's reward is a constant c of its human, shown in the remembered interaction; trained
    on its loss alone, the decoder's error from the latent falls far below the constant predictor's
    (the variance of c) on humans it never saw; with the memory absent (a first meeting) it cannot."""
    torch.manual_seed(0)
    n = 1024
    c = torch.rand(n) * 2 - 1
    errors = {}
    for present in (True, False):
        if which == "lili":
            net = LILINetConfig(OBS, HUMAN, ROBOT, memory_steps=3, latent_dim=4, encoder_hidden=32, policy_hidden=8)
            model, interactions = LILIModel(net), 1
            loss = LILILoss(model, LILIConfig(lambda_pred=1.0))
            key = "reward_error"
        else:
            net = RILINetConfig(OBS, HUMAN, ROBOT, memory_interactions=2, memory_steps=3, latent_dim=4, encoder_hidden=32, policy_hidden=8)
            model, interactions = RILIModel(net), 2
            loss = RILILoss(model, RILIConfig(lambda_pred=1.0))
            key = "pred"
        batch = _batch(n, net, _memory(n, net, interactions, c, present, noise=0.1), c)
        optimizer = torch.optim.Adam(loss.parameters(), lr=3e-3)  # the PPO part is skipped: only its own terms' gradients
        for _ in range(400):
            out = _own_terms(loss, batch)
            term = out["loss_lili" if which == "lili" else "loss_rili"]
            optimizer.zero_grad()
            term.backward()
            optimizer.step()
        fresh = torch.rand(n, generator=torch.Generator().manual_seed(7)) * 2 - 1  # humans it never saw
        held_out = _batch(n, net, _memory(n, net, interactions, fresh, present, seed=8, noise=0.1), fresh, seed=9)
        with torch.no_grad():
            errors[present] = float(_own_terms(loss, held_out)[key]) / float(fresh.var())
    assert errors[True] < 0.2, errors  # error / the constant predictor's, on held-out humans
    assert errors[False] > 0.8, errors


@pytest.mark.parametrize("name", ["lili", "rili"])
def test_memory_carries_over_episodes_and_resets_between_humans(name, mini_archive, tmp_path):
    population = Population.load(mini_archive)
    config = make_config(name, {"iterations": 2, "num_envs": 4, "epochs": 1, "minibatches": 2, "checkpoint_every": 1})
    policy = get_learner(name)(config).train(population, str(tmp_path / name))
    assert isinstance(policy, TrainedPolicy) and policy.interactions == config.interactions
    env = FrozenHumanVectorEnv(population, "train", 2, seed=0)
    seen = []
    play_interactions(env, policy, seed=0, assign=[0, 1], on_step=lambda s: seen.append((s.interaction, policy.inputs[0].clone())))
    first = [m for k, m in seen if k == 0]
    later = [m for k, m in seen if k == config.interactions - 1]
    assert all(m.abs().sum() == 0 for m in first)  # a first meeting remembers nothing
    assert all((m[:, -1, :, -1] == 1).all() for m in later)  # the last one remembers the one before
    memory_full = later[-1]
    seen.clear()
    play_interactions(env, policy, seed=0, assign=[0, 2], on_step=lambda s: seen.append((s.interaction, policy.inputs[0].clone())))
    start = seen[0][1]
    assert start[1].abs().sum() == 0 and start[0].abs().sum() > 0  # scene 1 met a new human: forgotten; scene 0 kept
    assert memory_full[0].abs().sum() > 0
    env.close()
    evaluation = member_evaluation(population, population.members("test"), policy, episodes=1)
    assert evaluation.interaction_returns.shape == (1, config.interactions)
    np.testing.assert_allclose(evaluation.returns, evaluation.interaction_returns.mean(axis=1))


