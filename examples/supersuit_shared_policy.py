"""A PettingZoo-generic path: one shared policy for both agents through SuperSuit and Stable-Baselines3.

Any PettingZoo ParallelEnv trainer that wants one policy for all agents needs their spaces made
equal: the human and the robot differ (reacher: observations 10 and 8, actions 2 and 2; itch: 16
and 25, 4 and 7), so SuperSuit pads them (``pad_observations_v0``, ``pad_action_space_v0``: zeros
to the largest size; the padded action entries are cut off again before the env sees them) and an
agent indicator is appended (``agent_indicator_v0``) so that the shared policy knows which agent it
drives. ``pettingzoo_env_to_vec_env_v1`` then turns the two agents into a two-env vector env and
``concat_vec_envs_v1`` stacks ``--copies`` copies of it for SB3's PPO. The script trains for
``--steps`` agent-steps and returns the mean episode return of the shared reward before and after.

    pip install stable-baselines3 supersuit
    python examples/supersuit_shared_policy.py --steps 200000
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def make_vec_env(env_id: str, copies: int, seed: int):
    import supersuit as ss

    import assistive_marl

    env = assistive_marl.make(env_id)
    env = ss.pad_observations_v0(env)
    env = ss.pad_action_space_v0(env)
    env = ss.agent_indicator_v0(env)
    env = ss.pettingzoo_env_to_vec_env_v1(env)
    vec = ss.concat_vec_envs_v1(env, copies, num_cpus=0, base_class="stable_baselines3")
    vec.venv.reset(seed=seed)  # SuperSuit's ConcatVecEnv seeds through reset
    return vec


def mean_return(model, env_id: str, episodes: int, seed: int) -> float:
    """The shared reward's mean episode return of the model's deterministic policy on both agents."""
    vec = make_vec_env(env_id, 1, seed)
    obs, returns, total, done = vec.reset(), [], 0.0, 0
    while len(returns) < episodes:
        actions, _ = model.predict(obs, deterministic=True)
        obs, rewards, dones, _ = vec.step(actions)
        total += float(rewards[0])  # both agents get the shared reward: count it once
        if dones[0]:
            returns.append(total)
            total = 0.0
    vec.close()
    return float(np.mean(returns))


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", default="AssistiveReacher-v1")
    parser.add_argument("--steps", type=int, default=200_000, help="agent-steps (both agents count)")
    parser.add_argument("--copies", type=int, default=4, help="env copies stacked")
    parser.add_argument("--episodes", type=int, default=10, help="evaluation episodes")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.utils import set_random_seed

    torch.set_num_threads(1)
    set_random_seed(args.seed)  # PPO(seed=...) would call the vector env's seed(), which SuperSuit's lacks
    vec = make_vec_env(args.env, args.copies, args.seed)
    model = PPO("MlpPolicy", vec, n_steps=250, batch_size=500, learning_rate=3e-4, verbose=0)
    before = mean_return(model, args.env, args.episodes, 10_000)
    model.learn(total_timesteps=args.steps)
    vec.close()
    result = {"before": before, "after": mean_return(model, args.env, args.episodes, 10_000), "steps": args.steps}
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
