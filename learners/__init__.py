"""Robot learning against frozen population humans, on TorchRL (see docs/architecture.md).

- ``learners.rl``: generic RL (the one PPO, MLP actors and critics, checkpoints, the metrics log, the
  collector bench); knows nothing of populations or robot learners;
- ``learners.api``: the :class:`~learners.api.Learner` / :class:`~learners.api.RobotPolicy`
  interfaces, the :class:`~learners.api.HumanPopulation` protocol and the registry;
- ``learners.frozen`` / ``learners.frozen_torch``: robot-only views of an env whose human is a frozen
  member (numpy, Gymnasium, TorchRL); ``learners.rollout``: the robot learners' rollout loop (training,
  evaluation, adaptation, RMA's phase 2; co-optimization runs TorchRL's collector);
- ``learners.model``: a learner's networks (``RobotModel``, ``FeatureActor``); ``learners.policy``: a
  trained model as a robot policy, and the training rollout's sampling robot; ``learners.trainer``: the
  one training loop, run by every trained learner (with hooks: the bench times it through them);
  ``learners.objectives``: PPO + behaviour cloning as a loss module; ``learners.history``: the history window;
- ``learners.evaluation`` / ``learners.references``: normalized reward, the evaluation protocol, the
  zero / scripted / expert reference robots;
- ``learners.rl.knobs``: a config field's valid range, declared with it and checked when a config is made;
  ``learners.budgets``: training budgets named once (the paper's);
- one folder per learner (networks, loss module, config): ``palm`` (with its ablations and its
  test-time adaptation), ``rnn``, ``mlp``, ``vrnn``, ``rma``, ``lili``, ``rili``, ``oracle``, and issue 40's
  candidates for new people: ``belief``, ``bayes``, ``gate`` (the gates, their members and threshold),
  ``conv_gate``, ``known_people``, ``reward_reader``, ``reward_gate``.

Import direction: ``assistive_marl`` <- ``learners`` <- ``populations`` <- ``experiments``.
"""
