"""History windows of a scripted population for the task-inference learners' tests (``belief``, ``bayes``):
each scene's human pushes at its task vector with Gaussian noise."""

from __future__ import annotations

import torch

OBS, HUMAN, ROBOT, TASK = 3, 2, 2, 2  #: the windows' sizes: observation, human action, robot action, task


def planted_windows(batch: int, window: int, generator: torch.Generator, filled: torch.Tensor | None = None, noise: float = 0.5,
                    low: float = -1.0, high: float = 1.0) -> tuple[torch.Tensor, torch.Tensor]:
    """(windows [batch, window, OBS + HUMAN + ROBOT], tasks [batch, TASK]): tasks uniform in [low, high], the
    human's pushes task + noise, observations and robot actions standard normal; the first ``window - filled``
    entries of a window zero (the padding before an episode's first steps; ``filled`` drawn in 1..window when None)."""
    task = low + (high - low) * torch.rand(batch, TASK, generator=generator)
    if filled is None:
        filled = torch.randint(1, window + 1, (batch,), generator=generator)
    history = torch.zeros(batch, window, OBS + HUMAN + ROBOT)
    history[:, :, :OBS] = torch.randn(batch, window, OBS, generator=generator)
    history[:, :, OBS:OBS + HUMAN] = task[:, None] + noise * torch.randn(batch, window, HUMAN, generator=generator)
    history[:, :, OBS + HUMAN:] = torch.randn(batch, window, ROBOT, generator=generator)
    keep = torch.arange(window)[None, :] >= (window - filled)[:, None]
    return history * keep[..., None], task
