"""The ``belief`` learner's traits (issue 40's candidate 2): its loss on values worked out by hand, a
belief that recovers a planted task and narrows as the history grows, features that never read the
true task, and a belief the policy's loss leaves alone unless told otherwise."""

import math

import pytest

torch = pytest.importorskip("torch")
from tensordict import TensorDict  # noqa: E402

from learners.api import make_config  # noqa: E402
from learners.belief import BeliefLoss, BeliefModel, BeliefNetConfig, TaskBeliefLoss  # noqa: E402

from planted_windows import HUMAN, OBS, ROBOT, TASK, planted_windows as _planted  # noqa: E402


def _model(window: int = 8, **arch) -> BeliefModel:
    return BeliefModel(BeliefNetConfig(obs_dim=OBS, human_act_dim=HUMAN, robot_act_dim=ROBOT, task_dim=TASK, window=window, **arch))


def test_loss_by_hand():
    # N(0, 1) belief, task (1, 0): 0.5 log(2 pi) + 0.5 * 1 for the first dimension, 0.5 log(2 pi) for the second
    # N(1, e^2) belief, task (1, 0) in the second row: log std 1 -> 0.5 log(2 pi) + 1 each, + 0.5 * (1 / e^2) on dim 2
    td = TensorDict({"belief_mean": torch.tensor([[0.0, 0.0], [1.0, 1.0]]), "belief_log_std": torch.tensor([[0.0, 0.0], [1.0, 1.0]]),
                     "task": torch.tensor([[1.0, 0.0], [1.0, 0.0]])}, [2])
    out = TaskBeliefLoss()(td)
    half_log_2pi = 0.5 * math.log(2 * math.pi)
    first = 2 * half_log_2pi + 0.5
    second = 2 * (half_log_2pi + 1.0) + 0.5 * math.exp(-2.0)
    assert float(out["loss_belief"]) == pytest.approx((first + second) / 2, rel=1e-6)
    assert float(out["belief_error"]) == pytest.approx((1.0 + 1.0) / 2)


def _fit(model: BeliefModel, window: int, steps: int = 400) -> None:
    generator = torch.Generator().manual_seed(0)
    optimizer = torch.optim.Adam(model.encoder.parameters(), lr=3e-3)
    loss = TaskBeliefLoss()
    for _ in range(steps):
        history, task = _planted(256, window, generator)
        mean, log_std = model.features.belief(history)
        value = loss(TensorDict({"belief_mean": mean, "belief_log_std": log_std, "task": task}, [256]))["loss_belief"]
        optimizer.zero_grad()
        value.backward()
        optimizer.step()


@pytest.fixture(scope="module")
def fitted() -> BeliefModel:
    torch.manual_seed(0)
    model = _model(window=8)
    _fit(model, window=8)
    return model.eval()


def test_belief_recovers_a_planted_task(fitted):
    history, task = _planted(2000, 8, torch.Generator().manual_seed(1), filled=torch.full((2000,), 8))
    with torch.no_grad():
        mean, std = fitted.belief(history)
    r2 = 1 - (mean - task).pow(2).sum() / (task - task.mean(0)).pow(2).sum()
    assert r2 > 0.85
    # the belief's spread is calibrated: the errors' z-scores have a variance near 1
    z = ((mean - task) / std).pow(2).mean()
    assert 0.6 < float(z) < 1.6


def test_belief_narrows_as_the_history_grows(fitted):
    stds = []
    for filled in (1, 2, 4, 8):
        history, _ = _planted(2000, 8, torch.Generator().manual_seed(2), filled=torch.full((2000,), filled))
        with torch.no_grad():
            stds.append(float(fitted.belief(history)[1].mean()))
    assert all(a > b for a, b in zip(stds, stds[1:])), stds
    # 8 pushes against 1: the posterior's std of a Gaussian mean shrinks by about sqrt(8) (the uniform prior caps the first)
    assert stds[0] / stds[-1] > 1.8, stds


def test_features_never_read_the_true_task():
    model = _model().eval()
    history, observation = torch.randn(5, 8, OBS + HUMAN + ROBOT), torch.randn(5, OBS)
    with torch.no_grad():
        deployed = model.actor_net(history, observation)
        with_task = model.actor_net(history, observation, torch.randn(5, TASK))
    for a, b in zip(deployed, with_task):
        torch.testing.assert_close(a, b)
    with torch.no_grad():
        torch.testing.assert_close(model.latent(history, observation), model.encoder(history)[0])


@pytest.mark.parametrize("policy_gradients", [False, True])
def test_the_policy_loss_trains_the_belief_only_when_told(policy_gradients):
    torch.manual_seed(0)
    model = _model(belief_policy_gradients=policy_gradients)
    config = make_config("belief", {"lambda_belief": 0.0, "lambda_bc": 1.0})  # the policy's terms alone
    loss = BeliefLoss(model, config)
    n = 16
    batch = TensorDict({"history": torch.randn(n, 8, OBS + HUMAN + ROBOT), "observation": torch.randn(n, OBS),
                        "task": torch.randn(n, TASK), "action": torch.rand(n, ROBOT) * 1.8 - 0.9,
                        "action_log_prob": torch.randn(n), "advantage": torch.randn(n, 1), "value_target": torch.randn(n, 1),
                        "expert_action": torch.rand(n, ROBOT) * 2 - 1}, [n])
    out = loss(batch)
    sum(out[key] for key in loss.loss_keys).backward()
    encoder_grad = sum(float(p.grad.abs().sum()) for p in model.encoder.parameters() if p.grad is not None)
    assert (encoder_grad > 0) == policy_gradients
    assert torch.isfinite(out["belief_nll"]) and float(out["loss_belief"].detach()) == 0.0
