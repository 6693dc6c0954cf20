"""PALM's adapters: ``algorithm2`` (the paper's test-time optimization) and ``online-offset``
(a latent offset fitted to the person as the robot plays).

| adapter | kind | rows | what it changes |
|---|---|---|---|
| ``algorithm2`` | between | ``<learner>+adapt`` (beside ``<learner>@adapted``) | a copy's encoder, fitted to L_pred on ``episodes`` episodes with the person (:mod:`learners.palm.adaptation`) |
| ``online-offset`` | within | ``<learner>+online`` (beside ``<learner>@online``) | the latent the head reads, at every step (:mod:`learners.palm.online`) |

Both apply to any robot with PALM's model (PALM and its ablations); both are seeded by the run's
training seed, so an evaluation of a run is the same whichever process runs it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from assistive_marl.randomness import derive_seed
from learners.adapters import Adapter, AdapterConfig, RunFacts, register_adapter
from learners.api import HumanPopulation, RobotPolicy
from learners.palm.adaptation import OPTIMIZERS, PARAMETERS, SCHEDULES, STEP_RULES, adapt_encoder, select_adaptation
from learners.palm.modules import PALMModel
from learners.palm.online import LatentOffsetPolicy, train_offsets
from learners.policy import TrainedPolicy
from learners.rl.knobs import knob

__all__ = ["Algorithm2", "Algorithm2Config", "OnlineOffset", "OnlineOffsetConfig"]


class _PALMAdapter(Adapter):
    """An adapter of robots with PALM's model (PALM and its ablations)."""

    def applies_to(self, policy: RobotPolicy) -> bool:
        return isinstance(policy, TrainedPolicy) and isinstance(policy.model, PALMModel)


@dataclass
class Algorithm2Config(AdapterConfig):
    """The paper's Algorithm 2 and the protocol that chooses its rate and step count (its D.2)."""

    episodes: int = knob(25, low=1)  #: episodes with the new human before adapting (the paper: 25); also each mini train / eval set
    lr: float = knob(1e-4, low=0)  #: rate delta of the steps (the paper: 1e-4); chosen anew when lr_candidates is not empty
    steps: int = knob(5, low=1)  #: batch schedule: step counts 1..this are tried on train humans, the chosen one taken (the paper: 1 to 5)
    lr_candidates: tuple[float, ...] = knob((1e-4, 1e-3, 1e-2, 1e-1, 1.0), low=0, low_open=True, each=True)  #: rates tried on train humans (empty: keep lr and steps)
    optimizer: str = knob("sgd", choices=OPTIMIZERS)  #: "sgd": theta <- theta - delta grad L_pred (Algorithm 2); "adam": a fresh Adam (an earlier variant)
    schedule: str = knob("batch", choices=SCHEDULES)  #: "batch": the steps after all the episodes (D.2); "per-episode": one step after each (Algorithm 2's loop)
    parameters: str = knob("encoder", choices=PARAMETERS)  #: what the steps change: "encoder" (D.1's E_theta), "decoder" (Algorithm 1's D_theta) or "both"
    step_rule: str = knob("held-out", choices=STEP_RULES)  #: step count chosen on the mini eval sets ("held-out") or lowest loss on the data fit ("fit")
    select_members: int = knob(2, low=1)  #: train members the rate and step count are chosen on
    kl_coeff: float | None = knob(None, low=0)  #: c_KL of the adaptation loss (None: the run's own kl_coeff)

    def kl_weight(self, run: RunFacts) -> float:
        """c_KL of the adaptation loss for the frozen ``run``: this config's, else the run's own."""
        return run.config.kl_coeff if self.kl_coeff is None else self.kl_coeff


@register_adapter
class Algorithm2(_PALMAdapter):
    name = "algorithm2"
    label = "adapt"
    same_label = "adapted"
    kind = "between"
    config_class = Algorithm2Config

    def prepare(self, policy: RobotPolicy, train_humans: HumanPopulation, run: RunFacts) -> dict[str, Any]:
        settings = self.config
        kl_coeff = settings.kl_weight(run)
        if not settings.lr_candidates:
            chosen: dict[str, Any] = {"lr": settings.lr, "steps": settings.steps}
        else:
            chosen = select_adaptation(policy, train_humans, settings, kl_coeff=kl_coeff, seed=run.seed)
        return {**chosen, "kl_coeff": kl_coeff, "seed": run.seed, "population": train_humans}

    def adapt(self, policy: RobotPolicy, state: dict[str, Any], person: Any) -> RobotPolicy:
        return adapt_encoder(policy, state["population"], person, self.config, lr=state["lr"], steps=max(int(state["steps"]), 0),
                             kl_coeff=state["kl_coeff"], seed=state["seed"])

    def record(self, state: dict[str, Any]) -> dict[str, Any]:
        return {key: value for key, value in state.items() if key not in ("kl_coeff", "seed", "population")}


@dataclass
class OnlineOffsetConfig(AdapterConfig):
    """The online latent offset (docs/online-adaptation.md, candidate 1b)."""

    episodes: int = knob(2, low=2)  #: consecutive episodes the policy plays with each person (the first adapts as it goes; the rows read the later ones)
    prior_weight: float = knob(1.0, low=0)  #: weight of |offset|^2 in the offset's fit to the person's actions
    lr: float = knob(0.1, low=0)  #: step size of the offset's gradient steps
    steps: int = knob(3, low=0)  #: gradient steps on the offset after every env step


@register_adapter
class OnlineOffset(_PALMAdapter):
    name = "online-offset"
    label = "online"
    same_label = "online"
    kind = "within"
    config_class = OnlineOffsetConfig

    def _fit(self) -> dict[str, Any]:
        return {"prior_weight": self.config.prior_weight, "lr": self.config.lr, "steps": self.config.steps}

    def prepare(self, policy: RobotPolicy, train_humans: HumanPopulation, run: RunFacts) -> dict[str, Any]:
        if train_humans is None:
            raise ValueError(f"adapter {self.name!r}: needs a population (what the online latent offset subtracts is "
                             "measured on its train humans)")
        # its own rollout seed: an in-distribution evaluation (seeded by the run's seed) meets other scenes
        return {"bias": train_offsets(train_humans, policy.model, self._fit(), seed=derive_seed(run.seed, "online-bias"))}

    def adapt(self, policy: RobotPolicy, state: dict[str, Any], person: Any) -> RobotPolicy:
        online = LatentOffsetPolicy(policy.model, bias=state["bias"], interactions=self.config.episodes, **self._fit())
        online.settings = self.record(state)
        return online

    def record(self, state: dict[str, Any]) -> dict[str, Any]:
        return {"method": "offset", "episodes": self.config.episodes, **self._fit()}
