"""Diagonal Gaussians, the one place their arithmetic is written (PALM's encoder and L_pred, VRNN's
per-step prior and posterior, RILI's partner and dynamics).

- :func:`gaussian_params`: a network output [..., 2k] as (mu, log sigma), log sigma clamped to
  [-10, 2] (so sigma stays in [4.5e-5, 7.4]: no overflow in exp, no zero variance);
- :func:`reparameterize`: z = mu + sigma * eps with eps from torch's RNG (gradients reach mu and sigma);
- :func:`kl_to_standard_normal`: KL(N(mu, sigma^2) || N(0, I)), summed over the last dim;
- :func:`kl_between`: KL(N(mu_q, sigma_q^2) || N(mu_p, sigma_p^2)), summed over the last dim.
"""

from __future__ import annotations

import torch

__all__ = ["LOG_SIGMA_RANGE", "gaussian_params", "kl_between", "kl_to_standard_normal", "reparameterize"]

LOG_SIGMA_RANGE = (-10.0, 2.0)  #: where log sigma is clamped


def gaussian_params(output: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(mu, log sigma) from the two halves of ``output``'s last dim, log sigma clamped to LOG_SIGMA_RANGE."""
    mu, log_sigma = output.chunk(2, dim=-1)
    return mu, log_sigma.clamp(*LOG_SIGMA_RANGE)


def reparameterize(mu: torch.Tensor, log_sigma: torch.Tensor) -> torch.Tensor:
    """A sample mu + sigma * eps, eps ~ N(0, I) drawn from torch's global RNG."""
    return mu + log_sigma.exp() * torch.randn_like(mu)


def kl_to_standard_normal(mu: torch.Tensor, log_sigma: torch.Tensor) -> torch.Tensor:
    """KL(N(mu, sigma^2) || N(0, I)) summed over the last dim: 0.5 sum(mu^2 + sigma^2 - 1 - log sigma^2)."""
    return 0.5 * (mu.pow(2) + (2 * log_sigma).exp() - 1.0 - 2 * log_sigma).sum(-1)


def kl_between(mu_q: torch.Tensor, log_sigma_q: torch.Tensor, mu_p: torch.Tensor, log_sigma_p: torch.Tensor) -> torch.Tensor:
    """KL(N(mu_q, sigma_q^2) || N(mu_p, sigma_p^2)) summed over the last dim:
    sum(log sigma_p - log sigma_q + (sigma_q^2 + (mu_q - mu_p)^2) / (2 sigma_p^2) - 1/2)."""
    var_q, var_p = (2 * log_sigma_q).exp(), (2 * log_sigma_p).exp()
    return (log_sigma_p - log_sigma_q + (var_q + (mu_q - mu_p).pow(2)) / (2 * var_p) - 0.5).sum(-1)
