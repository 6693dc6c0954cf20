"""Populations mixed across draws (learners.mixed_draws): another draw's experts with a draw's people,
and several draws' humans as one population of partners, in a preset's rows (``partner_draws``)."""

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("torchrl")

from learners.mixed_draws import BorrowedExperts, PopulationUnion, borrowed_expert_scores  # noqa: E402
from partner_draws import RenamedDraw  # noqa: E402


class _Draw:
    """A stand-in population: members named by the draw's seed, humans and experts answering with the seed."""

    def __init__(self, seed: int, conditions=({"task": 0}, {"task": 1}), env_id: str = "ItchScratching-v0", env_kwargs=None):
        self.env_id, self.spec = env_id, SimpleNamespace(env_kwargs=env_kwargs or {})
        self._members = [SimpleNamespace(id=f"s{seed}/c{i}", run=f"s{seed}", split="train" if i == 0 else "test", condition=c)
                         for i, c in enumerate(conditions)]
        self.seed = seed

    def members(self, split=None):
        return [m for m in self._members if split is None or m.split == split]

    def human(self, member):
        return lambda obs: np.full((len(obs), 1), self.seed + 0.5)

    def expert(self, member):
        return lambda obs: np.full((len(obs), 1), float(self.seed))


def test_a_union_routes_each_member_to_its_own_draw():
    first, second = _Draw(0), _Draw(1)
    union = PopulationUnion([first, second])
    assert [m.id for m in union.members("train")] == ["s0/c0", "s1/c0"] and len(union.members()) == 4
    obs = np.zeros((3, 2))
    for draw in (first, second):
        for member in draw.members():
            assert float(union.human(member)(obs)[0, 0]) == draw.seed + 0.5 and float(union.expert(member)(obs)[0, 0]) == draw.seed
    with pytest.raises(ValueError, match="member id 's0/c0' is in two of the populations"):
        PopulationUnion([first, _Draw(0)])
    with pytest.raises(ValueError, match="expected draws of one spec"):
        PopulationUnion([first, _Draw(1, env_kwargs={"variant": "far"})])
    with pytest.raises(ValueError, match="at least one population"):
        PopulationUnion([])


def test_borrowed_experts_are_the_other_draws_matched_by_condition():
    people, experts = _Draw(0), _Draw(1, conditions=({"task": 1}, {"task": 0}))  # the same conditions, in another order
    borrowed = BorrowedExperts(people, experts)
    obs = np.zeros((1, 2))
    for member in people.members():
        assert float(borrowed.human(member)(obs)[0, 0]) == 0.5 and float(borrowed.expert(member)(obs)[0, 0]) == 1.0
    with pytest.raises(ValueError, match="have a condition that no member of the experts' population has"):
        BorrowedExperts(people, _Draw(1, conditions=({"task": 2}, {"task": 0})))
    with pytest.raises(ValueError, match="share a condition; expected one member per condition"):
        BorrowedExperts(people, _Draw(1, conditions=({"task": 1}, {"task": 0}, {"task": 0})))
    with pytest.raises(ValueError, match="expected draws of one spec"):
        BorrowedExperts(people, _Draw(1, env_kwargs={"variant": "far"}))


def test_a_draws_own_experts_borrowed_score_one(mini_archive):
    from populations.archive import Population

    population = Population.load(mini_archive)
    scores = borrowed_expert_scores(population, population, splits=("train",), episodes=1)
    assert scores["train"] == pytest.approx(1.0)


def test_a_union_of_one_draw_trains_as_the_draw(mini_archive, tmp_path):
    from learners.api import get_learner, make_config
    from populations.archive import Population

    population = Population.load(mini_archive)
    tiny = {"iterations": 1, "num_envs": 4, "epochs": 1, "minibatches": 2, "checkpoint_every": 1, "seed": 3}
    for name, partners in (("alone", population), ("union", PopulationUnion([population]))):
        get_learner("mlp")(make_config("mlp", tiny)).train(partners, str(tmp_path / name))
    assert (tmp_path / "alone" / "log.csv").read_text().split("\n")[1].split(",")[:3] == \
        (tmp_path / "union" / "log.csv").read_text().split("\n")[1].split(",")[:3]


def test_partner_rows_train_with_every_other_draw_but_the_new_people(monkeypatch):
    from experiments import pipeline
    from experiments.presets import PRESETS, Preset, partner_populations

    screen = PRESETS["new-people-screen"]
    assert [partner_populations(screen, f"itch-d2@{i}", i) for i in range(3)] == [("itch-d2@2",), ("itch-d2@0",), ("itch-d2@1",)]
    assert set(screen.partner_draws) <= set(screen.variants)
    with pytest.raises(ValueError, match="Preset.partner_draws"):
        dataclasses.replace(screen, seeds=(0, 1))
    with pytest.raises(ValueError, match="Preset.partner_draws"):
        Preset(specs=("itch-d2",), partner_draws=("mlp",))
    with pytest.raises(ValueError, match=r"Preset.partner_draws names \['rnn-partner'\], which the preset does not train"):
        dataclasses.replace(screen, partner_draws=("rnn-partner",))
    protocol = PRESETS["protocol"]  # 10 draws; candidate 27's rows train with 4 or 2 of the 8 others, those after the new people's
    every = partner_populations(protocol, "itch-d2@8", 8, "reward-posterior-m32-partners-s2-own25")
    assert every == tuple(f"itch-d2@{k}" for k in range(8))  # all but its own (8) and its new people's (9), in order
    assert partner_populations(protocol, "itch-d2@8", 8, "reward-posterior-m32-partners-s2-own25-p4") == (
        "itch-d2@0", "itch-d2@1", "itch-d2@2", "itch-d2@3")  # 8 + 2, ..., 8 + 5 mod 10
    assert partner_populations(protocol, "itch-d2@3", 3, "reward-posterior-m32-partners-s2-own25-p2") == ("itch-d2@5", "itch-d2@6")
    for label, count, match in (("rnn-partners", 9, r"an int in \[1, 1\]"), ("mlp", 1, "not among partner_draws")):
        with pytest.raises(ValueError, match=match):
            dataclasses.replace(screen, partner_counts={label: count})
    for label, extra, match in (("rnn-partners", 0, "a positive int"), ("mlp", 2, "not among partner_draws")):
        with pytest.raises(ValueError, match=match):
            dataclasses.replace(screen, partner_extra_draws={label: extra})
    assert partner_populations(protocol, "itch-d2@8", 8, "reward-posterior-m32-partners-s2-own25-x10") == (
        *every, *(f"itch-d2@{k}" for k in range(10, 20)))  # candidate 28: the 8 others, then draws 10-19


def test_further_draws_are_built_only_where_their_row_runs(tmp_path):
    from experiments.pipeline import further_draws
    from experiments.presets import PRESETS

    protocol, row = PRESETS["protocol"], "reward-posterior-m32-partners-s2-own25-x10"
    extras = further_draws(protocol, ("itch-d2", "bathing"), ("mlp", row), str(tmp_path))
    assert sorted(extras) == sorted(f"itch-d2@{k}" for k in range(10, 20))  # bathing refuses the reward reader: none there
    assert extras["itch-d2@10"] == str(tmp_path / "populations" / "itch-d2@10")
    assert further_draws(protocol, ("itch-d2",), ("mlp",), str(tmp_path)) == {}  # no row with further draws


def test_a_run_builds_partner_jobs_with_every_other_draw(mini_archive, tmp_path, monkeypatch):
    import shutil

    from experiments import pipeline

    out = tmp_path / "results"
    for draw in range(6):  # four draws and two further ones (copies: the jobs are only built here, never run)
        shutil.copytree(mini_archive, out / "populations" / f"itch-mini@{draw}")
    preset = dataclasses.replace(pipeline.PRESETS["smoke"], learners=("mlp",), seeds=(0, 1, 2, 3), draws=True,
                                 variants={"mlp-partners": ("mlp", {}), "mlp-partners-1": ("mlp", {}), "mlp-partners-x2": ("mlp", {})},
                                 partner_draws=("mlp-partners", "mlp-partners-1", "mlp-partners-x2"), partner_counts={"mlp-partners-1": 1},
                                 partner_extra_draws={"mlp-partners-x2": 2})
    monkeypatch.setitem(pipeline.PRESETS, "partners", preset)
    built = {}

    def capture(jobs, *args, **kwargs):
        built.update({(job.key.robot, job.key.seed): job for job in jobs})
        raise KeyboardInterrupt  # the jobs are what this test reads

    monkeypatch.setattr(pipeline, "run_jobs", capture)
    with pytest.raises(KeyboardInterrupt):
        pipeline.run_preset("partners", str(out), workers=1)
    draw = lambda i: str(out / "populations" / f"itch-mini@{i}")  # noqa: E731
    plain, partners = built[("mlp", 0)], built[("mlp-partners", 0)]
    assert plain.function is pipeline._learner_job_with_people and plain.inputs == (draw(0), draw(1))
    assert partners.function is pipeline._learner_job_with_partners and partners.inputs == (draw(0), draw(1), draw(2), draw(3))
    assert partners.args == (*plain.args, 2)
    assert built[("mlp-partners-1", 0)].inputs == (draw(0), draw(1), draw(2))  # partner_counts: the draw after its new people's
    assert built[("mlp-partners-1", 3)].inputs == (draw(3), draw(0), draw(1))
    # partner_extra_draws: draws 4 and 5 after the others, trained with but never a replicate nor anyone's new people
    assert built[("mlp-partners-x2", 1)].inputs == (draw(1), draw(2), draw(0), draw(3), draw(4), draw(5))
    assert {seed for _, seed in built} == {0, 1, 2, 3, None} and not any("@4" in job.output or "@5" in job.output
                                                                        for job in built.values())
    seen = {}  # the job's call, as the job runner makes it, reaches the learner job with its partners
    monkeypatch.setattr(pipeline, "_learner_job", lambda *args, **kwargs: seen.update(args=args, kwargs=kwargs))
    partners.function(*partners.inputs, partners.output, *partners.args)
    assert seen["args"] == (draw(0), partners.output, *plain.args[1:])
    assert seen["kwargs"] == {"person_archive": draw(1), "person_draw": "itch-mini@1", "partner_archives": (draw(2), draw(3))}


def test_the_bc_loss_weighs_each_label_by_its_weight():
    import torch
    from tensordict import TensorDict
    from tensordict.nn import TensorDictModule

    from learners.objectives import BehaviourCloningLoss

    loss = BehaviourCloningLoss(TensorDictModule(torch.nn.Identity(), in_keys=["obs"], out_keys=["loc"]))
    # loc 0: the policy's action is tanh(0) = 0, so each row's error is its label's squared norm: 1, 4, 25
    batch = TensorDict({"obs": torch.zeros(3, 2), "expert_action": torch.tensor([[1.0, 0.0], [0.0, 2.0], [3.0, 4.0]])}, [3])
    assert float(loss(batch)["loss_bc"]) == pytest.approx(10.0)  # no weights: the plain mean
    batch["expert_weight"] = torch.tensor([1.0, 0.0, 1.0])
    assert float(loss(batch)["loss_bc"]) == pytest.approx(13.0)  # (1 + 25) / 2
    batch["expert_weight"] = torch.tensor([0.5, 1.0, 0.0])
    assert float(loss(batch)["loss_bc"]) == pytest.approx((0.5 + 4.0) / 1.5)
    batch["expert_weight"] = torch.zeros(3)  # a mini-batch of partners only: no BC at all
    assert float(loss(batch)["loss_bc"]) == 0.0


def test_partner_bc_weighs_only_the_partner_draws_labels(mini_archive):
    from learners.frozen import FrozenHumanVectorEnv
    from learners.trainer import partner_weight
    from populations.archive import Population

    union = PopulationUnion([_Draw(0), _Draw(1)])
    weight = partner_weight(union, 0.25)
    assert [weight(m) for m in union.members()] == [1.0, 1.0, 0.25, 0.25]
    assert partner_weight(union, 1.0) is None  # the default: the unweighted mean, as before the knob
    assert partner_weight(_Draw(0), 0.0) is None  # no partners: nothing to weigh

    population = Population.load(mini_archive)
    members = population.members("train")
    zeroed = members[0].id  # the env reports each scene's member's weight beside its label
    env = FrozenHumanVectorEnv(population, "train", 4, seed=0, label_weight=lambda m: 0.0 if m.id == zeroed else 1.0)
    try:
        _, info = env.reset(seed=0)
        expected = [0.0 if members[i].id == zeroed else 1.0 for i in info["member"]]
        assert info["expert_weight"].tolist() == expected and info["expert_action"].shape[0] == 4
    finally:
        env.close()
    plain = FrozenHumanVectorEnv(population, "train", 2, seed=0)
    try:
        assert "expert_weight" not in plain.reset(seed=0)[1]
    finally:
        plain.close()


def test_partner_scenes_draws_the_people_in_proportion_to_their_weight(mini_archive):
    from assistive_marl.randomness import check_seed, generator
    from learners.api import make_config
    from learners.frozen import FrozenHumanVectorEnv
    from learners.trainer import training_pool
    from populations.archive import Population

    population = Population.load(mini_archive)
    union = PopulationUnion([population, RenamedDraw(population, "p")])
    own = len(population.members("train"))
    tiny = {"num_envs": 4, "seed": 3}
    pool = training_pool(union, make_config("mlp", tiny))  # the default: every member alike, the uniform draws as ever
    try:
        assert pool.env.member_probabilities is None
    finally:
        pool.close()
    pool = training_pool(union, make_config("mlp", {**tiny, "partner_scenes": 0.25}))
    try:  # by hand: own members weigh 1, partners 0.25, so each own member gets 1 / (1.25 own) of the draws
        expected = [1 / (1.25 * own)] * own + [0.25 / (1.25 * own)] * own
        assert pool.env.member_probabilities == pytest.approx(expected)
        env = pool.env
        _, info = env.reset(seed=5)
        for j in range(env.num_envs):  # each scene's member is its keyed generator's weighted choice
            rng = generator(check_seed(5), "scene", j, 0)
            assert info["member"][j] == rng.choice(2 * own, p=env.member_probabilities)
    finally:
        pool.close()
    env = FrozenHumanVectorEnv(union, "train", 4, seed=0, member_weight=lambda m: float(not union.is_partner(m)))
    try:  # partners at weight 0: no partner is ever drawn
        drawn = {int(i) for _ in range(10) for i in env.reset()[1]["member"]}
        assert drawn and max(drawn) < own
    finally:
        env.close()
    for weight, match in ((lambda m: -1.0, "finite weight >= 0"), (lambda m: float("nan"), "finite weight >= 0"),
                          (lambda m: 0.0, "positive weight for at least one")):
        with pytest.raises(ValueError, match=match):
            FrozenHumanVectorEnv(union, "train", 2, member_weight=weight)


def test_human_action_bias_moves_each_episodes_human_by_a_constant_of_its_own_stream(mini_archive):
    from assistive_marl.randomness import check_seed, generator
    from learners.api import make_config
    from learners.frozen import FrozenHumanVectorEnv
    from learners.trainer import training_pool
    from populations.archive import Population

    population = Population.load(mini_archive)

    def play(bias: float, steps: int = 3):
        env = FrozenHumanVectorEnv(population, "train", 3, seed=0, expert_labels=False, human_action_bias=bias)
        try:
            _, info = env.reset(seed=7)
            actions = [env.step(np.zeros((3, env.robot_action_dim)))[4]["human_action"] for _ in range(steps)]
            return info["member"], actions, env.human_action_dim
        finally:
            env.close()

    members, plain, dim = play(0.0)
    members_biased, biased, _ = play(0.5, steps=1)
    assert (members_biased == members).all()  # the member draws (and reset seeds) are those without a bias
    for j in range(3):  # at the first step both see the same state: the difference is the scene's own constant, clipped
        bias = 0.5 * generator(check_seed(7), "human-bias", j, 0).standard_normal(dim)
        assert biased[0][j] == pytest.approx(np.clip(plain[0][j] + bias, -1.0, 1.0))
    assert not np.allclose(biased[0], plain[0])
    pool = training_pool(population, make_config("mlp", {"num_envs": 2, "seed": 3, "human_action_bias": 0.25}))
    try:  # the trainer's knob reaches the training rollout's scenes
        assert pool.env.human_action_bias == 0.25
    finally:
        pool.close()
    for bad in (-0.1, float("nan"), True):
        with pytest.raises(ValueError, match="human_action_bias"):
            FrozenHumanVectorEnv(population, "train", 1, human_action_bias=bad)


def test_biased_share_biases_a_share_of_the_episodes_and_biased_label_weight_reweighs_their_labels(mini_archive):
    from assistive_marl.randomness import check_seed, generator
    from learners.api import make_config
    from learners.frozen import FrozenHumanVectorEnv
    from learners.trainer import training_pool
    from populations.archive import Population

    population = Population.load(mini_archive)
    scenes = 8

    def first_step(**knobs):
        env = FrozenHumanVectorEnv(population, "train", scenes, seed=0, **knobs)
        try:
            _, info = env.reset(seed=7)
            step_info = env.step(np.zeros((scenes, env.robot_action_dim)))[4]
            return info, step_info, env.human_action_dim
        finally:
            env.close()

    _, plain, dim = first_step(expert_labels=False)
    info, half, _ = first_step(human_action_bias=0.5, biased_share=0.5, biased_label_weight=0.0)
    biased = []
    for j in range(scenes):  # the constant drawn first (as at share 1), then the uniform that says whether it applies
        rng = generator(check_seed(7), "human-bias", j, 0)
        constant, is_biased = 0.5 * rng.standard_normal(dim), rng.random() < 0.5
        expected = np.clip(plain["human_action"][j] + constant, -1.0, 1.0) if is_biased else plain["human_action"][j]
        assert half["human_action"][j] == pytest.approx(expected)
        biased.append(is_biased)
    assert 0 < sum(biased) < scenes  # both kinds of episode among the 8 scenes (seed 7)
    for infos in (info, half):  # the reset's and the step's labels: weight 0 where biased, 1 elsewhere
        assert infos["expert_weight"].tolist() == [0.0 if b else 1.0 for b in biased]
    _, every, _ = first_step(human_action_bias=0.5)  # the defaults: every episode biased, no weights reported
    assert "expert_weight" not in every
    pool = training_pool(population, make_config("mlp", {"num_envs": 2, "seed": 3, "human_action_bias": 0.25,
                                                         "biased_share": 0.5, "biased_bc": 0.0}))
    try:  # the trainer's knobs reach the training rollout's scenes
        assert (pool.env.biased_share, pool.env.biased_label_weight) == (0.5, 0.0)
    finally:
        pool.close()
    for name, bad in (("biased_share", 1.5), ("biased_share", -0.1), ("biased_label_weight", -1.0),
                      ("biased_label_weight", float("nan"))):
        with pytest.raises(ValueError, match=name):
            FrozenHumanVectorEnv(population, "train", 1, **{name: bad})


def test_partner_bc_zero_trains_the_partner_scenes_by_reward_only(mini_archive, tmp_path):
    from learners.api import get_learner, make_config
    from populations.archive import Population

    population = Population.load(mini_archive)
    tiny = {"iterations": 1, "num_envs": 4, "epochs": 1, "minibatches": 2, "checkpoint_every": 1, "seed": 3}
    logs = {}
    for name, partner_bc in (("default", 1.0), ("zero", 0.0)):
        # one draw as its own partner (its members renamed): every scene a partner's but the own draw's
        partner = RenamedDraw(population, "p")
        get_learner("mlp")(make_config("mlp", {**tiny, "partner_bc": partner_bc})).train(PopulationUnion([population, partner]),
                                                                                          str(tmp_path / name))
        logs[name] = (tmp_path / name / "log.csv").read_text().split("\n")
    header = logs["default"][0].split(",")
    default, zero = (dict(zip(header, map(float, logs[k][1].split(",")))) for k in ("default", "zero"))
    assert default["return"] == zero["return"]  # the same first rollout: the knob changes only the loss
    assert default["bc"] > 0 and zero["bc"] > 0 and default["bc"] != zero["bc"]  # only the own draw's labels count


def test_the_stream_salts_the_training_not_the_seed_its_evaluation_reads(mini_archive):
    import torch

    from assistive_marl.randomness import derive_seed
    from learners.api import get_learner, make_config
    from learners.trainer import training_seed, training_setup
    from populations.archive import Population

    population = Population.load(mini_archive)

    def first_weights(config: dict) -> tuple[int, torch.Tensor]:
        learner = get_learner("mlp")(make_config("mlp", {"num_envs": 2, "seed": 3, **config}))
        pool, model, _, _ = training_setup(learner, population)
        pool.close()
        return training_seed(learner.config), torch.cat([p.detach().flatten() for p in model.parameters()])

    plain_seed, plain = first_weights({})
    same_seed, same = first_weights({"stream": 0})
    salted_seed, salted = first_weights({"stream": 1})
    assert plain_seed == same_seed == 3 and torch.equal(plain, same)  # stream 0: the streams of seed 3 unsalted
    assert salted_seed == derive_seed(3, "training-stream", 1) != 3 and not torch.equal(plain, salted)  # another training
    assert make_config("mlp", {"seed": 3, "stream": 1}).seed == 3  # what the evaluation reads: the same scenes
    with pytest.raises(ValueError, match="stream"):
        make_config("mlp", {"stream": -1})
