"""The collectors' SamplingPolicy and the frozen policies play exactly TorchRL's TanhNormal actor."""

import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("torchrl")

from tensordict import TensorDict  # noqa: E402
from torchrl.modules import TanhNormal  # noqa: E402

from learners.rl.mlp import deterministic_action, sample_tanh_normal  # noqa: E402
from learners.rl.networks import MLPConfig, SamplingPolicy, actor_mlp, make_actor  # noqa: E402


def test_sampled_log_prob_matches_tanh_normal():
    torch.manual_seed(0)
    raw_loc = torch.randn(4096, 3) * 2
    scale = torch.rand(4096, 3) * 0.8 + 0.05
    action, log_prob = sample_tanh_normal(raw_loc, scale)
    reference = TanhNormal(raw_loc, scale, low=-1.0, high=1.0)
    inside = (action.abs() < 0.999).all(-1)  # away from saturation, where atanh(action) is exact
    assert inside.float().mean() > 0.8
    torch.testing.assert_close(log_prob[inside], reference.log_prob(action)[inside], atol=2e-3, rtol=1e-4)
    assert action.abs().max() < 1.0


def test_sample_distribution_matches_tanh_normal():
    torch.manual_seed(1)
    raw_loc = torch.full((50_000, 1), 0.7)
    scale = torch.full((50_000, 1), 0.4)
    ours, _ = sample_tanh_normal(raw_loc, scale)
    theirs = TanhNormal(raw_loc, scale, low=-1.0, high=1.0).sample()
    assert abs(float(ours.mean() - theirs.mean())) < 0.01
    assert abs(float(ours.std() - theirs.std())) < 0.01


def test_deterministic_action_is_tanh_normal_deterministic_sample():
    actor = make_actor("robot", MLPConfig(5, 4, (8,)))
    obs = torch.randn(16, 1, 5) * 3
    td = TensorDict({"robot": TensorDict({"observation": obs}, batch_size=(16, 1))}, batch_size=(16,))
    dist = actor.get_dist(td)
    torch.testing.assert_close(deterministic_action(actor_mlp(actor), obs), dist.deterministic_sample)
    policy = SamplingPolicy({"robot": actor}, deterministic=True)
    torch.testing.assert_close(policy(td.clone())["robot", "action"], dist.deterministic_sample)


def test_sampling_policy_log_prob_is_what_the_loss_recomputes():
    torch.manual_seed(2)
    actor = make_actor("human", MLPConfig(6, 4, (16,)))
    td = TensorDict({"human": TensorDict({"observation": torch.randn(64, 1, 6)}, batch_size=(64, 1))}, batch_size=(64,))
    out = SamplingPolicy({"human": actor})(td.clone())
    recomputed = actor.get_dist(out).log_prob(out["human", "action"])
    torch.testing.assert_close(out["human", "action_log_prob"], recomputed, atol=2e-3, rtol=1e-4)
