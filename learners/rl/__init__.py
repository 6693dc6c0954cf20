"""Generic reinforcement learning on TorchRL, shared by co-optimization and the robot learners.

``mlp`` (MLPs described by data, torch only), ``networks`` (actors, critics, the collectors'
sampling policy), ``ppo`` (the one PPO), ``checkpoint`` (resumable checkpoints without pickle),
``logger`` (the one metrics log) and ``bench`` (collector throughput). Nothing here knows about
populations or robot learners.
"""
