"""PALM and its baselines end to end on the tiny population: train, resume, encode, adapt, evaluate."""

import json
import os

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("torchrl")

from learners.api import get_learner, list_learners, load_policy, make_config  # noqa: E402
from learners.evaluation import member_returns, normalized_rewards  # noqa: E402
from learners.palm.adaptation import adapt_encoder  # noqa: E402
from learners.references import EXPERT, ZERO  # noqa: E402
from populations.archive import Population  # noqa: E402

TINY = {"iterations": 2, "num_envs": 4, "epochs": 1, "minibatches": 2, "checkpoint_every": 1}


@pytest.fixture(scope="module")
def trained_palm(mini_archive, tmp_path_factory):
    run_dir = str(tmp_path_factory.mktemp("palm") / "run")
    population = Population.load(mini_archive)
    learner = get_learner("palm")(make_config("palm", {**TINY, "adapt_episodes": 3}))
    learner.train(population, run_dir)
    return population, learner, run_dir


def test_builtins_registered():
    assert {"palm", "rnn", "mlp", "oracle"} <= set(list_learners())


def test_training_writes_log_checkpoint_and_resumes(trained_palm):
    population, learner, run_dir = trained_palm
    rows = open(os.path.join(run_dir, "log.csv")).read().splitlines()
    assert rows[0].startswith("iteration,return") and "loss_pred" in rows[0] and "pred" in rows[0].split(",") and len(rows) == 3
    assert json.load(open(os.path.join(run_dir, "checkpoints", "latest.json")))["step"] == 2
    # asking for more iterations resumes from the checkpoint instead of starting again
    more = get_learner("palm")(make_config("palm", {**TINY, "iterations": 3}))
    more.train(population, run_dir)
    rows = open(os.path.join(run_dir, "log.csv")).read().splitlines()
    assert [r.split(",")[0] for r in rows[1:]] == ["0", "1", "2"]


def test_loaded_policy_acts_and_matches(trained_palm):
    population, _, run_dir = trained_palm
    policy = load_policy(run_dir)
    members = population.members("train")
    returns = member_returns(population, members, policy, episodes=1)
    again = member_returns(population, members, load_policy(run_dir), episodes=1)
    np.testing.assert_allclose(returns, again)  # deterministic policy, seeded scenes
    zero = member_returns(population, members, ZERO, episodes=1)
    expert = member_returns(population, members, EXPERT, episodes=1)
    # the score of the loaded policy, worked out member by member from the three rollouts' returns
    # (every member whose expert beats the idle robot by more than 1e-3 counts; the others are left out)
    kept = [(r - z) / (e - z) for r, z, e in zip(returns, zero, expert) if e - z > 1e-3]
    score, left_out = normalized_rewards(returns, zero, expert)
    assert left_out == len(members) - len(kept) and score == pytest.approx(sum(kept) / len(kept))
    assert not np.array_equal(zero, expert)  # the two references are different robots


def latents_with(policy, population, member, episodes=2):
    """Mean encoder latent over an episode with one member's human."""
    from learners.frozen import FrozenHumanVectorEnv

    env = FrozenHumanVectorEnv(population, members=[member], num_envs=episodes, seed=0)
    obs, _ = env.reset(seed=0, assign=[0] * episodes)
    policy.reset(episodes)
    latents, human_moves = [], []
    for _ in range(env.max_steps):
        action = policy.act(obs)
        latents.append(torch.as_tensor(policy.latent()))
        obs, _, _, _, info = env.step(action)
        policy.observe(info["human_action"], action)
        human_moves.append(np.abs(info["human_action"]).mean())
    env.close()
    return torch.cat(latents).mean(0), float(np.mean(human_moves))


def test_encoder_separates_humans_that_behave_differently(trained_palm, tmp_path):
    """Humans of two co-optimization runs (seeds 0 and 1) behave differently; PALM's latents differ."""
    import dataclasses

    from populations.build import build_population
    from populations.builtin_specs import load_spec

    _, _, run_dir = trained_palm
    spec = load_spec("itch-mini")
    spec = dataclasses.replace(spec, seeds=(0, 1), coopt=dataclasses.replace(spec.coopt, iterations=2))
    population = Population.load(build_population(spec, str(tmp_path / "two"), workers=1))
    policy = load_policy(run_dir)
    first, second = (next(m for m in population.members("train") if m.run == run.run_id) for run in spec.runs())
    latent_a, moves_a = latents_with(policy, population, first)
    latent_b, moves_b = latents_with(policy, population, second)
    assert abs(moves_a - moves_b) > 1e-3  # the two humans do behave differently
    assert (latent_a - latent_b).abs().max() > 1e-3


def test_adaptation_lowers_prediction_loss_and_leaves_the_original(trained_palm):
    population, learner, run_dir = trained_palm
    policy = load_policy(run_dir)
    before = {k: v.clone() for k, v in policy.model.encoder.state_dict().items()}
    member = population.members("test")[0]
    config = make_config("palm", {**TINY, "adapt_episodes": 3, "adapt_lr": 1e-2, "adapt_steps": 4})
    adapted = adapt_encoder(policy, population, member, config)  # the defaults: plain gradient steps, exactly adapt_steps
    assert adapted.adaptation["loss_after"] < adapted.adaptation["loss_before"]
    assert adapted.adaptation["steps"] == 4 and adapted.adaptation["optimizer"] == "sgd"
    assert adapted.adaptation["latent_shift"] > 0 and adapted.adaptation["sigma"] > 0
    for key, value in policy.model.encoder.state_dict().items():
        assert torch.equal(value, before[key])  # the trained policy is untouched
    assert member_returns(population, [member], adapted, episodes=1).shape == (1,)


@pytest.mark.parametrize("name", ["rnn", "mlp"])
def test_baselines_train(name, mini_archive, tmp_path):
    population = Population.load(mini_archive)
    get_learner(name)(make_config(name, TINY)).train(population, str(tmp_path / name))
    policy = load_policy(str(tmp_path / name))
    assert type(policy.model) is get_learner(name).model_class
    assert member_returns(population, population.members("test"), policy, episodes=1).shape == (1,)


def test_reproduce_smoke_writes_table_csv_and_charts(smoke_run):
    from experiments.pipeline import run_preset

    out, report = smoke_run
    robots = {(r["robot"], r["split"]) for r in report["rows"]}
    assert {("palm", "IND"), ("palm", "OOD"), ("palm+adapt", "OOD"), ("rnn", "OOD"), ("mlp", "IND"), ("expert", "OOD"),
            ("zero", "IND"), ("scripted", "OOD"), ("palm+online", "OOD"), ("palm@online", "OOD"), ("palm+online", "IND")} <= robots
    assert not any(robot.startswith("rnn+") for robot, _ in robots)  # only PALM has the online setting
    by_robot = {(r["robot"], r["split"]): r for r in report["rows"]}
    for split in ("IND", "OOD"):
        assert by_robot[("expert", split)]["mean"] == pytest.approx(1.0)
        assert by_robot[("zero", split)]["mean"] == pytest.approx(0.0)
        assert by_robot[("palm", split)]["metric"] == "scratches"
    pairs = {(d["better"], d["worse"], d["split"]) for d in report["differences"]}
    assert any({b, w} == {"palm", "mlp"} and s == "OOD" for b, w, s in pairs)
    for d in report["differences"]:
        assert d["difference"] >= 0
    for name in ("results.md", "results.csv", "results.png", "timing.json", "differences.json"):
        assert (out / name).stat().st_size > 0
    assert (out / "runs" / "itch-mini" / "palm-s0" / "learning_curve.png").exists()
    assert (out / "runs" / "itch-mini" / "palm-s0" / "latents.png").exists()  # a latent learner's figure
    assert not (out / "runs" / "itch-mini" / "mlp-s0" / "latents.png").exists()
    assert (out / "runs" / "itch-mini" / "palm-s0" / "evaluation.json").exists()
    text = (out / "results.md").read_text()
    assert "## itch-mini" in text and "| palm |" in text and "goal-blind scripted" in text and "test decoding R^2" in text
    assert "| palm | online, first episode | IND |" in text and "| palm | adapt | OOD |" in text

    # a second run finds every job done and gives the same table
    again = run_preset("smoke", str(out), workers=1)
    assert again["rows"] == report["rows"]


def test_a_preset_variant_is_a_learner_with_config_changes_and_a_row_of_its_own(mini_archive, tmp_path, monkeypatch):
    import dataclasses
    import shutil

    from experiments import pipeline

    out = tmp_path / "results"
    (out / "populations").mkdir(parents=True)
    shutil.copytree(mini_archive, out / "populations" / "itch-mini")
    variant = dataclasses.replace(pipeline.PRESETS["smoke"], learners=("mlp",), variants={"mlp-fast": ("mlp", {"lr": 1e-3})})
    monkeypatch.setitem(pipeline.PRESETS, "variant", variant)
    report = pipeline.run_preset("variant", str(out), workers=1)
    assert {("mlp", "OOD"), ("mlp-fast", "OOD")} <= {(r["robot"], r["split"]) for r in report["rows"]}
    runs = out / "runs" / "itch-mini"
    plain, fast = (json.loads((runs / f"{label}-s0" / "learner.json").read_text()) for label in ("mlp", "mlp-fast"))
    assert plain["learner"] == fast["learner"] == "mlp" and fast["config"]["lr"] == 1e-3 != plain["config"]["lr"]
    broken = dataclasses.replace(variant, variants={"mlp-bad": ("mlp", {"lr": -1.0})})
    monkeypatch.setitem(pipeline.PRESETS, "broken", broken)
    monkeypatch.setattr(pipeline, "run_jobs", lambda *a, **k: pytest.fail("ran a job"))
    with pytest.raises(ValueError, match="lr: expected a number > 0"):  # before anything is built or run
        pipeline.run_preset("broken", str(tmp_path / "broken"), workers=1)
    assert not (tmp_path / "broken" / "populations" / "itch-mini").exists()


def test_adaptation_rate_chosen_on_train_humans_only(trained_palm, monkeypatch):
    from learners.palm import adaptation

    population, learner, run_dir = trained_palm
    seen = []
    real = adaptation.play_with_member

    def spy(policy, population, member, episodes, seed):
        seen.append(member.split)
        return real(policy, population, member, episodes, seed)

    monkeypatch.setattr(adaptation, "play_with_member", spy)
    config = make_config("palm", {**TINY, "adapt_episodes": 2, "adapt_lr_candidates": [1e-4, 1e-2], "adapt_select_members": 2,
                                  "adapt_steps": 3})
    choice = adaptation.select_adaptation(load_policy(run_dir), population, config)
    assert (choice["lr"], choice["steps"]) in {(lr, k) for lr in (1e-4, 1e-2) for k in (1, 2, 3)}
    assert set(choice["eval_loss"]) == {f"lr={lr:g},steps={k}" for lr in (1e-4, 1e-2) for k in (1, 2, 3)}
    assert choice["eval_loss"][f"lr={choice['lr']:g},steps={choice['steps']}"] == min(choice["eval_loss"].values())
    assert seen and set(seen) == {"train"}


def test_adaptation_rate_chosen_by_return_can_choose_not_to_adapt(trained_palm, monkeypatch):
    """With adapt_select_by="return", 0 (no adaptation) is a candidate, every candidate's adapted policy
    plays the mini eval episodes itself, and the highest mean return wins; only train humans are used."""
    from learners.palm import adaptation

    population, learner, run_dir = trained_palm
    seen = []
    real = adaptation.play_with_member

    def spy(policy, population, member, episodes, seed):
        record = getattr(policy, "adaptation", {})
        seen.append((member.split, record.get("lr"), record.get("steps")))
        return real(policy, population, member, episodes, seed)

    monkeypatch.setattr(adaptation, "play_with_member", spy)
    config = make_config("palm", {**TINY, "adapt_episodes": 2, "adapt_lr_candidates": [1e-2], "adapt_select_members": 2,
                                  "adapt_select_by": "return", "adapt_steps": 2})
    choice = adaptation.select_adaptation(load_policy(run_dir), population, config)
    assert set(choice["eval_return"]) == {"lr=0,steps=0", "lr=0.01,steps=1", "lr=0.01,steps=2"} and choice["by"] == "return"
    assert f"lr={choice['lr']:g},steps={choice['steps']}" == max(choice["eval_return"], key=choice["eval_return"].get)
    assert {split for split, _, _ in seen} == {"train"}
    # per member: one mini train rollout with the trained policy, then one mini eval rollout per candidate
    assert [(lr, k) for _, lr, k in seen] == [(None, None), (0.0, 0), (1e-2, 1), (1e-2, 2)] * 2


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


def test_the_step_count_is_chosen_on_data_the_steps_did_not_fit(trained_palm, monkeypatch):
    """Held-out rule: each step count is scored on the mini eval windows, not on the mini train set it
    fit; here the mini eval loss is made lowest after 3 of 5 steps, so 3 is chosen and then taken
    exactly at test time."""
    from learners.palm import adaptation
    from learners.palm.adaptation import PredictionAdapter, chosen_config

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
    config = make_config("palm", {**TINY, "adapt_episodes": 2, "adapt_lr_candidates": [1e-2], "adapt_select_members": 2})
    choice = adaptation.select_adaptation(load_policy(run_dir), population, config)
    assert len(held_out) == 2 and (choice["lr"], choice["steps"]) == (1e-2, 3)
    adapted = adaptation.adapt_encoder(load_policy(run_dir), population, population.members("test")[0], chosen_config(config, choice))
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
    config = make_config("palm", {**TINY, "adapt_episodes": 3, "adapt_lr": 1e-2, "adapt_schedule": "per-episode"})
    adapted = adaptation.adapt_encoder(load_policy(run_dir), population, population.members("test")[0], config)
    assert [episodes for episodes, _ in played] == [1, 1, 1] and adapted.adaptation["steps"] == 3
    assert all(not torch.equal(a, b) for (_, a), (_, b) in zip(played, played[1:]))  # each episode after a step
    assert adapted.adaptation["schedule"] == "per-episode"


def test_adaptation_options_are_checked_when_the_config_is_made():
    with pytest.raises(ValueError, match="adapt_select_by: expected one of"):
        make_config("palm", {"adapt_select_by": "loss"})
    with pytest.raises(ValueError, match="adapt_anchor_coeff: expected a number >= 0"):
        make_config("palm", {"adapt_anchor_coeff": -1.0})
    for name, bad in (("adapt_optimizer", "rmsprop"), ("adapt_schedule", "online"), ("adapt_parameters", "policy"),
                      ("adapt_step_rule", "best")):
        with pytest.raises(ValueError, match=f"{name}: expected one of"):
            make_config("palm", {name: bad})
    with pytest.raises(ValueError, match="adapt_steps: expected an int >= 1"):
        make_config("palm", {"adapt_steps": -1})


def test_adaptation_at_rate_zero_leaves_the_encoder(trained_palm):
    from learners.palm.adaptation import collect_prediction_data, optimize_encoder

    population, learner, run_dir = trained_palm
    policy = load_policy(run_dir)
    data = collect_prediction_data(policy, population, population.members("test")[0], 2, seed=3)
    adapted = optimize_encoder(policy, data, 0.0, 5, kl_coeff=0.1)
    assert adapted.adaptation["steps"] == 0 and adapted.adaptation["loss_after"] == adapted.adaptation["loss_before"]
    for key, value in policy.model.encoder.state_dict().items():
        assert torch.equal(value, adapted.model.encoder.state_dict()[key])


def test_latent_anchor_keeps_the_adapted_latent_near_the_trained_one(trained_palm):
    """The anchor's defining trait: with it, the latent mean moves less from the unadapted encoder's on
    the adaptation windows than without it (same data, rate and steps), and its loss_before includes
    no drift (the drift of the unadapted encoder is 0)."""
    from learners.palm.adaptation import collect_prediction_data, optimize_encoder

    population, learner, run_dir = trained_palm
    policy = load_policy(run_dir)
    data = collect_prediction_data(policy, population, population.members("test")[0], 2, seed=3)

    def latent(p):
        p.model.encoder.eval()
        with torch.no_grad():
            return p.model.encoder(data["history"], sample=False)[0]

    start = latent(policy)
    free = optimize_encoder(policy, data, 3e-2, 5, kl_coeff=0.1, optimizer="adam")
    anchored = optimize_encoder(policy, data, 3e-2, 5, kl_coeff=0.1, anchor_coeff=100.0, optimizer="adam")
    assert free.adaptation["loss_before"] == pytest.approx(anchored.adaptation["loss_before"], rel=1e-6)
    drift_free = (latent(free) - start).pow(2).sum(-1).mean()
    drift_anchored = (latent(anchored) - start).pow(2).sum(-1).mean()
    assert drift_free > 0 and drift_anchored < 0.5 * drift_free


def test_online_adaptation_is_evaluated_beside_palm_on_the_same_episodes(trained_palm):
    from learners.evaluation import evaluate_online

    population, learner, run_dir = trained_palm
    policy = load_policy(run_dir)
    assert evaluate_online(learner, policy, population) == {}  # adapt_online "none": nothing to evaluate
    config = {**TINY, "adapt_online": "offset", "online_episodes": 3}
    still = evaluate_online(get_learner("palm")(make_config("palm", {**config, "online_lr": 0.0})), policy, population)
    assert still["online"] == {"method": "offset", "episodes": 3, "prior_weight": 1.0, "lr": 0.0, "steps": 3}
    for split in ("train", "test"):  # no steps on the offset: no offset, no bias, PALM's own returns on every episode
        assert len(still[f"online_{split}"]["interaction_returns"][0]) == 3
        assert still[f"online_{split}"]["interaction_returns"] == still[f"online_{split}_before"]["interaction_returns"]
        assert len(still[f"online_{split}"]["returns"]) == len(population.members(split))
    moving = evaluate_online(get_learner("palm")(make_config("palm", {**config, "online_lr": 0.5})), policy, population, ("test",))
    assert "online_train" not in moving and moving["online_test_before"] == still["online_test_before"]
    assert moving["online_test"]["interaction_returns"] != still["online_test"]["interaction_returns"]
    assert policy.interactions == 1  # the plain policy played K episodes for the comparison and was given back as it was
    with pytest.raises(ValueError, match="needs a population"):  # its bias is measured on train humans
        get_learner("palm")(make_config("palm", config)).online_policy(policy, None)
    with pytest.raises(ValueError, match="online_episodes"):
        make_config("palm", {"online_episodes": 1})  # the rows read the episodes after the first


@pytest.mark.parametrize("name", ["mlp", "rili"])
def test_resumed_training_equals_uninterrupted(name, mini_archive, tmp_path):
    """Rollout seeds come from the iteration, the RNGs are checkpointed and so is what a rollout carries
    to the next (RILI's: each scene's member, met for 4 episodes running, and the robot's memory of
    them): a resumed run ends where an uninterrupted one does, bit for bit."""
    population = Population.load(mini_archive)
    straight = tmp_path / "straight"
    get_learner(name)(make_config(name, {**TINY, "iterations": 3})).train(population, str(straight))
    stopped = tmp_path / "stopped"
    get_learner(name)(make_config(name, {**TINY, "iterations": 2})).train(population, str(stopped))
    get_learner(name)(make_config(name, {**TINY, "iterations": 3})).train(population, str(stopped))
    a = load_policy(str(straight)).model.state_dict()
    b = load_policy(str(stopped)).model.state_dict()
    for key in a:
        assert torch.equal(a[key], b[key]), key


def test_adaptation_acceptance_keeps_the_trained_encoder_when_the_return_falls(trained_palm, monkeypatch):
    """adapt_accept: the adapted encoder is kept only if its return with the human is not lower than the
    adaptation episodes'; here the second rollout is made to score lower, so the encoder stays as trained."""
    from learners.palm import adaptation

    population, learner, run_dir = trained_palm
    policy = load_policy(run_dir)
    real = adaptation.play_with_member
    calls = []

    def scored(policy, population, member, episodes, seed):
        data, _ = real(policy, population, member, episodes, seed)
        calls.append(seed)
        return data, 10.0 if len(calls) == 1 else 5.0  # the adapted policy's episodes score lower

    monkeypatch.setattr(adaptation, "play_with_member", scored)
    config = make_config("palm", {**TINY, "adapt_episodes": 2, "adapt_lr": 3e-2, "adapt_accept": True})
    kept = adaptation.adapt_encoder(policy, population, population.members("test")[0], config)
    assert len(calls) == 2 and kept.adaptation["steps"] == 0 and kept.adaptation["rejected"]["accepted"] is False
    for key, value in policy.model.encoder.state_dict().items():
        assert torch.equal(value, kept.model.encoder.state_dict()[key])
    calls.clear()
    monkeypatch.setattr(adaptation, "play_with_member", lambda *a: (real(*a)[0], 1.0))  # equal returns: accepted
    accepted = adaptation.adapt_encoder(policy, population, population.members("test")[0], config)
    assert accepted.adaptation["accepted"] is True and accepted.adaptation["steps"] >= 1


def test_latent_offsets_are_drawn_per_episode_stored_and_read_by_the_loss(mini_archive, tmp_path):
    """``latent_offset_std`` > 0 (issue 23's candidate 3): each training scene's episode gets one offset,
    the batch keeps it, the loss's features are (o_t, mu_t + offset); a deployed policy acts without it."""
    from learners.trainer import TrainingHooks, train_robot

    population = Population.load(mini_archive)
    learner = get_learner("palm")(make_config("palm", {**TINY, "iterations": 1, "latent_offset_std": 0.5}))
    seen = {}
    policy = train_robot(learner, population, str(tmp_path / "run"), progress=False,
                         hooks=TrainingHooks(on_setup=lambda pool, robot: seen.update(robot=robot)))
    steps = seen["robot"].steps
    offsets = torch.stack([step["latent_offset"] for step in steps])  # [T, scenes, latent]
    assert offsets.shape == (len(steps), 4, 4)
    assert torch.equal(offsets, offsets[:1].expand_as(offsets))  # one offset a scene for the whole episode
    assert len({tuple(row.tolist()) for row in offsets[0]}) == 4 and 0.1 < float(offsets.std()) < 1.5  # the scenes' own draws
    model = policy.model
    step = steps[10].clone()
    features = model.features_op(step.select(*model.in_keys))["features"]
    mu = model.encoder(step["history"], sample=False)[0]
    torch.testing.assert_close(features, torch.cat((step["observation"], mu + step["latent_offset"]), dim=-1))
    # deployed: the loaded policy reads (history, observation) alone; its features carry mu itself
    loaded = get_learner("palm").load(str(tmp_path / "run"))
    assert loaded.model.in_keys == ("history", "observation", "latent_offset")
    plain = loaded.model.actor_net.features(step["history"], step["observation"])
    torch.testing.assert_close(plain, torch.cat((step["observation"], mu), dim=-1))
    # on a TensorDict without the offset (a deployed rollout's) the feature pass reads mu alone
    deployed = loaded.model(step.select("history", "observation"))
    torch.testing.assert_close(deployed["features"], plain)
    from learners.palm.modules import PALMModel, PALMNetConfig

    assert make_config("palm", {}).latent_offset_std == 0 and PALMModel(PALMNetConfig(5, 2, 3)).in_keys == ("history", "observation")
