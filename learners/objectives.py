"""The loss every trained robot learner starts from, as TorchRL ``LossModule``s: a TensorDict in,
weighted ``loss_*`` terms out (the trainer sums the names in ``loss_keys``, in that order).

- :class:`BehaviourCloningLoss`: L_BC = E ||a^exp_t - a^R_t||^2, a^R_t the policy's deterministic
  action on the on-policy state and a^exp_t the member expert's action there (DAgger labels);
- :class:`PPOBCLoss`: ``loss_ppo`` = lambda_PPO (L_clip + c_V L_V - c_H H) with TorchRL's
  ``ClipPPOLoss``, and ``loss_bc`` = lambda_BC L_BC. It also reports the unweighted parts
  (``objective``, ``critic``, ``entropy``, ``bc``) for the logs. A learner with more terms (PALM's
  L_pred) subclasses it and extends ``loss_keys``.
"""

from __future__ import annotations

from typing import Any, ClassVar

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.objectives import LossModule

from learners.rl.ppo import clip_ppo_loss, ppo_objective

__all__ = ["BehaviourCloningLoss", "PPOBCLoss"]


class BehaviourCloningLoss(LossModule):
    """Squared distance between the policy's deterministic action and the expert's."""

    def __init__(self, action_key: Any = ("robot", "loc"), expert_key: Any = ("robot", "expert_action")) -> None:
        super().__init__()
        self.action_key, self.expert_key = action_key, expert_key

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        # the policy's mode-like action is tanh of its Gaussian's mean (see learners.rl.mlp)
        action = torch.tanh(tensordict.get(self.action_key))
        expert = tensordict.get(self.expert_key).reshape(action.shape)
        return TensorDict({"loss_bc": (expert - action).pow(2).sum(-1).mean()}, batch_size=[])


class PPOBCLoss(LossModule):
    """lambda_PPO L_PPO + lambda_BC L_BC on a robot model's rollout (keys: ``observation``,
    ``history`` where the model reads one, ``action``, ``action_log_prob``, ``advantage``,
    ``value_target``, ``state_value``, ``expert_action``)."""

    loss_keys: ClassVar[tuple[str, ...]] = ("loss_ppo", "loss_bc")

    def __init__(self, model: Any, config: Any) -> None:
        super().__init__()
        self.ppo = clip_ppo_loss(model.actor, model.critic, clip_epsilon=config.clip_epsilon, entropy_coeff=config.entropy_coeff,
                                 critic_coeff=config.critic_coeff, critic_loss=config.critic_loss)
        self.ppo.set_keys(sample_log_prob="action_log_prob", action="action", value="state_value")
        self.bc = BehaviourCloningLoss(action_key="loc", expert_key="expert_action")
        self._model = [model]  # a reference: its parameters are the PPO loss's, registered once there
        self.lambda_ppo, self.lambda_bc = config.lambda_ppo, config.lambda_bc

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        model = self._model[0]
        terms = self.ppo(tensordict)
        loss_ppo = self.lambda_ppo * ppo_objective(terms)
        loc, _ = model.actor_net(*(tensordict.get(key) for key in model.in_keys))
        tensordict.set("loc", loc)
        loss_bc = self.bc(tensordict)["loss_bc"]
        return TensorDict({
            "loss_ppo": loss_ppo, "loss_bc": self.lambda_bc * loss_bc,
            "objective": terms["loss_objective"].detach(), "critic": terms["loss_critic"].detach(),
            "entropy": terms["entropy"].detach() if "entropy" in terms.keys() else torch.tensor(float("nan")),
            "bc": loss_bc.detach(),
        }, batch_size=[])
