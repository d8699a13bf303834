"""Actor and distributional critic networks for FastSAC, plus small math helpers.

The actor contract (what FastSAC needs from any actor): a plain actor is
    forward(obs_normalised) -> (mean, log_std)
the pre-tanh Gaussian (log_std already inside the configured bounds; FastSAC clamps again as a safety net).
A `ComposedActor` (GaitSpan's) declares `forward_parts(obs_norm, obs_raw)` instead: a deterministic base
action plus a residual of bounded range, and it receives raw observations beside the normalised ones.
An auxiliary actor loss (GaitSpan's coefficient anchor) is handed to the learner (``auxiliary_loss=``), which
calls it with the actor's input (normalised, or normalised and raw) and adds it to the actor loss.
Both learners' ``explore(obs, priv)`` return ``(actions, parts)``: the composed actor's parts of that very
pass (None for a plain actor), which the runner hands to ``env.step(actions, parts)``.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Protocol, runtime_checkable

import torch
from torch import nn


@runtime_checkable
class ComposedActor(Protocol):
    """An actor whose action is a deterministic base plus a bounded stochastic residual (GaitSpan's).

    ``forward_parts(obs_norm, obs_raw)`` returns at least: "a_wave" (N, A) the base action in raw units
    (differentiable in its learned parts), "mean" / "log_std" (N, A) of the residual's pre-tanh Gaussian, and
    "residual_scale" (N, A) the residual's bound around a_wave (or None: the whole action box). Learners
    pass it (normalised, raw) observations: it holds a frozen policy that must see raw ones.
    """

    def forward_parts(self, obs_norm: torch.Tensor, obs_raw: torch.Tensor) -> dict: ...


def mlp(
    in_dim: int,
    hidden_dims: Sequence[int],
    out_dim: int | None,
    layer_norm: bool = True,
    activation: type[nn.Module] = nn.SiLU,
) -> nn.Sequential:
    """Linear -> [LayerNorm] -> activation per hidden layer, then an optional linear output layer."""
    layers: list[nn.Module] = []
    last = in_dim
    for width in hidden_dims:
        layers.append(nn.Linear(last, width))
        if layer_norm:
            layers.append(nn.LayerNorm(width))
        layers.append(activation())
        last = width
    if out_dim is not None:
        layers.append(nn.Linear(last, out_dim))
    return nn.Sequential(*layers)


class GaussianActor(nn.Module):
    """MLP trunk with a mean head and a bounded log-std head (tanh-rescaled into [log_std_min, log_std_max])."""

    def __init__(
        self,
        num_obs: int,
        num_actions: int,
        hidden_dims: Sequence[int] = (512, 256, 128),
        layer_norm: bool = True,
        log_std_min: float = -5.0,
        log_std_max: float = 0.0,
    ) -> None:
        super().__init__()
        self.log_std_min = log_std_min
        self.log_std_max = log_std_max
        self.trunk = mlp(num_obs, hidden_dims, None, layer_norm)
        self.mean_head = nn.Linear(hidden_dims[-1], num_actions)
        self.log_std_head = nn.Linear(hidden_dims[-1], num_actions)
        # Zero heads: the first policy acts at the centre of the action box with a mid-range std.
        for head in (self.mean_head, self.log_std_head):
            nn.init.zeros_(head.weight)
            nn.init.zeros_(head.bias)

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(mean, log_std)``, (N, A) each, for normalised observations; log_std lies in [log_std_min, log_std_max]."""
        features = self.trunk(obs)
        mean = self.mean_head(features)
        unit = torch.tanh(self.log_std_head(features))  # smooth bound, no dead gradient like clamp
        log_std = self.log_std_min + 0.5 * (self.log_std_max - self.log_std_min) * (unit + 1.0)
        return mean, log_std


class DistributionalCritic(nn.Module):
    """An ensemble of categorical Q networks Z_i(s, a) over a fixed support of atoms."""

    def __init__(
        self,
        num_obs: int,
        num_actions: int,
        hidden_dims: Sequence[int] = (768, 384, 192),
        num_atoms: int = 101,
        v_min: float = -20.0,
        v_max: float = 20.0,
        num_critics: int = 2,
        layer_norm: bool = True,
    ) -> None:
        super().__init__()
        self.v_min, self.v_max, self.num_atoms = v_min, v_max, num_atoms
        self.q_nets = nn.ModuleList(
            mlp(num_obs + num_actions, hidden_dims, num_atoms, layer_norm) for _ in range(num_critics)
        )
        self.register_buffer("support", torch.linspace(v_min, v_max, num_atoms))

    def forward(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Logits, shape (num_critics, B, num_atoms)."""
        x = torch.cat([obs, actions], dim=-1)
        return torch.stack([q(x) for q in self.q_nets], dim=0)

    def expected_q(self, logits: torch.Tensor) -> torch.Tensor:
        """Mean of each categorical distribution, shape (num_critics, B)."""
        return (torch.softmax(logits.float(), dim=-1) * self.support).sum(-1)


def project_categorical(
    probs: torch.Tensor, target_atoms: torch.Tensor, v_min: float, v_max: float
) -> torch.Tensor:
    """Project a distribution with mass `probs` (B, K) sitting at `target_atoms` (B, K) onto the fixed
    support linspace(v_min, v_max, K) by linear interpolation between neighbouring atoms (C51).

    Mass is conserved exactly; the mean is preserved whenever the target atoms lie inside [v_min, v_max].
    """
    num_atoms = probs.shape[-1]
    delta = (v_max - v_min) / (num_atoms - 1)
    position = (target_atoms.clamp(v_min, v_max) - v_min) / delta  # fractional atom index in [0, K-1]
    lower = position.floor().clamp(0, num_atoms - 1)
    upper_weight = position - lower  # 0 when the target sits exactly on an atom
    lower_idx = lower.long()
    upper_idx = (lower_idx + 1).clamp(max=num_atoms - 1)
    projected = torch.zeros_like(probs)
    projected.scatter_add_(-1, lower_idx, probs * (1.0 - upper_weight))
    projected.scatter_add_(-1, upper_idx, probs * upper_weight)
    return projected


@torch.no_grad()
def polyak_update(target: Iterable[torch.Tensor], source: Iterable[torch.Tensor], tau: float) -> None:
    """target <- (1 - tau) * target + tau * source, in place."""
    target_list, source_list = list(target), list(source)
    torch._foreach_lerp_(target_list, source_list, tau)


def action_box(num_actions: int, low: torch.Tensor | None, high: torch.Tensor | None,
               device: torch.device) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """(low, high, scale, bias) of the action box on ``device``; [-1, 1] per joint where a side is not given.
    A squashed action is bias + scale * tanh(u)."""
    low_t = torch.full((num_actions,), -1.0) if low is None else torch.as_tensor(low).float()
    high_t = torch.full((num_actions,), 1.0) if high is None else torch.as_tensor(high).float()
    low_t, high_t = low_t.to(device), high_t.to(device)
    return low_t, high_t, (high_t - low_t) / 2, (high_t + low_t) / 2
