"""The loss every trained robot learner starts from, as TorchRL ``LossModule``s: a TensorDict in,
weighted ``loss_*`` terms out (the trainer sums the names in ``loss_keys``, in that order).

- :class:`BehaviourCloningLoss`: L_BC = E ||a^exp_t - a^R_t||^2, a^R_t the policy's deterministic
  action on the on-policy state and a^exp_t the member expert's action there (DAgger labels); with
  per-step weights (``expert_weight``), the weighted mean;
- :class:`PPOBCLoss`: ``loss_ppo`` = lambda_PPO (L_clip + c_V L_V - c_H H) with TorchRL's
  ``ClipPPOLoss``, and ``loss_bc`` = lambda_BC L_BC. It also reports the unweighted parts
  (``objective``, ``critic``, ``entropy``, ``bc``) for the logs. A learner with more terms (PALM's
  L_pred) subclasses it and extends ``loss_keys``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey
from torchrl.objectives import LossModule

from learners.rl.ppo import clip_ppo_loss, ppo_objective

__all__ = ["BehaviourCloningLoss", "PPOBCLoss"]


class BehaviourCloningLoss(LossModule):
    """Squared distance between the policy's deterministic action (tanh of its Gaussian's mean ``loc``,
    which ``actor``, a TensorDict module, writes from its ``in_keys``) and the expert's."""

    @dataclass
    class _AcceptedKeys:
        expert_action: NestedKey = "expert_action"  #: the member expert's action on the visited state (DAgger labels)
        expert_weight: NestedKey = "expert_weight"  #: optional: each label's weight (absent: every label counts 1)

    default_keys = _AcceptedKeys

    def __init__(self, actor: TensorDictModuleBase) -> None:
        super().__init__()
        self.actor = actor

    def _forward_value_estimator_keys(self, **kwargs: Any) -> None:
        pass  # no value estimator

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        loc = self.actor(tensordict.select(*self.actor.in_keys)).get("loc")
        action = torch.tanh(loc)  # the policy's mode-like action (see learners.rl.mlp)
        expert = tensordict.get(self.tensor_keys.expert_action).reshape(action.shape)
        error = (expert - action).pow(2).sum(-1)
        weight = tensordict.get(self.tensor_keys.expert_weight, None)
        if weight is None:
            return TensorDict({"loss_bc": error.mean()}, batch_size=[])
        weight = weight.reshape(error.shape)  # the weighted mean; a mini-batch of weight 0 only gives 0
        return TensorDict({"loss_bc": (weight * error).sum() / weight.sum().clamp_min(1e-8)}, batch_size=[])


class PPOBCLoss(LossModule):
    """lambda_PPO L_PPO + lambda_BC L_BC on a robot model's rollout. The model's feature pass runs once
    (``model.features_op`` on a shallow copy of the mini-batch: the caller's TensorDict is not written);
    PPO's actor and critic and BC read its ``features``. The model's inputs and outputs are under the
    model's names (``in_keys``, ``features``, ``loc``, ``state_value``: its modules were built with them);
    every other entry is read under the loss's ``_AcceptedKeys`` (``set_keys`` renames those, for the PPO
    and BC parts alike). A subclass's own terms read the copy that :meth:`model_outputs` returns."""

    @dataclass
    class _AcceptedKeys:
        action: NestedKey = "action"  #: the robot's sampled action
        action_log_prob: NestedKey = "action_log_prob"  #: its log-probability when sampled
        advantage: NestedKey = "advantage"  #: GAE's advantage
        value_target: NestedKey = "value_target"  #: GAE's value target
        expert_action: NestedKey = "expert_action"  #: the member expert's action (DAgger labels)
        expert_weight: NestedKey = "expert_weight"  #: optional: each label's weight (the trainer's ``partner_bc``)

    default_keys = _AcceptedKeys
    loss_keys: ClassVar[tuple[str, ...]] = ("loss_ppo", "loss_bc")

    def __init__(self, model: Any, config: Any) -> None:
        super().__init__()
        self.features = model.features_op  # first, so the loss's parameters come in the model's order
        self.ppo = clip_ppo_loss(model.policy_head, model.critic, clip_epsilon=config.clip_epsilon, entropy_coeff=config.entropy_coeff,
                                 critic_coeff=config.critic_coeff, critic_loss=config.critic_loss)
        self.bc = BehaviourCloningLoss(model.head)
        self.lambda_ppo, self.lambda_bc = config.lambda_ppo, config.lambda_bc
        self._forward_value_estimator_keys()

    def _forward_value_estimator_keys(self, **kwargs: Any) -> None:
        keys = self.tensor_keys
        # "state_value" is the critic's output key (the model's, as its inputs are), not a loss input
        self.ppo.set_keys(sample_log_prob=keys.action_log_prob, action=keys.action, value="state_value",
                          advantage=keys.advantage, value_target=keys.value_target)
        self.bc.set_keys(expert_action=keys.expert_action, expert_weight=keys.expert_weight)

    def model_outputs(self, tensordict: TensorDictBase) -> TensorDictBase:
        """A shallow copy of ``tensordict`` with the model's feature pass written into it."""
        return self.features(tensordict.copy())

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        return self.ppo_bc_terms(self.model_outputs(tensordict))

    def ppo_bc_terms(self, outputs: TensorDictBase) -> TensorDict:
        """The PPO and BC terms on ``outputs`` (a mini-batch with the feature pass written)."""
        terms = self.ppo(outputs)
        loss_ppo = self.lambda_ppo * ppo_objective(terms)
        loss_bc = self.bc(outputs)["loss_bc"]
        return TensorDict({
            "loss_ppo": loss_ppo, "loss_bc": self.lambda_bc * loss_bc,
            "objective": terms["loss_objective"].detach(), "critic": terms["loss_critic"].detach(),
            "entropy": terms["entropy"].detach() if "entropy" in terms.keys() else torch.tensor(float("nan")),
            "bc": loss_bc.detach(),
        }, batch_size=[])
