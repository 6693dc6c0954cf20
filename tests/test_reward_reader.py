"""The reward reader (learners.reward_reader): the reacher's task reward under hypothesized goals worked out by
hand, the posterior's step worked out by hand, a planted goal and C_H read from the reward of a person whose pushes
follow no known convention (a held-out goal), a scene read alike in any batch, the refusals, and a trained run
that reads its people's goals and refuses a missing or corrupt reward model, and phase 1 trained on the posterior it
reads (``reward_in_training``): the factors it acted on at each step are the posterior's of the steps before."""

import json
import math

import numpy as np
import pytest

pytest.importorskip("torchrl")

import assistive_marl  # noqa: E402
from learners.reward_reader import REWARD_MODEL, RewardPosterior, reward_env_class  # noqa: E402

REACHER = assistive_marl.spec("AssistiveReacher-v1").load()
PARAMETERS = REACHER.constructor_parameters()


def _core(human, hand) -> np.ndarray:
    """A reacher robot observation (joints, human, hand, contact, time) with the two positions that matter."""
    return np.array([[0.4, 2.3, *human, *hand, 0.0, 0.5]])


def test_the_reacher_gives_its_task_reward_under_each_goal_worked_out_by_hand():
    core = np.concatenate([_core((0.0, 0.5), (0.0, 0.4)), _core((0.0, 0.5), (0.0, 0.48))])
    goals = np.array([[0.3, 0.5], [0.0, 0.47], [0.0, 0.49]])
    rewards = REACHER.task_rewards_of_hypotheses(core, goals, PARAMETERS)
    # -|human - goal| - |hand - human| (+1 with both within 5 cm of the goal)
    np.testing.assert_allclose(rewards, [[-0.3 - 0.1, -0.03 - 0.1, -0.01 - 0.1],  # the hand 0.07 / 0.09 from the goal: no bonus
                                         [-0.3 - 0.02, -0.03 - 0.02 + 1, -0.01 - 0.02 + 1]], atol=1e-9)
    weighted = REACHER.task_rewards_of_hypotheses(core[:1], goals[:1], {**PARAMETERS, "distance_weight": 2.0})
    np.testing.assert_allclose(weighted, [[-0.6 - 0.1]], atol=1e-9)


def test_the_reacher_task_reward_at_the_true_goal_is_the_envs():
    env = assistive_marl.make("AssistiveReacher-v1")
    rng = np.random.default_rng(0)
    try:
        observations, _ = env.reset(seed=2, options={"condition": {"goal_angle": 1.0, "human_action_penalty": 2.0}})
        goal = observations["human_0"][8:10]
        for _ in range(30):
            actions = {agent: rng.uniform(-1, 1, 2).astype(np.float32) for agent in ("human_0", "robot_0")}
            observations, _, _, _, infos = env.step(actions)
            expected = infos["robot_0"]["task_reward"]
            got = REACHER.task_rewards_of_hypotheses(observations["robot_0"][None], goal[None], PARAMETERS)[0, 0]
            assert got == pytest.approx(expected, abs=1e-6)
    finally:
        env.close()


def test_unknown_env_arguments_are_refused_with_what_the_env_takes():
    assert PARAMETERS["human_max_force"] == 1.0 and PARAMETERS["action_cost_scale"] == 0.05  # v1's default, the core's
    assert REACHER.constructor_parameters(goal_bonus=2.0)["goal_bonus"] == 2.0
    with pytest.raises(ValueError, match="unknown env arguments \\['bogus'\\].*goal_bonus"):
        REACHER.constructor_parameters(bogus=1)


def test_one_step_of_the_posterior_worked_out_by_hand():
    posterior = RewardPosterior(REACHER, PARAMETERS, tasks=4, penalties=3, penalty_max=2.0, sigma=0.1, outlier=8.0)
    posterior.reset(1)
    core = _core((0.0, 0.5), (0.0, 0.4))
    human, robot = np.array([[0.6, 0.8]]), np.array([[3.0, 0.0]])  # |a_H| = 1; a_R clipped to (1, 0): |a_R| = 1
    # at goal (0.3, 0.5), C_H = 1: the task reward -0.4, both costs 0.05 each
    posterior.update(core, human, robot, np.array([-0.4 - 0.05 - 0.05]))
    # residual r - T_k + C_j 0.05 + 0.05: goals (0.3, .5), (0, .8), (-0.3, .5), (0, .2) -> T = -0.4, -0.4, -0.4, -0.4
    residual = (-0.5 + 0.05 + 0.4) + 0.05 * np.array([0.0, 1.0, 2.0])  # the same for every goal: one step from the centre
    np.testing.assert_allclose(posterior.log_weights[0], np.tile(-residual ** 2 / (2 * 0.01), (4, 1)), atol=1e-6)  # the goals are float32
    np.testing.assert_allclose(posterior.factors()[0, 2], (0 * math.exp(-0.125) + 1 + 2 * math.exp(-0.125)) / (1 + 2 * math.exp(-0.125)))
    far = RewardPosterior(REACHER, PARAMETERS, tasks=4, penalties=3, penalty_max=2.0, sigma=0.001, outlier=8.0)
    far.reset(1)
    far.update(core, human, robot, np.array([-0.5]))
    assert far.log_weights[0, 0, 0] == -8.0 and far.log_weights[0, 0, 1] == pytest.approx(0.0, abs=1e-9)  # the floor, the fit


def test_the_mode_is_a_task_value_where_a_spread_posterior_s_mean_is_none():
    posterior = RewardPosterior(REACHER, PARAMETERS, tasks=4, penalties=3, penalty_max=2.0, estimate="mode")
    posterior.reset(2)
    tasks = posterior.tasks  # goals at 0, 90, 180 and 270 degrees: their (cos, sin) mean is (0, 0), no goal at all
    posterior.log_weights[0] = np.log([[1, 1, 1], [2, 2, 2], [1, 1, 1], [2.5, 1, 1]])  # marginals 3, 6, 3, 4.5: goal 1
    posterior.log_weights[1] = np.log([[1, 1, 1]] * 4)  # uniform: the first goal (a tie), C_H's mean
    np.testing.assert_allclose(posterior.factors(), [[*tasks[1], (1.0 * 5 + 2.0 * 5) / 16.5],  # C_H 0, 1, 2 weigh 6.5, 5, 5
                                                     [*tasks[0], 1.0]], atol=1e-6)
    mean = RewardPosterior(REACHER, PARAMETERS, tasks=4, penalties=3, penalty_max=2.0)
    mean.reset(1)
    np.testing.assert_allclose(mean.factors()[0, :2], 0.0, atol=1e-6)  # the uniform posterior's mean goal: the centre
    with pytest.raises(ValueError, match="estimate expected 'mean' or 'mode', got 'median'"):
        RewardPosterior(REACHER, PARAMETERS, tasks=4, estimate="median")


def _follow_a_stranger(goal_angle: float, penalty: float, scenes: int = 1, steps: int = 25):
    """A real reacher episode with a person who pushes 60 degrees off the line to the goal (a convention no population
    has) and a robot that reaches for the person; each scene's posterior after ``steps`` steps."""
    posterior = RewardPosterior(REACHER, PARAMETERS)
    posterior.reset(scenes)
    envs = [assistive_marl.make("AssistiveReacher-v1") for _ in range(scenes)]
    rotation = np.array([[math.cos(1.05), -math.sin(1.05)], [math.sin(1.05), math.cos(1.05)]])
    try:
        observations = [env.reset(seed=4, options={"condition": {"goal_angle": goal_angle, "human_action_penalty": penalty}})[0]
                        for env in envs]
        for _ in range(steps):
            humans, robots, cores, rewards = [], [], [], []
            for env, obs in zip(envs, observations):
                to_goal = obs["human_0"][8:10] - obs["human_0"][0:2]
                human = 0.7 * rotation @ to_goal / max(np.linalg.norm(to_goal), 1e-6)
                robot = np.array([-0.3, 0.4]) if not obs["robot_0"][6] else np.zeros(2)
                obs, reward, *_ = env.step({"human_0": human.astype(np.float32), "robot_0": robot.astype(np.float32)})
                humans.append(human), robots.append(robot), cores.append(obs["robot_0"]), rewards.append(reward["robot_0"])
                observations[len(humans) - 1] = obs
            posterior.update(np.stack(cores), np.stack(humans), np.stack(robots), np.array(rewards))
    finally:
        for env in envs:
            env.close()
    return posterior


def test_a_planted_goal_and_penalty_are_read_from_the_reward_whatever_the_persons_convention():
    goal_angle = math.radians(40.0)  # a goal no reacher-far draw trains at (its train range is 137.8-32.1 degrees)
    posterior = _follow_a_stranger(goal_angle, 3.0)
    task, penalty = posterior.factors()[0, :2], posterior.factors()[0, 2]
    assert abs(math.degrees(math.atan2(task[1], task[0])) - 40.0) < 2.0  # the goal disc is 9.5 degrees wide
    assert np.linalg.norm(task) > 0.99 and abs(penalty - 3.0) < 0.2  # concentrated


def test_a_scene_is_read_alike_in_any_batch():
    alone = _follow_a_stranger(2.0, 0.5, scenes=1, steps=6)
    batch = _follow_a_stranger(2.0, 0.5, scenes=3, steps=6)
    np.testing.assert_array_equal(batch.log_weights[0], alone.log_weights[0])


def test_bad_evidence_and_envs_without_a_reward_model_are_refused():
    posterior = RewardPosterior(REACHER, PARAMETERS, tasks=4, penalties=3)
    posterior.reset(2)
    core, action = np.zeros((2, 8)), np.zeros((2, 2))
    with pytest.raises(ValueError, match="expected a finite reward of shape \\(2,\\), got shape \\(3,\\)"):
        posterior.update(core, action, action, np.zeros(3))
    with pytest.raises(ValueError, match="finite human action of shape \\(2, 2\\).*non-finite"):
        posterior.update(core, np.full((2, 2), np.nan), action, np.zeros(2))
    with pytest.raises(ValueError, match="reward-posterior.*task_hypotheses.*observes all its task reward"):
        reward_env_class("BedBathing-v0")


def test_a_trained_run_reads_its_peoples_goals_and_refuses_a_missing_or_corrupt_reward_model(tmp_path):
    from learners.api import get_learner, load_policy, make_config
    from learners.frozen import FrozenHumanVectorEnv
    from learners.rollout import play_episode
    from populations.archive import Population
    from populations.zoo import zoo_path

    population = Population.load(zoo_path("reacher-far"))
    run = tmp_path / "run"
    knobs = {"iterations": 2, "num_envs": 4, "epochs": 1, "minibatches": 2, "checkpoint_every": 1, "seed": 1}
    get_learner("reward-posterior")(make_config("reward-posterior", knobs)).train(population, str(run))
    policy = load_policy(str(run))
    env = FrozenHumanVectorEnv(population, "train", num_envs=8, seed=5)
    try:
        play_episode(env, policy, seed=5)
        truth = env.privileged()
    finally:
        env.close()
    read = policy.posterior.factors()
    error = np.degrees(np.abs((np.arctan2(read[:, 1], read[:, 0]) - np.arctan2(truth["task"][:, 1], truth["task"][:, 0])
                               + np.pi) % (2 * np.pi) - np.pi))
    assert error.max() < 5.0 and np.abs(read[:, 2] - truth["human_action_penalty"]).max() < 0.3
    latent = policy.latent()
    assert latent.shape == (8, 3) and (latent[:, 2] < 0.2).all()  # sure of the goal by the episode's end
    (run / REWARD_MODEL).write_text("{not json")
    with pytest.raises(ValueError, match="unreadable reward model"):
        load_policy(str(run))
    (run / REWARD_MODEL).unlink()
    with pytest.raises(ValueError, match="reward model .* has not been saved"):
        load_policy(str(run))
    json.dumps(PARAMETERS, default=str)  # the parameters a run saves are plain


def test_the_reward_gate_copies_its_members_tells_its_own_people_from_strangers_and_refuses_other_knobs(tmp_path):
    from learners.api import get_learner, load_policy, make_config
    from learners.evaluation import member_evaluation
    from learners.frozen import FrozenHumanVectorEnv
    from learners.mixed_draws import PopulationUnion
    from learners.rollout import play_episode
    from populations.archive import Population
    from populations.zoo import zoo_path
    from test_conv_gate import _draws

    union = PopulationUnion(_draws(Population.load(zoo_path("reacher-far")), 2))
    knobs = {"iterations": 1, "num_envs": 4, "epochs": 1, "minibatches": 2, "checkpoint_every": 1, "seed": 1, "reward_tasks": 36}
    get_learner("reward-posterior")(make_config("reward-posterior", knobs)).train(union.populations[0], str(tmp_path / "own"))
    get_learner("reward-posterior")(make_config("reward-posterior", knobs)).train(union, str(tmp_path / "partners"))
    gate_knobs = {**knobs, "own_run": "../own", "strangers_run": "../partners"}
    run = tmp_path / "gate"
    policy = get_learner("known-people-reward-gate")(make_config("known-people-reward-gate", gate_knobs)).train(union, str(run))
    for part, source in (("own", "own"), ("strangers", "partners")):  # copied, not trained again
        assert (run / part / "log.csv").read_bytes() == (tmp_path / source / "log.csv").read_bytes()
    assert (run / "known-people" / "people.json").exists()
    for draw, familiar in ((union.populations[0], True), (union.populations[1], False)):
        env = FrozenHumanVectorEnv(draw, "train", num_envs=4, seed=2)
        try:
            play_episode(env, policy, seed=2)
        finally:
            env.close()
        assert policy.familiar().all() == familiar and (~policy.familiar()).all() == (not familiar)
        assert policy.strangers.posterior.steps.min() == 99  # the strangers' member read every step's reward
    people = union.populations[0].members("train")[:2]
    trained = member_evaluation(union.populations[0], people, policy, 1, seed=4).returns
    np.testing.assert_array_equal(trained, member_evaluation(union.populations[0], people, load_policy(str(run)), 1, seed=4).returns)
    with pytest.raises(ValueError, match="other knobs \\(reward_sigma=[0-9.]+, here 0.01\\)"):
        get_learner("known-people-reward-gate")(make_config("known-people-reward-gate", {**gate_knobs, "reward_sigma": 0.01})).train(
            union, str(tmp_path / "other"))
    assert "human_core_from_robot" in get_learner("known-people-reward-gate").env_refusal("ItchScratching-v0")
    assert "task_hypotheses" in get_learner("known-people-reward-gate").env_refusal("BedBathing-v0")


@pytest.mark.parametrize("in_training", [False, True])
def test_phase_one_trains_on_the_posterior_it_reads_only_with_reward_in_training(tmp_path, in_training):
    import torch

    from learners.api import get_learner, make_config
    from learners.trainer import collect, training_setup
    from populations.archive import Population
    from populations.zoo import zoo_path

    population = Population.load(zoo_path("reacher-far"))
    knobs = {"iterations": 1, "num_envs": 3, "epochs": 1, "minibatches": 2, "checkpoint_every": 1, "seed": 2,
             "reward_tasks": 72, "reward_penalties": 11, "reward_in_training": in_training}
    learner = get_learner("reward-posterior")(make_config("reward-posterior", knobs))
    learner.train(population, str(tmp_path / "run"))  # writes the reward model the training robot reads
    pool, model, _, _ = training_setup(learner, population)
    try:
        robot = learner.sampling_robot(model, str(tmp_path / "run"))
        batch = collect(pool, robot, 7, 0.99, 0.95)
        truth = model.factors(pool.env.privileged())
    finally:
        pool.close()
    factors = batch["factors"]  # [B, T, task_dim + 1], what the policy acted on at each step
    if not in_training:  # the true task and C_H at every step
        assert torch.equal(factors, truth[:, None].expand_as(factors))
        return
    saved = json.loads((tmp_path / "run" / REWARD_MODEL).read_text())
    posterior = RewardPosterior(reward_env_class(saved["env_id"]), saved["parameters"], tasks=72, penalties=11)
    posterior.reset(factors.shape[0])
    uniform = np.concatenate((posterior.tasks.mean(0), [posterior.penalties.mean()]))
    assert np.allclose(factors[:, 0].numpy(), uniform, atol=1e-6)  # nothing read before the first reward
    for t in range(factors.shape[1] - 1):  # the same posterior fed the batch's steps gives the factors acted on
        posterior.update(batch["next_observation"][:, t].numpy(), batch["human_action"][:, t].numpy(),
                         batch["action"][:, t].numpy(), batch["reward"][:, t, 0].numpy())
        assert np.allclose(factors[:, t + 1].numpy(), posterior.factors(), atol=1e-3)  # the batch keeps float32 evidence
    last, truth = factors[:, -1].numpy(), truth.numpy()
    goal_error = np.abs(np.arctan2(last[:, 1], last[:, 0]) - np.arctan2(truth[:, 1], truth[:, 0]))
    assert (np.minimum(goal_error, 2 * np.pi - goal_error) < np.radians(10)).all()  # and it read the goal by the end
