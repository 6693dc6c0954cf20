"""The itch's task reward under hypothesized itches (the reward reader's model of ItchScratching-v0): its itches
cover both limbs, its distance term is the env's at the true itch as the arm moves, its scratch bonus is possible
where worked out by hand and at every scratch the env scores, and a planted itch and C_H are read from the reward of
a person and a robot that act at random."""

import numpy as np
import pytest

from assistive_marl.envs.bodies import FOREARM, UPPER_ARM
from assistive_marl.envs.itch_scratching_v0 import ItchScratchingEnv

ITCH = ItchScratchingEnv
PARAMETERS = ITCH.constructor_parameters()


def _random_steps(env, rng, steps):
    for _ in range(steps):
        actions = {"human_0": rng.uniform(-1, 1, 4).astype(np.float32), "robot_0": rng.uniform(-1, 1, 7).astype(np.float32)}
        observations, rewards, _, _, infos = env.step(actions)
        yield actions, observations, rewards, infos


def test_the_hypotheses_cover_both_limbs_and_sit_on_the_skin_at_rest():
    tasks, blocks = ITCH.task_hypotheses(50)  # 5 x 5 per limb
    assert tasks.shape == (50, 4) and blocks.shape == (50, 7)
    np.testing.assert_array_equal(blocks[:, 3:], tasks)
    assert sorted(set(tasks[:, 0])) == [0.0, 1.0] and sorted(set(np.round(tasks[:, 1], 6))) == [0.0, 0.25, 0.5, 0.75, 1.0]
    rest = ITCH.arm_at_rest()[0]
    shoulder, elbow, wrist = np.array((0.0, -0.21, 1.0)), rest[17:20], rest[20:23]
    assert np.linalg.norm(elbow - shoulder) == pytest.approx(UPPER_ARM["length"])
    for (fore, along), place in zip(tasks[:, :2], blocks[:, :3]):  # each itch is a limb's radius from its axis
        start, end, limb = (elbow, wrist, FOREARM) if fore else (shoulder, elbow, UPPER_ARM)
        axis = (end - start) / np.linalg.norm(end - start)
        offset = place - start
        assert offset @ axis == pytest.approx(along * limb["length"], abs=1e-6)
        assert np.linalg.norm(offset - (offset @ axis) * axis) == pytest.approx(limb["radius"], abs=1e-6)
    with pytest.raises(ValueError, match="at least 2 task values"):
        ITCH.task_hypotheses(1)


def test_the_distance_term_at_the_true_itch_is_the_envs_as_the_arm_moves():
    env = ITCH()
    rng = np.random.default_rng(0)
    try:
        for seed, limb in enumerate(("upper", "fore")):
            condition = {"itch": {"limb": limb, "along": 0.6, "around": 2.0}, "human_action_penalty": 3.0}
            env.reset(seed=seed, options={"condition": condition})
            for _, observations, _, infos in _random_steps(env, rng, 40):
                block = observations["human_0"][None, 9:16]
                got = ITCH.task_rewards_of_hypotheses(observations["robot_0"][None], block, PARAMETERS)[0, 0]
                assert got == pytest.approx(infos["robot_0"]["reward_distance"], abs=2e-3)  # the frames lag a substep
    finally:
        env.close()


def test_the_scratch_bonus_is_possible_only_in_contact_near_the_tool_worked_out_by_hand():
    tasks, blocks = ITCH.task_hypotheses(8)  # 2 x 2 per limb: along 0 and 1, around 0 and pi
    core = ITCH.arm_at_rest().copy()
    target = blocks[6, :3]  # the forearm's, along 1, around 0
    core[0, 7:10] = target + np.array((0.0, 0.0, 0.005))  # the tip 5 mm above it
    core[0, 10:13] = (0.0, 0.0, -1.0)  # the tool pointing down onto it
    core[0, 23] = 1.0  # in contact
    value, possible = ITCH.task_bonus_of_hypotheses(core, blocks, PARAMETERS)
    assert value == 5.0
    # the tool runs 12 cm straight up from its tip: an itch's distance from it is its horizontal distance from the tip,
    # with the height it lies below the tip or above the tool's end added in quadrature
    tip = core[0, 7:10]
    height = blocks[:, 2] - tip[2]
    beyond = np.where(height < 0, height, np.maximum(height - 0.12, 0.0))
    distance = np.hypot(np.linalg.norm(blocks[:, :2] - tip[:2], axis=-1), beyond)
    np.testing.assert_array_equal(possible[0], distance < 0.025 + 0.012 + 0.005)  # scratch radius, tool radius, a press
    assert possible[0, 6] and possible[0].sum() < 8
    core[0, 23] = 0.0
    assert not ITCH.task_bonus_of_hypotheses(core, blocks, PARAMETERS)[1].any()  # no contact, no scratch


def test_every_scratch_the_expert_scores_is_possible_under_the_true_itch():
    pytest.importorskip("torchrl")
    from learners.frozen import FrozenHumanVectorEnv
    from populations.archive import Population
    from populations.zoo import zoo_path

    population = Population.load(zoo_path("itch-d2"))
    env = FrozenHumanVectorEnv(population, "train", 4, seed=0)
    scratches = 0
    try:
        observations, _ = env.reset(seed=0)
        for _ in range(env.max_steps):
            observations, _, _, _, infos = env.step(env.expert_actions())
            blocks = np.concatenate((np.zeros((4, 3)), np.asarray(infos["task"])), axis=-1)
            possible = np.array([ITCH.task_bonus_of_hypotheses(observations[i:i + 1], blocks[i:i + 1], PARAMETERS)[1][0, 0]
                                 for i in range(4)])
            scratched = np.asarray(infos["scratched"]) > 0.5
            assert possible[scratched].all()
            scratches += int(scratched.sum())
    finally:
        env.close()
    assert scratches > 0


def test_a_planted_itch_and_c_h_are_read_from_the_reward_of_random_actions():
    from learners.reward_reader import RewardPosterior

    env = ITCH()
    rng = np.random.default_rng(0)
    rest = ITCH.arm_at_rest()
    try:
        for seed, (limb, along, around) in enumerate((("upper", 0.3, 1.0), ("fore", 0.7, 4.0))):
            posterior = RewardPosterior(ITCH, PARAMETERS, tasks=288, penalties=11)  # C_H on a grid of 1s
            posterior.reset(1)
            condition = {"itch": {"limb": limb, "along": along, "around": around}, "human_action_penalty": 3.0}
            env.reset(seed=seed, options={"condition": condition})
            for actions, observations, rewards, _ in _random_steps(env, rng, 60):
                posterior.update(observations["robot_0"][None], actions["human_0"][None], actions["robot_0"][None],
                                 np.array([rewards["robot_0"]]))
            weights = posterior.weights()[0]
            best = int(np.argmax(weights.sum(1)))
            truth = observations["human_0"][None, 12:16]
            assert ITCH._itches(rest, truth)[0, 0] == pytest.approx(ITCH._itches(rest, posterior.tasks[best:best + 1])[0, 0], abs=0.02)
            assert posterior.penalties[int(np.argmax(weights.sum(0)))] == 3.0
    finally:
        env.close()
