"""The robot's side of :class:`~learners.frozen.FrozenHumanVectorEnv` as a TorchRL env, batch [B].

The keys and specs are those of the robot group of :class:`~learners.rl.torch_env.AssistiveTorchEnv`,
so a TorchRL robot learner (a collector, a loss) runs on it as on the two-agent env.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from tensordict import TensorDictBase
from torchrl.envs import EnvBase

from assistive_marl.core import ROBOT
from learners.rl.torch_env import group_output, group_specs
from learners.frozen import FrozenHumanVectorEnv

__all__ = ["FrozenHumanTorchEnv"]


class FrozenHumanTorchEnv(EnvBase):
    """The robot's side of :class:`~learners.frozen.FrozenHumanVectorEnv` as a TorchRL env, batch [B].

    The human group is driven inside the env by frozen population members (one drawn per episode,
    per scene), so only the ``robot`` group shows, with the keys and shapes it has in
    :class:`AssistiveTorchEnv`. ``(robot, info)`` adds the privileged extras of the frozen-human
    view: ``expert_action`` (the member expert's action, for DAgger), ``human_action`` and ``member``.
    """

    batch_locked = True

    def __init__(self, population: Any, split: str = "train", num_envs: int = 1, *, seed: int | None = None,
                 device: str | torch.device | None = None) -> None:
        self.frozen = FrozenHumanVectorEnv(population, split, num_envs, seed=seed)
        super().__init__(batch_size=torch.Size([num_envs]), device=device)
        self.num_envs = num_envs
        self._seed = seed
        obs, info = self.frozen.reset(seed=seed)
        info = {**info, "human_action": np.zeros((num_envs, self.frozen.human_action_dim))}
        self._info_shapes = {k: tuple(np.shape(v)[1:]) for k, v in info.items()}
        box = self.frozen.vector.single_observation_spaces[ROBOT]
        robot_box = spaces.Box(box.low[: self.frozen.robot_obs_dim], box.high[: self.frozen.robot_obs_dim], dtype=np.float32)
        specs = group_specs(self.batch_size, {"robot": (robot_box, self.frozen.robot_action_dim)}, self._info_shapes, self.device)
        self.observation_spec, self.action_spec, self.reward_spec, self.done_spec = specs

    def _set_seed(self, seed: int | None) -> None:
        self._seed = seed

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(self.num_envs).cpu().numpy()
        seed, self._seed = self._seed, None
        obs, info = self.frozen.reset(seed=seed, mask=mask)
        info = {**info, "human_action": np.zeros((self.num_envs, self.frozen.human_action_dim))}
        return group_output(self.batch_size, {"robot": obs}, None, np.zeros(self.num_envs, bool), info, self._info_shapes, self.device)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get(("robot", "action")).reshape(self.num_envs, -1).detach().cpu().numpy()
        obs, rewards, _, truncations, info = self.frozen.step(action)
        return group_output(self.batch_size, {"robot": obs}, rewards, truncations, info, self._info_shapes, self.device)

    def close(self, *, raise_if_closed: bool = True) -> None:
        self.frozen.close()
        super().close(raise_if_closed=raise_if_closed)
