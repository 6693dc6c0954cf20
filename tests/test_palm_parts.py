"""PALM's parts against values worked out by hand: KL, prediction, behaviour cloning, history window."""

import math

import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("torchrl")

from tensordict import TensorDict  # noqa: E402
from tensordict.nn import TensorDictModule  # noqa: E402

from learners.history import HistoryWindow  # noqa: E402
from learners.objectives import BehaviourCloningLoss  # noqa: E402
from learners.palm.losses import PredictionLoss  # noqa: E402
from learners.rl.gaussian import kl_between, kl_to_standard_normal  # noqa: E402
from learners.palm.modules import ActionDecoder, HistoryEncoder, PALMNetConfig  # noqa: E402


def test_kl_of_a_known_gaussian():
    # mu = (1, 0), sigma = (1, 2): 0.5 * [(1 + 1 - 1 - 0) + (0 + 4 - 1 - ln 4)] = 2 - ln 2
    kl = kl_to_standard_normal(torch.tensor([[1.0, 0.0]]), torch.tensor([[0.0, math.log(2.0)]]))
    assert kl.item() == pytest.approx(2.0 - math.log(2.0), abs=1e-6)
    assert kl_to_standard_normal(torch.zeros(3, 4), torch.zeros(3, 4)).abs().max().item() == 0.0


def fixed_encoder_decoder(config):
    """Encoder whose heads ignore the history: mu = (1, 0, 0, 0), sigma = (1, 2, 1, 1); decoder outputs (0.2, -0.1)."""
    encoder, decoder = HistoryEncoder(config), ActionDecoder(config)
    with torch.no_grad():
        for head, bias in ((encoder.mu, [1.0, 0, 0, 0]), (encoder.log_sigma, [0.0, math.log(2.0), 0, 0])):
            head.weight.zero_()
            head.bias.copy_(torch.tensor(bias))
        last = decoder.net[-1]
        last.weight.zero_()
        last.bias.copy_(torch.tensor([0.2, -0.1]))
    return encoder.eval(), decoder


def test_prediction_loss_by_hand():
    config = PALMNetConfig(obs_dim=3, human_act_dim=2, robot_act_dim=1, latent_dim=4)
    encoder, decoder = fixed_encoder_decoder(config)
    batch = TensorDict(
        {"robot": {"history": torch.randn(2, 4, config.entry_dim)}, "human": {"action": torch.tensor([[0.5, 0.3], [0.2, -0.1]])}},
        batch_size=[2],
    )
    out = PredictionLoss(encoder, decoder, kl_coeff=0.1)(batch)
    # errors: (0.3^2 + 0.4^2) = 0.25 and 0 -> mean 0.125; KL = 2 - ln 2 for each sample, times 0.1
    assert out["loss_pred"].item() == pytest.approx(0.125, abs=1e-6)
    assert out["loss_kl"].item() == pytest.approx(0.1 * (2.0 - math.log(2.0)), abs=1e-6)


def test_behaviour_cloning_loss_by_hand():
    class Atanh(torch.nn.Module):  # an actor whose Gaussian mean is atanh of its input: its action is the input
        def forward(self, observation):
            return torch.atanh(observation), torch.ones_like(observation)

    batch = TensorDict({"observation": torch.tensor([[0.5, -0.5], [0.0, 0.0]]),
                        "robot": {"expert": torch.tensor([[1.0, 0.0], [0.0, 0.0]])}}, batch_size=[2])
    loss = BehaviourCloningLoss(TensorDictModule(Atanh(), in_keys=["observation"], out_keys=["loc", "scale"]))
    loss.set_keys(expert_action=("robot", "expert"))
    # (0.5^2 + 0.5^2) = 0.5 and 0 -> mean 0.25
    assert loss(batch)["loss_bc"].item() == pytest.approx(0.25, abs=1e-6)


def test_prediction_loss_trains_the_encoder_and_decoder():
    torch.manual_seed(0)
    config = PALMNetConfig(obs_dim=3, human_act_dim=2, robot_act_dim=1)
    encoder, decoder = HistoryEncoder(config), ActionDecoder(config)
    loss = PredictionLoss(encoder, decoder, kl_coeff=0.01)
    history = torch.randn(256, 4, config.entry_dim)
    target = torch.tanh(history[:, -1, :2])  # the next action is a function of the current observation
    batch = TensorDict({"robot": {"history": history}, "human": {"action": target}}, batch_size=[256])
    optimizer = torch.optim.Adam(loss.parameters(), lr=3e-3)
    first = loss(batch)["loss_pred"].item()
    for _ in range(200):
        out = loss(batch)
        optimizer.zero_grad()
        (out["loss_pred"] + out["loss_kl"]).backward()
        optimizer.step()
    assert loss(batch)["loss_pred"].item() < 0.5 * first


def test_history_window_current_zeros_padding_and_reset():
    window = HistoryWindow(num_envs=2, window=4, obs_dim=2, human_act_dim=1, robot_act_dim=1)
    first = window.push(torch.tensor([[1.0, 1.0], [2.0, 2.0]]))
    # episode start: three padding rows of zeros, then (o_0, 0, 0)
    assert first[:, :3].abs().sum() == 0
    assert first[0, 3].tolist() == [1.0, 1.0, 0.0, 0.0]
    window.record(torch.tensor([[0.5], [0.6]]), torch.tensor([[-0.5], [-0.6]]))
    second = window.push(torch.tensor([[3.0, 3.0], [4.0, 4.0]]))
    assert second[0, 2].tolist() == [1.0, 1.0, 0.5, -0.5]  # the past step carries its actions
    assert second[0, 3].tolist() == [3.0, 3.0, 0.0, 0.0]  # the current step's actions are zeros
    assert second[0, :2].abs().sum() == 0
    for t in range(5):  # the window slides: only the last 4 steps remain
        window.record(torch.full((2, 1), float(t)), torch.zeros(2, 1))
        latest = window.push(torch.full((2, 2), 10.0 + t))
    assert latest[0, :, 0].tolist() == [11.0, 12.0, 13.0, 14.0]
    window.reset()  # a new episode in every scene (the vector's scenes end their episodes together)
    assert window.buffer.abs().sum() == 0
    after = window.push(torch.tensor([[7.0, 7.0], [8.0, 8.0]]))
    assert after[:, :3].abs().sum() == 0 and after[1, 3].tolist() == [8.0, 8.0, 0.0, 0.0]
    with pytest.raises(ValueError, match="observation: expected shape"):
        window.push(torch.zeros(3, 2))


def test_frozen_encoder_gets_no_policy_gradient_but_still_learns_from_prediction():
    from learners.palm.modules import PALMModel

    history, observation = torch.randn(5, 4, 11), torch.randn(5, 6)
    for policy_gradients in (True, False):
        torch.manual_seed(0)
        model = PALMModel(PALMNetConfig(6, 2, 3, latent_policy_gradients=policy_gradients))
        loc, _ = model.actor_net(history, observation)
        loc.sum().backward()
        reached = any(p.grad is not None and p.grad.abs().sum() > 0 for p in model.encoder.parameters())
        assert reached == policy_gradients
        model.zero_grad()
        loss = PredictionLoss(model.encoder, model.decoder)
        loss.set_keys(history="history", human_action="human_action")
        out = loss(TensorDict({"history": history, "human_action": torch.randn(5, 2)}, [5]))
        (out["loss_pred"] + out["loss_kl"]).backward()
        assert any(p.grad.abs().sum() > 0 for p in model.encoder.parameters())


@pytest.mark.parametrize("name,field,value", [
    ("palm-no-pred", "lambda_pred", 0.0), ("palm-kl0", "kl_coeff", 0.0),
    ("palm-frozen-encoder", "latent_policy_gradients", False), ("palm-gru6", "encoder_layers", 6),
])
def test_each_ablation_changes_one_setting_of_palm(name, field, value):
    import dataclasses

    from learners.api import make_config

    base, variant = dataclasses.asdict(make_config("palm")), dataclasses.asdict(make_config(name))
    assert {k for k in base if base[k] != variant[k]} == {field} and variant[field] == value


def test_gaussian_kl_between_by_hand():

    # KL(N(1, 1) || N(0, 4)) = log 2 + (1 + 1) / 8 - 0.5 = 0.4431...
    value = kl_between(torch.tensor([[1.0]]), torch.tensor([[0.0]]), torch.tensor([[0.0]]), torch.tensor([[math.log(2.0)]]))
    assert float(value) == pytest.approx(math.log(2.0) + 2 / 8 - 0.5)
    same = kl_between(torch.zeros(3, 2), torch.zeros(3, 2), torch.zeros(3, 2), torch.zeros(3, 2))
    assert torch.equal(same, torch.zeros(3))


def test_vrnn_per_step_kl_is_nonzero_and_its_prior_depends_on_the_history():
    from learners.vrnn import VRNNEncoder, VRNNNetConfig

    torch.manual_seed(0)
    encoder = VRNNEncoder(VRNNNetConfig(6, 2, 3))
    window = torch.randn(5, 4, 11)
    state, kl, error, last_mu, prior_means = encoder(window)
    assert state.shape == (5, 64) and last_mu.shape == (5, 4) and prior_means.shape == (5, 4, 4)
    assert (kl > 0).all() and (error > 0).all()
    # the recurrent state starts at zeros: the first prior's mean is the prior net's on a zero state, in every row
    with torch.no_grad():
        first_prior = encoder.prior(torch.zeros(1, 64))[:, :4]  # its output's first half is the mean
    torch.testing.assert_close(prior_means[:, 0], first_prior.expand(5, 4))
    other = window.clone()
    other[:, 0] += 1.0  # a different first step
    _, _, _, _, other_priors = encoder(other)
    torch.testing.assert_close(other_priors[:, 0], prior_means[:, 0])  # the first prior sees no history
    assert (other_priors[:, 1:] - prior_means[:, 1:]).abs().max() > 1e-4  # the later ones do
