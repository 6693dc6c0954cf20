"""The ``gate`` learner (learners.gate): its choice by the mean logit so far, worked out by hand; that
its two GRUs are the ``rnn`` learner's; that its classifier tells its own people from strangers; and
that it is refused without partner draws, in and out of presets."""

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("torchrl")

import torch  # noqa: E402

from assistive_marl.randomness import derive_seed  # noqa: E402
from learners.gate import GateConfig, GatedPolicy, GateLearner  # noqa: E402
from learners.mixed_draws import PopulationUnion  # noqa: E402
from partner_draws import RenamedDraw, log_rows, other_people  # noqa: E402

TINY = {"iterations": 2, "num_envs": 4, "epochs": 1, "minibatches": 2, "checkpoint_every": 1, "seed": 2}


class _Constant:
    """A stand-in trained policy acting ``value`` everywhere and keeping what it observed."""

    def __init__(self, value: float) -> None:
        self.value, self.observed = value, []
        self.model = SimpleNamespace(net_config=SimpleNamespace(obs_dim=1, human_act_dim=1, robot_act_dim=1))

    def attach(self, env) -> None:
        pass

    def keys(self, rows: int) -> np.ndarray:
        return np.arange(rows)

    def reset(self, num_envs: int) -> None:
        self.observed = []

    def act(self, observation: np.ndarray) -> np.ndarray:
        return np.full((observation.shape[0], 1), self.value)

    def observe(self, human_action: np.ndarray, robot_action: np.ndarray) -> None:
        self.observed.append(robot_action.copy())


class _LastObservation(torch.nn.Module):
    """A stand-in classifier: the logit is the current step's observation."""

    window = 2

    def forward(self, window: torch.Tensor) -> torch.Tensor:
        return window[:, -1, 0]


def test_the_gate_acts_by_the_mean_logit_so_far():
    own, strangers = _Constant(1.0), _Constant(-1.0)
    policy = GatedPolicy(own, strangers, _LastObservation(), threshold=0.0)
    policy.reset(2)
    assert policy.latent() is None
    # the first step is the own GRU's, its logit not counted; then scene 0's logits -3, 4, -2 give means -3, 0.5, -1/3
    # (strangers, own, strangers), scene 1's 2, -1, -3 give 2, 0.5, -2/3 (own, own, strangers)
    chosen = []
    for logits in ([5.0, -5.0], [-3.0, 2.0], [4.0, -1.0], [-2.0, -3.0]):
        action = policy.act(np.array(logits, dtype=np.float32)[:, None])
        policy.observe(np.zeros((2, 1)), action)
        chosen.append(action[:, 0].tolist())
    assert chosen == [[1.0, 1.0], [-1.0, 1.0], [1.0, 1.0], [-1.0, -1.0]]
    # both GRUs saw every step, with the action the gate took
    assert [a[:, 0].tolist() for a in own.observed] == chosen == [a[:, 0].tolist() for a in strangers.observed]
    np.testing.assert_allclose(policy.latent()[:, 0], 1 / (1 + np.exp([1 / 3, 2 / 3])), rtol=1e-6)
    policy.reset(2)  # a reset forgets the logits: the first step is the own GRU's again, and the second counts alone
    assert policy.act(np.array([[-5.0], [-5.0]], dtype=np.float32))[:, 0].tolist() == [1.0, 1.0]
    assert policy.latent()[:, 0].tolist() == [0.5, 0.5]
    assert policy.act(np.array([[-1.0], [1.0]], dtype=np.float32))[:, 0].tolist() == [-1.0, 1.0]
    # the latent is shifted by the threshold: it crosses 0.5 where the members switch (means -1 and 1 here)
    policy.threshold = -1.5
    np.testing.assert_allclose(policy.latent()[:, 0], 1 / (1 + np.exp([-0.5, -2.5])), rtol=1e-6)
    # what play calls its latent follows the classifier's labels
    assert policy.latent_name == "familiar"
    assert GatedPolicy(own, strangers, _LastObservation(), 0.0, labels="return").latent_name == "own GRU better"


def test_with_two_classifiers_the_strangers_gru_acts_only_where_both_call_for_it():
    class _Feature(torch.nn.Module):  # a stand-in classifier: the logit is one entry of the current step's observation
        window = 2

        def __init__(self, index: int) -> None:
            super().__init__()
            self.index = index

        def forward(self, window: torch.Tensor) -> torch.Tensor:
            return window[:, -1, self.index]

    own, strangers = _Constant(1.0), _Constant(-1.0)
    own.model.net_config.obs_dim = 2
    policy = GatedPolicy(own, strangers, [_Feature(0), _Feature(1)], threshold=0.0, labels="both")
    policy.reset(3)
    # the first step is the own GRU's, uncounted; then per scene the first classifier's logits 1, -3 | -1, -1 | -2, 4 and
    # the second's -1, 0 | 2, -4 | -3, 1 give means after one step 1 | -1 | -2 and -1 | 2 | -3 (the larger: 1, 2, -2: own,
    # own, strangers), after two 1 - 3 = -1 | -1 | 1 and -1/2 | -1 | -1 (the larger: -1/2, -1, 1: strangers, strangers, own)
    chosen = []
    for first, second in (([9.0] * 3, [9.0] * 3), ([1.0, -1.0, -2.0], [-1.0, 2.0, -3.0]), ([-3.0, -1.0, 4.0], [0.0, -4.0, 1.0])):
        action = policy.act(np.stack([first, second], axis=1).astype(np.float32))
        policy.observe(np.zeros((3, 1)), action)
        chosen.append(action[:, 0].tolist())
    assert chosen == [[1.0, 1.0, 1.0], [1.0, 1.0, -1.0], [-1.0, -1.0, 1.0]]
    np.testing.assert_allclose(policy.latent()[:, 0], 1 / (1 + np.exp([0.5, 1.0, -1.0])), rtol=1e-6)  # of the larger mean
    assert policy.latent_name == "own GRU chosen"
    short = _Feature(0)
    short.window = 3
    with pytest.raises(ValueError, match="the same window"):
        GatedPolicy(own, strangers, [_Feature(0), short], threshold=0.0)


def test_the_gate_needs_partner_draws(mini_archive, tmp_path):
    from populations.archive import Population

    with pytest.raises(ValueError, match="expected the humans of several population draws"):
        GateLearner(GateConfig(**TINY)).train(Population.load(mini_archive), str(tmp_path / "run"))


def test_presets_train_the_gate_only_with_partner_draws():
    from experiments.presets import PRESETS, Preset, preset_learners

    assert "gate" not in preset_learners(PRESETS["standard"])  # "every learner" leaves out those that need partners
    assert "gate" in PRESETS["protocol"].partner_draws
    with pytest.raises(ValueError, match=r"\['gate'\] train only with partner draws' humans"):
        Preset(specs=("itch-mini",), learners=("rnn", "gate"), seeds=(0, 1, 2), draws=True)



def test_the_gate_trains_the_rnn_learners_grus_and_tells_its_own_people_from_strangers(mini_archive, tmp_path):
    from learners.api import load_policy
    from learners.evaluation import member_evaluation
    from learners.rnn import RNNConfig, RNNLearner
    from populations.archive import Population

    population = Population.load(mini_archive)
    union = PopulationUnion([population, RenamedDraw(population, "stranger", human=other_people)])
    config = GateConfig(**TINY, gate_own_scenes=8, gate_stranger_scenes=8, gate_iterations=60, gate_batch=64)
    policy = GateLearner(config).train(union, str(tmp_path / "gate"))
    assert isinstance(policy, GatedPolicy)

    # its GRUs are the rnn learner's, trained on the own draw and on the union with the same knobs
    for part, people in (("own", population), ("strangers", union)):
        RNNLearner(RNNConfig(**TINY)).train(people, str(tmp_path / f"rnn-{part}"))
        gate_log = (tmp_path / "gate" / part / "log.csv").read_text().splitlines()
        rnn_log = (tmp_path / f"rnn-{part}" / "log.csv").read_text().splitlines()
        header = gate_log[0].split(",")
        drop = header.index("seconds")
        assert [row.split(",")[:drop] for row in gate_log[1:]] == [row.split(",")[:drop] for row in rnn_log[1:]]

    # the classifier tells the two apart on its own data, and the loaded gate acts as the own GRU with its own people
    from learners.rl.checkpoint import checkpoint_extra

    figures = checkpoint_extra(str(tmp_path / "gate" / "gate"))["figures"]
    assert figures["windows_own"] == figures["windows_strangers"] > 0
    assert figures["train_own_called_own"] > 0.9 and figures["train_strangers_called_own"] < 0.1
    loaded = load_policy(str(tmp_path / "gate"))
    members, strangers = population.members("train"), [m for m in union.members("train") if union.is_partner(m)]
    member_evaluation(population, members, loaded, episodes=1, seed=0)
    assert (loaded.latent()[:, 0] > 0.5).all()  # at the last step, every own person is called own
    member_evaluation(union, strangers, loaded, episodes=1, seed=0)
    assert (loaded.latent()[:, 0] < 0.5).all()  # and every stranger a stranger
    # a threshold no logit reaches, or one every logit does: the strangers' GRU alone, or the own GRU alone
    for threshold, part in ((np.inf, "strangers"), (-np.inf, "own")):
        loaded.threshold = threshold
        alone = RNNLearner.load(str(tmp_path / "gate" / part))
        np.testing.assert_array_equal(member_evaluation(union, members + strangers, loaded, episodes=1, seed=0).returns,
                                      member_evaluation(union, members + strangers, alone, episodes=1, seed=0).returns)

    # labelled by return (gate_labels="return"): every scene played by both GRUs from the same start, a window's
    # label whether its scene's own-GRU return is at least the strangers' GRU's, its weight the gap
    from learners.gate.familiarity import _scenes, collect_return_windows, fit_familiarity
    from learners.rollout import play_scenes

    by_return = dataclasses.replace(config, gate_labels="return")
    windows, labels, weights, people = collect_return_windows(by_return, union, loaded.own, loaded.strangers)
    union_members, assign, own_people = _scenes(by_return, union)
    returns = []
    for driver in (loaded.own, loaded.strangers):  # each GRU alone on the same scenes, from the same seed
        total = np.zeros(len(assign))

        def add(step, part, total=total):
            total[part] += step.reward

        play_scenes(union, union_members, driver, assign, seed=derive_seed(config.seed, "gate-rollout", 0), on_step=add)
        returns.append(total)
    gap = returns[0] - returns[1]
    assert (gap != 0).any()
    steps = len(labels) // (2 * len(assign))  # windows per scene per GRU
    assert len(labels) == 2 * len(assign) * steps and steps > 0
    scene_of = np.tile(np.tile(np.arange(len(assign)), steps), 2)  # windows: GRU-major, step-major, scene-minor (one chunk)
    np.testing.assert_array_equal(labels.numpy(), (gap[scene_of] >= 0).astype(np.float32))
    np.testing.assert_allclose(weights.numpy(), np.abs(gap[scene_of]), rtol=1e-5)
    np.testing.assert_array_equal(people.numpy(), own_people[scene_of])
    refit = fit_familiarity(dataclasses.replace(by_return, gate_iterations=60), union, [loaded.own, loaded.strangers],
                            str(tmp_path / "by-return"))
    figures = checkpoint_extra(str(tmp_path / "by-return"))["figures"]
    assert figures["labels"] == "return" and figures["train_gap_chosen"] > 0.8  # it learns the choice worth the return
    assert refit.window == config.gate_window

    # a second train resumes every part (nothing retrained: the same classifier's weights)
    before = {k: v.clone() for k, v in loaded.classifier.state_dict().items()}
    again = GateLearner(config).train(union, str(tmp_path / "gate"))
    for key, value in again.classifier.state_dict().items():
        assert torch.equal(value, before[key])


def test_return_labels_with_no_return_gap_are_refused(monkeypatch, tmp_path):
    from learners.gate import familiarity

    windows = torch.zeros(4, 2, 3)
    zeros = torch.zeros(4)
    monkeypatch.setattr(familiarity, "collect_return_windows", lambda *args: (windows, zeros, zeros, torch.tensor([1.0, 1.0, 0.0, 0.0])))
    config = GateConfig(**TINY, gate_labels="return", gate_window=2)
    with pytest.raises(ValueError, match="scored the same on every scene"):
        familiarity.fit_familiarity(config, None, [None, None], str(tmp_path / "gate"))
    with pytest.raises(ValueError, match="gate_labels"):  # an unknown label kind is refused when the config is made
        GateConfig(**TINY, gate_labels="whose")


def test_the_rma_gate_reads_one_policy_with_its_own_peoples_adapter_or_every_draws(mini_archive, tmp_path):
    from learners.api import get_learner, load_policy, make_config
    from learners.rl.checkpoint import checkpoint_extra
    from populations.archive import Population

    population = Population.load(mini_archive)
    union = PopulationUnion([population, RenamedDraw(population, "stranger", human=other_people)])
    knobs = {**TINY, "adapter_iterations": 2, "gate_own_scenes": 8, "gate_stranger_scenes": 8, "gate_iterations": 20,
             "gate_batch": 64}
    config = make_config("rma-gate", knobs)
    assert config.gate_labels == "return"  # its classifier asks which member will score more by default
    get_learner("rma-gate")(config).train(union, str(tmp_path / "gate"))

    # the two members share phase 1 (the policy at the true task, with the own draw's people), trained once: the
    # strangers' member has the own member's log to its timings and its checkpoints to the byte; they differ in phase 2
    own, strangers = tmp_path / "gate" / "own", tmp_path / "gate" / "strangers"
    assert (own / "log.csv").read_bytes() == (strangers / "log.csv").read_bytes()
    assert sorted(p.name for p in (own / "checkpoints").iterdir()) == sorted(p.name for p in (strangers / "checkpoints").iterdir())
    for path in (own / "checkpoints").glob("*.safetensors"):
        assert path.read_bytes() == (strangers / "checkpoints" / path.name).read_bytes()
    assert log_rows(own / "adapter_log.csv") != log_rows(strangers / "adapter_log.csv")
    assert checkpoint_extra(str(tmp_path / "gate" / "gate"))["figures"]["labels"] == "return"
    loaded = load_policy(str(tmp_path / "gate"))
    assert isinstance(loaded, GatedPolicy) and loaded.latent_name == "own adapter better"
    assert loaded.own.model.in_keys == loaded.strangers.model.in_keys == ("history", "observation")  # no factors when deployed

    # with both labels it fits the classifier by people beside the one by return, from the same data seeds: started
    # from this run's members and classifier, it fits only the one by people, the network that labels alone would fit
    import shutil

    from learners.gate.familiarity import fit_familiarity

    shutil.copytree(tmp_path / "gate", tmp_path / "both")
    (tmp_path / "both" / "learner.json").unlink()
    both = get_learner("rma-gate")(make_config("rma-gate", {**knobs, "gate_labels": "both"})).train(union, str(tmp_path / "both"))
    assert checkpoint_extra(str(tmp_path / "both" / "gate-people"))["figures"]["labels"] == "people"
    by_people = fit_familiarity(dataclasses.replace(config, gate_labels="people"), union, [loaded.own, loaded.strangers],
                                str(tmp_path / "by-people"))
    for classifier, alone in zip(both.classifiers, (loaded.classifier, by_people)):
        for key, value in classifier.state_dict().items():
            assert torch.equal(value, alone.state_dict()[key]), key
    reloaded = load_policy(str(tmp_path / "both"))
    assert len(reloaded.classifiers) == 2 and reloaded.latent_name == "own adapter chosen"
    with pytest.raises(ValueError, match="gate_labels='both'"):  # one classifier is fitted by one kind of label
        fit_familiarity(dataclasses.replace(config, gate_labels="both"), union, [loaded.own, loaded.strangers], str(tmp_path / "x"))


def test_the_rma_gate_with_a_gru_for_strangers_is_rma_param_and_the_rnn_learner(mini_archive, tmp_path):
    from learners.api import get_learner, load_policy, make_config, read_run_info
    from learners.rma import RMAParam
    from learners.rnn import RNNConfig, RNNLearner
    from populations.archive import Population

    population = Population.load(mini_archive)
    union = PopulationUnion([population, RenamedDraw(population, "stranger", human=other_people)])
    knobs = {**TINY, "adapter_iterations": 2, "gate_own_scenes": 4, "gate_stranger_scenes": 4, "gate_iterations": 3,
             "gate_batch": 16, "strangers_member": "gru", "strangers_window": 6}
    config = make_config("rma-gate", knobs)
    get_learner("rma-gate")(config).train(union, str(tmp_path / "gate"))

    # own/ is rma-param on the own draw (phase 1 and its own people's adapter); strangers/ is the rnn learner's GRU
    # of strangers_window steps on the union, trained alone (no copy of RMA's phase 1), with the same trainer knobs
    RMAParam(config.rma_config("own")).train(population, str(tmp_path / "rma"))
    RNNLearner(RNNConfig(**TINY, window=6)).train(union, str(tmp_path / "rnn"))
    for part, alone in (("own", "rma"), ("strangers", "rnn")):
        gate_log = (tmp_path / "gate" / part / "log.csv").read_text().splitlines()
        alone_log = (tmp_path / alone / "log.csv").read_text().splitlines()
        drop = gate_log[0].split(",").index("seconds")
        assert [row.split(",")[:drop] for row in gate_log[1:]] == [row.split(",")[:drop] for row in alone_log[1:]]
    assert not (tmp_path / "gate" / "strangers" / "adapter_log.csv").exists()

    loaded = load_policy(str(tmp_path / "gate"))
    assert isinstance(loaded, GatedPolicy) and loaded.latent_name == "own adapter better"
    member, _ = read_run_info(str(tmp_path / "gate" / "strangers"))
    assert member.name == "rnn" and member.config.window == 6
    with pytest.raises(ValueError, match="strangers_member"):  # an unknown member is refused when the config is made
        make_config("rma-gate", {**knobs, "strangers_member": "palm"})
