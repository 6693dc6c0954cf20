"""The sub-commands the layers above the env library add: train, eval (the pipeline's protocol) and
their errors; the env library's parser gets them through the entry-point group."""

import pytest

pytest.importorskip("torchrl")

from assistive_marl.cli import build_parser, main  # noqa: E402

SMALL = ["--set", "iterations=2", "--set", "num_envs=4", "--set", "epochs=1", "--set", "minibatches=2"]


def test_layers_add_their_commands():
    commands = set(build_parser()._subparsers._group_actions[0].choices)
    assert {"envs", "render", "bench", "docs", "train", "eval", "populate", "probe", "reproduce"} <= commands


def test_train_then_eval_with_adaptation(mini_archive, tmp_path, capsys):
    run = str(tmp_path / "palm")
    assert main(["train", "palm", "--population", mini_archive, "--out", run, *SMALL]) == 0
    capsys.readouterr()
    assert main(["eval", run, "--population", mini_archive, "--episodes", "1", "--adapt", "--set", "episodes=2",
                 "--set", "select_members=1"]) == 0
    out = capsys.readouterr().out
    assert "IND: normalized reward" in out and "OOD: normalized reward" in out and "scratches" in out
    assert "OOD adapted: normalized reward" in out  # the same protocol as reproduce: the rate chosen on train humans
    assert "adaptation settings chosen on train humans" in out and "eval_loss" in out
    assert main(["eval", run, "--population", mini_archive, "--episodes", "1", "--adapter", "online-offset"]) == 0
    out = capsys.readouterr().out
    assert "OOD adapting online, episodes 2+ with each person: normalized reward" in out and "OOD adapted" not in out
    assert "IND without adapting, episodes 2+ with each person" in out and 'within-episode adaptation: {"method": "offset"' in out


def test_eval_adapt_only_with_settings_writes_json(mini_archive, tmp_path, capsys):
    import json

    run = str(tmp_path / "palm")
    assert main(["train", "palm", "--population", mini_archive, "--out", run, *SMALL]) == 0
    capsys.readouterr()
    path = str(tmp_path / "eval.json")
    settings = ["--set", "algorithm2.episodes=2", "--set", "algorithm2.select_members=1"]
    assert main(["eval", run, "--population", mini_archive, "--episodes", "1", "--adapt", "--adapt-only", "--adapt-members", "2",
                 *settings, "--set", "algorithm2.schedule=per-episode", "--json", path]) == 0
    out = capsys.readouterr().out
    assert "IND:" not in out and "OOD before adaptation (same members)" in out and "OOD adapted" in out
    result = json.loads(open(path).read())
    assert "train" not in result and "test" not in result  # --adapt-only skips the whole splits
    from populations.archive import Population

    expected = len(Population.load(mini_archive).members("test")[:2])
    assert len(result["adapted"]["returns"]) == len(result["adapted_before"]["returns"]) == expected >= 1
    assert result["adapter_configs"]["algorithm2"]["schedule"] == "per-episode" and "schedule" not in result["config"]
    assert result["adaptation"]["schedule"] == "per-episode" and set(result["adaptation"]["eval_loss"]) == {
        f"lr={lr:g},steps=5" for lr in (1e-4, 1e-3, 1e-2, 1e-1, 1.0)}  # the per-episode loop fixes the step count
    # the diagnostic in distribution: adapting to train humans, scored against the train split's references
    assert main(["eval", run, "--population", mini_archive, "--episodes", "1", "--adapt", "--adapt-only", "--adapt-members", "1",
                 *settings, "--adapt-split", "train", "--json", path]) == 0
    assert "IND adapted" in capsys.readouterr().out and json.loads(open(path).read())["adapt_split"] == "train"
    # a setting no adapter has, and --adapt-only without an adapter that adapts between episodes, are refused by name
    assert main(["eval", run, "--population", mini_archive, "--adapt", "--set", "adapt_by=return"]) == 2
    assert "--set adapt_by: no adapter run here has it" in capsys.readouterr().err
    assert main(["eval", run, "--population", mini_archive, "--adapt-only"]) == 2
    assert "--adapt-only: needs an adapter that adapts between episodes" in capsys.readouterr().err


def test_eval_of_a_directory_that_is_not_a_run(mini_archive, tmp_path, capsys):
    assert main(["eval", str(tmp_path), "--population", mini_archive]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a training run (no learner.json)" in err[0]


def test_train_rejects_an_unknown_config_key(mini_archive, tmp_path, capsys):
    assert main(["train", "rnn", "--population", mini_archive, "--out", str(tmp_path / "r"), "--set", "latent=3"]) == 2
    assert "unknown config key 'latent'" in capsys.readouterr().err


def test_latents_figure_and_decoding_number(mini_archive, tmp_path, capsys):
    import json

    run = str(tmp_path / "palm")
    assert main(["train", "palm", "--population", mini_archive, "--out", run, *SMALL]) == 0
    capsys.readouterr()
    figure = tmp_path / "latents.png"
    assert main(["latents", run, "--population", mini_archive, "--out", str(figure), "--episodes", "1"]) == 0
    out = capsys.readouterr().out
    report = json.loads(out[: out.rindex("}") + 1])
    assert report["points_train"] == 3 and report["points_test"] == 1 and figure.stat().st_size > 0
    mlp = str(tmp_path / "mlp")
    assert main(["train", "mlp", "--population", mini_archive, "--out", mlp, *SMALL]) == 0
    assert main(["latents", mlp, "--population", mini_archive, "--out", str(figure)]) == 2
    assert "shows no latent" in capsys.readouterr().err


def test_bench_torchrl_comes_from_the_learning_layer(capsys):
    import json

    assert main(["bench", "--torchrl", "--env", "AssistiveReacher-v0", "--batch", "2", "--frames", "200", "--json"]) == 0
    (row,) = json.loads(capsys.readouterr().out)
    assert row["env_id"] == "AssistiveReacher-v0" and row["num_envs"] == 2 and row["collector_frames_per_s"] > 0


def test_bench_learner_splits_an_iteration(mini_archive, capsys):
    import json

    assert main(["bench", "--learner", "palm", "--population", mini_archive, "--set", "num_envs=4", "--set", "epochs=1",
                 "--set", "minibatches=2", "--json"]) == 0
    (row,) = json.loads(capsys.readouterr().out)
    assert row["learner"] == "palm" and row["transitions"] == 4 * 100
    parts = row["physics_s"] + row["humans_s"] + row["experts_s"] + row["policy_s"]
    assert 0 < parts <= row["rollout_s"] and row["update_s"] > 0 and row["transitions_per_s"] > 0
    assert main(["bench", "--learner", "palm"]) == 2
    assert "--population" in capsys.readouterr().err
