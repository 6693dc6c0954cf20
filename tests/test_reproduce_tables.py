"""The results table's arithmetic on hand-made evaluations (no training): normalized reward per
member, normalized mean return per split, sample std over seeds, and the pairwise differences."""

import os

import numpy as np
import pytest

pytest.importorskip("torchrl")

from experiments.tables import summarize  # noqa: E402
from learners.rl.jobs import JobKey as K  # noqa: E402


def _scores(returns, metric):
    return {"returns": returns, "metric": metric, "metric_name": "scratches"}


def test_summarize_by_hand():
    results = {
        K("s", "zero"): {"train": _scores([0.0, 10.0], [0, 0]), "test": _scores([0.0, 10.0], [0, 0])},
        K("s", "expert"): {"train": _scores([10.0, 30.0], [5, 5]), "test": _scores([10.0, 12.0], [4, 4])},
        # seed 0: test per member (5 - 0) / 10 = 0.5 and (11 - 10) / 2 = 0.5 -> 0.5; pooled (8 - 5) / (11 - 5) = 0.5
        K("s", "palm", 0): {"train": _scores([10.0, 30.0], [5, 5]), "test": _scores([5.0, 11.0], [2, 3])},
        # seed 1: test per member 1.0 and (10 - 10) / 2 = 0 -> 0.5; pooled (10 - 5) / 6 = 0.8333
        K("s", "palm", 1): {"train": _scores([5.0, 20.0], [1, 3]), "test": _scores([10.0, 10.0], [4, 0])},
        # one seed: test per member 0 and -1 -> -0.5; pooled (4 - 5) / 6 = -0.1667
        K("s", "mlp", 0): {"train": _scores([0.0, 10.0], [0, 0]), "test": _scores([0.0, 8.0], [0, 1])},
    }
    rows, differences = summarize(results)
    by = {(r["robot"], r["split"]): r for r in rows}
    palm = by[("palm", "OOD")]
    assert palm["mean"] == pytest.approx(0.5) and palm["std"] == pytest.approx(0.0)
    assert palm["pooled_mean"] == pytest.approx((0.5 + 5 / 6) / 2)
    assert palm["pooled_std"] == pytest.approx(abs(5 / 6 - 0.5) / 2 ** 0.5)  # sample std of two values
    assert palm["metric_mean"] == pytest.approx((2.5 + 2.0) / 2) and palm["seeds"] == 2
    # IND: seed 0 = 1.0 per member; seed 1 = (0.5 + 0.5) / 2 = 0.5 -> mean 0.75, sample std 0.3536
    assert by[("palm", "IND")]["mean"] == pytest.approx(0.75) and by[("palm", "IND")]["std"] == pytest.approx(0.5 / 2 ** 0.5)
    assert by[("mlp", "OOD")]["mean"] == pytest.approx(-0.5) and by[("mlp", "OOD")]["pooled_mean"] == pytest.approx(-1 / 6)
    assert by[("zero", "OOD")]["mean"] == 0.0 and by[("expert", "OOD")]["mean"] == pytest.approx(1.0)
    assert by[("expert", "OOD")]["kind"] == "reference" and palm["kind"] == "learner"
    ood = {(d["measure"], d["better"], d["worse"]): d for d in differences if d["split"] == "OOD"}
    d = ood[("normalized reward", "palm", "mlp")]
    assert d["difference"] == pytest.approx(1.0) and d["pooled_std"] == pytest.approx(0.0)  # mlp has one seed: std 0
    assert d["in_pooled_stds"] is None  # no spread, no ratio (it was inf, which strict JSON cannot hold)
    ratio = ood[("normalized mean return", "palm", "mlp")]
    assert ratio["in_pooled_stds"] == pytest.approx(ratio["difference"] / ratio["pooled_std"])
    assert ("normalized reward", "mlp", "palm") not in ood
    assert ood[("normalized mean return", "palm", "mlp")]["difference"] == pytest.approx((0.5 + 5 / 6) / 2 + 1 / 6)
    # both palm seeds (0.5, 0.83) score above mlp's one (-0.17): probability of improvement 1; none on the other measure
    assert ood[("normalized mean return", "palm", "mlp")]["poi"] == 1.0 and "poi" not in d
    # the t interval over the two seeds' 0.5 and 0.8333: se 0.2357 / sqrt(2) = 0.1667, half 12.7062 * 0.1667
    assert palm["pooled_low"] == pytest.approx(2 / 3 - 2.11770, abs=1e-4) and palm["pooled_high"] == pytest.approx(2 / 3 + 2.11770, abs=1e-4)
    assert np.isnan(by[("mlp", "OOD")]["pooled_low"])  # one seed: no interval
    versus = ood[("normalized mean return", "palm", "mlp")]
    assert versus["test"] == "welch" and np.isnan(versus["p"]) and versus["poi_degenerate"]  # mlp has one run


def test_learners_on_the_same_population_draws_are_paired():
    """Two learners on population draws s@a, s@b, s@c of spec s (each draw with its own references; the
    RNN's seeds numbered otherwise): one row per learner, their difference the paired t over draws.
    X - Y per draw: 0.11, 0.09, 0.10 (sd 0.01), so 0.10 +- 4.3027 * 0.01 / sqrt(3); Welch's on the same
    scores spans 0."""
    ref = {split: _scores([0.0], [0]) for split in ("train", "test")}
    top = {split: _scores([10.0], [0]) for split in ("train", "test")}
    results = {}
    for seed, (draw, x, y) in enumerate((("s@a", 3.1, 2.0), ("s@b", 6.9, 6.0), ("s@c", 9.0, 8.0))):
        results[K(draw, "zero")], results[K(draw, "expert")] = ref, top
        results[K(draw, "palm", seed)] = {"train": _scores([x], [0]), "test": _scores([x], [0])}
        results[K(draw, "rnn", (seed + 1) % 3)] = {"train": _scores([y], [0]), "test": _scores([y], [0])}
    _, differences = summarize(results)
    d = next(d for d in differences if d["measure"] == "normalized mean return" and d["split"] == "OOD")
    assert (d["better"], d["worse"], d["test"]) == ("palm", "rnn", "paired")
    assert d["difference_low"] == pytest.approx(0.1 - 0.024841, abs=1e-5) and d["difference_high"] == pytest.approx(0.1 + 0.024841, abs=1e-5)
    from experiments.intervals import difference
    assert difference([0.31, 0.69, 0.9], [0.2, 0.6, 0.8]).low < 0 < d["difference_low"]


def test_adaptation_gain_is_paired_by_hand():
    """Two seeds, the same two humans before and after: test references zero 0, 0 and expert 10, 10, so
    the normalized mean return is the mean return / 10; seed 0 gains (6 - 4) / 10 = 0.2 on both humans,
    seed 1 (5 - 4) / 10 = 0.1 on both: gain 0.15, sd 0.0707 over the two seeds, so the paired t interval
    0.15 +- t(0.975, 1) 0.05 = 0.15 +- 0.6353."""
    from experiments.tables import adaptation_gains

    ref = {"train": _scores([0.0], [0]), "test": _scores([0.0, 0.0], [0, 0])}
    results = {K("s", "zero"): ref, K("s", "expert"): {"train": _scores([10.0], [0]), "test": _scores([10.0, 10.0], [0, 0])}}
    for seed, after in ((0, [6.0, 6.0]), (1, [5.0, 5.0])):
        results[K("s", "palm", seed)] = {"test": _scores([4.0, 4.0], [0, 0]), "adapted": _scores(after, [0, 0]),
                                     "adapted_before": _scores([4.0, 4.0], [0, 0])}
    (gain,) = adaptation_gains(results)
    assert (gain["robot"], gain["what"], gain["split"], gain["seeds"], gain["members"]) == ("palm", "adapt", "OOD", 2, 4)
    assert gain["gain"] == pytest.approx(0.15)
    assert gain["gain_low"] == pytest.approx(0.15 - 0.63531, abs=1e-4) and gain["gain_high"] == pytest.approx(0.15 + 0.63531, abs=1e-4)


def test_adapted_rows_are_compared_on_the_same_members():
    results = {
        K("s", "zero"): {"train": _scores([0.0, 0.0], [0, 0]), "test": _scores([0.0, 10.0], [0, 0])},
        K("s", "expert"): {"train": _scores([10.0, 10.0], [5, 5]), "test": _scores([10.0, 12.0], [4, 4])},
        # adapted to the first test member only: before 6 / 10 = 0.6 on it, after 8 / 10 = 0.8
        K("s", "palm", 0): {"train": _scores([5.0, 5.0], [1, 1]), "test": _scores([6.0, 11.0], [3, 1]),
                     "adapted": _scores([8.0], [2])},
    }
    rows, _ = summarize(results)
    by = {(r["robot"], r["split"]): r for r in rows}
    assert by[("palm+adapt", "OOD")]["mean"] == pytest.approx(0.8)
    assert by[("palm@adapted", "OOD")]["mean"] == pytest.approx(0.6) and by[("palm@adapted", "OOD")]["metric_mean"] == 3
    assert by[("palm", "OOD")]["mean"] == pytest.approx((0.6 + 0.5) / 2)  # the whole split
    results[K("s", "palm", 0)]["adapted"] = _scores([8.0, 11.0], [2, 1])  # every test member adapted: no extra row
    assert ("palm@adapted", "OOD") not in {(r["robot"], r["split"]) for r in summarize(results)[0]}


def test_adapted_rows_use_the_same_way_of_evaluating_when_recorded():
    results = {
        K("s", "zero"): {"train": _scores([0.0, 0.0], [0, 0]), "test": _scores([0.0, 10.0], [0, 0])},
        K("s", "expert"): {"train": _scores([10.0, 10.0], [5, 5]), "test": _scores([10.0, 12.0], [4, 4])},
        K("s", "palm", 0): {"train": _scores([5.0, 5.0], [1, 1]), "test": _scores([6.0, 11.0], [3, 1]),
                     "adapted": _scores([8.0, 11.0], [2, 1]), "adapted_before": _scores([4.0, 12.0], [1, 4])},
    }
    by = {(r["robot"], r["split"]): r for r in summarize(results)[0]}
    assert by[("palm@adapted", "OOD")]["mean"] == pytest.approx((0.4 + 1.0) / 2)  # adapted_before, not test
    assert by[("palm+adapt", "OOD")]["mean"] == pytest.approx((0.8 + 0.5) / 2)


def _online(episodes):
    """``online_scores`` of per-member consecutive episode returns (metric = return / 10)."""
    rows = [list(map(float, e)) for e in episodes]
    return {"returns": [sum(r[1:]) / (len(r) - 1) for r in rows], "metric": [sum(r[1:]) / (len(r) - 1) / 10 for r in rows],
            "first_returns": [r[0] for r in rows], "first_metric": [r[0] / 10 for r in rows], "metric_name": "scratches",
            "interaction_returns": rows}


def test_online_rows_and_gains_by_hand():
    """References zero 0 and expert 10 on both splits (normalized mean return = mean return / 10). One
    seed, two test humans, 3 consecutive episodes each: without adapting 4, 4, 4 on both; adapting
    online 3, 6, 8 and 5, 6, 6: the +online row reads episodes 2-3, (6 + 8 + 6 + 6) / 4 / 10 = 0.65, the
    @online row 0.4, gain +0.25; the first episode (3 + 5) / 2 / 10 - 0.4 = 0.0."""
    from experiments.tables import adaptation_gains

    ref = {split: _scores([0.0, 0.0], [0, 0]) for split in ("train", "test")}
    top = {split: _scores([10.0, 10.0], [0, 0]) for split in ("train", "test")}
    results = {K("s", "zero"): ref, K("s", "expert"): top,
               K("s", "palm", 0): {"train": _scores([5.0, 5.0], [0, 0]), "test": _scores([4.0, 4.0], [0, 0]),
                                   "online_test": _online([[3, 6, 8], [5, 6, 6]]), "online_test_before": _online([[4, 4, 4], [4, 4, 4]]),
                                   "online_train": _online([[5, 5, 5], [5, 5, 5]]), "online_train_before": _online([[5, 5, 5], [5, 5, 5]])}}
    by = {(r["robot"], r["split"]): r for r in summarize(results)[0]}
    assert by[("palm+online", "OOD")]["pooled_mean"] == pytest.approx(0.65)
    assert by[("palm+online", "OOD")]["metric_mean"] == pytest.approx(0.65)
    assert by[("palm@online", "OOD")]["pooled_mean"] == pytest.approx(0.4)
    assert by[("palm+online", "IND")]["pooled_mean"] == pytest.approx(0.5) == by[("palm@online", "IND")]["pooled_mean"]
    gains = {(g["what"], g["split"]): g for g in adaptation_gains(results)}
    assert set(gains) == {("online", "OOD"), ("online, first episode", "OOD"), ("online", "IND"), ("online, first episode", "IND")}
    assert gains[("online", "OOD")]["gain"] == pytest.approx(0.25) and gains[("online", "OOD")]["members"] == 2
    assert gains[("online, first episode", "OOD")]["gain"] == pytest.approx(0.0, abs=1e-12)
    assert gains[("online", "IND")]["gain"] == pytest.approx(0.0, abs=1e-12)
    assert np.isnan(gains[("online", "OOD")]["gain_low"])  # one seed: no interval over seeds


def test_jobs_run_longest_first():
    from experiments.pipeline import seconds_per_frame
    from learners.rl.jobs import Job, longest_first

    manifest = {"runs": [{"stats": {"frames": 1000, "train_seconds": 2.0}},
                         {"stats": {"frames": 1000, "train_seconds": 6.0}},
                         {"stats": {"frames": 2000, "train_seconds": 2.0}}]}
    assert seconds_per_frame(manifest) == pytest.approx(0.002)  # the median of 0.001, 0.002, 0.006
    assert seconds_per_frame({"runs": [{"stats": {"frames": 10}}]}) == 1.0  # no timing recorded
    costs = {K("r", "zero"): float("inf"), K("r", "mlp", 0): 1.0, K("i", "zero"): float("inf"), K("i", "mlp", 0): 2.0,
             K("i", "palm", 0): 2.0}
    jobs = [Job(key, print, "unused", cost=cost) for key, cost in costs.items()]
    assert [job.key for job in longest_first(jobs)] == [K("r", "zero"), K("i", "zero"), K("i", "mlp", 0), K("i", "palm", 0),
                                                       K("r", "mlp", 0)]


def test_a_spec_without_its_references_is_left_out():
    """A snapshot of a running directory may have a learner finished before the references."""
    results = {K("s", "mlp", 0): {"train": _scores([0.0, 10.0], [0, 0]), "test": _scores([0.0, 8.0], [0, 1])},
               K("t", "zero"): {"train": _scores([0.0], [0]), "test": _scores([0.0], [0])},
               K("t", "expert"): {"train": _scores([10.0], [1]), "test": _scores([10.0], [1])},
               K("t", "mlp", 0): {"train": _scores([5.0], [0]), "test": _scores([5.0], [0])}}
    rows, _ = summarize(results)
    assert {r["spec"] for r in rows} == {"t"}
    assert next(r for r in rows if r["robot"] == "mlp" and r["split"] == "OOD")["mean"] == pytest.approx(0.5)


def test_population_time_is_recorded_as_each_run_finishes(tmp_path, monkeypatch):
    # a reproduce killed in its population stage keeps that stage's time up to its last finished run
    import json
    import time

    import populations.build
    from experiments.pipeline import run_preset

    def killed_after_one_run(targets, *, on_run_done=None, **kwargs):
        time.sleep(0.01)
        on_run_done(None)
        raise KeyboardInterrupt  # before the next run finishes

    monkeypatch.setattr(populations.build, "build_populations", killed_after_one_run)
    with pytest.raises(KeyboardInterrupt):
        run_preset("smoke", str(tmp_path / "out"))
    timing = json.loads((tmp_path / "out" / "timing.json").read_text())
    assert timing["populations"] >= 0.01 and "training and evaluation" not in timing


def test_paper_core_evaluates_on_the_zoo_and_builds_nothing(tmp_path, monkeypatch):
    """paper-core names the shipped archives: no co-optimization runs, the paper's budget for every
    learner, and a named archive that is not there is an error rather than a build."""
    import dataclasses

    import populations.build
    from experiments import pipeline
    from experiments.presets import PAPER_PRESET_BUDGET, PRESETS, preset_archive
    from learners.learner_bench import PAPER_BUDGET as BENCH_BUDGET
    from learners.budgets import PAPER_BUDGET
    from populations.zoo import zoo_path

    preset = PRESETS["paper-core"]
    assert preset_archive(preset, "itch-d1", str(tmp_path)) == os.path.abspath(zoo_path("itch-d1"))
    assert preset_archive(preset, "reacher-far", str(tmp_path)) == os.path.abspath(zoo_path("reacher-far"))
    assert preset.learner_config == PAPER_PRESET_BUDGET == {**PAPER_BUDGET, "checkpoint_every": 10}
    assert PRESETS["paper"].learner_config is PAPER_PRESET_BUDGET and BENCH_BUDGET is PAPER_BUDGET  # one declaration
    assert (PAPER_BUDGET["iterations"], PAPER_BUDGET["num_envs"] * 100, PAPER_BUDGET["epochs"], PAPER_BUDGET["minibatches"],
            PAPER_BUDGET["lr"]) == (200, 19_200, 30, 20, 5e-5)  # the paper's D.2
    ten = PRESETS["paper-reacher"]  # paper-core's reacher jobs over 10 seeds: seeds 0-2 are the same jobs
    assert ten.seeds == tuple(range(10)) and ten.learners == ("palm", "rnn")
    for field in ("learner_config", "eval_episodes", "adapt_members"):
        assert getattr(ten, field) == getattr(preset, field), field
    assert ten.archives == {"reacher-far": preset.archives["reacher-far"]}
    monkeypatch.setattr(populations.build, "build_populations", lambda *a, **k: pytest.fail("built a population"))
    out = pipeline.run_preset("paper-core", str(tmp_path / "run"), tables_only=True)
    assert out["rows"] == []
    monkeypatch.setitem(pipeline.PRESETS, "broken", dataclasses.replace(preset, archives={"reacher-far": str(tmp_path / "none")}))
    with pytest.raises(FileNotFoundError, match="'reacher-far'.*no manifest.json"):
        pipeline.run_preset("broken", str(tmp_path / "broken"))


def test_presets_name_only_specs_they_run_and_judged_reacher_split():
    """A per-spec setting keyed by a spec the preset does not run is refused, not silently ignored;
    the presets whose populations are judged by the margin rule run the reacher on reacher-far, and the
    standard preset runs every setting on its shipped archive."""
    from experiments.presets import PRESETS, Preset, preset_spec

    with pytest.raises(ValueError, match=r"spec_overrides names specs \['reacher'\].*\['reacher-far'\]"):
        Preset(specs=("reacher-far",), spec_overrides={"reacher": {"seeds": (0,)}})
    with pytest.raises(ValueError, match=r"archives names specs \['itch-d9'\]"):
        Preset(specs=("itch-d1",), archives={"itch-d9": "zoo:itch-d1"})
    for name in ("standard", "paper", "paper-core", "paper-reacher", "latent-size"):
        assert "reacher" not in PRESETS[name].specs and "reacher-far" in PRESETS[name].specs, name
    assert preset_spec(PRESETS["standard"], "reacher-far").seeds == (0,)  # the zoo's runs
    assert set(PRESETS["standard"].archives) == set(PRESETS["standard"].specs)  # the shipped, judged builds
    assert preset_spec(PRESETS["paper"], "reacher-far").seeds == (0, 1)  # the reacher spec's two seeds


def test_reproduce_runs_only_the_populations_asked_for(tmp_path, monkeypatch):
    """``--specs`` (``run_preset(specs=...)``) makes jobs for those populations only, in the preset's
    order; a population the preset does not run is refused before any work."""
    from experiments import pipeline
    from experiments.presets import PRESETS, preset_specs

    assert preset_specs(PRESETS["paper-core"]) == ("reacher-far", "itch-d1")
    assert preset_specs(PRESETS["paper-core"], ("itch-d1", "reacher-far")) == ("reacher-far", "itch-d1")
    seen, tabled = [], []

    def fake_run_jobs(jobs, *args, read_only=False, **kwargs):
        (tabled if read_only else seen).extend(job.key for job in jobs)
        return {}

    monkeypatch.setattr(pipeline, "run_jobs", fake_run_jobs)
    pipeline.run_preset("paper-core", str(tmp_path / "run"), specs=("reacher-far",), learners=("mlp",))
    learner_jobs = sorted(key for key in seen if key.seed is not None)
    assert learner_jobs == [K("reacher-far", "mlp", seed) for seed in (0, 1, 2)]
    assert {key[0] for key in seen} == {"reacher-far"}  # its reference robots too, and nothing of itch-d1
    # then the directory's tables: every row of the preset read (none run), where its populations are built
    assert {key.robot for key in tabled if key.seed is not None} == {"palm", "rnn", "mlp"}
    for bad in (("itch-d9",), ()):
        with pytest.raises(ValueError, match=r"specs: .*; expected some of \['reacher-far', 'itch-d1'\]"):
            pipeline.run_preset("paper-core", str(tmp_path / "bad"), specs=bad)


def test_job_machines_counts_learner_jobs_by_cpu():
    """Each learner job's evaluation names the CPU that ran it; the table counts them, references aside."""
    from experiments.tables import job_machines

    amd, intel = {"machine": {"cpu": "AMD EPYC"}}, {"machine": {"cpu": "Intel Xeon"}}
    results = {K("reacher-far", "palm", 0): amd, K("reacher-far", "palm", 1): intel, K("reacher-far", "mlp", 0): amd,
               K("reacher-far", "rnn", 0): {"test": {}}, K("reacher-far", "zero"): amd}
    assert job_machines(results) == {"AMD EPYC": 2, "Intel Xeon": 1, "not recorded": 1}


def test_headroom_marks_splits_that_cannot_separate_learners():
    """Zero 0 and expert 10 on one member (normalized mean return = return / 10). IND: the best learner
    scores 9.6 -> 0.96 >= 0.95, at the ceiling. OOD: the best 0.8 and the goal-blind robot 0.5: a robot
    that ignores the person gets half the headroom. Spec t, without a goal-blind robot: separates. Spec u:
    the best learner 0.14 against the goal-blind robot's 0.12, less than 0.10 clear: nothing learns it."""
    from experiments.tables import headroom

    def evaluations(train, test):
        return {"train": _scores([train], [0]), "test": _scores([test], [0])}

    results = {K("s", "zero"): evaluations(0.0, 0.0), K("s", "expert"): evaluations(10.0, 10.0),
               K("s", "scripted"): evaluations(2.0, 5.0), K("s", "palm", 0): evaluations(9.6, 8.0),
               K("s", "mlp", 0): evaluations(5.0, 3.0),
               K("t", "zero"): evaluations(0.0, 0.0), K("t", "expert"): evaluations(10.0, 10.0), K("t", "mlp", 0): evaluations(9.0, 4.0),
               K("u", "zero"): evaluations(0.0, 0.0), K("u", "expert"): evaluations(10.0, 10.0),
               K("u", "scripted"): evaluations(1.2, 1.2), K("u", "mlp", 0): evaluations(1.4, 1.4)}
    rows, _ = summarize(results)
    room = {(h["spec"], h["split"]): h for h in headroom(rows)}
    assert room[("s", "IND")]["best"] == "palm" and not room[("s", "IND")]["separates"]
    assert "reaches 0.96 >= 0.95" in room[("s", "IND")]["why_not"]
    assert room[("s", "OOD")]["goal_blind"] == pytest.approx(0.5) and not room[("s", "OOD")]["separates"]
    assert "goal-blind robot reaches 0.50" in room[("s", "OOD")]["why_not"]
    assert room[("t", "IND")]["separates"] and room[("t", "OOD")]["separates"] and room[("t", "OOD")]["goal_blind"] is None
    assert not room[("u", "OOD")]["separates"] and "no learner clears the goal-blind robot (0.12) by 0.1" in room[("u", "OOD")]["why_not"]


def test_a_row_of_fewer_replicates_is_not_the_splits_best_learner():
    """A screen's row (3 replicates) above a full row (10) at 0.97: the ceiling is the full row's 0.70."""
    from experiments.tables import headroom

    rows = [{"spec": "s", "split": "IND", "robot": robot, "kind": kind, "pooled_mean": score, "seeds": seeds}
            for robot, kind, score, seeds in (("screened", "learner", 0.97, 3), ("rnn", "learner", 0.7, 10),
                                              ("zero", "reference", 0.0, 10))]
    (cell,) = headroom(rows)
    assert cell["best"] == "rnn" and cell["best_score"] == 0.7 and cell["separates"]


def test_a_privileged_learners_rows_are_a_bound_left_out_of_the_headroom():
    from experiments.tables import _privileged_learner, headroom

    assert _privileged_learner("rma-teacher") and not _privileged_learner("rma-param") and not _privileged_learner("expert")
    rows = [{"spec": "s", "split": "IND", "robot": robot, "kind": kind, "pooled_mean": score}
            for robot, kind, score in (("rma-teacher", "bound", 1.01), ("rnn", "learner", 0.7), ("zero", "reference", 0.0))]
    (cell,) = headroom(rows)
    assert cell["best"] == "rnn" and cell["separates"]  # the bound at 1.01 would have put the split at its ceiling
