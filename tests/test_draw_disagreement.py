"""tools/draw_disagreement.py: how much the draws' experts and humans disagree on the same states."""

from types import SimpleNamespace

import numpy as np
import pytest

from project_tools import load_tool


def _tool():
    return load_tool("draw_disagreement")


class _Draw:
    """Members of two conditions; the expert answers (seed, condition's task) and the human the seed."""

    def __init__(self, seed, order=(0, 1)):
        self.env_id, self.spec, self.seed = "ItchScratching-v0", SimpleNamespace(env_kwargs={}), seed
        self._members = [SimpleNamespace(id=f"s{seed}/c{t}", split="train", condition={"task": t}) for t in order]

    def members(self, split=None):
        return list(self._members)

    def expert(self, member):
        return lambda obs: np.tile([float(self.seed), float(member.condition["task"])], (len(obs), 1))

    def human(self, member):
        return lambda obs: np.full((len(obs), 1), float(self.seed))


def test_disagreement_by_hand():
    tool = _tool()
    # 2 draws, 2 states, 1 dim: draw 0 says 0 and 2, draw 1 says 2 and 2
    figures = tool.disagreement([np.array([[[0.0], [2.0]], [[2.0], [2.0]]])])
    assert figures["across draws"] == pytest.approx(0.5)  # variances 1 and 0
    assert figures["draw 0 over states"] == pytest.approx(1.0)  # 0 and 2 about their mean 1
    assert figures["draw 0 to the others' mean"] == pytest.approx(2.0)  # (0 - 2)^2 and 0
    assert figures["states"] == 2


def test_the_probe_asks_each_draw_for_the_same_condition_on_real_rows_only():
    tool = _tool()
    probe = tool._Probe([_Draw(0), _Draw(3, order=(1, 0))])  # the second draw lists its conditions the other way round
    member = probe.members()[1]  # task 1
    obs = np.array([[1.0, 2.0], [0.0, 0.0], [3.0, 0.0]])  # the middle row is a block's zero padding
    assert probe.expert(member)(obs).tolist() == [[0.0, 1.0]] * 3  # draw 0's own answer is what acts
    probe.human(member)(obs)
    experts, humans = probe.expert_rows[0], probe.human_rows[0]
    assert experts.shape == (2, 2, 2) and experts[1].tolist() == [[3.0, 1.0], [3.0, 1.0]]  # draw 3's member of task 1
    assert humans[:, :, 0].tolist() == [[0.0, 0.0], [3.0, 3.0]]
    assert tool.disagreement(probe.expert_rows)["across draws"] == pytest.approx(2.25)  # (0 - 3)^2 / 4, task agrees
