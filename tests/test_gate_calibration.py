"""The gate's threshold from training data (learners.gate.calibration): the fold and the pick worked out by hand;
in a trained run the fold fit's people, the pick and the deployed threshold, its resumes and refusals; ``start_from``."""

import json
import math
import shutil

import numpy as np
import pytest

pytest.importorskip("torchrl")

from learners.gate import GatedPolicy  # noqa: E402
from learners.gate.calibration import CALIBRATION, THRESHOLD_FILE, THRESHOLDS, fold_tasks, pick_threshold  # noqa: E402
from learners.mixed_draws import PopulationUnion  # noqa: E402
from test_conv_gate import _draws  # noqa: E402
from test_gate import TINY  # noqa: E402


def test_the_fold_is_the_share_of_tasks_farthest_from_their_mean():
    line = np.arange(8.0)[:, None]  # mean 3.5: 0 and 7 are farthest, then 1 and 6
    assert np.flatnonzero(fold_tasks(line, 0.25)).tolist() == [0, 7]
    assert np.flatnonzero(fold_tasks(line, 0.5)).tolist() == [0, 1, 6, 7]
    assert fold_tasks(line, 0.01).sum() == 1 and fold_tasks(line, 0.99).sum() == 7  # at least 1, at most N - 1
    # three quarters of a circle (reacher-far's training goals): the fold is the goals on either side of the gap
    angles = np.array([a for a in np.arange(16) * 2 * math.pi / 16 if not math.pi / 4 <= a < 3 * math.pi / 4])
    fold = fold_tasks(np.stack([np.cos(angles), np.sin(angles)], axis=1), 4 / 12)
    assert sorted(np.round(angles[fold] / (2 * math.pi / 16)).astype(int).tolist()) == [0, 1, 6, 7]
    with pytest.raises(ValueError, match="at least 2 distinct training tasks"):
        fold_tasks(np.zeros((1, 2)), 0.25)


def test_the_pick_is_the_best_score_and_a_tie_goes_to_the_threshold_nearest_the_default():
    assert pick_threshold([0.5, 0.6, 0.6, 0.4, 0.1]) == -0.5
    assert pick_threshold([0.7, 0.6, 0.6, 0.4, 0.1]) == 0.0
    assert pick_threshold([0.1, 0.2, 0.3, 0.4, 0.5]) == THRESHOLDS[-1]
    with pytest.raises(ValueError, match="finite score per threshold"):
        pick_threshold([0.1, float("nan"), 0.3, 0.4, 0.5])


def test_a_task_fold_gate_picks_its_threshold_from_training_data_and_start_from_reuses_a_run(mini_archive, tmp_path,
                                                                                           monkeypatch):
    import learners.gate
    from learners.api import get_learner, load_policy, make_config

    from populations.archive import Population

    union = PopulationUnion(_draws(Population.load(mini_archive), 3))
    fitted_with = []  # each classifier fit's people: the job's two, then the fold's two
    real_fit = learners.gate.fit_familiarity

    def recording_fit(config, people, drivers, directory):
        fitted_with.append([m for m in people.members("train")])
        return real_fit(config, people, drivers, directory)

    monkeypatch.setattr(learners.gate, "fit_familiarity", recording_fit)
    knobs = {**TINY, "adapter_iterations": 2, "gate_own_scenes": 4, "gate_stranger_scenes": 4, "gate_iterations": 3,
             "gate_batch": 16, "gate_labels": "both", "gate_threshold_from": "task-fold", "gate_edge_share": 0.3}
    run = tmp_path / "gate"
    policy = get_learner("rma-gate")(make_config("rma-gate", knobs)).train(union, str(run))
    record = json.loads((run / THRESHOLD_FILE).read_text())
    assert record["thresholds"] == list(THRESHOLDS) and len(record["score"]) == len(THRESHOLDS)
    assert record["score"] == pytest.approx([(a + b) / 2 for a, b in zip(record["own_fold"], record["held_out_draw"])])
    assert record["pick"] == pick_threshold(record["score"]) and policy.threshold == record["pick"]
    assert record["training_tasks"] == 3 and len(record["fold_tasks"]) == 1  # round(0.3 * 3) of the mini archive's 3
    assert record["held_out_draw_name"] == union.populations[-1].spec.name
    for part in ("gate", "gate-people"):  # the fold's own classifiers, beside the job's
        assert (run / CALIBRATION / part / "latest.json").exists() and (run / part / "latest.json").exists()

    # the job's classifiers saw every draw's train people; the fold's neither the held-out draw nor the fold's conditions
    everyone = {m.id for m in union.members("train")}
    held_out = {m.id for m in union.populations[-1].members()}
    own = {m.id: m for m in union.populations[0].members("train")}
    fold = {json.dumps(own[i].condition, sort_keys=True) for i in record["fold_member_ids"]}
    assert len(fitted_with) == 4 and all({m.id for m in people} == everyone for people in fitted_with[:2])
    for people in fitted_with[2:]:
        assert people and not {m.id for m in people} & held_out
        assert not {json.dumps(m.condition, sort_keys=True) for m in people} & fold
        held_out_train = len(union.populations[-1].members("train"))
        assert len(people) == len(everyone) - held_out_train - 2 * len(record["fold_member_ids"])  # the fold in two draws
    loaded = load_policy(str(run))
    assert isinstance(loaded, GatedPolicy) and loaded.threshold == record["pick"]

    # trained again, a finished run keeps its pick (read back); killed before its pick, the calibration resumes from the
    # fold's saved classifiers to the same scores; another edge share is refused, not read as this one
    before = (run / THRESHOLD_FILE).read_bytes()
    get_learner("rma-gate")(make_config("rma-gate", knobs)).train(union, str(run))
    assert (run / THRESHOLD_FILE).read_bytes() == before
    (run / THRESHOLD_FILE).unlink()
    with pytest.raises(ValueError, match="threshold .* has not been picked yet"):
        load_policy(str(run))
    get_learner("rma-gate")(make_config("rma-gate", knobs)).train(union, str(run))
    assert json.loads((run / THRESHOLD_FILE).read_text())["score"] == record["score"] and len(fitted_with) == 4
    with pytest.raises(ValueError, match="picked with gate_edge_share=0.3, this config has 0.5"):
        get_learner("rma-gate")(make_config("rma-gate", {**knobs, "gate_edge_share": 0.5})).train(union, str(run))
    with pytest.raises(ValueError, match="at least 2 partner draws, got 2 draws"):
        get_learner("rma-gate")(make_config("rma-gate", knobs)).train(PopulationUnion(union.populations[:2]), str(tmp_path / "y"))

    # start_from: the run's members and classifiers copied to the byte (not its calibration, which decides no network),
    # here for a fixed threshold; once whole, the copy no longer reads its source
    started = tmp_path / "started"
    fixed = {**knobs, "gate_threshold_from": "fixed", "gate_threshold": -1.0, "start_from": "../gate"}
    assert get_learner("rma-gate")(make_config("rma-gate", fixed)).train(union, str(started)).threshold == -1.0
    copied = [p for part in ("own", "strangers", "gate", "gate-people") for p in (run / part).rglob("*.safetensors")]
    assert copied and all(p.read_bytes() == (started / p.relative_to(run)).read_bytes() for p in copied)
    assert not (started / THRESHOLD_FILE).exists() and not (started / CALIBRATION).exists()
    assert json.loads((started / "learner.json").read_text())["config"]["start_from"] == "../gate"

    # a source with other knobs would not give the same networks, one not finished would give half: both refused
    other = tmp_path / "other"
    shutil.copytree(run, other)
    info = json.loads((other / "learner.json").read_text())
    (other / "learner.json").write_text(json.dumps({**info, "config": {**info["config"], "gate_iterations": 4}}))
    with pytest.raises(ValueError, match="gate_iterations=4, here 3"):
        get_learner("rma-gate")(make_config("rma-gate", {**knobs, "start_from": "../other"})).train(union, str(tmp_path / "x"))
    (other / "learner.json").write_text(json.dumps(info))
    shutil.rmtree(other / "gate-people")
    with pytest.raises(ValueError, match="gate-people/.* has not been saved"):
        get_learner("rma-gate")(make_config("rma-gate", {**knobs, "start_from": "../other"})).train(union, str(tmp_path / "z"))
    shutil.rmtree(run)
    get_learner("rma-gate")(make_config("rma-gate", fixed)).train(union, str(started))  # its source gone


def test_the_conv_gate_refuses_the_threshold_knobs_it_does_not_read(mini_archive, tmp_path):
    from learners.api import get_learner, make_config
    from populations.archive import Population

    union = PopulationUnion(_draws(Population.load(mini_archive), 3))
    for knobs in ({"gate_threshold_from": "task-fold"}, {"start_from": "../other"}):
        with pytest.raises(ValueError, match="gate_threshold_from and start_from are the gate's and rma-gate's knobs"):
            get_learner("conv-gate")(make_config("conv-gate", knobs)).train(union, str(tmp_path / "conv"))
    assert not (tmp_path / "conv").exists()
