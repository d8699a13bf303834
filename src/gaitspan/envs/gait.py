"""The per-foot gait clock of the released seeds (Holosoma convention).

Phases start at (0, pi) for (left, right), advance by 2 pi dt / period per control step and are wrapped
to [-pi, pi). While the command norm is below 0.01 both are held at pi (standing); when motion resumes
they restart at (0, pi). ``cycles`` counts unwrapped gait cycles since the last restart, which GaitWave
needs to build phase accumulators at other rates without a jump at the wrap.
"""

from __future__ import annotations

import math

import torch

from gaitspan.envs.math import wrap_to_pi

STANDING_THRESHOLD = 0.01
PHASE_OFFSET = (0.0, math.pi)


class GaitClock:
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
        self.cycles[ids] = 0.0
        self.standing[ids] = torch.linalg.norm(command[ids], dim=1) < STANDING_THRESHOLD

    def advance(self, command: torch.Tensor) -> None:
        """One control step, given the (N, 3) command that is active for the next step."""
        standing = torch.linalg.norm(command, dim=1) < STANDING_THRESHOLD
        restarted = self.standing & ~standing
        self.cycles = torch.where(standing | restarted, torch.zeros_like(self.cycles), self.cycles + self.dt / self.period)
        self.standing = standing
