"""Generic reinforcement learning on TorchRL, shared by co-optimization and the robot learners.

``mlp`` (MLPs described by data, torch only), ``networks`` (actors, critics, the collectors'
sampling policy), ``ppo`` (the one PPO), ``checkpoint`` (resumable checkpoints without pickle),
``logger`` (the one metrics log), ``bench`` (collector throughput), ``torch_env`` (the vector of
scenes as a TorchRL env), ``rows`` (row results computed in blocks placed by scene key), ``resources`` (peak
resident memory), ``jobs`` (typed jobs and the one runner: a process pool or Ray, longest first), ``job_progress``
(progress bars of jobs) and ``ray_session`` (Ray start-up).
Nothing here knows about populations or robot learners.
"""
