"""The ``bayes`` learner's traits (issue 40's candidate 3): the posterior and its evidence on values worked
out by hand and against a brute-force marginal, a posterior that concentrates on a scripted human's true
task (inside and beyond the train range) once the human model is fitted, a mixture of conventions that
tells which one a scripted person follows, padding that adds nothing, and a human model the policy's
loss never trains."""

import math

import pytest

torch = pytest.importorskip("torch")
from tensordict import TensorDict  # noqa: E402

from learners.api import make_config  # noqa: E402
from learners.bayes import BayesLoss, BayesModel, BayesNetConfig, HumanModelLoss, gaussian_task_posterior  # noqa: E402

from planted_windows import HUMAN, OBS, ROBOT, TASK, planted_windows  # noqa: E402

NOISE = 0.5  # the scripted human's action noise


def _model(window: int = 8, **arch) -> BayesModel:
    return BayesModel(BayesNetConfig(obs_dim=OBS, human_act_dim=HUMAN, robot_act_dim=ROBOT, task_dim=TASK, window=window, **arch))


def test_posterior_by_hand():
    # one task number, one action number, a = 2 tau + noise(1), prior N(0, 1), two steps of a = 2:
    # precision 1 + 4 + 4 = 9, information 2 * 2 + 2 * 2 = 8: mean 8 / 9, variance 1 / 9
    args = dict(offset=torch.zeros(1, 3, 1), gain=torch.full((1, 3, 1, 1), 2.0), action=torch.tensor([[[2.0], [2.0], [50.0]]]),
                noise_std=torch.ones(1), prior_mean=torch.zeros(1), prior_std=torch.ones(1))
    mean, covariance, evidence = gaussian_task_posterior(mask=torch.tensor([[1.0, 1.0, 0.0]]), **args)  # the third step masked out
    assert float(mean) == pytest.approx(8 / 9) and float(covariance) == pytest.approx(1 / 9)
    # the evidence: (a_1, a_2) ~ N(0, [[5, 4], [4, 5]]), determinant 9, a^T S^-1 a = 8 / 9
    assert float(evidence) == pytest.approx(-math.log(2 * math.pi) - 0.5 * math.log(9) - 4 / 9, rel=1e-6)
    # the offset is subtracted, the prior's mean and spread enter as a pseudo-observation: prior N(1, 0.5^2),
    # one step a = 3 with offset 1 (so a - f = 2), gain 2: precision 4 + 4 = 8, information 4 * 1 + 2 * 2 = 8
    mean, covariance, _ = gaussian_task_posterior(
        offset=torch.ones(1, 1, 1), gain=torch.full((1, 1, 1, 1), 2.0), action=torch.full((1, 1, 1), 3.0), mask=torch.ones(1, 1),
        noise_std=torch.ones(1), prior_mean=torch.ones(1), prior_std=torch.full((1,), 0.5))
    assert float(mean) == pytest.approx(1.0) and float(covariance) == pytest.approx(1 / 8)


def test_evidence_is_the_marginal_likelihood():
    generator = torch.Generator().manual_seed(0)
    steps, act, task = 5, 2, 3
    offset, gain = torch.randn(1, steps, act, generator=generator), torch.randn(1, steps, act, task, generator=generator)
    action, noise = torch.randn(1, steps, act, generator=generator), torch.rand(act, generator=generator) + 0.3
    prior_mean, prior_std = torch.randn(task, generator=generator), torch.rand(task, generator=generator) + 0.5
    mask = torch.tensor([[1.0, 0.0, 1.0, 1.0, 0.0]])
    _, _, evidence = gaussian_task_posterior(offset, gain, action, mask, noise, prior_mean, prior_std)
    keep = mask[0].bool()
    design = gain[0, keep].reshape(-1, task).double()  # the kept steps' actions stacked: a = f + X tau + e
    covariance = design @ torch.diag(prior_std.double() ** 2) @ design.T + torch.diag((noise.double() ** 2).repeat(int(keep.sum())))
    marginal = torch.distributions.MultivariateNormal((offset[0, keep].reshape(-1).double() + design @ prior_mean.double()), covariance)
    assert float(evidence) == pytest.approx(float(marginal.log_prob(action[0, keep].reshape(-1).double())), rel=1e-4)


def test_human_model_loss_by_hand():
    model = _model()
    torch.nn.init.zeros_(model.human.body[-1].weight)
    torch.nn.init.zeros_(model.human.body[-1].bias)  # the model predicts a^H = 0 at every task, sigma 1
    td = TensorDict({"observation": torch.randn(2, OBS), "human_action": torch.tensor([[1.0, 0.0], [2.0, 2.0]]),
                     "task": torch.tensor([[1.0, 0.0], [0.0, 0.0]])}, [2])
    with torch.no_grad():
        out = HumanModelLoss(model.human, model.prior)(td)
    half_log_2pi = 0.5 * math.log(2 * math.pi)
    assert float(out["loss_human"]) == pytest.approx(((2 * half_log_2pi + 0.5) + (2 * half_log_2pi + 4.0)) / 2, rel=1e-6)
    assert float(out["loss_prior"]) == pytest.approx(((2 * half_log_2pi + 0.5) + 2 * half_log_2pi) / 2, rel=1e-6)


def _scripted(batch: int, window: int, generator: torch.Generator, filled: torch.Tensor | None = None, low: float = -1.0,
              high: float = 1.0) -> tuple[torch.Tensor, torch.Tensor]:
    """Windows of the scripted population: each scene's human pushes at its task (uniform in [low, high]), noise NOISE."""
    return planted_windows(batch, window, generator, filled, noise=NOISE, low=low, high=high)


@pytest.fixture(scope="module")
def fitted() -> BayesModel:
    """The human model and the prior fitted to the scripted population by their likelihood alone, as training fits them."""
    torch.manual_seed(0)
    model = _model(window=16, human_hidden=16)
    loss = HumanModelLoss(model.human, model.prior)
    optimizer = torch.optim.Adam(loss.parameters(), lr=1e-2)
    generator = torch.Generator().manual_seed(0)
    for _ in range(600):
        history, task = _scripted(256, 1, generator, filled=torch.ones(256, dtype=torch.long))
        td = TensorDict({"observation": history[:, 0, :OBS], "human_action": history[:, 0, OBS:OBS + HUMAN], "task": task}, [256])
        out = loss(td)
        optimizer.zero_grad()
        (out["loss_human"] + out["loss_prior"]).backward()
        optimizer.step()
    return model.eval()


def test_the_fit_finds_the_scripted_human(fitted):
    assert fitted.human.noise_std()[0].tolist() == pytest.approx([NOISE, NOISE], abs=0.05)
    prior_std = fitted.prior.std()
    assert prior_std.tolist() == pytest.approx([1 / math.sqrt(3)] * TASK, abs=0.05)  # uniform on [-1, 1]


# beyond the train range the fitted gain's small error (a few per cent) shows as a bias: z^2 1.2-1.5 there
@pytest.mark.parametrize("low, high, z_high", [(-1.0, 1.0, 1.4), (1.5, 2.0, 1.7)], ids=["train range", "beyond it"])
def test_the_posterior_concentrates_on_the_true_task(fitted, low, high, z_high):
    errors, stds = [], []
    for filled in (2, 4, 8, 16):  # filled - 1 past steps with both actions known
        history, task = _scripted(2000, 16, torch.Generator().manual_seed(filled), torch.full((2000,), filled), low, high)
        mean, std = fitted.belief(history)
        errors.append(float((mean - task).pow(2).mean().sqrt()))
        stds.append(float(std.mean()))
        z = ((mean - task) / std).pow(2).mean()
        assert 0.7 < float(z) < z_high, (filled, float(z))  # calibrated: the errors' z-scores have a variance near 1
    assert all(a > b for a, b in zip(stds, stds[1:])) and all(a > b for a, b in zip(errors, errors[1:])), (stds, errors)
    # 15 pushes of noise 0.5: the Gaussian mean's std 0.5 / sqrt(15) = 0.13 (the prior barely shrinks it)
    assert stds[-1] == pytest.approx(NOISE / math.sqrt(15), rel=0.15) and errors[-1] < 0.16


def test_a_constant_task_number_keeps_a_floored_prior():
    # a task number that never varies in training (itch D1's fixed angle): its prior's std stops at the floor
    model = _model()
    loss = HumanModelLoss(model.human, model.prior)
    optimizer = torch.optim.Adam(loss.parameters(), lr=5e-2)
    for _ in range(200):
        task = torch.stack((torch.rand(64), torch.zeros(64)), dim=-1)
        out = loss(TensorDict({"observation": torch.randn(64, OBS), "human_action": torch.randn(64, HUMAN), "task": task}, [64]))
        optimizer.zero_grad()
        (out["loss_human"] + out["loss_prior"]).backward()
        optimizer.step()
    assert float(model.prior.std()[1].detach()) == pytest.approx(0.01) and math.isfinite(float(out["loss_prior"].detach()))


def test_a_near_singular_precision_still_gives_the_posterior():
    # sigma at its floor over 31 steps of two near-parallel gains: a precision whose Cholesky fails in float32 and
    # float64 alike; the posterior is the prior's symmetric split of tau_1 + tau_2 = 1 / 100 (the actions pin only that)
    gain = torch.tensor([[1e2, 1e2 * (1 + 1e-5)]]).expand(1, 31, 1, 2).contiguous()
    mean, covariance, evidence = gaussian_task_posterior(torch.zeros(1, 31, 1), gain, torch.ones(1, 31, 1), torch.ones(1, 31),
                                                         torch.full((1,), 1e-2), torch.zeros(2), torch.ones(2))
    assert mean.dtype == torch.float32 and bool(torch.isfinite(covariance).all() & torch.isfinite(evidence).all())
    assert mean[0].tolist() == pytest.approx([0.005, 0.005], rel=1e-3)
    assert covariance[0].reshape(-1).tolist() == pytest.approx([0.5, -0.5, -0.5, 0.5], abs=1e-3)  # the unpinned direction keeps the prior


def test_padding_and_the_current_step_add_nothing(fitted):
    history, _ = _scripted(4, 16, torch.Generator().manual_seed(3), filled=torch.ones(4, dtype=torch.long))
    history[:, -1, OBS:] = torch.randn(4, HUMAN + ROBOT)  # the current entry's actions (zeros in a rollout) are not read
    mean, std = fitted.belief(history)
    torch.testing.assert_close(mean, fitted.prior.mean.detach().expand(4, -1))
    torch.testing.assert_close(std, (2.0 * fitted.prior.std()).detach().expand(4, -1))  # prior_scale 2


def test_features_never_read_the_true_task():
    model = _model().eval()
    history, observation = torch.randn(5, 8, OBS + HUMAN + ROBOT), torch.randn(5, OBS)
    with torch.no_grad():
        deployed = model.actor_net(history, observation)
        with_task = model.actor_net(history, observation, torch.randn(5, TASK))
    for a, b in zip(deployed, with_task):
        torch.testing.assert_close(a, b)


@pytest.mark.parametrize("arch", [{}, {"conventions": 2, "convention_labels": True}], ids=["one model", "conventions"])
def test_only_the_likelihood_trains_the_human_model(arch):
    torch.manual_seed(0)
    model = _model(**arch)
    n = 16
    batch = TensorDict({"history": torch.randn(n, 8, OBS + HUMAN + ROBOT), "observation": torch.randn(n, OBS),
                        "convention": torch.randint(0, 2, (n,)).float(),
                        "task": torch.randn(n, TASK), "human_action": torch.randn(n, HUMAN), "action": torch.rand(n, ROBOT) * 1.8 - 0.9,
                        "action_log_prob": torch.randn(n), "advantage": torch.randn(n, 1), "value_target": torch.randn(n, 1),
                        "expert_action": torch.rand(n, ROBOT) * 2 - 1}, [n])
    grads = {}
    for lambda_human in (0.0, 1.0):
        model.zero_grad()
        loss = BayesLoss(model, make_config("bayes", {"lambda_human": lambda_human, **arch}))
        out = loss(batch)
        sum(out[key] for key in loss.loss_keys).backward()
        grads[lambda_human] = sum(float(p.grad.abs().sum()) for p in (*model.human.parameters(), *model.prior.parameters())
                                  if p.grad is not None)
        assert all(torch.isfinite(out[key]) for key in ("human_nll", "prior_nll", "belief_nll", "belief_error"))
    assert grads[0.0] == 0.0 and grads[1.0] > 0


def _two_conventions(batch: int, window: int, generator: torch.Generator):
    """Full windows of a population with two conventions: half the people push at their task, half at it
    plus what they see of the robot (the observation's first two numbers); returns the windows, the tasks
    and each person's convention. (Two conventions that differ by a change of task alone, such as pushing
    at the task turned by 90 degrees, cannot be told apart from the actions while the task is unknown.)"""
    history, task = _scripted(batch, window, generator, filled=torch.full((batch,), window))
    convention = torch.randint(0, 2, (batch,), generator=generator)
    push = task[:, None] + convention[:, None, None] * history[:, :, :HUMAN]
    history[:, :, OBS:OBS + HUMAN] = push + NOISE * torch.randn(batch, window, HUMAN, generator=generator)
    return history, task, convention


def test_a_mixture_of_conventions_tells_which_one_a_person_follows():
    torch.manual_seed(0)
    generator = torch.Generator().manual_seed(0)
    models = {name: _model(window=8, human_hidden=16, conventions=conventions, convention_labels=name == "labelled")
              for name, conventions in ((1, 1), (2, 2), ("labelled", 2))}
    for name, model in models.items():
        loss = HumanModelLoss(model.human, model.prior, OBS, labelled=name == "labelled")
        optimizer = torch.optim.Adam(loss.parameters(), lr=1e-2)
        for _ in range(300):
            history, task, convention = _two_conventions(128, 8, generator)
            td = TensorDict({"history": history, "task": task, "observation": history[:, -2, :OBS], "convention": convention.float(),
                             "human_action": history[:, -2, OBS:OBS + HUMAN]}, [128])
            out = loss(td)
            optimizer.zero_grad()
            (out["loss_human"] + out["loss_prior"]).backward()
            optimizer.step()
    history, task, convention = _two_conventions(2000, 8, torch.Generator().manual_seed(1))
    errors, beliefs = {}, {}
    for name, model in models.items():
        beliefs[name] = model.eval().features.belief(history)
        errors[name] = float((beliefs[name][0] - task).pow(2).mean().sqrt())
    # fitted with each person's convention, component c is convention c
    assert float((beliefs["labelled"][2].argmax(-1) == convention).float().mean()) > 0.95 and errors["labelled"] < 0.22
    weights = beliefs[2][2]  # the two conventions' model: each person's posterior over the convention
    matched = max(float((weights.argmax(-1) == convention).float().mean()), float((weights.argmax(-1) != convention).float().mean()))
    assert matched > 0.95 and float(weights.max(-1).values.mean()) > 0.9  # told apart (the components' order is arbitrary)
    # 7 past pushes: the mixture reaches a known convention's error, 0.5 / sqrt(7) = 0.19; one model of everyone
    # carries the other convention's spread as noise, sqrt(0.25 + 0.25) / sqrt(7) = 0.27
    assert errors[2] == pytest.approx(NOISE / math.sqrt(7), rel=0.15) and errors[1] == pytest.approx(math.sqrt(0.5 / 7), rel=0.15)
    assert models[2].actor_net.feature_dim == OBS + 2 * TASK + 2


class _Member:
    def __init__(self, run: str) -> None:
        self.run = run


class _Env:  # what training_inputs reads of a training env: its members and the scenes' privileged infos
    def __init__(self, runs: list[str], assigned: list[int]) -> None:
        self.members, self.assigned = [_Member(run) for run in runs], assigned

    def privileged(self):
        import numpy as np

        return {"task": np.zeros((len(self.assigned), TASK), np.float32), "member": np.array(self.assigned)}


def test_convention_labels_name_each_scene_its_persons_run():
    model = _model(conventions=2, convention_labels=True)
    assert model.in_keys == ("history", "observation", "task", "convention") and _model().in_keys[-1] == "task"
    task, labels = model.training_inputs(_Env(["p-s3", "p-s1", "p-s3"], [0, 1, 2, 1]))
    assert labels.tolist() == [1.0, 0.0, 1.0, 0.0]  # runs by name: p-s1 is convention 0
    with pytest.raises(ValueError, match="expected conventions 3"):
        _model(conventions=2, convention_labels=True).training_inputs(_Env(["a", "b", "c"], [0]))
    # conventions 0: one per co-optimization run of the train people, counted from the env's sizes
    per_run = BayesModel(BayesNetConfig(obs_dim=OBS, human_act_dim=HUMAN, robot_act_dim=ROBOT, task_dim=TASK, runs=3, conventions=0,
                                        convention_labels=True))
    assert per_run.human.conventions == 3 and per_run.training_inputs(_Env(["a", "b", "c"], [2]))[1].tolist() == [2.0]
    with pytest.raises(ValueError, match="name no runs"):
        _model(conventions=0)
