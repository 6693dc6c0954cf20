"""PALM and its baselines end to end on the tiny population: train, resume, encode, evaluate (PALM's
adapters: tests/test_adapters.py)."""

import json
import os

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("torchrl")

from learners.api import get_learner, list_learners, load_policy, make_config  # noqa: E402
from learners.evaluation import member_returns, normalized_rewards  # noqa: E402
from learners.references import EXPERT, ZERO  # noqa: E402
from populations.archive import Population  # noqa: E402

TINY = {"iterations": 2, "num_envs": 4, "epochs": 1, "minibatches": 2, "checkpoint_every": 1}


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


def test_a_copied_training_resumes_where_its_source_ended(trained_palm, tmp_path):
    import dataclasses

    from assistive_marl.files import STAGING_MARK
    from learners.trainer import copy_training

    population, learner, run_dir = trained_palm
    target = tmp_path / "copy"
    (target / ("checkpoints" + STAGING_MARK + "copy")).mkdir(parents=True)  # what a killed copy leaves
    assert copy_training(run_dir, str(target))
    assert not copy_training(run_dir, str(target))  # a run with checkpoints of its own keeps them
    assert not list(target.glob("*" + STAGING_MARK + "*"))
    log = (target / "log.csv").read_bytes()
    assert log == open(os.path.join(run_dir, "log.csv"), "rb").read()
    step = json.load(open(target / "checkpoints" / "latest.json"))["step"]
    get_learner("palm")(dataclasses.replace(learner.config, iterations=step)).train(population, str(target))
    assert (target / "log.csv").read_bytes() == log  # nothing trained again
    a, b = load_policy(run_dir).model.state_dict(), load_policy(str(target)).model.state_dict()
    assert all(torch.equal(a[key], b[key]) for key in a)
    with pytest.raises(ValueError, match="no checkpoint to copy"):
        copy_training(str(tmp_path / "nothing"), str(tmp_path / "other"))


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
