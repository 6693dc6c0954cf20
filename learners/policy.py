"""A trained model as a robot policy: :class:`TrainedPolicy` acts deterministically (evaluation,
adaptation, ``play``); :class:`SamplingRobot` samples and keeps each step (the training rollout).

Both keep, per scene, the history window a model reads and, for a model with memory across
episodes, its interaction memory; rows are computed in blocks placed by scene key
(:func:`~learners.rl.rows.by_blocks`), so a chunked rollout gives the same numbers as a whole one.
"""

from __future__ import annotations

import numpy as np

from assistive_marl.extras import missing_extra

try:
    import torch
    from tensordict import TensorDict
except ModuleNotFoundError as err:  # the env library alone was installed
    raise missing_extra(err, "learners (the shared trainer)") from err

from learners.frozen import FrozenHumanVectorEnv
from learners.history import HistoryWindow
from learners.interactions import InteractionMemory
from learners.model import RobotModel
from learners.rl.mlp import sample_tanh_normal
from learners.rl.rows import by_blocks
from learners.rollout import Step

__all__ = ["SamplingRobot", "TrainedPolicy"]


class TrainedPolicy:
    """A trained model as a :class:`~learners.api.RobotPolicy`: deterministic actions (tanh of the
    Gaussian's mean) from the observations and its own history window, and, for a model with
    memory across episodes, its :class:`~learners.interactions.InteractionMemory` (``start_episode``
    keeps it while the human stays, ``reset`` forgets it)."""

    def __init__(self, model: RobotModel) -> None:
        self.model = model
        self.env: FrozenHumanVectorEnv | None = None  #: the scenes it plays (their keys place its rows)
        self.window: HistoryWindow | None = None
        self.memory: InteractionMemory | None = None
        self.inputs: tuple[torch.Tensor, ...] = ()  #: the model's inputs at the last ``act``, in ``in_keys`` order
        self.num_envs = 0
        #: history steps kept (``"history"`` in the model's in_keys), past interactions remembered (``"memory"``)
        self.window_steps = model.net_config.window if "history" in model.in_keys else 0
        self.memory_interactions = model.net_config.memory_interactions if "memory" in model.in_keys else 0
        #: consecutive episodes with one human the policy is meant for (evaluation plays that many)
        self.interactions = int(getattr(model.net_config, "interactions", 1)) if self.memory_interactions else 1

    def attach(self, env: FrozenHumanVectorEnv) -> None:
        """The scenes it is about to play: the policy computes each scene's row at the scene's key."""
        self.env = env

    def keys(self, rows: int) -> np.ndarray:
        """The scene keys of ``rows`` rows: the attached env's, else 0..rows-1."""
        keys = getattr(self.env, "keys", None)
        return keys if keys is not None and len(keys) == rows else np.arange(rows)

    def reset(self, num_envs: int) -> None:
        c = self.model.net_config
        self.num_envs = num_envs
        self.window = (HistoryWindow(num_envs, self.window_steps, c.obs_dim, c.human_act_dim, c.robot_act_dim)
                       if self.window_steps else None)
        self.memory = (InteractionMemory(num_envs, self.memory_interactions, c.memory_steps, c.obs_dim, c.human_act_dim, c.robot_act_dim)
                       if self.memory_interactions else None)

    def start_episode(self, new_human: np.ndarray) -> None:
        """A new episode in every scene; the memory of past episodes stays where the human did not change."""
        new_human = np.asarray(new_human, bool)
        if self.memory is None or new_human.shape[0] != self.num_envs:
            self.reset(new_human.shape[0])
            return
        self.memory.start_episode(new_human)
        if self.window is not None:
            self.window.reset()

    def _inputs(self, observation: np.ndarray) -> tuple[torch.Tensor, ...]:
        if observation.shape[0] != self.num_envs:
            self.reset(observation.shape[0])
        obs = torch.as_tensor(observation, dtype=torch.float32)
        inputs: list[torch.Tensor] = []
        if self.window is not None:
            inputs.append(self.window.push(obs))
        if self.memory is not None:
            self.memory.push(obs)
            inputs.append(self.memory.tensor())
        self.inputs = (*inputs, obs)
        return self.inputs

    @torch.no_grad()
    def act(self, observation: np.ndarray) -> np.ndarray:
        inputs = self._inputs(observation)
        return by_blocks(lambda *x: torch.tanh(self.model.actor_net(*x)[0]), inputs, self.keys(observation.shape[0])).numpy()

    def observe(self, human_action: np.ndarray, robot_action: np.ndarray) -> None:
        human, robot = torch.as_tensor(human_action, dtype=torch.float32), torch.as_tensor(robot_action, dtype=torch.float32)
        if self.window is not None:
            self.window.record(human, robot)
        if self.memory is not None:
            self.memory.record(human, robot)

    def observe_reward(self, reward: np.ndarray) -> None:
        """The step's reward (what a memory of interactions keeps beside the actions)."""
        if self.memory is not None:
            self.memory.record_reward(torch.as_tensor(reward, dtype=torch.float32))

    @torch.no_grad()
    def latent(self) -> np.ndarray | None:
        if not self.inputs or type(self.model).latent is RobotModel.latent:
            return None
        return by_blocks(self.model.latent, self.inputs, self.keys(self.inputs[0].shape[0])).numpy()


class SamplingRobot(TrainedPolicy):
    """The training rollout's robot: samples from the actor and keeps each step's TensorDict. A model
    that trains on privileged inputs (in its ``in_keys`` beyond history, memory and observation) gets
    them from the env here, through its ``training_inputs(env)`` method.
    Its noise is keyed by scene (``policy-noise`` of :mod:`assistive_marl.randomness`): each scene draws
    its episode's standard normals from its own stream, so a chunked rollout samples the same actions."""

    def reset(self, num_envs: int) -> None:
        super().reset(num_envs)
        self.steps: list[TensorDict] = []
        self._draw_noise(num_envs)

    def start_episode(self, new_human: np.ndarray) -> None:
        super().start_episode(new_human)
        self.steps = []
        self._draw_noise(len(new_human))

    def _draw_noise(self, num_envs: int) -> None:
        """[B, T, act] standard normals for the episode, one stream per scene (none unattached); the
        episode's training inputs are made anew at its first step."""
        self.noise, self._episode_inputs = None, None
        if self.env is not None and self.env.num_envs == num_envs:
            shape = (self.env.max_steps, self.model.net_config.robot_act_dim)
            self.noise = torch.as_tensor(np.stack([rng.standard_normal(shape) for rng in self.env.episode_generators("policy-noise")]),
                                         dtype=torch.float32)

    def _inputs(self, observation: np.ndarray) -> tuple[torch.Tensor, ...]:
        inputs = super()._inputs(observation)
        if len(self.model.in_keys) > len(inputs):  # the rest are training-time inputs, fixed for an episode
            if self._episode_inputs is None:  # once an episode, not every step (the env's member and task hold)
                training_inputs = getattr(self.model, "training_inputs", None)
                if training_inputs is None:
                    raise TypeError(f"{type(self.model).__name__} reads {list(self.model.in_keys)} but defines no training_inputs "
                                    "(a model's inputs beyond history, memory and observation come from the training env)")
                self._episode_inputs = tuple(training_inputs(self.env))
            inputs = inputs + self._episode_inputs
            self.inputs = inputs
        return inputs

    @torch.no_grad()
    def act(self, observation: np.ndarray) -> np.ndarray:
        inputs = self._inputs(observation)
        rows = observation.shape[0]
        if self.noise is not None:
            noise = self.noise[:, len(self.steps)]
        else:  # not attached to a FrozenHumanVectorEnv: torch's global RNG
            noise = torch.randn(rows, self.model.net_config.robot_act_dim)

        def sample(*block: torch.Tensor) -> tuple[torch.Tensor, ...]:
            *x, eps = block
            features = self.model.actor_net.features(*x)  # one feature pass for the actor and the critic
            loc, scale = self.model.actor_net.head(features)
            value = self.model.critic.module(features)
            return (loc, scale, *sample_tanh_normal(loc, scale, noise=eps), value)

        loc, scale, action, log_prob, value = by_blocks(sample, (*inputs, noise), self.keys(rows))
        td = TensorDict({**dict(zip(self.model.in_keys, inputs)), "loc": loc, "scale": scale, "action": action,
                         "action_log_prob": log_prob, "state_value": value}, batch_size=[rows])
        self.steps.append(td)
        return action.numpy()

    def record(self, step: Step) -> None:
        expert = step.info.get("expert_action")  # absent where the env was built without expert labels
        self.steps[-1].update({
            "expert_action": torch.zeros_like(self.steps[-1]["action"]) if expert is None else torch.as_tensor(expert, dtype=torch.float32),
            "human_action": torch.as_tensor(step.next_info["human_action"], dtype=torch.float32),
            "reward": torch.as_tensor(step.reward, dtype=torch.float32).unsqueeze(-1),
            "done": torch.as_tensor(step.truncated).unsqueeze(-1),
            "next_observation": torch.as_tensor(step.next_observation, dtype=torch.float32),
        })
        weight = step.info.get("expert_weight")  # only where the trainer weighs the labels (partner_bc)
        if weight is not None:
            self.steps[-1]["expert_weight"] = torch.as_tensor(weight, dtype=torch.float32)
