"""PALM's test-time adaptation (the paper's Algorithm 2): fit the prediction network to one new human.

The default is the paper's letter. The robot plays ``adapt_episodes`` (25, i.e. 2,500 steps)
episodes with the new human; then the encoder takes plain gradient steps
theta <- theta - delta * grad L_pred (L_pred with its KL, on every window of those episodes as one
batch). The rate delta and the number of steps (1 to ``adapt_steps`` = 5) are chosen beforehand on
train humans only, with the paper's protocol (its D.2): for each of ``adapt_select_members``
members, a mini train set of ``adapt_episodes`` episodes that the steps fit and a mini evaluation
set of as many that scores them, so the step count is chosen on data the steps did not fit
(:func:`select_adaptation`). The paper's 1e-4 is among the candidate rates; the larger ones are
there because a plain step on a mean loss moves the weights by delta times a small gradient (a
loss summed over the 2,500 steps, which the paper may mean, has a gradient 2,500 times larger).

The paper is ambiguous in two places, so both readings of each are settings:

- ``adapt_schedule``: ``"batch"`` (D.2: after all 25 episodes, 1-5 steps) or ``"per-episode"``
  (Algorithm 2's loop: one step after each episode, on all the episodes so far, the next episode
  played with the updated network);
- ``adapt_parameters``: ``"encoder"`` (D.1 writes E_theta) or ``"decoder"`` (Algorithm 1 names the
  decoder D_theta; the policy does not read the decoder, so adapting it alone cannot change what the
  robot does), or ``"both"``.

The earlier variant and three safeguards beyond the paper stay as settings (measured in
docs/results.md): ``adapt_optimizer="adam"`` (a fresh Adam, whose first step moves every weight by
about the rate whatever the gradient) with ``adapt_step_rule="fit"`` (keep the step with the lowest
L_pred on the data it fit); ``adapt_select_by="return"`` (choose by the adapted policy's return on
the mini evaluation episodes, not adapting among the candidates); ``adapt_accept`` (keep an
adaptation only if the next ``adapt_episodes`` episodes' return is not lower: reads the reward at
test time, which Algorithm 2 does not); ``adapt_anchor_coeff`` (a trust region on the latent mean).

This module is the protocol (what is played, chosen and kept); the gradient steps themselves are
:mod:`learners.palm.prediction_steps`.
"""

from __future__ import annotations

import copy
import dataclasses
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

__all__ = ["OPTIMIZERS", "PARAMETERS", "SCHEDULES", "SELECTION_CRITERIA", "STEP_RULES", "PredictionAdapter", "adapter_for",
           "adapt_encoder", "chosen_config", "collect_prediction_data", "latent_shift", "loss_value", "optimize_encoder",
           "play_with_member", "select_adaptation"]

SCHEDULES = ("batch", "per-episode")  #: after all the episodes (D.2) / one step after each (Algorithm 2's loop)
STEP_RULES = ("held-out", "fit")  #: the step count chosen on held-out train-human data / the lowest loss on the data fit
SELECTION_CRITERIA = ("pred_loss", "return")  #: what the settings are chosen by on train humans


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


def adapter_for(policy: TrainedPolicy, config: Any, lr: float, seed: int) -> PredictionAdapter:
    """A :class:`PredictionAdapter` on ``policy`` at rate ``lr`` with the adaptation settings of
    ``config`` (KL weight, optimizer, parameters, anchor), its steps seeded by ``seed``."""
    return PredictionAdapter(policy, lr=lr, kl_coeff=config.kl_coeff, optimizer=config.adapt_optimizer,
                             parameters=config.adapt_parameters, anchor_coeff=config.adapt_anchor_coeff, seed=seed)


def _per_episode(policy: TrainedPolicy, population: HumanPopulation, member: Any, config: Any, lr: float,
                 data_seed: Callable[[int], int], steps_seed: int) -> tuple[TrainedPolicy, float]:
    """Algorithm 2's loop: play one episode with the network as it is, add its windows to all the
    episodes' so far, take one step on them; ``adapt_episodes`` times. The adapted policy and the
    mean return of the episodes played while adapting."""
    adapter = adapter_for(policy, config, lr, steps_seed)
    seen: list[TensorDict] = []
    returns = []
    current = adapter.snapshot()
    for episode in range(config.adapt_episodes):
        data, episode_return = play_with_member(current, population, member, 1, data_seed(episode))
        seen.append(data)
        returns.append(episode_return)
        adapter.step(torch.cat(seen))
        current = adapter.snapshot()
    everything = torch.cat(seen)
    before = loss_value(policy.model, everything, config.kl_coeff)  # the unadapted network: no drift to anchor
    current.adaptation = {"loss_before": before, "loss_after": adapter.value(everything), "steps": adapter.steps, "lr": lr,
                          **adapter.latent_shift(everything)}
    return current, float(np.mean(returns))


def _settings(config: Any) -> dict[str, Any]:
    return {"schedule": config.adapt_schedule, "optimizer": config.adapt_optimizer, "parameters": config.adapt_parameters,
            "step_rule": config.adapt_step_rule}


def _adapt(policy: TrainedPolicy, population: HumanPopulation, member: Any, config: Any, lr: float, steps: int,
           data_seed: int, steps_seed: int) -> tuple[TrainedPolicy, float]:
    """One adaptation as ``config`` says, at rate ``lr`` and ``steps`` steps (batch schedule); the
    adapted policy and the mean return of the episodes it was fit on."""
    if config.adapt_schedule == "per-episode":
        return _per_episode(policy, population, member, config, lr, lambda e: derive_seed(data_seed, "adaptation-data", e),
                            steps_seed)
    data, before = play_with_member(policy, population, member, config.adapt_episodes, data_seed)
    keep = "last" if config.adapt_step_rule == "held-out" else "lowest"
    adapted = descend(policy, data, lr, steps, config.kl_coeff, config.adapt_anchor_coeff, steps_seed,
                          config.adapt_optimizer, config.adapt_parameters, keep)
    return adapted, before


def adapt_encoder(policy: TrainedPolicy, population: HumanPopulation, member: Any, config: Any) -> TrainedPolicy:
    """Algorithm 2 on a copy of ``policy`` at ``config.adapt_lr`` (and, batch schedule, ``adapt_steps``
    steps: exactly, under the held-out rule; the lowest-loss of 1..adapt_steps under the fit rule).
    With ``adapt_accept``, the adapted copy then plays ``adapt_episodes`` more episodes with the human
    and is kept only if their mean return is at least that of the adaptation episodes (else an
    unadapted copy is returned, with the rejected adaptation's record)."""
    if config.adapt_lr <= 0 or (config.adapt_schedule == "batch" and config.adapt_steps <= 0):  # chosen not to adapt
        return copy_policy(policy, {"steps": 0, "lr": 0.0, **_settings(config)})
    adapted, before = _adapt(policy, population, member, config, config.adapt_lr, config.adapt_steps,
                             derive_seed(config.seed, "adaptation-data"), derive_seed(config.seed, "adaptation-steps"))
    adapted.adaptation.update(_settings(config))
    if config.adapt_accept and adapted.adaptation["steps"] > 0:
        _, after = play_with_member(adapted, population, member, config.adapt_episodes, derive_seed(config.seed, "adaptation-check"))
        adapted.adaptation.update(return_before=before, return_after=after, accepted=after >= before)
        if after < before:
            return copy_policy(policy, {"steps": 0, "lr": 0.0, "rejected": adapted.adaptation})
    return adapted


def _candidates(config: Any) -> list[tuple[float, int]]:
    """(rate, steps) pairs tried on train humans: with the batch schedule and the held-out rule every
    step count 1..adapt_steps per rate (all scored from one descent per rate); else one per rate (the
    fit rule or the schedule fixes the steps); (0, 0), not adapting, too when choosing by return."""
    rates = [lr for lr in config.adapt_lr_candidates if lr > 0]
    every_count = config.adapt_schedule == "batch" and config.adapt_step_rule == "held-out"
    pairs = [(lr, k) for lr in rates for k in (range(1, config.adapt_steps + 1) if every_count else (config.adapt_steps,))]
    return ([(0.0, 0)] if config.adapt_select_by == "return" else []) + pairs


def _name(lr: float, steps: int) -> str:
    return f"lr={lr:g},steps={steps}"


def select_adaptation(policy: TrainedPolicy, population: HumanPopulation, config: Any) -> dict[str, Any]:
    """Choose the adaptation's rate (and, batch schedule with the held-out rule, its step count) on
    D_train humans only, never D_test, as the paper's D.2 does: for each of the first
    ``adapt_select_members`` train members, adapt on a mini train set and score on a mini evaluation
    set of ``adapt_episodes`` episodes each. ``adapt_select_by="pred_loss"`` (the paper's): the lowest
    mean adaptation loss on the mini evaluation windows (played by the unadapted robot) wins;
    ``"return"``: the highest mean return of the adapted policy itself on the mini evaluation
    episodes, not adapting among the candidates. Returns the choice and every candidate's score."""
    by_return = config.adapt_select_by == "return"
    pairs = _candidates(config)
    base = copy.deepcopy(policy.model.encoder).eval()  # the unadapted encoder: the anchor of every candidate's score
    scores: dict[tuple[float, int], list[float]] = {pair: [] for pair in pairs}
    for index, member in enumerate(population.members("train")[: config.adapt_select_members]):
        train_seed, eval_seed = derive_seed(config.seed, "selection-train", index), derive_seed(config.seed, "selection-eval", index)
        steps_seed = derive_seed(config.seed, "selection-steps", index)
        mini_eval = None if by_return else collect_prediction_data(policy, population, member, config.adapt_episodes, eval_seed)

        def score(pair: tuple[float, int], adapted: TrainedPolicy) -> None:
            if by_return:
                scores[pair].append(play_with_member(adapted, population, member, config.adapt_episodes, eval_seed)[1])
            else:
                scores[pair].append(loss_value(adapted.model, mini_eval, config.kl_coeff, base, config.adapt_anchor_coeff))

        every_count = config.adapt_schedule == "batch" and config.adapt_step_rule == "held-out"
        mini_train = collect_prediction_data(policy, population, member, config.adapt_episodes, train_seed) if every_count else None
        if (0.0, 0) in scores:
            score((0.0, 0), copy_policy(policy, {"lr": 0.0, "steps": 0}))
        rates = sorted({lr for lr, _ in pairs if lr > 0})
        if every_count:
            for lr in rates:  # one descent per rate; every count scored on the mini evaluation set
                descend(policy, mini_train, lr, config.adapt_steps, config.kl_coeff, config.adapt_anchor_coeff, steps_seed,
                         config.adapt_optimizer, config.adapt_parameters, "last", each=lambda k, p, lr=lr: score((lr, k), p))
        else:
            for lr in rates:
                score((lr, config.adapt_steps), _adapt(policy, population, member, config, lr, config.adapt_steps, train_seed,
                                                       steps_seed)[0])
    means = {pair: float(np.mean(values)) for pair, values in scores.items()}
    lr, steps = (max if by_return else min)(means, key=means.get)
    return {"lr": lr, "steps": steps, "by": config.adapt_select_by, **_settings(config),
            ("eval_return" if by_return else "eval_loss"): {_name(*pair): value for pair, value in means.items()}}


def chosen_config(config: Any, choice: dict[str, Any]) -> Any:
    """``config`` with the rate and step count :func:`select_adaptation` chose."""
    return dataclasses.replace(config, adapt_lr=choice["lr"], adapt_steps=max(int(choice["steps"]), 0))
