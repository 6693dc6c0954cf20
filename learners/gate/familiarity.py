"""The gate's familiarity classifier: is the person one of the own draw's people, or a stranger?

:class:`FamiliarityClassifier` reads the robot's history window (the entries the GRU reads: the
observation, the human's and the robot's actions; all-zero steps are the window's padding and stay
zero after the input normalization) and gives one logit, positive for the own draw's people.
:func:`fit_familiarity` collects its data by letting the trained GRUs play with the own draw's train
people (label 1) and with partner draws' (label 0), the scenes split between the GRUs in turn, keeps
the window of every other step (consecutive windows share all but one step), and fits it by binary
cross-entropy with Adam, each mini-batch half own and half strangers. With ``gate_labels="return"``
the label is not whose person it is but which GRU scored more: every scene is played by both GRUs
from the same start, its windows (from both) are labelled 1 where the own GRU's return is at least
the strangers' GRU's, and mini-batches draw windows in proportion to the scene's return gap, so the
fit minimizes the return the choice loses rather than the people it misnames. It saves one checkpoint in
the gate's folder (:mod:`learners.rl.checkpoint`: safetensors, written atomically), with the fit's
figures in its ``extra`` and a one-row ``log.csv`` beside it (the fit's seconds). "The GRUs" here are
the gate's two members: ``rma-gate``'s are two RMA runs.
"""

from __future__ import annotations

import dataclasses
import os
import time
from typing import Any, Callable, Sequence

import numpy as np
import torch
from torch import nn

from assistive_marl.randomness import derive_seed, generator
from learners.history import HistoryWindow
from learners.rl.checkpoint import checkpoint_extra, latest_pointer, load_checkpoint, save_checkpoint
from learners.rl.logger import MetricLog
from learners.rollout import Step, play_scenes
from learners.trainer import training_seed

__all__ = ["FamiliarityClassifier", "FamiliarityNet", "fit_familiarity", "history_window", "load_familiarity"]

KEEP_EVERY = 2  #: windows of every other step go into the data


@dataclasses.dataclass(frozen=True)
class FamiliarityNet:
    entry_dim: int  #: obs + act_H + act_R
    window: int  #: steps read
    hidden: int  #: GRU hidden size
    outputs: int = 1  #: logits: 1 (own people, or the own member better), or one per member (``conv-gate``)


class FamiliarityClassifier(nn.Module):
    """window [B, w, entry] -> logit [B] (positive: the own draw's people), on normalized entries; with
    ``net.outputs`` K > 1, logits [B, K] (one per member)."""

    def __init__(self, net: FamiliarityNet) -> None:
        super().__init__()
        self.net = net
        self.window = net.window
        self.gru = nn.GRU(net.entry_dim, net.hidden, batch_first=True)
        self.head = nn.Linear(net.hidden, net.outputs)
        self.register_buffer("mean", torch.zeros(net.entry_dim))
        self.register_buffer("std", torch.ones(net.entry_dim))

    def set_normalization(self, windows: torch.Tensor) -> None:
        """Mean and spread of the real (non-padding) entries of ``windows`` [N, w, entry]."""
        entries = windows.reshape(-1, windows.shape[-1])
        entries = entries[entries.abs().sum(-1) > 0]
        self.mean.copy_(entries.mean(0))
        self.std.copy_(entries.std(0).clamp_min(1e-3))

    def forward(self, window: torch.Tensor) -> torch.Tensor:
        real = (window.abs().sum(-1, keepdim=True) > 0).to(window.dtype)
        _, hidden = self.gru((window - self.mean) / self.std * real)
        logits = self.head(hidden[-1])
        return logits.squeeze(-1) if self.net.outputs == 1 else logits


def history_window(policy: Any, num_envs: int, steps: int) -> HistoryWindow:
    """A window of ``steps`` steps of the entries a trained policy's model reads, for ``num_envs`` scenes."""
    c = policy.model.net_config
    return HistoryWindow(num_envs, steps, c.obs_dim, c.human_act_dim, c.robot_act_dim)


class _Recorder:
    """A trained policy acting, while the gate's own window of its history is kept at every step."""

    def __init__(self, policy: Any, window: int) -> None:
        self.policy, self.window_steps = policy, window
        self.window: HistoryWindow | None = None
        self.last: torch.Tensor | None = None

    def attach(self, env: Any) -> None:
        self.policy.attach(env)

    def reset(self, num_envs: int) -> None:
        self.window = history_window(self.policy, num_envs, self.window_steps)
        self.policy.reset(num_envs)

    def act(self, observation: np.ndarray) -> np.ndarray:
        if self.window is None or observation.shape[0] != self.window.buffer.shape[0]:
            self.reset(observation.shape[0])
        self.last = self.window.push(torch.as_tensor(observation, dtype=torch.float32))
        return self.policy.act(observation)

    def observe(self, human_action: np.ndarray, robot_action: np.ndarray) -> None:
        self.window.record(torch.as_tensor(human_action, dtype=torch.float32), torch.as_tensor(robot_action, dtype=torch.float32))
        self.policy.observe(human_action, robot_action)

    def latent(self) -> None:
        return None


def _scenes(config: Any, population: Any) -> tuple[list[Any], np.ndarray, np.ndarray]:
    """(members, assign, labels): ``gate_own_scenes`` scenes cycling the own draw's train people, then
    ``gate_stranger_scenes`` with partner draws' train people drawn without replacement (cycling when fewer)."""
    members = population.members("train")
    own = [i for i, m in enumerate(members) if not population.is_partner(m)]
    strangers = np.array([i for i, m in enumerate(members) if population.is_partner(m)])
    if not own or not len(strangers):
        raise ValueError(f"gate: expected train people of the own draw and of partner draws, got {len(own)} and {len(strangers)}")
    rng = generator(training_seed(config), "gate-data")
    picked = np.concatenate([rng.permutation(strangers) for _ in range(-(-config.gate_stranger_scenes // len(strangers)))])
    assign = np.concatenate([np.resize(own, config.gate_own_scenes), picked[: config.gate_stranger_scenes]])
    labels = np.array([0.0 if population.is_partner(members[i]) else 1.0 for i in assign], dtype=np.float32)
    return members, assign, labels


def collect_windows(config: Any, population: Any, drivers: Sequence[Any]) -> tuple[torch.Tensor, torch.Tensor]:
    """(windows [N, w, entry], labels [N]): every other step's window of the scenes of :func:`_scenes`,
    scene j driven by ``drivers[j % len(drivers)]``; labels 1 for the own draw's people."""
    members, assign, labels = _scenes(config, population)
    windows, targets = [], []
    for d, driver in enumerate(drivers):
        scenes = np.arange(d, len(assign), len(drivers))
        got, _ = _play(population, members, driver, assign[scenes], config.gate_window, derive_seed(training_seed(config), "gate-rollout", d))
        windows += [window for _, window in got]
        targets += [torch.as_tensor(labels[scenes[rows]]) for rows, _ in got]
    return torch.cat(windows), torch.cat(targets)


def collect_return_windows(config: Any, population: Any, own: Any, strangers: Any) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """(windows [N, w, entry], labels [N], weights [N], people [N]): every scene of :func:`_scenes` played
    by both GRUs from the same start (one seed), every other step's window of both; a window's label is
    1 where its scene's own-GRU return is at least the strangers' GRU's, its weight that return gap,
    ``people`` 1 for the own draw's people."""
    members, assign, people = _scenes(config, population)
    seed = derive_seed(training_seed(config), "gate-rollout", 0)
    played = [_play(population, members, driver, assign, config.gate_window, seed) for driver in (own, strangers)]
    gap = played[0][1] - played[1][1]  # [scenes] own GRU's return - strangers' GRU's
    windows, labels, weights, owners = [], [], [], []
    for got, _ in played:
        for rows, window in got:
            windows.append(window)
            labels.append(torch.as_tensor((gap[rows] >= 0).astype(np.float32)))
            weights.append(torch.as_tensor(np.abs(gap[rows]), dtype=torch.float32))
            owners.append(torch.as_tensor(people[rows]))
    return torch.cat(windows), torch.cat(labels), torch.cat(weights), torch.cat(owners)


def _play(population: Any, members: list[Any], driver: Any, assign: np.ndarray, window: int,
          seed: int, keep_every: int = KEEP_EVERY, at_step: int | None = None) -> tuple[list[tuple[np.ndarray, torch.Tensor]], np.ndarray]:
    """``driver`` plays the scenes ``assign``: ([(scene rows, windows)] of every ``keep_every``-th step, or of step
    ``at_step`` only (one past the episode: none), [scenes] returns)."""
    recorder, got, returns, rows = _Recorder(driver, window), [], np.zeros(len(assign)), np.arange(len(assign))

    def keep(step: Step, part: slice) -> None:
        returns[part] += step.reward
        if (step.t == at_step) if at_step is not None else (step.t % keep_every == keep_every - 1):
            got.append((rows[part], recorder.last))

    play_scenes(population, members, recorder, assign, seed=seed, on_step=keep)
    return got, returns


def fit_familiarity(config: Any, population: Any, drivers: Sequence[Any], directory: str) -> FamiliarityClassifier:
    """Collect the data with ``drivers`` (trained policies), fit the classifier, save it in ``directory``."""
    if config.gate_labels not in ("people", "return"):
        raise ValueError(f"gate: one classifier is fitted by 'people' or by 'return' labels, got gate_labels={config.gate_labels!r}")
    started = time.perf_counter()
    if config.gate_labels == "return":
        windows, labels, weights, people = collect_return_windows(config, population, *drivers)
    else:
        windows, labels = collect_windows(config, population, drivers)
        weights, people = None, labels
    if weights is not None and not weights.sum() > 0:
        raise ValueError("gate: the two GRUs scored the same on every scene of the classifier's data; "
                         "expected a return gap to learn from (gate_labels='return')")
    collected = time.perf_counter()
    classifier = new_classifier(config, windows)
    batches = torch.Generator().manual_seed(derive_seed(training_seed(config), "gate-batches", 1))
    own, strangers = torch.nonzero(people > 0.5).squeeze(-1), torch.nonzero(people < 0.5).squeeze(-1)
    half = config.gate_batch // 2

    def draw_rows() -> torch.Tensor:
        if weights is None:  # half own people, half strangers
            return torch.cat([own[torch.randint(len(own), (half,), generator=batches)],
                              strangers[torch.randint(len(strangers), (half,), generator=batches)]])
        return torch.multinomial(weights, config.gate_batch, replacement=True, generator=batches)  # by the return at stake

    losses = adam_fit(config, classifier, windows, labels, draw_rows, nn.functional.binary_cross_entropy_with_logits)
    with torch.no_grad():
        called_own = torch.cat([classifier(windows[i : i + 4096]) for i in range(0, len(windows), 4096)]) >= 0
    figures = {"windows_own": int(len(own)), "windows_strangers": int(len(strangers)),
               "final_loss": float(np.mean(losses[-50:])),  # the last 50 steps' mean
               "train_own_called_own": float(called_own[own].float().mean()),
               "train_strangers_called_own": float(called_own[strangers].float().mean()),
               "labels": config.gate_labels,
               "collect_seconds": round(collected - started, 1), "fit_seconds": round(time.perf_counter() - collected, 1)}
    if weights is not None:  # the share of the return at stake that the classifier's choice keeps, on its data
        figures["train_gap_chosen"] = float((weights * (called_own.float() == labels).float()).sum() / weights.sum())
        figures["own_gru_better_own_people"] = float((labels[own] > 0.5).float().mean())
        figures["own_gru_better_strangers"] = float((labels[strangers] > 0.5).float().mean())
    save_classifier(config, classifier, figures, directory, started)
    return classifier


def new_classifier(config: Any, windows: torch.Tensor, outputs: int = 1) -> FamiliarityClassifier:
    """A classifier of ``config``'s window and width over ``windows``' entries, its initial weights from its own
    seeded stream (the global RNG is left as it was), normalized on ``windows``."""
    with torch.random.fork_rng():
        torch.manual_seed(derive_seed(training_seed(config), "gate-batches", 0))
        classifier = FamiliarityClassifier(FamiliarityNet(windows.shape[-1], config.gate_window, config.gate_hidden, outputs))
    classifier.set_normalization(windows)
    return classifier


def adam_fit(config: Any, classifier: FamiliarityClassifier, windows: torch.Tensor, targets: torch.Tensor,
             draw_rows: Callable[[], torch.Tensor], loss: Callable[[torch.Tensor, torch.Tensor], torch.Tensor]) -> list[float]:
    """``config.gate_iterations`` Adam steps of ``loss(classifier(windows[rows]), targets[rows])``, ``rows`` drawn
    anew each step; the steps' losses."""
    optimizer = torch.optim.Adam(classifier.parameters(), lr=config.gate_lr)
    losses = []
    for _ in range(config.gate_iterations):
        rows = draw_rows()
        value = loss(classifier(windows[rows]), targets[rows])
        optimizer.zero_grad()
        value.backward()
        optimizer.step()
        losses.append(float(value.detach()))
    classifier.eval()
    return losses


def save_classifier(config: Any, classifier: FamiliarityClassifier, figures: dict[str, Any], directory: str,
                    started: float) -> None:
    """The fitted classifier in ``directory`` (its net and ``figures`` in the checkpoint's extra) and a one-row
    ``log.csv`` beside it: the fit's loss and its seconds since ``started``."""
    save_checkpoint(directory, config.gate_iterations, {"classifier": classifier}, {},
                    {"net": dataclasses.asdict(classifier.net), "figures": figures})
    log = MetricLog(os.path.join(directory, "log.csv"))
    log.log(config.gate_iterations, {"loss": figures["final_loss"], "seconds": time.perf_counter() - started})
    log.close()


def load_familiarity(directory: str) -> FamiliarityClassifier | None:
    """The saved classifier of ``directory``, or None where none has been saved."""
    if latest_pointer(directory) is None:
        return None
    classifier = FamiliarityClassifier(FamiliarityNet(**checkpoint_extra(directory)["net"]))
    load_checkpoint(directory, {"classifier": classifier}, {}, restore_rng=False)
    return classifier.eval()
