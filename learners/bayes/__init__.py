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

With ``conventions`` C > 1 the human model is a mixture: a person follows one of C conventions
(each its own f_c, G_c and sigma_c, with mixing weights pi), fixed for the person, so the model is
fitted by the likelihood of each window's past steps at the true task, log sum_c pi_c prod_j
N(a^H_j; f_c + G_c tau, sigma_c^2), and the posterior is a mixture of the C Gaussian posteriors, each
weighted by pi_c times its evidence (the window's marginal likelihood under convention c). The policy
then reads the mixture's mean and log std (moment-matched) and the C weights: which convention this
person follows. It is meant for partners from several co-optimization draws, whose conventions a
single linear-Gaussian model averages away. With C = 1 (the default) each step is fitted once, at
the step where it is the current one.

It differs from ``belief`` (candidate 2) in where the belief comes from: ``belief`` regresses the task
on the history (a discriminative encoder), ``bayes`` fits how people act at each task and inverts it.
"""

from __future__ import annotations

import math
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
           "HumanModel", "HumanModelLoss", "TaskPrior", "gaussian_task_posterior", "split_window"]

MIN_NOISE_STD = 1e-2  #: floor of the human model's sigma: a near-deterministic fit would make one step's action decide the task
#: floor of the prior's std: a task number that never varies in training (itch D1's fixed angle) would drive it to 0
MIN_PRIOR_STD = 1e-2


@dataclass
class BayesArch:
    window: int = knob(32, low=2)  #: history steps the posterior reads (the last w - 1 with both actions known)
    human_hidden: int = knob(64, low=1)  #: hidden size of the human model's MLP (two layers)
    policy_hidden: int = knob(100, low=1)  #: policy and critic hidden size (PALM's)
    prior_scale: float = knob(2.0, low=0.0, low_open=True)  #: the prior's std over the train tasks' fitted std
    conventions: int = knob(1, low=0)  #: conventions a person may follow (1: one model of everyone; 0: one per co-optimization run)
    convention_labels: bool = False  #: fit convention c to the people of the c-th co-optimization run (by name), not let the fit find it


@dataclass
class BayesConfig(BayesArch, TrainerConfig):
    lambda_human: float = knob(1.0, low=0)  #: weight of the human model's and the prior's negative log-likelihoods


BayesNetConfig = with_dims(BayesArch)


def gaussian_task_posterior(offset: torch.Tensor, gain: torch.Tensor, action: torch.Tensor, mask: torch.Tensor,
                            noise_std: torch.Tensor, prior_mean: torch.Tensor, prior_std: torch.Tensor
                            ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The exact posterior over the task tau of a linear-Gaussian observation model, and its evidence.

    ``action`` [..., w, A] observed as N(offset + gain tau, diag noise_std^2), ``offset`` [..., w, A], ``gain``
    [..., w, A, T], ``mask`` [..., w] (1 where a step counts), ``noise_std`` broadcastable to [..., w, A]; the
    prior N(prior_mean, diag prior_std^2), each [T]. Returns the posterior's mean [..., T], its covariance
    [..., T, T] and the log evidence [...], the masked actions' marginal log-likelihood with tau integrated out."""
    weight = mask[..., None] / noise_std.pow(2)  # [..., w, A]
    residual = action - offset
    prior_precision = prior_std.pow(-2)
    precision = torch.diag_embed(prior_precision) + torch.einsum("...wat,...wa,...was->...ts", gain, weight, gain)
    information = prior_precision * prior_mean + torch.einsum("...wat,...wa->...t", gain, weight * residual)
    cholesky, failed = torch.linalg.cholesky_ex(precision)
    if bool(failed.any()):  # rounding broke a positive-definite precision (a sharp noise model, near-parallel gains)
        if precision.dtype != torch.float64:  # redo in float64
            inputs = (offset, gain, action, mask, noise_std, prior_mean, prior_std)
            return tuple(out.to(offset.dtype) for out in gaussian_task_posterior(*(x.double() for x in inputs)))  # type: ignore[return-value]
        # still indefinite in float64: a jitter of 1e-10 of the mean diagonal, far below any prior precision
        scale = torch.diagonal(precision, dim1=-2, dim2=-1).mean(-1)[..., None, None]
        precision = precision + 1e-10 * scale * torch.eye(precision.shape[-1], dtype=precision.dtype)
        cholesky = torch.linalg.cholesky(precision)
    mean = torch.cholesky_solve(information[..., None], cholesky)[..., 0]
    covariance = torch.cholesky_inverse(cholesky)
    # Bayesian linear regression's evidence: -n/2 log 2 pi + 1/2 log|D| + 1/2 log|P_0| - 1/2 log|P_N|
    # - 1/2 (r^T D r + m_0^T P_0 m_0 - m_N^T P_N m_N), over the n observed numbers; the last bracket written as
    # the fit's residuals and the posterior's distance from the prior, which does not cancel in float32
    observed = mask[..., None].expand_as(residual)
    log_det_noise = (observed * weight.clamp_min(torch.finfo(weight.dtype).tiny).log()).sum((-1, -2))
    log_det_posterior = 2 * torch.diagonal(cholesky, dim1=-2, dim2=-1).log().sum(-1)
    misfit = residual - torch.einsum("...wat,...t->...wa", gain, mean)
    quadratic = (weight * misfit.pow(2)).sum((-1, -2)) + (prior_precision * (mean - prior_mean).pow(2)).sum(-1)
    evidence = 0.5 * (log_det_noise + prior_precision.log().sum(-1) - log_det_posterior - quadratic
                      - observed.sum((-1, -2)) * math.log(2 * math.pi))
    return mean, covariance, evidence


class HumanModel(nn.Module):
    """a^H ~ N(f_c(o) + G_c(o) tau, diag sigma_c^2) for convention c of C, drawn with weights pi: one MLP of
    the robot's observation gives every convention's offset f_c and gain G_c; sigma_c is a learned
    per-dimension std (at least ``MIN_NOISE_STD``), pi a learned softmax."""

    def __init__(self, obs_dim: int, human_act_dim: int, task_dim: int, hidden: int, conventions: int = 1) -> None:
        super().__init__()
        self.human_act_dim, self.task_dim, self.conventions = human_act_dim, task_dim, conventions
        self.body = build_mlp(MLPConfig(obs_dim, conventions * human_act_dim * (1 + task_dim), (hidden, hidden)))
        # one convention keeps the parameters of the learner before conventions existed, so its checkpoints load
        self.log_std = nn.Parameter(torch.zeros(human_act_dim) if conventions == 1 else torch.zeros(conventions, human_act_dim))
        self.mixing_logits = nn.Parameter(torch.zeros(conventions)) if conventions > 1 else None

    def terms(self, observation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Observations [..., obs] -> (offset [..., C, A], gain [..., C, A, T])."""
        out = self.body(observation).reshape(*observation.shape[:-1], self.conventions, self.human_act_dim * (1 + self.task_dim))
        offset, gain = out[..., : self.human_act_dim], out[..., self.human_act_dim:]
        return offset, gain.reshape(*gain.shape[:-1], self.human_act_dim, self.task_dim)

    def noise_std(self) -> torch.Tensor:
        """[C, A]."""
        return self.log_std.exp().clamp_min(MIN_NOISE_STD).reshape(self.conventions, self.human_act_dim)

    def mean(self, observation: torch.Tensor, task: torch.Tensor) -> torch.Tensor:
        """Each convention's expected action [..., C, A] of a person at ``task`` [..., T] seen as ``observation``."""
        offset, gain = self.terms(observation)
        return offset + (gain @ task[..., None, :, None])[..., 0]

    def nll(self, observation: torch.Tensor, task: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Each convention's negative log-likelihood of ``action`` [..., A], summed over its dimensions ([..., C])."""
        mean = self.mean(observation, task)
        variance = self.noise_std().pow(2).expand_as(mean)
        return F.gaussian_nll_loss(mean, action[..., None, :].expand_as(mean), variance, full=True, eps=0.0, reduction="none").sum(-1)

    def window_nll(self, observation: torch.Tensor, action: torch.Tensor, mask: torch.Tensor, task: torch.Tensor,
                   convention: torch.Tensor | None = None) -> torch.Tensor:
        """-log sum_c pi_c prod_j N(a_j; f_c(o_j) + G_c(o_j) tau, sigma_c^2) of a window's masked steps:
        ``observation`` [N, w, obs], ``action`` [N, w, A], ``mask`` [N, w], ``task`` [N, T] -> [N]; given each
        window's ``convention`` [N] (its index), -log pi_c prod_j N(...) of that convention instead."""
        per_step = self.nll(observation, task[:, None].expand(-1, observation.shape[1], -1), action)  # [N, w, C]
        per_convention = (per_step * mask[..., None]).sum(1) - self.log_mixing()  # [N, C]
        if convention is not None:
            return per_convention.gather(-1, convention.long().reshape(-1, 1))[:, 0]
        return -torch.logsumexp(-per_convention, dim=-1)

    def log_mixing(self) -> torch.Tensor:
        """log pi [C] (0 with one convention)."""
        return self.log_std.new_zeros(1) if self.mixing_logits is None else F.log_softmax(self.mixing_logits, dim=-1)


class TaskPrior(nn.Module):
    """The train scenes' task distribution as a diagonal Gaussian, fitted by maximum likelihood (its std
    at least ``MIN_PRIOR_STD``)."""

    def __init__(self, task_dim: int) -> None:
        super().__init__()
        self.mean = nn.Parameter(torch.zeros(task_dim))
        self.log_std = nn.Parameter(torch.zeros(task_dim))

    def floored_log_std(self) -> torch.Tensor:
        return self.log_std.clamp_min(math.log(MIN_PRIOR_STD))

    def std(self) -> torch.Tensor:
        return self.floored_log_std().exp()

    def nll(self, task: torch.Tensor) -> torch.Tensor:
        variance = (2 * self.floored_log_std()).exp().expand_as(task)
        return F.gaussian_nll_loss(self.mean.expand_as(task), task, variance, full=True, eps=0.0, reduction="none").sum(-1)


def split_window(history: torch.Tensor, obs_dim: int, human_act_dim: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """A window [N, w, entry] -> its past steps' (observations [N, w - 1, obs], human actions [N, w - 1, A],
    mask [N, w - 1]): the current entry's actions are not known yet, and the zero padding before an
    episode's first steps is masked out (an entry of zeros only is taken for padding: a real step is never
    all zeros, since its observation holds positions)."""
    if history.ndim != 3:
        raise ValueError(f"history: expected a window [N, w, entry], got shape {tuple(history.shape)}")
    past = history[:, :-1]
    mask = (past.abs().sum(-1) > 0).to(history.dtype)
    return past[..., :obs_dim], past[..., obs_dim: obs_dim + human_act_dim], mask


class BayesFeatures(BeliefFeatures):
    """(window, o_t[, training inputs]) -> concat(o_t, posterior mean, posterior log std[, convention
    weights]); its ``encoder`` is the human model. The training inputs (the true task, the convention)
    are the loss's alone: the features never read them."""

    def __init__(self, human: HumanModel, prior: TaskPrior, obs_dim: int, prior_scale: float) -> None:
        super().__init__(human, policy_gradients=False, task_dim=human.task_dim)
        self.prior, self.obs_dim, self.prior_scale = prior, obs_dim, prior_scale
        if human.conventions > 1:
            self.belief_keys = (*BeliefFeatures.belief_keys, "convention_weights")
            self.belief_dim += human.conventions

    @torch.no_grad()  # the posterior is read, never trained through: the human model learns from its likelihood alone
    def belief(self, history: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """Window [N, w, entry] -> (mean, log std) of the posterior over the task, each [N, task], and with
        several conventions their posterior weights [N, C]."""
        human: HumanModel = self.encoder
        observation, action, mask = split_window(history, self.obs_dim, human.human_act_dim)
        offset, gain = human.terms(observation)  # [N, w, C, A], [N, w, C, A, T]: conventions in front, one posterior each
        mean, covariance, evidence = gaussian_task_posterior(
            offset.movedim(2, 1), gain.movedim(2, 1), action[:, None], mask[:, None], human.noise_std()[:, None],
            self.prior.mean, self.prior_scale * self.prior.std())
        variance = torch.diagonal(covariance, dim1=-2, dim2=-1)  # [N, C, T]
        if human.conventions == 1:
            return mean[:, 0], 0.5 * variance[:, 0].log()
        weights = torch.softmax(human.log_mixing() + evidence, dim=-1)  # [N, C]
        mixture_mean = (weights[..., None] * mean).sum(1)
        mixture_variance = (weights[..., None] * (variance + (mean - mixture_mean[:, None]).pow(2))).sum(1)
        return mixture_mean, 0.5 * mixture_variance.clamp_min(1e-12).log(), weights


class BayesModel(BeliefModel):
    """The human model, the task prior, the policy pi(o_t, posterior mean, posterior log std[, convention
    weights]) and a critic."""

    arch_class = BayesArch
    latent_name = "task posterior"

    @property
    def in_keys(self) -> tuple[str, ...]:  # type: ignore[override]
        """With ``convention_labels``, each training scene's convention too (a training-only input, as the task)."""
        return ("history", "observation", "task", "convention") if self.net_config.convention_labels else ("history", "observation", "task")

    def training_inputs(self, env: Any) -> tuple[torch.Tensor, ...]:
        """Each training scene's true task and, with ``convention_labels``, the index of its person's
        co-optimization run among the training people's runs (by name)."""
        task = super().training_inputs(env)
        if not self.net_config.convention_labels:
            return task
        runs = sorted({member.run for member in env.members})
        if len(runs) != self.human.conventions:
            raise ValueError(f"bayes: convention_labels needs one convention per co-optimization run of the training people; "
                             f"expected conventions {len(runs)} (runs {runs}) or 0, got {self.human.conventions}")
        index = {run: i for i, run in enumerate(runs)}
        labels = [index[env.members[i].run] for i in env.privileged()["member"]]
        return (*task, torch.tensor(labels, dtype=torch.float32))

    def _belief_features(self, config: Any) -> BayesFeatures:
        conventions = config.conventions or config.runs
        if conventions < 1:
            raise ValueError("bayes: conventions 0 means one per co-optimization run of the train people, but the env's sizes name "
                             "no runs (RobotDims.runs 0)")
        self.human = HumanModel(config.obs_dim, config.human_act_dim, config.task_dim, config.human_hidden, conventions)
        self.prior = TaskPrior(config.task_dim)
        return BayesFeatures(self.human, self.prior, config.obs_dim, config.prior_scale)


class HumanModelLoss(LossModule):
    """The human model's negative log-likelihood of the person's actions at the true task (``loss_human``)
    and the prior's of the true task (``loss_prior``), averaged over the batch. With one convention, of
    the step's action a^H_t at o_t; with several, of the window's past actions together (a person keeps
    one convention), divided by the window's steps, which needs ``history`` and the sizes to split it."""

    @dataclass
    class _AcceptedKeys:
        observation: NestedKey = "observation"  #: the robot's observation o_t
        human_action: NestedKey = "human_action"  #: the person's action a^H_t at the same step
        history: NestedKey = "history"  #: the window of past steps (read with several conventions)
        task: NestedKey = "task"  #: the scene's true task vector
        convention: NestedKey = "convention"  #: the scene's convention index (read with ``labelled``)

    default_keys = _AcceptedKeys

    def __init__(self, human: HumanModel, prior: TaskPrior, obs_dim: int | None = None, labelled: bool = False) -> None:
        super().__init__()
        self.human, self.prior, self.obs_dim, self.labelled = human, prior, obs_dim, labelled
        if human.conventions > 1 and obs_dim is None:
            raise ValueError(f"HumanModelLoss: a human model of {human.conventions} conventions is fitted on windows; "
                             "expected obs_dim to split them")

    def _forward_value_estimator_keys(self, **kwargs: Any) -> None:
        pass  # no value estimator

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        keys = self.tensor_keys
        action = tensordict.get(keys.human_action)
        task = tensordict.get(keys.task).reshape(*action.shape[:-1], -1)
        if self.human.conventions == 1:
            human = self.human.nll(tensordict.get(keys.observation), task, action)[..., 0]
        else:
            observation, past_action, mask = split_window(tensordict.get(keys.history), self.obs_dim, self.human.human_act_dim)
            # per step of the window, so the term keeps one step's scale beside PPO and BC under the shared gradient clip
            # (a step then weighs the sum of 1 / n over the windows holding it; an episode's last step is in none)
            convention = tensordict.get(keys.convention) if self.labelled else None
            human = self.human.window_nll(observation, past_action, mask, task, convention) / mask.sum(-1).clamp_min(1.0)
        return TensorDict({"loss_human": human.mean(), "loss_prior": self.prior.nll(task).mean()}, batch_size=[])


class BayesLoss(PPOBCLoss):
    """PPO + BC on the policy and lambda_human (L_human + L_prior) on the human model and the prior
    (``loss_human``); ``human_nll``, ``prior_nll`` and the posterior's ``belief_nll`` and ``belief_error``
    (its mean's squared error from the true task) for the logs."""

    loss_keys = ("loss_ppo", "loss_bc", "loss_human")

    def __init__(self, model: BayesModel, config: BayesConfig) -> None:
        super().__init__(model, config)
        self.human_model = HumanModelLoss(model.human, model.prior, model.net_config.obs_dim, model.net_config.convention_labels)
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
