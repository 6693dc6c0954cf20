"""The gate's familiarity classifier: is the person one of the own draw's people, or a stranger?

:class:`FamiliarityClassifier` reads the robot's history window (the entries the GRU reads: the
observation, the human's and the robot's actions; all-zero steps are the window's padding and stay
zero after the input normalization) and gives one logit, positive for the own draw's people.
:func:`fit_familiarity` collects its data by letting the trained GRUs play with the own draw's train
people (label 1) and with partner draws' (label 0), the scenes split between the GRUs in turn, keeps
the window of every other step (consecutive windows share all but one step), and fits it by binary
cross-entropy with Adam, each mini-batch half own and half strangers. It saves one checkpoint in
the gate's folder (:mod:`learners.rl.checkpoint`: safetensors, written atomically), with the fit's
figures in its ``extra`` and a one-row ``log.csv`` beside it (the fit's seconds).
"""

from __future__ import annotations

import dataclasses
import os
import time
from typing import Any, Sequence

import numpy as np
import torch
from torch import nn

from assistive_marl.randomness import derive_seed, generator
from learners.history import HistoryWindow
from learners.rl.checkpoint import checkpoint_extra, latest_pointer, load_checkpoint, save_checkpoint
from learners.rl.logger import MetricLog
from learners.rollout import Step, play_scenes

__all__ = ["FamiliarityClassifier", "FamiliarityNet", "fit_familiarity", "history_window", "load_familiarity"]

KEEP_EVERY = 2  #: windows of every other step go into the data


@dataclasses.dataclass(frozen=True)
class FamiliarityNet:
    entry_dim: int  #: obs + act_H + act_R
    window: int  #: steps read
    hidden: int  #: GRU hidden size


class FamiliarityClassifier(nn.Module):
    """window [B, w, entry] -> logit [B] (positive: the own draw's people), on normalized entries."""

    def __init__(self, net: FamiliarityNet) -> None:
        super().__init__()
        self.net = net
        self.window = net.window
        self.gru = nn.GRU(net.entry_dim, net.hidden, batch_first=True)
        self.head = nn.Linear(net.hidden, 1)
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
        return self.head(hidden[-1]).squeeze(-1)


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
    rng = generator(config.seed, "gate-data")
    picked = np.concatenate([rng.permutation(strangers) for _ in range(-(-config.gate_stranger_scenes // len(strangers)))])
    assign = np.concatenate([np.resize(own, config.gate_own_scenes), picked[: config.gate_stranger_scenes]])
    labels = np.array([0.0 if population.is_partner(members[i]) else 1.0 for i in assign], dtype=np.float32)
    return members, assign, labels


def collect_windows(config: Any, population: Any, drivers: Sequence[Any]) -> tuple[torch.Tensor, torch.Tensor]:
    """(windows [N, w, entry], labels [N]): every other step's window of the scenes of :func:`_scenes`,
    scene j driven by ``drivers[j % len(drivers)]``."""
    members, assign, labels = _scenes(config, population)
    windows, targets = [], []
    for d, driver in enumerate(drivers):
        scenes = np.arange(d, len(assign), len(drivers))
        recorder = _Recorder(driver, config.gate_window)

        def keep(step: Step, part: slice, scenes: np.ndarray = scenes, recorder: _Recorder = recorder) -> None:
            if step.t % KEEP_EVERY == KEEP_EVERY - 1:
                windows.append(recorder.last)
                targets.append(torch.as_tensor(labels[scenes[part]]))

        play_scenes(population, members, recorder, assign[scenes], seed=derive_seed(config.seed, "gate-rollout", d), on_step=keep)
    return torch.cat(windows), torch.cat(targets)


def fit_familiarity(config: Any, population: Any, drivers: Sequence[Any], directory: str) -> FamiliarityClassifier:
    """Collect the data with ``drivers`` (trained policies), fit the classifier, save it in ``directory``."""
    started = time.perf_counter()
    windows, labels = collect_windows(config, population, drivers)
    collected = time.perf_counter()
    with torch.random.fork_rng():  # the classifier's initial weights, from its own stream; the global RNG is left as it was
        torch.manual_seed(derive_seed(config.seed, "gate-batches", 0))
        classifier = FamiliarityClassifier(FamiliarityNet(windows.shape[-1], config.gate_window, config.gate_hidden))
    classifier.set_normalization(windows)
    optimizer = torch.optim.Adam(classifier.parameters(), lr=config.gate_lr)
    batches = torch.Generator().manual_seed(derive_seed(config.seed, "gate-batches", 1))
    own, strangers = torch.nonzero(labels > 0.5).squeeze(-1), torch.nonzero(labels < 0.5).squeeze(-1)
    half = config.gate_batch // 2
    losses = []
    for _ in range(config.gate_iterations):
        rows = torch.cat([own[torch.randint(len(own), (half,), generator=batches)],
                          strangers[torch.randint(len(strangers), (half,), generator=batches)]])
        loss = nn.functional.binary_cross_entropy_with_logits(classifier(windows[rows]), labels[rows])
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(float(loss.detach()))
    classifier.eval()
    with torch.no_grad():
        called_own = torch.cat([classifier(windows[i : i + 4096]) for i in range(0, len(windows), 4096)]) >= 0
    figures = {"windows_own": int(len(own)), "windows_strangers": int(len(strangers)),
               "final_loss": float(np.mean(losses[-50:])),  # the last 50 steps' mean
               "train_own_called_own": float(called_own[own].float().mean()),
               "train_strangers_called_own": float(called_own[strangers].float().mean()),
               "collect_seconds": round(collected - started, 1), "fit_seconds": round(time.perf_counter() - collected, 1)}
    save_checkpoint(directory, config.gate_iterations, {"classifier": classifier}, {},
                    {"net": dataclasses.asdict(classifier.net), "figures": figures})
    log = MetricLog(os.path.join(directory, "log.csv"))
    log.log(config.gate_iterations, {"loss": figures["final_loss"], "seconds": time.perf_counter() - started})
    log.close()
    return classifier


def load_familiarity(directory: str) -> FamiliarityClassifier | None:
    """The saved classifier of ``directory``, or None where none has been saved."""
    if latest_pointer(directory) is None:
        return None
    classifier = FamiliarityClassifier(FamiliarityNet(**checkpoint_extra(directory)["net"]))
    load_checkpoint(directory, {"classifier": classifier}, {}, restore_rng=False)
    return classifier.eval()
