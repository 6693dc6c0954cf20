"""Bad input refused with one line naming the value and what is accepted, before any work."""

import dataclasses

import pytest


@pytest.mark.parametrize("fps", ["0", "nan", "-3", "inf", "fast"])
def test_play_refuses_a_frame_rate_that_is_not_a_positive_number(fps, tmp_path, capsys):
    from assistive_marl.cli import build_parser  # the command line's own parser, in this process (the same refusal, no start-up)

    with pytest.raises(SystemExit) as stopped:
        build_parser().parse_args(["play", "AssistiveReacher-v1", "--robot", str(tmp_path), "--fps", fps])
    assert stopped.value.code == 2
    assert f"--fps: expected a finite number > 0, got '{fps}'" in capsys.readouterr().err


def test_a_spec_without_seeds_or_penalties_is_refused_at_once():
    from populations.builtin_specs import load_spec

    spec = load_spec("itch-mini")
    for field in ("seeds", "human_action_penalties"):
        with pytest.raises(ValueError, match=rf"spec 'itch-mini': {field}: expected a non-empty list, got \[\]"):
            dataclasses.replace(spec, **{field: ()})


def test_algorithm2_settings_that_leave_no_candidate_are_refused():
    pytest.importorskip("torchrl")
    from learners.adapters import make_adapter

    with pytest.raises(ValueError, match="steps: expected an int >= 1, got 0"):
        make_adapter("algorithm2", {"steps": 0})
    with pytest.raises(ValueError, match=r"lr_candidates: expected a sequence of numbers > 0, got \(0,\)"):
        make_adapter("algorithm2", {"lr_candidates": [0]})


def test_probe_refuses_a_window_longer_than_the_episode(mini_archive):
    pytest.importorskip("torchrl")
    from populations.archive import Population
    from populations.probe import probe_population

    with pytest.raises(ValueError, match=r"window: expected 1 to \d+ \(the episode's steps\), got 500"):
        probe_population(Population.load(mini_archive), episodes=1, window=500)


def test_more_mini_batches_than_transitions_are_refused_before_the_run_directory(mini_archive, tmp_path):
    pytest.importorskip("torchrl")
    from learners.api import get_learner, make_config
    from populations.archive import Population

    run_dir = tmp_path / "run"
    config = make_config("mlp", {"num_envs": 2, "minibatches": 201, "iterations": 1})
    with pytest.raises(ValueError, match=r"^minibatches: expected at most the 200 transitions of an iteration "
                                         r"\(num_envs 2 x 100 steps\), got 201$"):
        get_learner("mlp")(config).train(Population.load(mini_archive), str(run_dir))
    assert not run_dir.exists()


@pytest.mark.parametrize("argv, message", [
    (["reproduce", "--preset", "smoke", "--workers", "100000"], "workers: expected at most "),
    (["reproduce", "--preset", "smoke", "--address", "127.0.0.1:1"], "address: only with backend 'ray' (got backend 'local'"),
    (["populate", "itch-mini", "--max-scenes", "3"], "max-scenes: expected at least 'itch-mini''s coopt.num_envs, 4 "),
])
def test_commands_refuse_before_writing_anything(argv, message, tmp_path, capsys):
    pytest.importorskip("torchrl")
    from assistive_marl.cli import main

    out = tmp_path / "out"
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("assistive-marl: error: ") and message in err, err
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == []  # no lock file, no timing, no run directory


def test_a_preset_key_no_learner_has_is_refused_not_dropped(tmp_path, monkeypatch):
    pytest.importorskip("torchrl")
    from experiments.pipeline import run_preset
    from experiments.presets import PRESETS

    typo = dataclasses.replace(PRESETS["smoke"], learner_config={**PRESETS["smoke"].learner_config, "iteration": 60})
    monkeypatch.setitem(PRESETS, "typo", typo)
    with pytest.raises(ValueError, match=r"^preset learner_config: \['iteration'\] is a field of no learner's config; "
                                         r"expected one of \['actor_hidden', "):
        run_preset("typo", str(tmp_path / "out"))
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("argv, message", [
    (["train", "mlp", "--population", "zoo:itch-d1", "--set", "seed=5"],
     "--set seed: this command sets seed from --seed; expected --seed, not --set seed"),
    (["bench", "--learner", "mlp", "--population", "zoo:itch-d1", "--set", "iterations=3"],
     "--set iterations: this command sets iterations from --iterations; expected --iterations, not --set iterations"),
    (["bench", "--learner", "mlp", "--population", "zoo:itch-d1", "--set", "seed=3"],
     "--set seed: this command sets seed from its fixed seed 0"),
])
def test_a_set_that_a_flag_would_override_is_refused(argv, message, tmp_path, capsys, monkeypatch):
    pytest.importorskip("torchrl")
    from assistive_marl.cli import main

    monkeypatch.chdir(tmp_path)  # train's default run directory would go here
    assert main(argv) == 2
    assert message in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
