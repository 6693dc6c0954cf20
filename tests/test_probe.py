"""The informativeness probe: decoding R^2 worked by hand, and the figures of a real population."""

import numpy as np
import pytest

pytest.importorskip("torchrl")

from populations.probe import decoding_r2, probe_population, probe_table  # noqa: E402


def test_decoding_r2_by_hand():
    x_train = np.array([[0.0], [1.0], [2.0], [3.0]])
    y_train = 2 * x_train + 1
    x_test = np.array([[4.0], [6.0]])
    # a tiny ridge barely shrinks the exact line y = 2x + 1: R^2 ~ 1 on points beyond the train range
    assert decoding_r2(x_train, y_train, x_test, 2 * x_test + 1, ridge=1e-9) == pytest.approx(1.0, abs=1e-6)
    # predicting 9 and 13 for targets 13 and 9: SSE = 32, SST = 8 around their mean 11 -> 1 - 32 / 8 = -3
    assert decoding_r2(x_train, y_train, x_test, np.array([[13.0], [9.0]]), ridge=1e-9) == pytest.approx(-3.0, abs=1e-6)
    # a target that does not vary among the test members is left out; none left -> nan
    two = np.concatenate([y_train, np.ones_like(y_train)], axis=1)
    test_two = np.concatenate([2 * x_test + 1, np.ones((2, 1))], axis=1)
    assert decoding_r2(x_train, two, x_test, test_two, ridge=1e-9) == pytest.approx(1.0, abs=1e-6)
    assert np.isnan(decoding_r2(x_train, y_train, x_test, np.ones((2, 1))))


def test_noise_does_not_decode():
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=(200, 10)), rng.normal(size=(200, 2))
    assert decoding_r2(x[:150], y[:150], x[150:], y[150:]) < 0.1


def test_probe_of_a_real_population(mini_archive):
    from populations.archive import Population

    population = Population.load(mini_archive)
    report = probe_population(population, episodes=1, window=5)
    run = report["runs"]["p3.5-s0"]
    assert set(run) >= {"train", "test", "decoding_r2", "test_margin_share"}
    assert np.isnan(run["decoding_r2"])  # one test itch (0.9): the R^2 of a constant target is undefined, not 1 or 0
    for split in ("train", "test"):
        assert run[split]["human_action_norm"] > 0
        assert all(np.isfinite(value) for value in run[split].values()), run[split]
    # 4 co-optimization iterations make no expert: a train margin <= 0 gives no share (NaN), never a ratio of noise
    margins = [run[s]["expert_return"] - run[s]["zero_return"] for s in ("train", "test")]
    if margins[0] > 1e-9:
        assert run["test_margin_share"] == pytest.approx(margins[1] / margins[0])
    else:
        assert np.isnan(run["test_margin_share"])
        assert "task_cosine" not in run[split]  # the itch human acts in joint space: no task direction
        assert "expert_scratches" in run[split] and "zero_scratches" in run[split]
    assert report["runs"]["all"]["train"]["expert_return"] == pytest.approx(run["train"]["expert_return"])
    table = probe_table(report)
    assert table.count("\n") == 1 + 4  # header, rule, two runs x two splits
    # the build wrote the same report beside the manifest
    import json
    import os

    written = json.load(open(os.path.join(mini_archive, "report.json")))
    assert written["runs"].keys() == report["runs"].keys()


def test_probe_command(mini_archive, capsys, tmp_path):
    import json

    from assistive_marl.cli import main

    assert main(["probe", mini_archive, "--episodes", "1", "--window", "5", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["population"] == "itch-mini" and report["window"] == 5 and "p3.5-s0" in report["runs"]
    assert main(["probe", mini_archive, "--episodes", "1"]) == 0
    assert "| p3.5-s0 | test |" in capsys.readouterr().out
    assert main(["probe", str(tmp_path)]) == 2  # not an archive: one clear error line
    assert "manifest.json" in capsys.readouterr().err
