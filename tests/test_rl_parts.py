"""The generic RL parts: the metrics log (and its time) across a resume, the PPO update's arithmetic, a job pool's ETA."""

import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("torchrl")

from tensordict import TensorDict  # noqa: E402

from learners.rl.logger import MetricLog, logged_seconds, read_log  # noqa: E402
from learners.rl.ppo import ppo_update  # noqa: E402


def test_resumed_log_holds_each_step_once(tmp_path):
    path = str(tmp_path / "log.csv")
    log = MetricLog(path)
    for step in range(5):  # the killed run got to step 4; its checkpoint was at step 3
        log.log(step, {"return": float(step)})
    resumed = MetricLog(path, resume_from=3)
    for step in range(3, 6):
        resumed.log(step, {"return": 10.0 + step})
    rows = read_log(path)
    assert [int(r["iteration"]) for r in rows] == [0, 1, 2, 3, 4, 5]
    assert [float(r["return"]) for r in rows] == [0.0, 1.0, 2.0, 13.0, 14.0, 15.0]
    with pytest.raises(ValueError, match=r"keys \['loss'\] are not among the log's columns"):
        resumed.log(6, {"return": 1.0, "loss": 2.0})


def test_logged_seconds_sum_every_invocation_each_step_once(tmp_path):
    """Steps 0-4 take 1, 2, 3, 4, 5 s; the run is killed after step 4 with its checkpoint at step 3 and
    resumed, taking 10 s for each of steps 3-5: 1 + 2 + 3 + 10 + 10 + 10 = 36 (the lost 4 + 5 not counted)."""
    path = str(tmp_path / "log.csv")
    assert logged_seconds(path) == 0.0  # no file yet
    log = MetricLog(path)
    for step in range(5):
        log.log(step, {"return": 0.0, "seconds": step + 1.0})
    assert logged_seconds(path) == pytest.approx(15.0)
    resumed = MetricLog(path, resume_from=3)
    for step in range(3, 6):
        resumed.log(step, {"return": 0.0, "seconds": 10.0})
    assert logged_seconds(path) == pytest.approx(36.0)
    assert logged_seconds(path, column="absent") == 0.0


def test_ppo_update_steps_and_means_by_hand():
    """w starts at 0; loss_a = (w - 1)^2 and loss_b = w^2 / 2 summed, plain SGD at lr 0.25, no clip:
    d/dw = 2(w - 1) + w, so w: 0 -> 0.5 -> 0.625 (two mini-batches of one pass)."""
    weight = torch.nn.Parameter(torch.zeros(()))
    optimizer = torch.optim.SGD([weight], lr=0.25)

    def loss(minibatch):
        return TensorDict({"loss_a": (weight - 1) ** 2, "loss_b": weight ** 2 / 2, "seen": torch.tensor(float(len(minibatch)))}, [])

    batch = TensorDict({"x": torch.arange(4.0)}, [4])
    means = ppo_update(loss, batch, optimizer, epochs=1, minibatch_size=2, max_grad_norm=100.0, loss_keys=("loss_a", "loss_b"))
    assert float(weight.detach()) == pytest.approx(0.625)
    assert means["seen"] == 2.0
    assert means["loss_a"] == pytest.approx((1.0 + 0.25) / 2)  # (0 - 1)^2 and (0.5 - 1)^2
    assert means["loss_b"] == pytest.approx((0.0 + 0.125) / 2)


def _palm_batch(n: int = 8):
    gen = torch.Generator().manual_seed(1)
    return TensorDict({
        "history": torch.randn(n, 4, 10, generator=gen), "observation": torch.randn(n, 5, generator=gen),
        "action": torch.rand(n, 3, generator=gen) * 1.8 - 0.9, "action_log_prob": torch.randn(n, generator=gen),
        "state_value": torch.randn(n, 1, generator=gen), "advantage": torch.randn(n, 1, generator=gen),
        "value_target": torch.randn(n, 1, generator=gen), "expert_action": torch.rand(n, 3, generator=gen) - 0.5,
        "human_action": torch.randn(n, 2, generator=gen),
    }, batch_size=[n])


@pytest.mark.parametrize("name,module", [("palm", "encoder.gru"), ("rnn", "gru"), ("mlp", None)])
def test_a_loss_runs_the_feature_module_once_and_its_gradients_are_those_of_separate_passes(name, module):
    """PALM's GRU (read by the policy, the critic, BC and L_pred) and the RNN's (policy, critic, BC) run
    once per loss call; the gradients equal those of a loss that passes each term its own features."""
    from learners.api import get_learner, make_config
    from learners.model import FEATURES, RobotDims

    learner = get_learner(name)(make_config(name, {}))
    torch.manual_seed(0)
    model = learner.build_model(RobotDims(5, 2, 3))
    loss = learner.loss_module(model)
    batch = _palm_batch()
    calls = []
    if module is not None:
        model.get_submodule(module).register_forward_hook(lambda *a: calls.append(1))
    torch.manual_seed(2)
    out = loss(batch)
    assert len(calls) == (1 if module else 0)
    total = sum(out[key] for key in loss.loss_keys)
    shared = torch.autograd.grad(total, list(model.actor_net.parameters()), allow_unused=True)

    # by hand: the same terms, each reading a feature pass of its own
    def own_features(td):
        return model.features_op(td.copy())

    torch.manual_seed(2)
    ppo = loss.ppo(own_features(batch))
    by_hand = loss.lambda_ppo * (ppo["loss_objective"] + ppo["loss_critic"] + ppo["loss_entropy"])
    loc = model.head(own_features(batch)).get("loc")
    by_hand = by_hand + loss.lambda_bc * (batch["expert_action"] - torch.tanh(loc)).pow(2).sum(-1).mean()
    if name == "palm":
        pred = loss.prediction(batch)  # its own encoder pass, from the history
        by_hand = by_hand + loss.lambda_pred * (pred["loss_pred"] + pred["loss_kl"])
    assert torch.allclose(total, by_hand, rtol=1e-6, atol=1e-7)
    separate = torch.autograd.grad(by_hand, list(model.actor_net.parameters()), allow_unused=True)
    for a, b in zip(shared, separate):
        assert (a is None) == (b is None)
        if a is not None:
            torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
    assert FEATURES not in batch.keys()  # the caller's batch is not written


@pytest.mark.parametrize("name", ["palm", "vrnn", "rnn", "mlp"])
def test_a_model_writes_its_outputs_into_the_tensordict_as_its_plain_calls_give_them(name):
    from learners.api import get_learner, make_config
    from learners.model import RobotDims

    learner = get_learner(name)(make_config(name, {}))
    torch.manual_seed(0)
    model = learner.build_model(RobotDims(5, 2, 3)).eval()
    batch = _palm_batch()
    inputs = [batch[key] for key in model.in_keys]
    out = model(batch.select(*model.in_keys))
    loc, scale = model.actor_net(*inputs)
    torch.testing.assert_close(out["loc"], loc, rtol=0, atol=0)
    torch.testing.assert_close(out["scale"], scale, rtol=0, atol=0)
    features = model.actor_net.features(*inputs)
    torch.testing.assert_close(out["features"], features, rtol=0, atol=0)
    # the critic: its own MLP on the features (no gradient reaches them)
    torch.testing.assert_close(out["state_value"], model.critic.module.body(features), rtol=0, atol=0)
    latent = model.latent(*inputs)
    if latent is None:
        assert "latent" not in out.keys()
    else:
        torch.testing.assert_close(out["latent"], latent, rtol=0, atol=0)
    out["state_value"].sum().backward()
    assert all(p.grad is None for p in model.actor_net.features.parameters())  # the critic's value stops at the features


def test_in_keys_must_follow_the_order_the_policy_builds_its_inputs_in():
    from learners.model import check_in_keys

    for good in [("observation",), ("history", "observation"), ("memory", "observation"), ("history", "observation", "factors")]:
        check_in_keys(good)
    for bad in [("observation", "history"), ("history",), ("factors", "observation"), ("observation", "memory")]:
        with pytest.raises(ValueError, match="in_keys"):
            check_in_keys(bad)


def test_prediction_loss_reads_the_feature_pass_encoder_state_or_computes_it():
    from learners.palm.losses import PredictionLoss
    from learners.palm.modules import PALMModel, PALMNetConfig

    torch.manual_seed(0)
    model = PALMModel(PALMNetConfig(5, 2, 3)).eval()  # eval: z = mu, no sampling to line up
    loss = PredictionLoss(model.encoder, model.decoder, read_encoder_state=True)
    loss.set_keys(history="history", human_action="human_action")
    batch = _palm_batch()
    computed = loss(batch)
    written = model.features_op(batch.copy())
    assert "encoder_state" in written.keys()
    written["encoder_state"] = written["encoder_state"] * 0  # a planted state is what it reads
    planted = loss(written)
    adapting = PredictionLoss(model.encoder, model.decoder)  # by default (adaptation's) it runs the encoder itself
    adapting.set_keys(history="history", human_action="human_action")
    torch.testing.assert_close(adapting(written)["loss_pred"], computed["loss_pred"], rtol=0, atol=0)
    zeros = model.decoder(model.encoder.mu(torch.zeros(1, model.net_config.encoder_hidden)))
    expected = (zeros - batch["human_action"]).pow(2).sum(-1).mean()
    torch.testing.assert_close(planted["loss_pred"], expected)
    assert not torch.equal(planted["loss_pred"], computed["loss_pred"])
    torch.testing.assert_close(loss(model.features_op(batch.copy()))["loss_pred"], computed["loss_pred"], rtol=0, atol=0)


def test_job_progress_eta_counts_the_workers_once():
    from learners.rl.job_progress import JobProgress, eta_seconds

    # two workers finishing a 10 s job each by t = 10 s: 5 s a job for the pool, 10 jobs left -> 50 s
    assert eta_seconds(10.0, 2, 10) == 50.0
    assert eta_seconds(3.0, 0, 4) is None
    now = [0.0]
    progress = JobProgress(12, 2, "jobs", disable=True, clock=lambda: now[0])
    assert progress.postfix() == {"running": 2, "left": 10, "eta": "?"}  # left: not started (12 - 0 done - 2 running)
    now[0] = 10.0
    progress.finished()
    progress.finished()
    assert progress.postfix() == {"running": 2, "left": 8, "eta": "0.8min"}  # 10 to finish at 5 s a job: 50 s
    for _ in range(9):
        progress.finished()
    assert progress.postfix() == {"running": 1, "left": 0, "eta": "0.0min"}
    progress.close()

    # a resume: 8 of 12 finished before (read, not run), 4 to run on 2 workers
    resumed = JobProgress(12, 2, "jobs", to_run=4, disable=True, clock=lambda: now[0])
    for _ in range(8):
        resumed.finished(ran=False)
    assert resumed.postfix() == {"running": 2, "left": 2, "eta": "?"}  # no job has run yet: no rate
    now[0] = 20.0
    resumed.finished()
    assert resumed.postfix() == {"running": 2, "left": 1, "eta": "0.5min"}  # 10 s a job since it began, 3 to finish
    resumed.finished()
    resumed.finished()
    assert resumed.postfix()["running"] == 1 and resumed.postfix()["left"] == 0
    tables = JobProgress(5, 2, "jobs", to_run=0, disable=True)  # tables only: every job read, none running
    tables.finished(ran=False)
    assert tables.postfix() == {"running": 0, "left": 4, "eta": "?"}


def test_run_bars_turn_a_jobs_own_bar_off_inside_the_context(mini_archive, tmp_path, monkeypatch):
    import learners.trainer
    from learners.api import get_learner, make_config
    from learners.rl.job_progress import run_bars, run_bars_enabled
    from populations.archive import Population

    disabled = []  # what each training bar was built with
    real_tqdm = learners.trainer.tqdm
    monkeypatch.setattr(learners.trainer, "tqdm", lambda *a, **k: disabled.append(k["disable"]) or real_tqdm(*a, **k))
    config = make_config("mlp", {"iterations": 1, "num_envs": 2, "epochs": 1, "minibatches": 1})
    population = Population.load(mini_archive)
    assert run_bars_enabled()
    with run_bars(False):  # a job in a pool: its bar would write over the pool's
        with run_bars(True):
            assert run_bars_enabled()
        assert not run_bars_enabled()
        get_learner("mlp")(config).train(population, str(tmp_path / "in-pool"))
    assert run_bars_enabled()
    get_learner("mlp")(config).train(population, str(tmp_path / "alone"))
    assert disabled == [True, False]


def test_losses_read_the_keys_they_declare_and_set_keys_renames_them():
    """PPOBCLoss (and its subclasses) reads only its _AcceptedKeys; renamed with set_keys, the same batch
    under other names gives the same terms, bit for bit; an undeclared name is refused."""
    from learners.api import get_learner, make_config
    from learners.model import RobotDims

    learner = get_learner("palm")(make_config("palm", {}))
    torch.manual_seed(0)
    model = learner.build_model(RobotDims(5, 2, 3))
    loss = learner.loss_module(model)
    n = 8
    batch = _palm_batch(n)
    torch.manual_seed(2)
    plain = loss(batch.clone())
    declared = ("action", "action_log_prob", "advantage", "value_target", "expert_action", "human_action")
    renamed = TensorDict({f"my_{k}" if k in declared else k: v for k, v in batch.items()}, batch_size=[n])
    loss.set_keys(**{k: f"my_{k}" for k in declared})  # the model's inputs and its critic's output keep their names
    torch.manual_seed(2)
    other = loss(renamed)
    for key in ("loss_ppo", "loss_bc", "loss_pred", "bc", "pred"):
        assert torch.equal(plain[key], other[key]), key
    assert set(renamed.keys()) == set(TensorDict({f"my_{k}" if k in declared else k: 0 for k in batch.keys()}, []).keys())  # nothing written into the input
    with pytest.raises(ValueError, match="not an accepted tensordict key"):
        loss.set_keys(reward="r")
