"""TorchRL view of :class:`assistive_marl.vector.VectorEnv`: B scenes as one env with batch size [B].

It lives in the learning layer because it needs torch and torchrl (the ``train`` extra), which the env
library never imports; it is generic (no population, no learner) and serves co-optimization and the
robot learners' TorchRL view alike.

Keys, specs and shapes are exactly those ``torchrl.envs.PettingZooWrapper`` gives a single env of
the same id, with a leading batch dimension (tested): groups ``human`` and ``robot``, each with a
singleton agent dimension, ``(group, "observation")`` [B, 1, obs], ``(group, "action")`` [B, 1, act]
in [-1, 1], ``(group, "reward")`` [B, 1, 1], ``(group, "done" | "terminated" | "truncated")``
[B, 1, 1], ``(group, "info", key)`` [B, 1, ...] (float32), and root ``done`` / ``terminated`` /
``truncated`` [B, 1]. So a learner written against ``PettingZooWrapper`` runs on this env unchanged,
one policy call per B env steps.

Episodes end by truncation; the collector resets the ended scenes through ``"_reset"``. Each reset
scene's condition comes from ``condition_sampler(rng)`` when one is given (a run's list of
conditions, for example), else from the env's default distribution.
"""

from __future__ import annotations

import copy

from typing import Any, Callable

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from assistive_marl.core import HUMAN, ROBOT
from assistive_marl.vector import VectorEnv

__all__ = ["AssistiveTorchEnv", "GROUPS", "group_specs", "group_output"]

GROUPS = {"human": HUMAN, "robot": ROBOT}
ConditionSampler = Callable[[np.random.Generator], dict[str, Any]]


def group_specs(
    batch: torch.Size, groups: dict[str, tuple[Any, int]], info_shapes: dict[str, tuple[int, ...]], device: Any
) -> tuple[Composite, Composite, Composite, Composite]:
    """Observation, action, reward and done specs, PettingZooWrapper-style, for ``groups``
    {name: (observation Box, action size)}, each group with a singleton agent dimension."""
    b = tuple(batch)
    # Leaves live on a device; the containers carry none, as in PettingZooWrapper's specs.
    leaf = device if device is not None else torch.device("cpu")
    obs, act, rew, done = {}, {}, {}, {}
    for group, (space, n_act) in groups.items():
        n_obs = space.shape[0]
        info = Composite(
            {k: Unbounded(shape=(*b, 1, *shape), dtype=torch.float32, device=leaf) for k, shape in info_shapes.items()},
            shape=(*b, 1),
        )
        obs[group] = Composite(
            observation=Bounded(
                low=torch.as_tensor(space.low).expand(*b, 1, n_obs).clone(),
                high=torch.as_tensor(space.high).expand(*b, 1, n_obs).clone(),
                shape=(*b, 1, n_obs), dtype=torch.float32, device=leaf,
            ),
            info=info,
            shape=(*b, 1),
        )
        act[group] = Composite(
            action=Bounded(low=-1.0, high=1.0, shape=(*b, 1, n_act), dtype=torch.float32, device=leaf), shape=(*b, 1)
        )
        rew[group] = Composite(reward=Unbounded(shape=(*b, 1, 1), dtype=torch.float32, device=leaf), shape=(*b, 1))
        done[group] = Composite(
            {k: Categorical(2, shape=(*b, 1, 1), dtype=torch.bool, device=leaf) for k in ("done", "terminated", "truncated")},
            shape=(*b, 1),
        )
    for k in ("done", "terminated", "truncated"):
        done[k] = Categorical(2, shape=(*b, 1), dtype=torch.bool, device=leaf)
    return Composite(obs, shape=b), Composite(act, shape=b), Composite(rew, shape=b), Composite(done, shape=b)


def group_output(
    batch: torch.Size, group_obs: dict[str, np.ndarray], rewards: np.ndarray | None, truncations: np.ndarray,
    info: dict[str, np.ndarray], info_shapes: dict[str, tuple[int, ...]], device: Any,
) -> TensorDictBase:
    """The TensorDict a step (or, without rewards, a reset) returns, for the specs of :func:`group_specs`."""
    b = batch[0]
    truncated = torch.from_numpy(np.asarray(truncations, dtype=bool)).reshape(b, 1)
    terminated = torch.zeros_like(truncated)
    info_values = {k: torch.as_tensor(info[k], dtype=torch.float32).reshape(b, 1, *shape) for k, shape in info_shapes.items()}
    out: dict[str, Any] = {"done": truncated, "terminated": terminated, "truncated": truncated}
    for group, observation in group_obs.items():
        entry: dict[str, Any] = {
            "observation": torch.as_tensor(observation, dtype=torch.float32).reshape(b, 1, -1),
            "done": truncated.reshape(b, 1, 1),
            "terminated": terminated.reshape(b, 1, 1),
            "truncated": truncated.reshape(b, 1, 1),
            "info": TensorDict._new_unsafe(info_values, batch_size=(b, 1)),
        }
        if rewards is not None:
            entry["reward"] = torch.as_tensor(rewards, dtype=torch.float32).reshape(b, 1, 1)
        out[group] = TensorDict._new_unsafe(entry, batch_size=(b, 1))
    # _new_unsafe skips TensorDict's per-key validation (~1 ms a step here); shapes are built right above.
    return TensorDict._new_unsafe(out, batch_size=batch, device=device)


class AssistiveTorchEnv(EnvBase):
    """``num_envs`` scenes of ``env_id`` with batch size [num_envs]; ``env_kwargs`` go to each scene."""

    batch_locked = True

    def __init__(
        self,
        env_id: str,
        num_envs: int = 1,
        *,
        seed: int | None = None,
        condition_sampler: ConditionSampler | None = None,
        device: str | torch.device | None = None,
        **env_kwargs: Any,
    ) -> None:
        self.vector = VectorEnv(env_id, num_envs, autoreset=False, **env_kwargs)
        super().__init__(batch_size=torch.Size([num_envs]), device=device)
        self.env_id = env_id
        self.num_envs = num_envs
        self.condition_sampler = condition_sampler
        self._seed = seed
        self._rng = np.random.default_rng(seed)
        self._before_reset: dict[str, Any] | None = None  # the random state the last reset started from
        # One reset to learn the info keys and shapes (TorchRL's wrapper also builds them from reset).
        _, info = self.vector.reset(seed=seed)
        self._info_shapes = {k: tuple(np.shape(v)[1:]) for k, v in info.items()}
        self._make_specs()

    # ------------------------------------------------------------------ specs
    def _make_specs(self) -> None:
        groups = {
            group: (self.vector.single_observation_spaces[agent], self.vector.single_action_spaces[agent].shape[0])
            for group, agent in GROUPS.items()
        }
        specs = group_specs(self.batch_size, groups, self._info_shapes, self.device)
        self.observation_spec, self.action_spec, self.reward_spec, self.done_spec = specs

    # ------------------------------------------------------------------ EnvBase
    def _set_seed(self, seed: int | None) -> None:
        self._seed = seed
        self._rng = np.random.default_rng(seed)

    def _random_state(self) -> dict[str, Any]:
        return {"sampler": self._rng.bit_generator.state, "seed": self._seed,
                "scenes": [scene._np_random.bit_generator.state for scene in self.vector.envs]}

    def random_state_before_last_reset(self) -> dict[str, Any] | None:
        """What the condition sampler, the pending seed and every scene's RNG were just before the
        latest reset: restored with :meth:`restore_random_state` into a new env, its next reset draws
        what that reset drew (a resumed run's first batch, whose reset the old run had done before
        it checkpointed)."""
        return copy.deepcopy(self._before_reset)

    def restore_random_state(self, state: dict[str, Any]) -> None:
        if len(state["scenes"]) != self.num_envs:
            raise ValueError(f"random state: expected {self.num_envs} scenes, got {len(state['scenes'])}")
        self._rng.bit_generator.state = state["sampler"]
        self._seed = state["seed"]
        for scene, scene_state in zip(self.vector.envs, state["scenes"]):
            scene._np_random.bit_generator.state = scene_state

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        self._before_reset = self._random_state()
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(self.num_envs).cpu().numpy()
        which = np.ones(self.num_envs, bool) if mask is None else mask
        options = None
        if self.condition_sampler is not None:
            options = {"conditions": [self.condition_sampler(self._rng) if w else None for w in which]}
        seed, self._seed = self._seed, None  # a seed applies to the next reset only
        obs, info = self.vector.reset(seed=seed, options=options, mask=mask)
        false = np.zeros(self.num_envs, dtype=bool)
        return self._output(obs, None, false, info)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        actions = {
            agent: tensordict.get((group, "action")).reshape(self.num_envs, -1).detach().cpu().numpy()
            for group, agent in GROUPS.items()
        }
        obs, rewards, _, truncations, info = self.vector.step(actions)
        return self._output(obs, rewards, truncations, info)

    def _output(
        self, obs: dict[str, np.ndarray], rewards: np.ndarray | None, truncations: np.ndarray, info: dict[str, np.ndarray]
    ) -> TensorDictBase:
        group_obs = {group: obs[agent] for group, agent in GROUPS.items()}
        return group_output(self.batch_size, group_obs, rewards, truncations, info, self._info_shapes, self.device)

    def close(self, *, raise_if_closed: bool = True) -> None:
        self.vector.close()
        super().close(raise_if_closed=raise_if_closed)
