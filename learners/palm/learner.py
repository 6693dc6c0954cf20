"""The ``palm`` learner: its config, and how it trains (the shared trainer with :class:`PALMLoss`),
loads and adapts (:mod:`learners.palm.adaptation`)."""

from __future__ import annotations

import dataclasses
from typing import Any

from learners.api import HumanPopulation, RobotPolicy, register_learner
from learners.rl.knobs import knob
from learners.palm.adaptation import (OPTIMIZERS, PARAMETERS, SCHEDULES, SELECTION_CRITERIA, STEP_RULES, adapt_encoder,
                                      chosen_config, select_adaptation)
from learners.palm.losses import PALMLoss
from learners.palm.modules import PALMArch, PALMModel
from learners.palm.online import ONLINE_METHODS, make_online_policy
from learners.policy import TrainedPolicy
from learners.trainer import TrainedLearner, TrainerConfig

__all__ = ["PALMConfig", "PALMLearner"]


@dataclasses.dataclass
class PALMConfig(PALMArch, TrainerConfig):
    """PALM's settings: its networks' sizes (:class:`~learners.palm.modules.PALMArch`), the trainer's and
    PPO's knobs, L_pred's weights and the test-time adaptation's settings."""

    lambda_pred: float = knob(0.1, low=0)  #: weight of the prediction loss L_pred (the paper: 0.1)
    kl_coeff: float = knob(0.1, low=0)  #: c_KL, weight of the KL in L_pred
    adapt_episodes: int = knob(25, low=1)  #: episodes with the new human before adapting (the paper: 25); also each mini train / eval set
    adapt_lr: float = knob(1e-4, low=0)  #: rate delta of the test-time steps (the paper: 1e-4); chosen anew when candidates are given
    adapt_steps: int = knob(5, low=1)  #: batch schedule: step counts 1..this are tried on train humans, the chosen one taken (the paper: 1 to 5)
    adapt_lr_candidates: tuple[float, ...] = knob((1e-4, 1e-3, 1e-2, 1e-1, 1.0), low=0, low_open=True, each=True)  #: rates tried on train humans (empty: keep adapt_lr and adapt_steps)
    adapt_optimizer: str = knob("sgd", choices=OPTIMIZERS)  #: "sgd": theta <- theta - delta grad L_pred (Algorithm 2); "adam": a fresh Adam (the earlier default)
    adapt_schedule: str = knob("batch", choices=SCHEDULES)  #: "batch": the steps after all the episodes (D.2); "per-episode": one step after each (Algorithm 2's loop)
    adapt_parameters: str = knob("encoder", choices=PARAMETERS)  #: what the steps change: "encoder" (D.1's E_theta), "decoder" (Algorithm 1's D_theta) or "both"
    adapt_step_rule: str = knob("held-out", choices=STEP_RULES)  #: step count chosen on the mini eval sets ("held-out") or lowest loss on the data fit ("fit")
    adapt_select_members: int = knob(2, low=1)  #: train members the settings are chosen on
    adapt_select_by: str = knob("pred_loss", choices=SELECTION_CRITERIA)  #: how the settings are chosen: "pred_loss" (the paper's, lowest L_pred) or "return" (highest return, not adapting a candidate)
    adapt_accept: bool = False  #: keep an adapted encoder only if it does not lower the return with that human (reads the reward at test time)
    adapt_anchor_coeff: float = knob(0.0, low=0)  #: weight of the latent mean's squared drift from the unadapted encoder's during adaptation (0: the paper's loss)
    adapt_online: str = knob("none", choices=ONLINE_METHODS)  #: within-episode adaptation evaluated beside Algorithm 2 ("<name>+online" rows): "offset", the relative latent offset of docs/online-adaptation.md; "none"
    online_episodes: int = knob(2, low=2)  #: consecutive episodes the online policy plays with each person (the first adapts as it goes; the rows read the later ones)
    online_prior_weight: float = knob(1.0, low=0)  #: weight of |offset|^2 in the online offset's fit to the person's actions
    online_lr: float = knob(0.1, low=0)  #: step size of the online offset's gradient steps
    online_steps: int = knob(3, low=0)  #: gradient steps on the online offset after every env step


@register_learner
class PALMLearner(TrainedLearner):
    name = "palm"
    config_class = PALMConfig
    model_class = PALMModel
    loss_class = PALMLoss
    adapts = True

    def prepare_adaptation(self, policy: TrainedPolicy, population: HumanPopulation) -> dict[str, Any]:
        if not self.config.adapt_lr_candidates:
            return {"lr": self.config.adapt_lr, "steps": self.config.adapt_steps}
        choice = select_adaptation(policy, population, self.config)
        self.config = chosen_config(self.config, choice)
        return choice

    def adapt(self, policy: TrainedPolicy, population: HumanPopulation, member: Any) -> TrainedPolicy:
        return adapt_encoder(policy, population, member, self.config)

    def online_policy(self, policy: TrainedPolicy, population: HumanPopulation) -> RobotPolicy | None:
        return make_online_policy(policy, population, self.config)
