"""PALM's test-time adaptation (the paper's Algorithm 2): fit the prediction network to one new human.

The mechanics of the ``algorithm2`` adapter (:mod:`learners.palm.adapters`, whose config
:class:`~learners.palm.adapters.Algorithm2Config` every function here reads as ``settings``). The
default is the paper's letter. The robot plays ``settings.episodes`` (25, i.e. 2,500 steps) episodes
with the new human; then the encoder takes plain gradient steps theta <- theta - delta * grad L_pred
(L_pred with its KL, on every window of those episodes as one batch). The rate delta and the number
of steps (1 to ``settings.steps`` = 5) are chosen beforehand on train humans only, with the paper's
protocol (its D.2): for each of ``settings.select_members`` members, a mini train set of
``settings.episodes`` episodes that the steps fit and a mini evaluation set of as many that scores
them, so the step count is chosen on data the steps did not fit (:func:`select_adaptation`). The
paper's 1e-4 is among the candidate rates; the larger ones are there because a plain step on a mean
loss moves the weights by delta times a small gradient (a loss summed over the 2,500 steps, which
the paper may mean, has a gradient 2,500 times larger).

The paper is ambiguous in two places, so both readings of each are settings:

- ``schedule``: ``"batch"`` (D.2: after all 25 episodes, 1-5 steps) or ``"per-episode"``
  (Algorithm 2's loop: one step after each episode, on all the episodes so far, the next episode
  played with the updated network);
- ``parameters``: ``"encoder"`` (D.1 writes E_theta) or ``"decoder"`` (Algorithm 1 names the
  decoder D_theta; the policy does not read the decoder, so adapting it alone cannot change what the
  robot does), or ``"both"``.

The earlier variant stays as settings: ``optimizer="adam"`` (a fresh Adam, whose first step moves
every weight by about the rate whatever the gradient) with ``step_rule="fit"`` (keep the step with
the lowest L_pred on the data it fit). The gradient steps themselves are
:mod:`learners.palm.prediction_steps`.
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np
import torch
from tensordict import TensorDict

from assistive_marl.randomness import derive_seed
from learners.api import HumanPopulation
from learners.palm.prediction_steps import (OPTIMIZERS, PARAMETERS, PredictionAdapter, copy_policy, descend, latent_shift,
                                            loss_value, optimize_encoder)
from learners.rollout import Step, play_scenes
from learners.policy import TrainedPolicy

__all__ = ["OPTIMIZERS", "PARAMETERS", "SCHEDULES", "STEP_RULES", "PredictionAdapter", "adapter_for", "adapt_encoder",
           "collect_prediction_data", "kept_step", "latent_shift", "loss_value", "optimize_encoder", "play_with_member", "select_adaptation"]

SCHEDULES = ("batch", "per-episode")  #: after all the episodes (D.2) / one step after each (Algorithm 2's loop)
STEP_RULES = ("held-out", "fit")  #: the step count chosen on held-out train-human data / the lowest loss on the data fit


def play_with_member(policy: TrainedPolicy, population: HumanPopulation, member: Any, episodes: int,
                     seed: int) -> tuple[TensorDict, float]:
    """The windows the policy read and the human's next actions over ``episodes`` episodes with one
    member (step-major: every scene's step 0, then step 1, ...), and the episodes' mean return; the
    episodes play at once, under the scene budget."""
    windows: dict[int, torch.Tensor] = {}
    targets: dict[int, torch.Tensor] = {}
    returns = np.zeros(episodes)

    def keep(step: Step, part: slice) -> None:
        window = policy.inputs[0]  # the window the policy read at this step
        if step.t not in windows:
            windows[step.t] = window.new_zeros((episodes, *window.shape[1:]))
            targets[step.t] = torch.zeros((episodes, step.next_info["human_action"].shape[-1]))
        windows[step.t][part] = window
        targets[step.t][part] = torch.as_tensor(step.next_info["human_action"], dtype=torch.float32)
        returns[part] += step.reward

    play_scenes(population, [member], policy, np.zeros(episodes, dtype=np.int64), seed=seed, on_step=keep)
    steps = sorted(windows)
    data = TensorDict({"history": torch.cat([windows[t] for t in steps]), "human_action": torch.cat([targets[t] for t in steps])},
                      batch_size=[len(steps) * episodes])
    return data, float(returns.sum()) / episodes


def collect_prediction_data(policy: TrainedPolicy, population: HumanPopulation, member: Any, episodes: int, seed: int) -> TensorDict:
    """:func:`play_with_member`'s windows and human actions alone."""
    return play_with_member(policy, population, member, episodes, seed)[0]


def adapter_for(policy: TrainedPolicy, settings: Any, kl_coeff: float, lr: float, seed: int) -> PredictionAdapter:
    """A :class:`PredictionAdapter` on ``policy`` at rate ``lr`` with ``settings``' optimizer and
    parameters and the KL weight ``kl_coeff``, its steps seeded by ``seed``."""
    return PredictionAdapter(policy, lr=lr, kl_coeff=kl_coeff, optimizer=settings.optimizer, parameters=settings.parameters,
                             seed=seed)


def _per_episode(policy: TrainedPolicy, population: HumanPopulation, member: Any, settings: Any, kl_coeff: float, lr: float,
                 data_seed: Callable[[int], int], steps_seed: int) -> TrainedPolicy:
    """Algorithm 2's loop: play one episode with the network as it is, add its windows to all the
    episodes' so far, take one step on them; ``settings.episodes`` times."""
    adapter = adapter_for(policy, settings, kl_coeff, lr, steps_seed)
    seen: list[TensorDict] = []
    current = adapter.snapshot()
    for episode in range(settings.episodes):
        seen.append(play_with_member(current, population, member, 1, data_seed(episode))[0])
        adapter.step(torch.cat(seen))
        current = adapter.snapshot()
    everything = torch.cat(seen)
    before = loss_value(policy.model, everything, kl_coeff)
    current.adaptation = {"loss_before": before, "loss_after": adapter.value(everything), "steps": adapter.steps, "lr": lr,
                          **adapter.latent_shift(everything)}
    return current


def kept_step(settings: Any) -> str:
    """Which of the descent's steps an adaptation keeps: ``"last"`` under the held-out rule (the count was
    chosen on held-out data), ``"lowest"`` loss on the data fit under the fit rule."""
    return "last" if settings.step_rule == "held-out" else "lowest"


def _scores_every_count(settings: Any) -> bool:
    """Whether the selection scores every step count 1..steps (batch schedule, held-out rule)."""
    return settings.schedule == "batch" and settings.step_rule == "held-out"


def _settings(settings: Any) -> dict[str, Any]:
    return {"schedule": settings.schedule, "optimizer": settings.optimizer, "parameters": settings.parameters,
            "step_rule": settings.step_rule}


def _adapt(policy: TrainedPolicy, population: HumanPopulation, member: Any, settings: Any, kl_coeff: float, lr: float,
           steps: int, data_seed: int, steps_seed: int) -> TrainedPolicy:
    """One adaptation as ``settings`` say, at rate ``lr`` and ``steps`` steps (batch schedule)."""
    if settings.schedule == "per-episode":
        return _per_episode(policy, population, member, settings, kl_coeff, lr,
                            lambda e: derive_seed(data_seed, "adaptation-data", e), steps_seed)
    data = collect_prediction_data(policy, population, member, settings.episodes, data_seed)
    keep = kept_step(settings)
    return descend(policy, data, lr, steps, kl_coeff, steps_seed, settings.optimizer, settings.parameters, keep)


def adapt_encoder(policy: TrainedPolicy, population: HumanPopulation, member: Any, settings: Any, *, lr: float, steps: int,
                  kl_coeff: float, seed: int) -> TrainedPolicy:
    """Algorithm 2 on a copy of ``policy`` at rate ``lr`` (and, batch schedule, ``steps`` steps: exactly,
    under the held-out rule; the lowest-loss of 1..steps under the fit rule), seeded by ``seed``."""
    if lr <= 0 or (settings.schedule == "batch" and steps <= 0):  # chosen not to adapt
        return copy_policy(policy, {"steps": 0, "lr": 0.0, **_settings(settings)})
    adapted = _adapt(policy, population, member, settings, kl_coeff, lr, steps, derive_seed(seed, "adaptation-data"),
                     derive_seed(seed, "adaptation-steps"))
    adapted.adaptation.update(_settings(settings))
    return adapted


def _candidates(settings: Any) -> list[tuple[float, int]]:
    """(rate, steps) pairs tried on train humans: with the batch schedule and the held-out rule every
    step count 1..steps per rate (all scored from one descent per rate); else one per rate (the fit
    rule or the schedule fixes the steps)."""
    rates = [lr for lr in settings.lr_candidates if lr > 0]
    every_count = _scores_every_count(settings)
    return [(lr, k) for lr in rates for k in (range(1, settings.steps + 1) if every_count else (settings.steps,))]


def _name(lr: float, steps: int) -> str:
    return f"lr={lr:g},steps={steps}"


def select_adaptation(policy: TrainedPolicy, population: HumanPopulation, settings: Any, *, kl_coeff: float,
                      seed: int) -> dict[str, Any]:
    """Choose the adaptation's rate (and, batch schedule with the held-out rule, its step count) on
    D_train humans only, never D_test, as the paper's D.2 does: for each of the first
    ``settings.select_members`` train members, adapt on a mini train set and score on a mini
    evaluation set of ``settings.episodes`` episodes each; the lowest mean adaptation loss on the mini
    evaluation windows (played by the unadapted robot) wins. Returns the choice and every candidate's
    score."""
    pairs = _candidates(settings)
    scores: dict[tuple[float, int], list[float]] = {pair: [] for pair in pairs}
    every_count = _scores_every_count(settings)
    for index, member in enumerate(population.members("train")[: settings.select_members]):
        train_seed, eval_seed = derive_seed(seed, "selection-train", index), derive_seed(seed, "selection-eval", index)
        steps_seed = derive_seed(seed, "selection-steps", index)
        mini_eval = collect_prediction_data(policy, population, member, settings.episodes, eval_seed)

        def score(pair: tuple[float, int], adapted: TrainedPolicy) -> None:
            scores[pair].append(loss_value(adapted.model, mini_eval, kl_coeff))

        rates = sorted({lr for lr, _ in pairs})
        if every_count:  # one descent per rate; every count scored on the mini evaluation set
            mini_train = collect_prediction_data(policy, population, member, settings.episodes, train_seed)
            for lr in rates:
                descend(policy, mini_train, lr, settings.steps, kl_coeff, steps_seed, settings.optimizer, settings.parameters,
                        "last", each=lambda k, p, lr=lr: score((lr, k), p))
        else:
            for lr in rates:
                score((lr, settings.steps), _adapt(policy, population, member, settings, kl_coeff, lr, settings.steps,
                                                   train_seed, steps_seed))
    means = {pair: float(np.mean(values)) for pair, values in scores.items()}
    lr, steps = min(means, key=means.get)
    return {"lr": lr, "steps": steps, "by": "pred_loss", **_settings(settings),
            "eval_loss": {_name(*pair): value for pair, value in means.items()}}
