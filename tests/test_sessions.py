"""A recorded play session (experiments.sessions): saved without pickles, loaded as arrays, replayed
to the same rewards, and a damaged or foreign file refused."""

import json

import numpy as np
import pytest

pytest.importorskip("torchrl")

from experiments.play import ScriptedKeys, play, with_adapters  # noqa: E402
from experiments.sessions import SESSION_VERSION, load_session, replay, save_session  # noqa: E402
from learners.adapters import make_adapter  # noqa: E402


def test_a_session_is_saved_loaded_and_replayed_to_the_same_rewards(trained_palm, tmp_path):
    population, learner, run_dir = trained_palm
    member = population.members("test")[0]
    policy, _ = with_adapters(type(learner).load(run_dir), learner, [make_adapter("online-offset")], population)
    presses = ["d"] * 30 + [set()] * 70 + ["a"] * 20 + ["q"]  # one whole episode, 20 steps of the next, then quit
    steps = play(population.env_id, policy, ScriptedKeys(presses), episodes=2, condition=member.condition, seed=3)
    path = str(tmp_path / "session.npz")
    save_session(path, steps, env_id=population.env_id, condition=member.condition, seed=3, robot=run_dir,
                 adapters=["online-offset"], member=member.id)
    session = load_session(path)
    assert session.meta["version"] == SESSION_VERSION and session.meta["member"] == member.id and session.episodes == 2
    assert session.episode.tolist() == [0] * 100 + [1] * 20 and session.t[100] == 0
    np.testing.assert_array_equal(session.human_action[:30, 0], 1.0)  # d: +1 on the first dimension
    np.testing.assert_array_equal(session.human_action[100:, 0], -1.0)
    np.testing.assert_array_equal(session.robot_action, np.stack([s.robot_action for s in steps]).astype(np.float32))
    np.testing.assert_array_equal(session.robot_observation[1], steps[1].robot_observation.astype(np.float32))
    assert session.latent.shape == (120, 4) and session.latent_shift.shape == (120, 4) and session.keys[0] == "d"
    assert not np.allclose(session.human_observation[0], session.human_observation[29])  # the person moved
    replayed = replay(session)  # both agents' recorded actions from the recorded seeds: the same physics
    np.testing.assert_allclose(replayed, session.reward, rtol=0, atol=1e-9)
    with np.load(path, allow_pickle=False) as data:  # no pickled object anywhere in the file
        assert json.loads(str(data["meta"]))["format"] == "assistive-marl-session"


def test_a_damaged_or_foreign_session_file_is_refused(tmp_path):
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a session")
    with pytest.raises(ValueError, match="not a readable session file"):
        load_session(str(junk))
    other = tmp_path / "other.npz"
    np.savez(other, meta=np.array(json.dumps({"format": "assistive-marl-session", "version": 99})))
    with pytest.raises(ValueError, match="version 99; expected 'assistive-marl-session' version 1"):
        load_session(str(other))
    partial = tmp_path / "partial.npz"
    np.savez(partial, meta=np.array(json.dumps({"format": "assistive-marl-session", "version": 1})), reward=np.zeros(3))
    with pytest.raises(ValueError, match="damaged session"):
        load_session(str(partial))
    with pytest.raises(ValueError, match="no steps to save"):
        save_session(str(tmp_path / "none.npz"), [], env_id="AssistiveReacher-v1", condition=None, seed=0)


def test_play_replay_refuses_what_it_does_not_take(tmp_path, capsys):
    from assistive_marl.cli import main

    assert main(["play", "AssistiveReacher-v1", "--replay", str(tmp_path / "s.npz")]) == 2
    assert "takes no ENV, --robot or --record" in capsys.readouterr().err
    assert main(["play", "AssistiveReacher-v1"]) == 2
    assert "expected ENV and --robot RUN (or --replay FILE)" in capsys.readouterr().err
