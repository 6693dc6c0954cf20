"""Stable-Baselines3 PPO as the robot, against frozen zoo humans, on the single-agent robot view.

``learners.frozen.RobotGymEnv`` is a plain Gymnasium env (the robot's observation without the task,
the shared reward; a member of the population's train split drawn per episode acts as the human),
so any single-agent library trains on it. This script trains SB3's PPO for ``--steps`` steps on
``zoo:reacher`` and compares its deterministic policy's mean return with the zero robot's (the arm
held still) on the same members and seeds.

    pip install stable-baselines3
    python examples/sb3_robot.py --steps 30000
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def evaluate(population, act, episodes: int, seed: int) -> float:
    """Mean return of ``act(obs) -> action`` over ``episodes`` episodes of the train humans."""
    from learners.frozen import RobotGymEnv

    env = RobotGymEnv(population, "train")
    returns = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        done, total = False, 0.0
        while not done:
            obs, reward, terminated, truncated, _ = env.step(act(obs))
            total += reward
            done = terminated or truncated
        returns.append(total)
    env.close()
    return float(np.mean(returns))


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--population", default="zoo:reacher", help="population archive directory or zoo:NAME")
    parser.add_argument("--steps", type=int, default=30_000, help="PPO environment steps")
    parser.add_argument("--episodes", type=int, default=20, help="evaluation episodes")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    import torch
    from stable_baselines3 import PPO

    from learners.frozen import RobotGymEnv
    from populations.archive import Population

    torch.set_num_threads(1)
    population = Population.load(args.population)
    env = RobotGymEnv(population, "train")
    model = PPO("MlpPolicy", env, n_steps=1000, batch_size=250, learning_rate=3e-4, seed=args.seed, verbose=0)
    model.learn(total_timesteps=args.steps)
    env.close()
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    result = {
        "ppo_return": evaluate(population, lambda obs: model.predict(obs, deterministic=True)[0], args.episodes, 10_000),
        "zero_return": evaluate(population, lambda obs: zero, args.episodes, 10_000),
        "steps": args.steps,
    }
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
