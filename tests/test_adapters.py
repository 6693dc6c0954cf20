"""Adapters (learners.adapters): PALM's ``algorithm2`` and ``online-offset`` on the tiny population, the
registry, a third-party adapter through the entry-point group, and ``eval``'s adapter settings."""

import json

import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("torchrl")

from learners.adapters import RunFacts, get_adapter, list_adapters, make_adapter  # noqa: E402
from learners.api import get_learner, load_policy, make_config  # noqa: E402
from learners.evaluation import evaluate_online, member_returns  # noqa: E402
from populations.archive import Population  # noqa: E402

TINY = {"iterations": 2, "num_envs": 4, "epochs": 1, "minibatches": 2, "checkpoint_every": 1}


def _run(learner):
    return RunFacts(seed=learner.config.seed, config=learner.config)


def test_builtin_adapters_are_registered_with_their_kinds_and_labels():
    assert {"algorithm2", "online-offset"} <= set(list_adapters())
    assert (get_adapter("algorithm2").kind, get_adapter("algorithm2").label) == ("between", "adapt")
    assert (get_adapter("online-offset").kind, get_adapter("online-offset").label) == ("within", "online")
    with pytest.raises(ValueError, match="unknown adapter 'algorithm3': expected one of"):
        get_adapter("algorithm3")


def test_algorithm2_lowers_prediction_loss_and_leaves_the_original(trained_palm):
    population, learner, run_dir = trained_palm
    policy = load_policy(run_dir)
    before = {k: v.clone() for k, v in policy.model.encoder.state_dict().items()}
    member = population.members("test")[0]
    adapter = make_adapter("algorithm2", {"episodes": 3, "lr": 1e-2, "steps": 4, "lr_candidates": []})
    state = adapter.prepare(policy, population, _run(learner))
    assert adapter.record(state) == {"lr": 1e-2, "steps": 4}  # no candidates: the settings as given
    adapted = adapter.adapt(policy, state, member)  # the defaults: plain gradient steps, exactly `steps`
    assert adapted.adaptation["loss_after"] < adapted.adaptation["loss_before"]
    assert adapted.adaptation["steps"] == 4 and adapted.adaptation["optimizer"] == "sgd"
    assert adapted.adaptation["latent_shift"] > 0 and adapted.adaptation["sigma"] > 0
    for key, value in policy.model.encoder.state_dict().items():
        assert torch.equal(value, before[key])  # the trained policy is untouched
    assert member_returns(population, [member], adapted, episodes=1).shape == (1,)
    assert learner.config == make_config("palm", TINY)  # nothing changed the run's config


def test_algorithm2_applies_to_palm_models_only(trained_palm, mini_archive, tmp_path):
    population, learner, run_dir = trained_palm
    get_learner("mlp")(make_config("mlp", TINY)).train(population, str(tmp_path / "mlp"))
    for name in ("algorithm2", "online-offset"):
        assert make_adapter(name).applies_to(load_policy(run_dir))
        assert not make_adapter(name).applies_to(load_policy(str(tmp_path / "mlp")))


def test_the_rate_is_chosen_on_train_humans_only(trained_palm, monkeypatch):
    from learners.palm import adaptation

    population, learner, run_dir = trained_palm
    seen = []
    real = adaptation.play_with_member

    def spy(policy, population, member, episodes, seed):
        seen.append(member.split)
        return real(policy, population, member, episodes, seed)

    monkeypatch.setattr(adaptation, "play_with_member", spy)
    adapter = make_adapter("algorithm2", {"episodes": 2, "lr_candidates": [1e-4, 1e-2], "select_members": 2, "steps": 3})
    choice = adapter.record(adapter.prepare(load_policy(run_dir), population, _run(learner)))
    assert (choice["lr"], choice["steps"]) in {(lr, k) for lr in (1e-4, 1e-2) for k in (1, 2, 3)}
    assert set(choice["eval_loss"]) == {f"lr={lr:g},steps={k}" for lr in (1e-4, 1e-2) for k in (1, 2, 3)}
    assert choice["eval_loss"][f"lr={choice['lr']:g},steps={choice['steps']}"] == min(choice["eval_loss"].values())
    assert seen and set(seen) == {"train"}


def test_the_step_count_is_chosen_on_data_the_steps_did_not_fit(trained_palm, monkeypatch):
    """Held-out rule: each step count is scored on the mini eval windows, not on the mini train set it
    fit; here the mini eval loss is made lowest after 3 of 5 steps, so 3 is chosen and then taken
    exactly at test time."""
    from learners.palm import adaptation
    from learners.palm.adaptation import PredictionAdapter

    population, learner, run_dir = trained_palm
    held_out = []
    real_collect, real_value, real_snapshot = (adaptation.collect_prediction_data, adaptation.loss_value,
                                               PredictionAdapter.snapshot)

    def collect(policy, population, member, episodes, seed):
        data = real_collect(policy, population, member, episodes, seed)
        if seed in {adaptation.derive_seed(0, "selection-eval", i) for i in range(2)}:
            held_out.append(data)
        return data

    def snapshot(self):
        out = real_snapshot(self)
        out.model.steps_taken = self.steps  # travels with the copy that is scored
        return out

    def value(model, data, *args, **kwargs):
        if any(data is d for d in held_out):
            return float((getattr(model, "steps_taken", 0) - 3) ** 2)
        return real_value(model, data, *args, **kwargs)

    monkeypatch.setattr(adaptation, "collect_prediction_data", collect)
    monkeypatch.setattr(adaptation, "loss_value", value)
    monkeypatch.setattr(PredictionAdapter, "snapshot", snapshot)
    adapter = make_adapter("algorithm2", {"episodes": 2, "lr_candidates": [1e-2], "select_members": 2})
    state = adapter.prepare(load_policy(run_dir), population, _run(learner))
    assert len(held_out) == 2 and (state["lr"], state["steps"]) == (1e-2, 3)
    adapted = adapter.adapt(load_policy(run_dir), state, population.members("test")[0])
    assert adapted.adaptation["steps"] == 3 and adapted.adaptation["step_rule"] == "held-out"


def test_per_episode_schedule_steps_after_every_episode(trained_palm, monkeypatch):
    """Algorithm 2's loop: one step after each episode, the next episode played by the updated
    network, the steps on every episode so far."""
    from learners.palm import adaptation

    population, learner, run_dir = trained_palm
    played = []
    real = adaptation.play_with_member

    def spy(policy, population, member, episodes, seed):
        played.append((episodes, next(policy.model.encoder.parameters()).detach().clone()))
        return real(policy, population, member, episodes, seed)

    monkeypatch.setattr(adaptation, "play_with_member", spy)
    adapter = make_adapter("algorithm2", {"episodes": 3, "lr": 1e-2, "schedule": "per-episode", "lr_candidates": []})
    policy = load_policy(run_dir)
    adapted = adapter.adapt(policy, adapter.prepare(policy, population, _run(learner)), population.members("test")[0])
    assert [episodes for episodes, _ in played] == [1, 1, 1] and adapted.adaptation["steps"] == 3
    assert all(not torch.equal(a, b) for (_, a), (_, b) in zip(played, played[1:]))  # each episode after a step
    assert adapted.adaptation["schedule"] == "per-episode"


def test_a_plain_gradient_step_is_theta_minus_rate_times_the_gradient(trained_palm):
    """One default step at rate delta moves exactly the chosen parameters to theta - delta * grad of
    L_pred + KL (the gradient taken here with the step's own seed for the latent samples), and nothing else."""
    from assistive_marl.randomness import derive_seed
    from learners.palm.adaptation import PredictionAdapter, collect_prediction_data
    from learners.palm.losses import PredictionLoss

    population, learner, run_dir = trained_palm
    policy = load_policy(run_dir)
    data = collect_prediction_data(policy, population, population.members("test")[0], 2, seed=3)
    delta = 0.05
    for parameters in ("encoder", "decoder"):
        reference = load_policy(run_dir).model  # the gradient by hand: the same loss, the same samples
        loss = PredictionLoss(reference.encoder, reference.decoder, 0.1)
        loss.set_keys(history="history", human_action="human_action")
        reference.encoder.train()
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(derive_seed(7, "adaptation-steps", 0))
            out = loss(data)
            (out["loss_pred"] + out["loss_kl"]).backward()
        adapter = PredictionAdapter(policy, lr=delta, kl_coeff=0.1, parameters=parameters, seed=7)
        adapter.step(data)
        moved = getattr(adapter.policy.model, parameters)
        for name, theta in getattr(reference, parameters).named_parameters():
            torch.testing.assert_close(dict(moved.named_parameters())[name], theta - delta * theta.grad, rtol=0, atol=1e-7)
        changed = {id(p) for p in moved.parameters()}
        original = dict(policy.model.named_parameters())
        for name, value in adapter.policy.model.named_parameters():  # the other network, the policy head, the critic
            if id(value) not in changed:
                assert torch.equal(value, original[name]), name
    adam = PredictionAdapter(policy, lr=delta, kl_coeff=0.1, optimizer="adam", seed=7)
    adam.step(data)  # Adam's first step is about delta * sign(grad), not delta * grad
    assert not torch.allclose(next(adam.policy.model.encoder.parameters()), next(adapter.policy.model.encoder.parameters()))


def test_the_adaptation_loss_is_the_runs_own_unless_set(trained_palm):
    population, learner, run_dir = trained_palm
    policy = load_policy(run_dir)
    kl0 = RunFacts(seed=0, config=make_config("palm-kl0", TINY))
    assert make_adapter("algorithm2", {"lr_candidates": []}).prepare(policy, population, kl0)["kl_coeff"] == 0.0
    assert make_adapter("algorithm2", {"lr_candidates": [], "kl_coeff": 0.5}).prepare(policy, population, kl0)["kl_coeff"] == 0.5


def test_adapter_settings_are_checked_when_made():
    for key, bad, expected in (("optimizer", "rmsprop", "optimizer: expected one of"), ("schedule", "online", "schedule: expected one of"),
                               ("parameters", "policy", "parameters: expected one of"), ("step_rule", "best", "step_rule: expected one of"),
                               ("steps", -1, "steps: expected an int >= 1"), ("episodes", "5", "'episodes' expected int"),
                               ("accept", True, "unknown config key 'accept'")):
        with pytest.raises(ValueError, match=expected):
            make_adapter("algorithm2", {key: bad})
    with pytest.raises(ValueError, match="episodes: expected an int >= 2"):
        make_adapter("online-offset", {"episodes": 1})  # the rows read the episodes after the first


def test_adaptation_at_rate_zero_leaves_the_encoder(trained_palm):
    from learners.palm.adaptation import collect_prediction_data, optimize_encoder

    population, learner, run_dir = trained_palm
    policy = load_policy(run_dir)
    data = collect_prediction_data(policy, population, population.members("test")[0], 2, seed=3)
    adapted = optimize_encoder(policy, data, 0.0, 5, kl_coeff=0.1)
    assert adapted.adaptation["steps"] == 0 and adapted.adaptation["loss_after"] == adapted.adaptation["loss_before"]
    for key, value in policy.model.encoder.state_dict().items():
        assert torch.equal(value, adapted.model.encoder.state_dict()[key])


def test_online_offset_is_evaluated_beside_palm_on_the_same_episodes(trained_palm):
    population, learner, run_dir = trained_palm
    policy = load_policy(run_dir)

    def online(**settings):
        adapter = make_adapter("online-offset", {"episodes": 3, **settings})
        return adapter, adapter.prepare(policy, population, _run(learner))

    still = evaluate_online(*online(lr=0.0), policy, population, seed=0)
    assert still["online"] == {"method": "offset", "episodes": 3, "prior_weight": 1.0, "lr": 0.0, "steps": 3}
    for split in ("train", "test"):  # no steps on the offset: no offset, no bias, PALM's own returns on every episode
        assert len(still[f"online_{split}"]["interaction_returns"][0]) == 3
        assert still[f"online_{split}"]["interaction_returns"] == still[f"online_{split}_before"]["interaction_returns"]
        assert len(still[f"online_{split}"]["returns"]) == len(population.members(split))
    moving = evaluate_online(*online(lr=0.5), policy, population, seed=0, splits=("test",))
    assert "online_train" not in moving and moving["online_test_before"] == still["online_test_before"]
    assert moving["online_test"]["interaction_returns"] != still["online_test"]["interaction_returns"]
    assert policy.interactions == 1  # the plain policy played K episodes for the comparison and was given back as it was
    with pytest.raises(ValueError, match="needs a population"):  # its bias is measured on train humans
        make_adapter("online-offset").prepare(policy, None, _run(learner))


def test_two_adapters_of_one_kind_are_refused(trained_palm):
    from learners.evaluation import applying_adapters

    with pytest.raises(ValueError, match="at most one adapter of kind 'between'"):
        applying_adapters([make_adapter("algorithm2"), make_adapter("algorithm2", {"lr": 0.1})], load_policy(trained_palm[2]))


GAIN_ADAPTER = '''
from dataclasses import dataclass

from learners.adapters import Adapter, AdapterConfig
from learners.rl.knobs import knob


@dataclass
class GainConfig(AdapterConfig):
    gain: float = knob(0.5, low=0)  #: the factor on the robot's actions


class Scaled:
    def __init__(self, policy, gain):
        self.policy, self.gain = policy, gain

    def __getattr__(self, name):
        return getattr(self.policy, name)

    def act(self, observation):
        return self.gain * self.policy.act(observation)


class GainAdapter(Adapter):
    name, label, same_label, kind, config_class = "gain", "gain", "ungained", "between", GainConfig

    def applies_to(self, policy):
        return True

    def prepare(self, policy, train_humans, run):
        return {"gain": self.config.gain}

    def adapt(self, policy, state, person):
        return Scaled(policy, state["gain"])
'''


def test_a_third_party_adapter_plugs_in_through_its_entry_point(mini_archive, smoke_run, tmp_path, monkeypatch):
    """An adapter package installed beside ours (fewer than 40 lines) is found by name, runs in ``eval``
    on any learner's run, and its rows carry its own labels."""
    import sys

    from experiments.tables import adapter_labels
    from assistive_marl.cli import main

    root = tmp_path / "site"
    (root / "gain_adapters").mkdir(parents=True)
    assert len(GAIN_ADAPTER.strip().splitlines()) < 40
    (root / "gain_adapters" / "__init__.py").write_text(GAIN_ADAPTER)
    (root / "gain_adapters-0.1.dist-info").mkdir()
    (root / "gain_adapters-0.1.dist-info" / "METADATA").write_text("Metadata-Version: 2.1\nName: gain-adapters\nVersion: 0.1\n")
    (root / "gain_adapters-0.1.dist-info" / "entry_points.txt").write_text("[assistive_marl.adapters]\ngain = gain_adapters:GainAdapter\n")
    monkeypatch.syspath_prepend(str(root))
    try:
        assert "gain" in list_adapters()
        run = str(smoke_run[0] / "runs" / "itch-mini" / "mlp-s0")
        out = tmp_path / "eval.json"
        assert main(["eval", run, "--population", mini_archive, "--episodes", "1", "--adapter", "gain", "--set", "gain=0.0",
                     "--adapt-only", "--json", str(out)]) == 0
        result = json.loads(out.read_text())
        assert result["adaptation"] == {"gain": 0.0} and result["adapter_configs"] == {"gain": {"gain": 0.0}}
        assert adapter_labels(result)["between"] == ("gain", "ungained")
        assert main(["eval", run, "--population", mini_archive, "--episodes", "1", "--adapt"]) == 2  # Algorithm 2: PALM only
    finally:
        sys.modules.pop("gain_adapters", None)


def test_eval_refuses_training_settings_and_settings_of_adapters_it_does_not_run(trained_palm, mini_archive, capsys):
    from assistive_marl.cli import main

    population, learner, run_dir = trained_palm
    base = ["eval", run_dir, "--population", mini_archive, "--episodes", "1"]
    for extra, expected in ((["--adapt", "--set", "iterations=5"], "--set iterations: a training setting of learner 'palm'"),
                            (["--set", "window=8"], "--set window: a training setting of learner 'palm'"),
                            (["--adapt", "--set", "online-offset.lr=0.2"], "adapter 'online-offset' is not run by this command"),
                            (["--adapt", "--adapter", "online-offset", "--set", "lr=0.2"], "a setting of several adapters run"),
                            (["--adapter", "online-offset", "--set", "schedule=batch"], "no adapter run here has it"),
                            (["--adapt", "--set", "algorithm2.rate=0.2"], "unknown config key 'rate'"),
                            (["--adapter", "algorithm3"], "unknown adapter 'algorithm3'")):
        assert main(base + extra) == 2, extra
        assert expected in capsys.readouterr().err, extra


def test_a_run_stored_with_adaptation_settings_in_its_config_still_loads(trained_palm, tmp_path, caplog):
    """Runs trained before adapters were named stored Algorithm 2's and the online offset's settings in
    their learner config; they never changed training, so the run reads without them, saying so."""
    import logging
    import shutil

    from learners.api import RUN_INFO, read_run_info

    population, learner, run_dir = trained_palm
    old = tmp_path / "old"
    shutil.copytree(run_dir, old)
    info = json.loads((old / RUN_INFO).read_text())
    info["config"].update(adapt_online="offset", adapt_episodes=2, online_lr=0.5, adapt_accept=True)
    (old / RUN_INFO).write_text(json.dumps(info))
    with caplog.at_level(logging.INFO, logger="learners.api"):
        loaded, _ = read_run_info(str(old))
    assert loaded.config == learner.config
    assert "['adapt_accept', 'adapt_episodes', 'adapt_online', 'online_lr'] are the adapters' now" in caplog.text
