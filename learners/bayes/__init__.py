"""The ``bayes`` learner: Bayesian inference of the task under a model of the humans, then a policy
that acts on the posterior (shared autonomy's recipe, Javdani et al. 2015/2018), issue 40's candidate 3
(docs/new-people.md).

The human model is fitted to the train population: the person's action given what the robot observes
and the task, a^H ~ N(f(o) + G(o) tau, diag sigma^2), where f and G (a [human action x task] matrix)
come from one MLP of the robot's observation o and sigma is learned per action dimension. Linear in the
task tau, the model makes the posterior over the task exact and Gaussian (Bayesian linear regression):
from the window's past steps j, with a Gaussian prior N(m_0, S_0) over the task,

    precision = S_0^-1 + sum_j G_j^T D G_j,   mean = precision^-1 (S_0^-1 m_0 + sum_j G_j^T D (a^H_j - f_j)),

D = diag(1 / sigma^2) (:func:`gaussian_task_posterior`). The prior is the train scenes' task
distribution fitted as a diagonal Gaussian, its spread widened by ``prior_scale`` so that a held-out
task range is not ruled out before the person has acted. The window's padding (before an episode's
first steps) and its current entry (whose actions are not known yet) add nothing.

The policy and the critic act on concat(o_t, posterior mean, posterior log std): the task-conditioned
policy of the recipe, trained on the posterior it will be deployed with (not on the true task), so it
learns what to do while the person is still ambiguous. Trained in one phase by the shared trainer:
lambda_PPO L_PPO + lambda_BC L_BC on the policy, and lambda_human (the human model's negative
log-likelihood of the person's action at the true task + the prior's of the true task) on the model
(:class:`HumanModelLoss`), the task being the privileged one the training env hands the learner per
scene. The policy's loss never reaches the human model: the posterior is a function of the model, not
one more layer of the policy. ``latent()`` is the posterior's mean, which ``play`` shows live.

It differs from ``belief`` (candidate 2) in where the belief comes from: ``belief`` regresses the task
on the history (a discriminative encoder), ``bayes`` fits how people act at each task and inverts it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
import torch.nn.functional as F
from tensordict import TensorDict, TensorDictBase
from tensordict.utils import NestedKey
from torch import nn
from torchrl.objectives import LossModule

from learners.api import register_learner
from learners.belief import BeliefFeatures, BeliefModel, TaskBeliefLoss
from learners.model import with_dims
from learners.objectives import PPOBCLoss
from learners.rl.knobs import knob
from learners.rl.mlp import MLPConfig, build_mlp
from learners.trainer import TrainedLearner, TrainerConfig

__all__ = ["BayesArch", "BayesConfig", "BayesFeatures", "BayesLearner", "BayesLoss", "BayesModel", "BayesNetConfig",
           "HumanModel", "HumanModelLoss", "TaskPrior", "gaussian_task_posterior"]

MIN_NOISE_STD = 1e-2  #: floor of the human model's sigma: a near-deterministic fit would make one step's action decide the task


@dataclass
class BayesArch:
    window: int = knob(32, low=1)  #: history steps the posterior reads (the last w - 1 with both actions known)
    human_hidden: int = knob(64, low=1)  #: hidden size of the human model's MLP (two layers)
    policy_hidden: int = knob(100, low=1)  #: policy and critic hidden size (PALM's)
    prior_scale: float = knob(2.0, low=0.0, low_open=True)  #: the prior's std over the train tasks' fitted std


@dataclass
class BayesConfig(BayesArch, TrainerConfig):
    lambda_human: float = knob(1.0, low=0)  #: weight of the human model's and the prior's negative log-likelihoods


BayesNetConfig = with_dims(BayesArch)


def gaussian_task_posterior(offset: torch.Tensor, gain: torch.Tensor, action: torch.Tensor, mask: torch.Tensor,
                            noise_std: torch.Tensor, prior_mean: torch.Tensor, prior_std: torch.Tensor
                            ) -> tuple[torch.Tensor, torch.Tensor]:
    """The exact posterior over the task tau of a linear-Gaussian observation model.

    ``action`` [N, w, A] observed as N(offset + gain tau, diag noise_std^2), ``offset`` [N, w, A], ``gain``
    [N, w, A, T], ``mask`` [N, w] (1 where a step counts), ``noise_std`` [A]; the prior N(prior_mean,
    diag prior_std^2), each [T]. Returns the posterior's mean [N, T] and covariance [N, T, T]."""
    weight = mask[..., None] / noise_std.pow(2)  # [N, w, A]
    prior_precision = prior_std.pow(-2)
    precision = torch.diag_embed(prior_precision).expand(*gain.shape[:-3], -1, -1) + torch.einsum(
        "nwat,nwa,nwas->nts", gain, weight, gain)
    information = prior_precision * prior_mean + torch.einsum("nwat,nwa->nt", gain, weight * (action - offset))
    cholesky = torch.linalg.cholesky(precision)
    mean = torch.cholesky_solve(information[..., None], cholesky)[..., 0]
    covariance = torch.cholesky_inverse(cholesky)
    return mean, covariance


class HumanModel(nn.Module):
    """a^H ~ N(f(o) + G(o) tau, diag sigma^2): one MLP of the robot's observation gives the offset f and the
    gain G; sigma is a learned per-dimension std (at least ``MIN_NOISE_STD``)."""

    def __init__(self, obs_dim: int, human_act_dim: int, task_dim: int, hidden: int) -> None:
        super().__init__()
        self.human_act_dim, self.task_dim = human_act_dim, task_dim
        self.body = build_mlp(MLPConfig(obs_dim, human_act_dim * (1 + task_dim), (hidden, hidden)))
        self.log_std = nn.Parameter(torch.zeros(human_act_dim))

    def terms(self, observation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Observations [..., obs] -> (offset [..., A], gain [..., A, T])."""
        out = self.body(observation)
        offset, gain = out[..., : self.human_act_dim], out[..., self.human_act_dim:]
        return offset, gain.reshape(*gain.shape[:-1], self.human_act_dim, self.task_dim)

    def noise_std(self) -> torch.Tensor:
        return self.log_std.exp().clamp_min(MIN_NOISE_STD)

    def mean(self, observation: torch.Tensor, task: torch.Tensor) -> torch.Tensor:
        """The model's expected action of a person at ``task`` [..., T] seen as ``observation``."""
        offset, gain = self.terms(observation)
        return offset + (gain @ task[..., None])[..., 0]

    def nll(self, observation: torch.Tensor, task: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """The negative log-likelihood of ``action`` [..., A], summed over its dimensions ([...])."""
        variance = self.noise_std().pow(2).expand_as(action)
        return F.gaussian_nll_loss(self.mean(observation, task), action, variance, full=True, eps=0.0, reduction="none").sum(-1)


class TaskPrior(nn.Module):
    """The train scenes' task distribution as a diagonal Gaussian, fitted by maximum likelihood."""

    def __init__(self, task_dim: int) -> None:
        super().__init__()
        self.mean = nn.Parameter(torch.zeros(task_dim))
        self.log_std = nn.Parameter(torch.zeros(task_dim))

    def nll(self, task: torch.Tensor) -> torch.Tensor:
        variance = (2 * self.log_std).exp().expand_as(task)
        return F.gaussian_nll_loss(self.mean.expand_as(task), task, variance, full=True, eps=0.0, reduction="none").sum(-1)


class BayesFeatures(BeliefFeatures):
    """(window, o_t[, task]) -> concat(o_t, posterior mean, posterior log std); its ``encoder`` is the
    human model. The true task is a training input of the loss alone: the features never read it."""

    def __init__(self, human: HumanModel, prior: TaskPrior, obs_dim: int, prior_scale: float) -> None:
        super().__init__(human, policy_gradients=False)
        self.prior, self.obs_dim, self.prior_scale = prior, obs_dim, prior_scale

    @torch.no_grad()  # the posterior is read, never trained through: the human model learns from its likelihood alone
    def belief(self, history: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Window [N, w, entry] -> (mean, log std) of the posterior over the task, each [N, task]."""
        human: HumanModel = self.encoder
        past = history[:, :-1]  # the current entry's actions are not known yet
        mask = (past.abs().sum(-1) > 0).to(history.dtype)  # the zero padding before an episode's first steps
        observation = past[..., : self.obs_dim]
        action = past[..., self.obs_dim: self.obs_dim + human.human_act_dim]
        offset, gain = human.terms(observation)
        mean, covariance = gaussian_task_posterior(offset, gain, action, mask, human.noise_std(), self.prior.mean,
                                                   self.prior_scale * self.prior.log_std.exp())
        return mean, 0.5 * torch.diagonal(covariance, dim1=-2, dim2=-1).log()


class BayesModel(BeliefModel):
    """The human model, the task prior, the policy pi(o_t, posterior mean, posterior log std) and a critic."""

    arch_class = BayesArch
    latent_name = "task posterior"

    def _belief_features(self, config: Any) -> BayesFeatures:
        self.human = HumanModel(config.obs_dim, config.human_act_dim, config.task_dim, config.human_hidden)
        self.prior = TaskPrior(config.task_dim)
        return BayesFeatures(self.human, self.prior, config.obs_dim, config.prior_scale)


class HumanModelLoss(LossModule):
    """The human model's negative log-likelihood of the person's action at the true task (``loss_human``)
    and the prior's of the true task (``loss_prior``), each summed over dimensions, averaged over the batch."""

    @dataclass
    class _AcceptedKeys:
        observation: NestedKey = "observation"  #: the robot's observation o_t
        human_action: NestedKey = "human_action"  #: the person's action a^H_t at the same step
        task: NestedKey = "task"  #: the scene's true task vector

    default_keys = _AcceptedKeys

    def __init__(self, human: HumanModel, prior: TaskPrior) -> None:
        super().__init__()
        self.human, self.prior = human, prior

    def _forward_value_estimator_keys(self, **kwargs: Any) -> None:
        pass  # no value estimator

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        keys = self.tensor_keys
        observation, action = tensordict.get(keys.observation), tensordict.get(keys.human_action)
        task = tensordict.get(keys.task).reshape(*action.shape[:-1], -1)
        return TensorDict({"loss_human": self.human.nll(observation, task, action).mean(), "loss_prior": self.prior.nll(task).mean()},
                          batch_size=[])


class BayesLoss(PPOBCLoss):
    """PPO + BC on the policy and lambda_human (L_human + L_prior) on the human model and the prior
    (``loss_human``); ``human_nll``, ``prior_nll`` and the posterior's ``belief_nll`` and ``belief_error``
    (its mean's squared error from the true task) for the logs."""

    loss_keys = ("loss_ppo", "loss_bc", "loss_human")

    def __init__(self, model: BayesModel, config: BayesConfig) -> None:
        super().__init__(model, config)
        self.human_model = HumanModelLoss(model.human, model.prior)
        self.posterior = TaskBeliefLoss()  # the posterior's fit to the true task: a diagnostic, never minimised
        self.lambda_human = config.lambda_human

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        outputs = self.model_outputs(tensordict)
        out = self.ppo_bc_terms(outputs)
        fit = self.human_model(outputs)
        out.set("loss_human", self.lambda_human * (fit["loss_human"] + fit["loss_prior"]))
        out.set("human_nll", fit["loss_human"].detach())
        out.set("prior_nll", fit["loss_prior"].detach())
        posterior = self.posterior(outputs)
        out.set("belief_nll", posterior["loss_belief"].detach())
        out.set("belief_error", posterior["belief_error"])
        return out


@register_learner
class BayesLearner(TrainedLearner):
    name = "bayes"
    config_class = BayesConfig
    model_class = BayesModel
    loss_class = BayesLoss
