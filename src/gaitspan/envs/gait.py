"""The per-foot gait clock of the released seeds (Holosoma convention).

Phases start at (0, pi) for (left, right), advance by 2 pi dt / period per control step and are wrapped
to [-pi, pi). While the command norm is below 0.01 both are held at pi (standing); when motion resumes
they restart at (0, pi). ``cycles`` counts unwrapped gait cycles since the last restart, which GaitWave
needs to build phase accumulators at other rates without a jump at the wrap.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch

from gaitspan.envs.math import wrap_to_pi

STANDING_THRESHOLD = 0.01
PHASE_OFFSET = (0.0, math.pi)


class GaitClock:
    """Per-env gait clock: unwrapped cycles advanced by dt / period each control step, held at 0 while the
    command is a stand (|command| < STANDING_THRESHOLD); `phase` gives the (left, right) phases, pi apart."""
    def __init__(self, num_envs: int, dt: float, device, period: float = 1.0):
        self.dt = dt
        self.offset = torch.tensor(PHASE_OFFSET, device=device)
        self.period = torch.full((num_envs,), period, device=device)
        self.cycles = torch.zeros(num_envs, device=device)  # unwrapped, in gait cycles
        self.standing = torch.ones(num_envs, dtype=torch.bool, device=device)

    @property
    def phase(self) -> torch.Tensor:
        """(N, 2) left/right phases in [-pi, pi); pi for both while standing."""
        moving = wrap_to_pi(2 * math.pi * self.cycles[:, None] + self.offset)
        return torch.where(self.standing[:, None], torch.full_like(moving, math.pi), moving)

    def reset(self, ids: torch.Tensor, command: torch.Tensor) -> None:
        """Restart the clocks of ``ids`` at cycle 0, standing where their (N, 3) ``command`` is a stand."""
        self.cycles[ids] = 0.0
        self.standing[ids] = torch.linalg.norm(command[ids], dim=1) < STANDING_THRESHOLD

    def advance(self, command: torch.Tensor) -> None:
        """One control step, given the (N, 3) command that is active for the next step."""
        standing = torch.linalg.norm(command, dim=1) < STANDING_THRESHOLD
        restarted = self.standing & ~standing
        self.cycles = torch.where(standing | restarted, torch.zeros_like(self.cycles), self.cycles + self.dt / self.period)
        self.standing = standing


def scaled_phases(cycles: torch.Tensor, standing: torch.Tensor, scales: Sequence[float] | torch.Tensor) -> torch.Tensor:
    """(N, K, 2) left/right phases in [-pi, pi) per scale: wrap(2 pi rho_k cycles + (0, pi)); pi while standing."""
    rho = torch.as_tensor(scales, dtype=cycles.dtype, device=cycles.device)
    offset = torch.tensor(PHASE_OFFSET, dtype=cycles.dtype, device=cycles.device)
    # (2 pi rho) * cycles, in this order, so that rho = 1 reproduces GaitClock.phase bit for bit.
    moving = wrap_to_pi((2 * math.pi * rho)[None, :, None] * cycles[:, None, None] + offset)
    return torch.where(standing[:, None, None], torch.full_like(moving, math.pi), moving)


def wave_phase_features(phases: torch.Tensor) -> torch.Tensor:
    """(N, K, 2) phases -> (N, 4K) observation block: for each scale k, (sin L, sin R, cos L, cos R).

    Per scale the order is the seed layout's own (sin_phase then cos_phase, each (left, right)).
    """
    return torch.cat([torch.sin(phases), torch.cos(phases)], dim=-1).flatten(-2)


def split_wave_phase_features(features: torch.Tensor, num_scales: int) -> tuple[torch.Tensor, torch.Tensor]:
    """(..., 4K) block -> sin (..., K, 2) and cos (..., K, 2)."""
    per_scale = features.unflatten(-1, (num_scales, 4))
    return per_scale[..., 0:2], per_scale[..., 2:4]


def mirror_wave_phase_features(features: torch.Tensor) -> torch.Tensor:
    """Left/right mirror image of the block (swap L and R of every sin and cos), for symmetry augmentation."""
    per_pair = features.unflatten(-1, (features.shape[-1] // 2, 2))
    return per_pair.flip(-1).flatten(-2)


# ------------------------------------------------------------------------------------------ the memory
