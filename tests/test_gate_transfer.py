"""``rma-gate`` with ``strangers_member="transferable"`` (learners.gate.transfer): the pick worked out by hand;
that the own draw's teacher is own/'s phase 1, the others rma-teacher runs, and that the strangers' member is
the pick's phase 1 read by an adapter fitted with every draw's people."""

import json

import numpy as np
import pytest

pytest.importorskip("torchrl")

from learners.gate import GatedPolicy  # noqa: E402
from learners.gate.transfer import TEACHERS, TRANSFER, pick_first, transfer_pick  # noqa: E402
from learners.mixed_draws import PopulationUnion  # noqa: E402
from test_conv_gate import _draws  # noqa: E402
from test_gate import TINY  # noqa: E402


def test_the_pick_is_the_teacher_with_the_best_mean_over_the_other_draws():
    nan = np.nan
    scores = np.array([[nan, 0.2, 0.9], [0.5, nan, 0.4], [0.1, 0.8, nan]])  # means 0.55, 0.45, 0.45
    assert transfer_pick(scores) == 0
    assert transfer_pick(np.array([[nan, 0.3], [0.3, nan]])) == 0  # a tie: the first
    assert transfer_pick(np.array([[nan, 0.1, 0.1], [0.0, nan, 1.0], [0.2, 0.2, nan]])) == 1
    assert pick_first(["a", "b", "c"], 2) == ["c", "a", "b"] and pick_first(["a", "b"], 0) == ["a", "b"]


@pytest.mark.slow  # CI runs it with the slow ones (the default suite's 6-minute budget)
def test_the_strangers_member_is_the_transferable_teacher_read_with_every_draws_people(mini_archive, tmp_path):
    from learners.api import get_learner, load_policy, make_config, read_run_info
    from populations.archive import Population

    population = Population.load(mini_archive)
    union = PopulationUnion(_draws(population, 3))
    knobs = {**TINY, "adapter_iterations": 2, "gate_own_scenes": 4, "gate_stranger_scenes": 4, "gate_iterations": 3,
             "gate_batch": 16, "gate_labels": "both", "strangers_member": "transferable"}
    learner = get_learner("rma-gate")(make_config("rma-gate", knobs))
    learner.train(union, str(tmp_path / "gate"))
    run = tmp_path / "gate"

    # the own draw's teacher is own/'s phase 1, copied; the others are rma-teacher runs on their draw's people
    assert (run / TEACHERS / "0" / "log.csv").read_bytes() == (run / "own" / "log.csv").read_bytes()
    assert [read_run_info(str(run / TEACHERS / str(k)))[0].name for k in range(3)] == ["rma-teacher"] * 3
    record = json.loads((run / TRANSFER).read_text())
    scores = np.array([[np.nan if v is None else v for v in row] for row in record["scores"]])
    assert scores.shape == (3, 3) and np.isnan(np.diag(scores)).all() and np.isfinite(scores[~np.eye(3, dtype=bool)]).all()
    pick = record["pick"]
    assert pick == transfer_pick(scores)

    # the strangers' member starts from the pick's phase 1 (its checkpoints to the byte) and fits its own adapter on
    # every draw's people
    for path in (run / TEACHERS / str(pick) / "checkpoints").glob("*.safetensors"):
        assert path.read_bytes() == (run / "strangers" / "checkpoints" / path.name).read_bytes()
    member, _ = read_run_info(str(run / "strangers"))
    assert member.name == "rma-param" and member.config.adapter_people == "partners"
    assert (run / "strangers" / "adapter_log.csv").exists()
    assert isinstance(load_policy(str(run)), GatedPolicy)

    # a finished run trained again keeps its pick and scores (read back, not measured again)
    before = (run / TRANSFER).read_bytes()
    learner.train(union, str(run))
    assert (run / TRANSFER).read_bytes() == before

    # the pick decides: the same run with another draw's teacher picked gives a strangers' member of that phase 1
    import shutil

    other = tmp_path / "other"
    shutil.copytree(run, other)
    for part in ("strangers", "gate", "gate-people"):
        shutil.rmtree(other / part)
    forced = 2 if pick != 2 else 1
    (other / TRANSFER).write_text(json.dumps({**record, "pick": forced}))
    learner.train(union, str(other))
    for path in (other / TEACHERS / str(forced) / "checkpoints").glob("*.safetensors"):
        assert path.read_bytes() == (other / "strangers" / "checkpoints" / path.name).read_bytes()
        assert path.read_bytes() != (other / "own" / "checkpoints" / path.name).read_bytes()  # not the own draw's policy
