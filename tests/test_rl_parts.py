"""The generic RL parts: the metrics log across a resume, the PPO update's arithmetic, a job pool's ETA."""

import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("torchrl")

from tensordict import TensorDict  # noqa: E402

from learners.rl.logger import MetricLog, read_log  # noqa: E402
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


def test_shared_passes_compute_a_module_once_and_keep_the_gradients():
    import torch
    from torch import nn

    from learners.rl.shared_passes import shared, shared_passes

    torch.manual_seed(0)
    inner = nn.Linear(3, 2)
    outer = nn.Sequential(inner)
    calls = []
    inner.register_forward_hook(lambda *a: calls.append(1))
    x = torch.randn(5, 3)

    def loss() -> torch.Tensor:
        with torch.no_grad():
            detached = shared(inner, x)  # the critic's way: no gradients
        a = shared(inner, x)
        b = shared(inner, x.reshape(5, 3))  # a view of the same storage is the same input
        return (a.pow(2).sum() + b.sum() + detached.sum()), detached

    inner.zero_grad()
    plain, _ = loss()
    plain.backward()
    plain_grad = inner.weight.grad.clone()
    assert len(calls) == 3  # outside the context: a plain call each time
    calls.clear()
    inner.zero_grad()
    with shared_passes(outer):
        total, detached = loss()
    total.backward()
    assert len(calls) == 2  # the no-grad pass, then one pass with gradients shared by both callers
    assert not detached.requires_grad
    assert total.item() == plain.item()
    torch.testing.assert_close(inner.weight.grad, plain_grad)
    calls.clear()
    with shared_passes(outer):
        shared(inner, x)
        shared(inner, x + 0)  # other values: another pass
        with torch.no_grad():
            assert not shared(inner, x).requires_grad  # a graded output handed out detached
    assert len(calls) == 2


def test_job_progress_eta_counts_the_workers_once():
    from learners.rl.job_progress import JobProgress, eta_seconds

    # two workers finishing a 10 s job each by t = 10 s: 5 s a job for the pool, 10 jobs left -> 50 s
    assert eta_seconds(10.0, 2, 10) == 50.0
    assert eta_seconds(3.0, 0, 4) is None
    now = [0.0]
    progress = JobProgress(12, 2, "jobs", disable=True, clock=lambda: now[0])
    assert progress.postfix() == {"running": 2, "left": 12, "eta": "?"}
    now[0] = 10.0
    progress.finished()
    progress.finished()
    assert progress.postfix() == {"running": 2, "left": 10, "eta": "0.8min"}  # 50 s; the old bar said 25 s
    for _ in range(9):
        progress.finished()
    assert progress.postfix() == {"running": 1, "left": 1, "eta": "0.0min"}
    progress.close()

    resumed = JobProgress(12, 2, "jobs", disable=True, clock=lambda: now[0])  # a resume: 8 finished before
    for _ in range(8):
        resumed.finished(ran=False)
    assert resumed.postfix() == {"running": 2, "left": 4, "eta": "?"}  # no job has run yet: no rate
    now[0] = 20.0
    resumed.finished()
    assert resumed.postfix() == {"running": 2, "left": 3, "eta": "0.5min"}  # 10 s a job since it began, not 10 / 9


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
    gen = torch.Generator().manual_seed(1)
    batch = TensorDict({
        "history": torch.randn(n, 4, 10, generator=gen), "observation": torch.randn(n, 5, generator=gen),
        "action": torch.rand(n, 3, generator=gen) * 1.8 - 0.9, "action_log_prob": torch.randn(n, generator=gen),
        "state_value": torch.randn(n, 1, generator=gen), "advantage": torch.randn(n, 1, generator=gen),
        "value_target": torch.randn(n, 1, generator=gen), "expert_action": torch.rand(n, 3, generator=gen) - 0.5,
        "human_action": torch.randn(n, 2, generator=gen),
    }, batch_size=[n])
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
