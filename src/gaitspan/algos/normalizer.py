"""Empirical (running) observation normalisation."""

from __future__ import annotations

import torch
from torch import nn


class EmpiricalNormalizer(nn.Module):
    """Running mean/variance over everything passed to `update`, merged batch-wise (Chan et al.).

    `forward` returns (x - mean) / (std + eps) clipped to [-clip, clip]. State lives in buffers so it is in
    `state_dict` (checkpointed with the agent).
    """

    def __init__(self, size: int, eps: float = 1e-2, clip: float = 10.0) -> None:
        super().__init__()
        self.eps, self.clip = eps, clip
        self.register_buffer("mean", torch.zeros(size))
        self.register_buffer("var", torch.ones(size))
        self.register_buffer("count", torch.zeros((), dtype=torch.long))

    @property
    def std(self) -> torch.Tensor:
        """Running standard deviation, sqrt(var)."""
        return self.var.sqrt()

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        """Merge the rows of ``x`` (any leading shape, last axis ``size``) into the running mean and variance."""
        x = x.reshape(-1, self.mean.shape[0]).float()
        batch_count = x.shape[0]
        if batch_count == 0:
            return
        batch_mean = x.mean(0)
        batch_var = x.var(0, unbiased=False)
        old_count = self.count.to(torch.float64)
        total = old_count + batch_count
        # Fractions in float64 so long runs (1e9+ samples) do not lose the new batch's weight.
        new_weight = (batch_count / total).float()
        old_weight = (old_count / total).float()
        delta = batch_mean - self.mean
        self.mean.add_(delta * new_weight)
        self.var.copy_(old_weight * self.var + new_weight * batch_var + delta.square() * old_weight * new_weight)
        self.count.add_(batch_count)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(x - mean) / (std + eps), clipped to [-clip, clip]."""
        return ((x - self.mean) / (self.std + self.eps)).clamp(-self.clip, self.clip)
