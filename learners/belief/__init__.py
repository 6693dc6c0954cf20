"""The ``belief`` learner: task inference as an explicit belief (Humplik et al. 2019, "Meta
reinforcement learning as task inference"; the belief half of VariBAD, Zintgraf et al. 2020), issue
40's candidate 2 (docs/new-people.md).

PALM's encoder (a GRU over the robot's history window, then two linear heads) gives a diagonal Gaussian
belief over the task, N(m_t, s_t^2) with m_t, log s_t of the task vector's size: the privileged task
the envs report (the itch's position, the reacher's goal, the bathing target), which the training env
hands the learner per scene (``FrozenHumanVectorEnv.privileged``) and a deployed robot never sees.
The policy and the critic act on concat(o_t, m_t, log s_t): the belief's mean and its spread.

Trained in one phase by the shared trainer: lambda_PPO L_PPO + lambda_BC L_BC on the policy and
lambda_belief L_belief on the encoder, where L_belief is the Gaussian negative log-likelihood of the
true task under the belief (:class:`TaskBeliefLoss`; ``torch.nn.functional.gaussian_nll_loss``, summed
over the task's dimensions). The belief is detached where the policy reads it (``belief_policy_gradients``
False, the default): the encoder is what the likelihood makes it, an estimate of the task, not one more
layer of the policy. ``latent()`` is the belief's mean, which ``play`` shows live.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
import torch.nn.functional as F
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from tensordict.utils import NestedKey
from torch import nn
from torchrl.objectives import LossModule

from learners.api import register_learner
from learners.model import FEATURES, FeatureActor, RobotModel, with_dims
from learners.objectives import PPOBCLoss
from learners.palm.modules import HistoryEncoder, PALMNetConfig
from learners.rl.knobs import knob
from learners.trainer import TrainedLearner, TrainerConfig

__all__ = ["BeliefArch", "BeliefConfig", "BeliefFeatures", "BeliefLearner", "BeliefLoss", "BeliefModel", "BeliefNetConfig",
           "TaskBeliefLoss"]


@dataclass
class BeliefArch:
    window: int = knob(4, low=1)  #: history steps the belief's GRU reads (PALM's window)
    encoder_hidden: int = knob(64, low=1)  #: GRU hidden size (PALM's)
    policy_hidden: int = knob(100, low=1)  #: policy and critic hidden size (PALM's)
    belief_policy_gradients: bool = False  #: whether the policy's loss trains the belief's encoder too (False: L_belief alone)


@dataclass
class BeliefConfig(BeliefArch, TrainerConfig):
    lambda_belief: float = knob(1.0, low=0)  #: weight of L_belief, the task's negative log-likelihood under the belief


BeliefNetConfig = with_dims(BeliefArch)


class BeliefFeatures(nn.Module):
    """(window, o_t[, task]) -> concat(o_t, belief mean, belief log std). The true task is a training
    input of the loss alone: the features never read it. ``belief_keys`` name what :meth:`belief`
    returns (a subclass may return more than the mean and the log std), ``belief_dim`` their total size."""

    belief_keys: tuple[str, ...] = ("belief_mean", "belief_log_std")

    def __init__(self, encoder: nn.Module, policy_gradients: bool, task_dim: int) -> None:
        super().__init__()
        self.encoder, self.policy_gradients, self.belief_dim = encoder, policy_gradients, 2 * task_dim

    def forward(self, history: torch.Tensor, observation: torch.Tensor, *training_inputs: torch.Tensor) -> torch.Tensor:
        return self.from_belief(observation, *self.belief(history))

    def belief(self, history: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """Window [N, w, entry] -> (mean, log std) of the belief, each [N, task] (never sampled)."""
        mean, log_std, _ = self.encoder(history, sample=False)
        return mean, log_std

    def from_belief(self, observation: torch.Tensor, *belief: torch.Tensor) -> torch.Tensor:
        belief_features = torch.cat(belief, dim=-1)
        return torch.cat((observation, belief_features if self.policy_gradients else belief_features.detach()), dim=-1)


class BeliefModel(RobotModel):
    """The belief encoder, the policy pi(o_t, m_t, log s_t) and a critic on the same features."""

    arch_class = BeliefArch
    in_keys = ("history", "observation", "task")  # task: the training rollout's privileged target (training_inputs)
    latent_name = "task belief"
    latent_is_task = True

    def __init__(self, config: Any) -> None:
        super().__init__(config)
        if config.task_dim <= 0:
            raise ValueError(f"{type(self).__name__}: the env reports no task vector (task_dim {config.task_dim}); a belief over "
                             "the task needs one")
        self.features = features = self._belief_features(config)
        actor = FeatureActor(features, config.obs_dim + features.belief_dim, config.policy_hidden, config.robot_act_dim)
        # one pass over the window per mini-batch: the belief is written for the loss, then the features read it
        keys = list(features.belief_keys)
        feature_pass = TensorDictSequential(
            TensorDictModule(features, in_keys=["history"], out_keys=keys, method="belief"),
            TensorDictModule(features, in_keys=["observation", *keys], out_keys=[FEATURES], method="from_belief"),
        )
        self._finish(actor, config.policy_hidden, features_op=feature_pass)

    def _belief_features(self, config: Any) -> BeliefFeatures:
        """The feature module; a subclass with another source of the belief overrides it."""
        # PALM's encoder (a GRU, then a Gaussian's mean and clamped log std), sized to the task vector
        self.encoder = HistoryEncoder(PALMNetConfig(config.obs_dim, config.human_act_dim, config.robot_act_dim, window=config.window,
                                                    latent_dim=config.task_dim, encoder_hidden=config.encoder_hidden))
        return BeliefFeatures(self.encoder, config.belief_policy_gradients, config.task_dim)

    def latent(self, history: torch.Tensor, observation: torch.Tensor, task: torch.Tensor | None = None) -> torch.Tensor:
        """The belief's mean: the task the robot thinks it is serving."""
        return self.features.belief(history)[0]

    def belief(self, history: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(mean, std) of the belief over the task from a window."""
        mean, log_std = self.features.belief(history)[:2]
        return mean, log_std.exp()

    def training_inputs(self, env: Any) -> tuple[torch.Tensor, ...]:
        """Each training scene's true task vector (the loss's target), from the env's privileged infos."""
        return (torch.as_tensor(env.privileged()["task"], dtype=torch.float32),)


class TaskBeliefLoss(LossModule):
    """L_belief: the negative log-likelihood of the true task under the belief, summed over the task's
    dimensions, averaged over the batch (``loss_belief``); ``belief_error``, the mean's squared error
    (detached), for the logs."""

    @dataclass
    class _AcceptedKeys:
        belief_mean: NestedKey = "belief_mean"  #: the belief's mean over the task
        belief_log_std: NestedKey = "belief_log_std"  #: its log standard deviation
        task: NestedKey = "task"  #: the true task vector (the target)

    default_keys = _AcceptedKeys

    def _forward_value_estimator_keys(self, **kwargs: Any) -> None:
        pass  # no value estimator

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        keys = self.tensor_keys
        mean, log_std = tensordict.get(keys.belief_mean), tensordict.get(keys.belief_log_std)
        task = tensordict.get(keys.task).reshape(mean.shape)
        nll = F.gaussian_nll_loss(mean, task, (2 * log_std).exp(), full=True, eps=0.0, reduction="none").sum(-1).mean()
        return TensorDict({"loss_belief": nll, "belief_error": (mean - task).pow(2).sum(-1).mean().detach()}, batch_size=[])


class BeliefLoss(PPOBCLoss):
    """PPO + BC on the policy and lambda_belief L_belief on the encoder (``loss_belief``); ``belief_nll``
    and ``belief_error`` are its unweighted parts."""

    loss_keys = ("loss_ppo", "loss_bc", "loss_belief")

    def __init__(self, model: BeliefModel, config: BeliefConfig) -> None:
        super().__init__(model, config)
        self.belief = TaskBeliefLoss()  # reads the model's entries under the model's names
        self.lambda_belief = config.lambda_belief

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        outputs = self.model_outputs(tensordict)
        out = self.ppo_bc_terms(outputs)
        belief = self.belief(outputs)
        out.set("loss_belief", self.lambda_belief * belief["loss_belief"])
        out.set("belief_nll", belief["loss_belief"].detach())
        out.set("belief_error", belief["belief_error"])
        return out


@register_learner
class BeliefLearner(TrainedLearner):
    name = "belief"
    config_class = BeliefConfig
    model_class = BeliefModel
    loss_class = BeliefLoss

