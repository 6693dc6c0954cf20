"""Robot learning on the assistive envs, on TorchRL.

``learners.envs`` (B scenes as one TorchRL env with PettingZooWrapper's specs; the frozen-human
robot view), ``learners.ppo`` (PPO for one agent group), ``learners.networks`` / ``learners.mlp``
(actors, critics, plain MLPs by config), ``learners.checkpoint`` (resumable checkpoints without
pickle), ``learners.rollout`` and ``learners.evaluation`` (returns, normalized reward),
``learners.frozen`` (robot-only views against frozen population humans, Gymnasium included),
``learners.base`` (the Learner interface and registry), ``learners.palm`` / ``learners.robot_nets``
/ ``learners.robot_learning`` / ``learners.builtin`` (PALM, RNN, MLP, oracle, test-time adaptation).
Import direction: ``assistive_marl`` <- ``learners`` <- ``populations``.
"""
