"""RLlib's PPO on an assistive-marl env: both agents, each with a policy of its own.

The env is RLlib's PettingZoo wrapper around the ParallelEnv
(``ray.rllib.env.wrappers.pettingzoo_env.ParallelPettingZooEnv(assistive_marl.make(...))``), and
everything else is RLlib's (its new API stack): PPO with two RL modules, ``human`` and ``robot``,
``policy_mapping_fn`` sending ``human_0`` to one and ``robot_0`` to the other, both learning from
the shared reward, as Assistive Gym's own co-optimization trains its pairs with RLlib. The script
prints each module's mean episode return per training iteration and returns the shared return's.

RLlib pins its own Gymnasium (ray 2.61: gymnasium 1.2.2), which this project's ``gymnasium>=1.0``
admits, so it goes in an environment of its own (the ``rllib`` extra), not beside the ``train``
extra's newer Gymnasium; docs/trainers.md has the measured run.

    python3 -m venv .venv-rllib && .venv-rllib/bin/pip install -e ".[rllib]"
    .venv-rllib/bin/python examples/rllib_ppo.py --iterations 10
"""

from __future__ import annotations

import argparse
import json

AGENT_MODULES = {"human_0": "human", "robot_0": "robot"}


def main(argv: list[str] | None = None) -> list[float]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", default="AssistiveReacher-v1", help="assistive-marl env id")
    parser.add_argument("--iterations", type=int, default=10, help="PPO training iterations")
    parser.add_argument("--batch", type=int, default=2000, help="env steps per iteration (20 reacher episodes)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    import ray
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
    from ray.tune.registry import register_env

    import assistive_marl

    env_name = f"assistive_marl/{args.env}"
    register_env(env_name, lambda config: ParallelPettingZooEnv(assistive_marl.make(args.env)))
    config = (
        PPOConfig()
        .environment(env_name)
        .env_runners(num_env_runners=0, rollout_fragment_length="auto")  # sampling in this process: 2 cores are enough
        .multi_agent(policies=set(AGENT_MODULES.values()),
                     policy_mapping_fn=lambda agent_id, episode, **kwargs: AGENT_MODULES[agent_id])
        .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={name: RLModuleSpec() for name in AGENT_MODULES.values()}),
                   model_config=DefaultModelConfig(fcnet_hiddens=[64, 64]))
        .training(train_batch_size_per_learner=args.batch, minibatch_size=250, num_epochs=6, lr=3e-4, gamma=0.99)
        .debugging(seed=args.seed)
    )
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, ignore_reinit_error=True)
    try:
        algo = config.build_algo()
        returns = []
        for iteration in range(args.iterations):
            result = algo.train()
            # both agents get the shared reward: each module's mean episode return is the pair's return
            per_module = result["env_runners"]["module_episode_returns_mean"]
            returns.append(float(per_module["robot"]))
            print(json.dumps({"iteration": iteration, **{m: round(float(r), 2) for m, r in per_module.items()}}), flush=True)
        algo.stop()
    finally:
        ray.shutdown()
    return returns


if __name__ == "__main__":
    main()
