"""Scenes packed into one PyBullet client (assistive_marl.packing) step to the same bits as alone."""

import copy

import numpy as np
import pytest

import assistive_marl
from assistive_marl.core import HUMAN, ROBOT
from assistive_marl.packing import MAX_SCENES_PER_CLIENT, SharedWorld
from assistive_marl.registration import list_envs, spec
from assistive_marl.scripted import demo_controller
from assistive_marl.vector import VectorEnv


def _actions(scenes, rng, step):
    """The demo controller's actions (the robot touches the human: contacts) with noise on half the scenes."""
    human, robot = [], []
    for i, scene in enumerate(scenes):
        action = demo_controller(scene)(scene)
        noise = 0.5 if (i + step // 20) % 2 else 0.0
        human.append(np.clip(action[HUMAN] + noise * rng.uniform(-1, 1, scene.human_action_dim), -1, 1))
        robot.append(np.clip(action[ROBOT] + noise * rng.uniform(-1, 1, scene.robot_action_dim), -1, 1))
    return {HUMAN: np.array(human), ROBOT: np.array(robot)}


EXACT = [e for e in list_envs() if spec(e).load().packs_bit_exact]
WITH_CONTACTS = [e for e in list_envs() if e not in EXACT]


def test_the_envs_without_contacts_pack():
    assert EXACT == ["AssistiveReacher-v0", "AssistiveReacher-v1"]
    assert len({scene._client for scene in VectorEnv("AssistiveReacher-v1", 20).envs}) == 3  # 8 a client
    assert len({scene._client for scene in VectorEnv("ItchScratching-v0", 3).envs}) == 3  # a client each


@pytest.mark.parametrize("env_id", EXACT)
def test_packed_scenes_step_to_the_same_bits_as_alone(env_id):
    # 17 scenes in clients of 16 and 1, against 17 envs of their own; resets staggered so that scenes
    # start episodes while their client-mates are mid-episode
    count, steps = 17, 110
    packed = VectorEnv(env_id, count, autoreset=False, scenes_per_client=16)  # the most: slot 15 sets bit 31
    alone = [assistive_marl.make(env_id) for _ in range(count)]
    assert len({scene._client for scene in packed.envs}) == 2
    obs, info = packed.reset(seed=[100 + i for i in range(count)])
    for i, env in enumerate(alone):
        first, _ = env.reset(seed=100 + i)
        for agent in (HUMAN, ROBOT):
            np.testing.assert_array_equal(first[agent], obs[agent][i])
    rng = np.random.default_rng(0)
    for step in range(1, steps + 1):
        actions = _actions(alone, rng, step)
        obs, rewards, _, _, infos = packed.step(actions)
        lone = [env.step({a: actions[a][i] for a in actions}) for i, env in enumerate(alone)]
        for agent in (HUMAN, ROBOT):
            np.testing.assert_array_equal(np.stack([o[agent] for o, *_ in lone]), obs[agent], err_msg=f"step {step}")
        np.testing.assert_array_equal([r[ROBOT] for _, r, *_ in lone], rewards, err_msg=f"step {step}")
        for key in packed.info_keys:
            np.testing.assert_array_equal(np.array([inf[ROBOT][key] for *_, inf in lone], dtype=infos[key].dtype),
                                          infos[key], err_msg=f"step {step}, {key}")
        restart = [(step + 7 * i) % 37 == 0 for i in range(count)]
        if any(restart):
            obs, _ = packed.reset(seed=[1_000 * step + i for i in range(count)], mask=restart)
            for i in np.flatnonzero(restart):
                first, _ = alone[i].reset(seed=1_000 * step + int(i))
                np.testing.assert_array_equal(first[ROBOT], obs[ROBOT][i])
    packed.close()
    for env in alone:
        env.close()


@pytest.mark.parametrize("env_id", WITH_CONTACTS)
def test_packed_scenes_with_contacts_stay_apart(env_id):
    # asked for, contact scenes pack too: they never touch each other (built at one place, a collision
    # between two would throw both arms about), and differ from lone scenes only in the last bits at first
    count, steps = 6, 40
    packed = VectorEnv(env_id, count, autoreset=False, scenes_per_client=16)
    alone = [assistive_marl.make(env_id) for _ in range(count)]
    obs, _ = packed.reset(seed=[100 + i for i in range(count)])
    for i, env in enumerate(alone):
        env.reset(seed=100 + i)
    rng = np.random.default_rng(0)
    contacts = 0
    for step in range(steps):
        actions = _actions(alone, rng, step)
        obs, _, _, _, infos = packed.step(actions)
        contacts += int(np.sum(infos["contact"]))
        for i, env in enumerate(alone):
            o, *_ = env.step({a: actions[a][i] for a in actions})
            np.testing.assert_allclose(o[HUMAN], obs[HUMAN][i], atol=0.02, err_msg=f"scene {i}, step {step}")
    assert contacts > 5, "expected the robots to touch the humans"
    packed.close()
    for env in alone:
        env.close()


def test_a_packed_scene_steps_only_with_its_vector():
    vector = VectorEnv("AssistiveReacher-v1", 3)
    scene = vector.envs[0]
    scene.reset(seed=0)
    with pytest.raises(RuntimeError, match="steps with its vector"):
        scene.step({HUMAN: np.zeros(2), ROBOT: np.zeros(2)})
    twin = copy.deepcopy(scene)  # a copy gets a client of its own and steps alone
    assert twin._world is None and twin._client != scene._client
    twin.reset(seed=0)
    twin.step({HUMAN: np.zeros(2), ROBOT: np.zeros(2)})
    twin.close()
    vector.close()
    assert vector.envs == [] and vector._worlds == []


def test_shared_worlds_refuse_what_they_cannot_hold():
    world = SharedWorld(1)
    assistive_marl.make("AssistiveReacher-v1", world=world)
    with pytest.raises(RuntimeError, match="holds 1 scenes"):
        assistive_marl.make("AssistiveReacher-v1", world=world)
    world.close()
    with pytest.raises(RuntimeError, match="closed"):
        assistive_marl.make("AssistiveReacher-v1", world=world)
    other = SharedWorld(2)
    assistive_marl.make("AssistiveReacher-v1", world=other)  # gravity 0
    with pytest.raises(ValueError, match="this shared world is"):
        assistive_marl.make("ItchScratching-v0", world=other)  # gravity 9.81
    other.close()
    with pytest.raises(ValueError, match="capacity"):
        SharedWorld(MAX_SCENES_PER_CLIENT + 1)
    with pytest.raises(ValueError, match="scenes_per_client"):
        VectorEnv("AssistiveReacher-v1", 2, scenes_per_client=0)
    with pytest.raises(ValueError, match="does not render"):
        assistive_marl.make("AssistiveReacher-v1", world=SharedWorld(1), render_mode="rgb_array")
    with pytest.raises(ValueError, match="world: expected"):
        assistive_marl.make("AssistiveReacher-v1", world=3)
