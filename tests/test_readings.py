"""The research readings of scripts/readings (outside the installed packages) still run: each on the
suite's smoke run (the tiny itch population, one PALM seed), writing what it measures."""

import json
import os
import subprocess
import sys

import pytest

pytest.importorskip("torchrl")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
READINGS = os.path.join(ROOT, "scripts", "readings")


def _run(script: str, *args: str) -> str:
    done = subprocess.run([sys.executable, os.path.join(READINGS, script), *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


@pytest.mark.slow
def test_the_readings_run_on_a_tiny_population(smoke_run, tmp_path):
    results = str(smoke_run[0])
    out = tmp_path / "adaptation.json"
    text = _run("adaptation_readings.py", results, "--spec", "itch-mini", "--members", "1", "--episodes", "1",
                "--settings", "letter", "--out", str(out))
    found = json.loads(out.read_text())
    assert "itch-mini | letter | before" in text and len(found["letter|palm-s0"]["after"]) == 1
    out = tmp_path / "headroom.json"
    text = _run("latent_headroom.py", results, "--spec", "itch-mini", "--out", str(out))
    assert "task decoding R^2" in text and json.loads(out.read_text())
    gif = tmp_path / "play.gif"
    member = json.loads((smoke_run[0] / "populations" / "itch-mini" / "manifest.json").read_text())
    text = _run("play_gif.py", str(smoke_run[0] / "runs" / "itch-mini" / "palm-s0"), "--population",
                str(smoke_run[0] / "populations" / "itch-mini"), "--member", _test_member(member), "--keys", "a:20,-:80",
                "--adapter", "online-offset", "--every", "10", "--out", str(gif))
    assert gif.read_bytes()[:6] == b"GIF89a" and "10 frames" in text


def _test_member(manifest: dict) -> str:
    return next(m["id"] for m in manifest["members"] if m["split"] == "test")


def test_the_rma_reader_error_is_what_the_hand_gives():
    import numpy as np

    sys.path.insert(0, READINGS)
    try:
        from rma_reader_error import reading
    finally:
        sys.path.remove(READINGS)
    # one scene, two steps, a 1-d z: read 1 then 2 where the teacher's z is 1 then 3
    read, target = np.array([[[1.0], [2.0]]]), np.array([[[1.0], [3.0]]])
    found = reading(read, target, trained_mean=np.array([1.0]))
    assert found["error"] == 0.5  # (0 + 1) / 2 over both steps
    assert found["error_late"] == 1.0 and found["bias"] == 1.0  # the second half: the last step alone
    assert found["slope"] == 0.5  # about the trained mean 1: the teacher moved 2, the reader 1


def test_protocol_pairs_pairs_by_draw_and_takes_the_better_gru(tmp_path):
    import csv

    scores = {("cand", "IND"): [0.8, 1.0], ("rnn", "IND"): [0.5, 0.9], ("rnn-w32", "IND"): [0.6, 0.6],
              ("cand", "OOD-person"): [0.6, 0.8]}
    with open(tmp_path / "results.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, ["spec", "robot", "split", "pooled_per_seed", "draws"])
        writer.writeheader()
        for (robot, split), values in scores.items():
            writer.writerow({"spec": "s", "robot": robot, "split": split, "pooled_per_seed": repr(values), "draws": repr(["s@0", "s@1"])})
    text = _run("protocol_pairs.py", str(tmp_path), "--spec", "s", "--row", "cand", "--against", "gru")
    assert "IND        cand 0.900" in text and "- rnn: +0.200" in text  # the better GRU by mean (0.7 against 0.6), paired
    # keeps 0.7 / 0.9; OOD-person - 0.8 IND per draw: 0.6 - 0.64 and 0.8 - 0.8
    assert "keeps 0.78 of its IND score" in text and "OOD-person - 0.8 IND -0.020" in text


def test_the_threshold_reading_parses_its_thresholds_and_names_bad_ones():
    import argparse

    sys.path.insert(0, READINGS)
    try:
        from gate_thresholds import thresholds_list
    finally:
        sys.path.remove(READINGS)
    assert thresholds_list("0,-0.5, -1") == (0.0, -0.5, -1.0)
    with pytest.raises(argparse.ArgumentTypeError, match="comma-separated numbers"):
        thresholds_list("0,low")
    with pytest.raises(argparse.ArgumentTypeError, match="at least one"):
        thresholds_list(",")


def test_the_expert_bias_reading_keeps_1_unbiased_and_moves_with_a_bias(mini_archive):
    from populations.archive import Population

    sys.path.insert(0, READINGS)
    try:
        from expert_bias import draw_reading
    finally:
        sys.path.remove(READINGS)
    found = draw_reading(Population.load(mini_archive), [0.0, 0.5], scenes=3, seed=1)
    assert found["expert normalized@0"] == 1.0  # sigma 0 plays the unbiased scenes again, exactly
    assert found["expert@0.5"] != found["expert@0"] and set(found) == {
        "zero@0", "expert@0", "zero@0.5", "expert@0.5", "expert normalized@0", "expert normalized@0.5"}
