"""Robot learning on the assistive envs, on TorchRL: the batched TorchRL env, PPO, networks, checkpoints.

Built so far: ``learners.envs`` (B scenes as one TorchRL env with PettingZooWrapper's specs),
``learners.ppo`` (PPO for one agent group), ``learners.networks`` / ``learners.mlp`` (actors,
critics, plain MLPs by config), ``learners.checkpoint`` (resumable checkpoints without pickle),
``learners.rollout`` (evaluation of numpy policies). PALM and its baselines follow (issue 4).
Import direction: ``assistive_marl`` <- ``learners`` <- ``populations``.
"""
