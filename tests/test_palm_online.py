"""The online latent offset (learners.palm.online): a test per trait, on synthetic decoders and a
random PALM model (no environment)."""

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from learners.palm.modules import PALMModel, PALMNetConfig  # noqa: E402
from learners.palm.online import LatentOffsetPolicy, fit_offset  # noqa: E402
from learners.policy import TrainedPolicy  # noqa: E402


def _linear_decoder(weights: torch.Tensor) -> torch.nn.Module:
    decoder = torch.nn.Linear(weights.shape[1], weights.shape[0], bias=False)
    with torch.no_grad():
        decoder.weight.copy_(weights)
    return decoder


def test_the_offset_moves_to_a_planted_latent():
    # actions = W (mu_s + planted): with no prior the fit recovers the planted offset; with a prior of
    # weight c it stops at the ridge solution (W^T W + c I)^-1 W^T W planted, worked out here by hand
    gen = torch.Generator().manual_seed(0)
    weights = torch.randn(3, 2, generator=gen)
    decoder = _linear_decoder(weights)
    latents = torch.randn(2, 40, 2, generator=gen)
    planted = torch.tensor([[0.5, -0.3], [-0.2, 0.4]])
    actions = (latents + planted[:, None, :]) @ weights.T
    free = fit_offset(decoder, latents, actions, torch.zeros(2, 2), prior_weight=0.0, lr=0.05, steps=2000)
    torch.testing.assert_close(free, planted, atol=1e-4, rtol=0)
    c = 0.5
    gram = weights.T @ weights
    ridge = planted @ (torch.linalg.solve(gram + c * torch.eye(2), gram)).T
    shrunk = fit_offset(decoder, latents, actions, torch.zeros(2, 2), prior_weight=c, lr=0.05, steps=2000)
    torch.testing.assert_close(shrunk, ridge, atol=1e-4, rtol=0)
    assert (shrunk.norm(dim=-1) < planted.norm(dim=-1)).all()
    assert decoder.weight.equal(weights)  # the decoder is read, never changed


def test_a_mask_leaves_out_the_last_persons_actions():
    weights = torch.eye(2)
    decoder = _linear_decoder(weights)
    latents = torch.zeros(1, 4, 2)
    actions = torch.tensor([[[9.0, 9.0], [9.0, 9.0], [1.0, 0.0], [1.0, 0.0]]])  # the first two: another person
    mask = torch.tensor([[False, False, True, True]])
    fitted = fit_offset(decoder, latents, actions, torch.zeros(1, 2), prior_weight=0.0, lr=0.2, steps=500, mask=mask)
    torch.testing.assert_close(fitted, torch.tensor([[1.0, 0.0]]), atol=1e-4, rtol=0)


def _model() -> PALMModel:
    torch.manual_seed(0)
    return PALMModel(PALMNetConfig(obs_dim=6, human_act_dim=2, robot_act_dim=3))


def _play(policy, steps: int, seed: int = 1) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    policy.reset(3)
    actions = []
    for _ in range(steps):
        action = policy.act(rng.uniform(-1, 1, (3, 6)).astype(np.float32))
        policy.observe(rng.uniform(-1, 1, (3, 2)).astype(np.float32), action)
        actions.append(action)
    return actions


def test_without_steps_it_acts_as_palm_and_its_networks_stay_frozen():
    model = _model()
    frozen = {k: v.clone() for k, v in model.state_dict().items()}
    plain = _play(TrainedPolicy(model), 8)
    still = _play(LatentOffsetPolicy(model, lr=0.0), 8)
    for a, b in zip(plain, still):
        np.testing.assert_array_equal(a, b)  # a zero offset: PALM's actions, bit for bit
    moving = LatentOffsetPolicy(model, lr=0.5, steps=3, prior_weight=0.1)
    adapted = _play(moving, 8)
    assert not np.array_equal(adapted[-1], plain[-1]) and moving.offset.abs().sum() > 0
    for key, value in model.state_dict().items():
        assert value.equal(frozen[key]), key  # encoder, decoder and head untouched


def test_the_offset_stays_with_the_person_and_goes_with_a_new_one():
    policy = LatentOffsetPolicy(_model(), lr=0.5, steps=3, prior_weight=0.1)
    _play(policy, 5)
    kept = policy.offset.clone()
    policy.start_episode(np.array([False, True, False]))  # scene 1 meets a new person
    assert policy.offset[1].abs().sum() == 0 and policy.offset[[0, 2]].equal(kept[[0, 2]])
    assert policy.history.since.tolist() == [0, 5, 0]
    policy.start_episode(np.array([True, True, True]))  # everyone new (a new chunk of people): nothing kept
    assert policy.history.size == 0 and policy.offset.abs().sum() == 0
    copy = policy.fresh()
    assert copy.model is policy.model and copy.bias is policy.bias and copy.history.size == 0 and copy.lr == policy.lr


def test_the_relative_offset_subtracts_the_train_humans_offset_after_as_many_steps():
    model = _model()
    bias = torch.arange(8, dtype=torch.float32).reshape(2, 4) / 10  # after 1 step, after 2 steps (and on)
    policy = LatentOffsetPolicy(model, lr=0.0, bias=bias)  # no fit: the offset stays 0, only the bias acts
    rng = np.random.default_rng(2)
    policy.reset(3)
    for t in range(4):
        policy.act(rng.uniform(-1, 1, (3, 6)).astype(np.float32))
        expected = policy._last_mu - (0 if t == 0 else bias[min(t, 2) - 1])
        torch.testing.assert_close(torch.as_tensor(policy.latent()), expected)
        policy.observe(rng.uniform(-1, 1, (3, 2)).astype(np.float32), np.zeros((3, 3), np.float32))
