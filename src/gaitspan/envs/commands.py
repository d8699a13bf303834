"""Velocity commands: ranges, standing probability, and the high-speed sampling bias ramp."""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass
class CommandConfig:
    lin_vel_x: tuple[float, float] = (-1.0, 1.0)  # m/s
    lin_vel_y: tuple[float, float] = (-1.0, 1.0)  # m/s
    ang_vel_yaw: tuple[float, float] = (-1.0, 1.0)  # rad/s
    resample_s: float = 10.0
    standing_prob: float = 0.2
    # High-speed bias (paper, General Training Setup): forward speed = lo + (hi - lo) * u**(1/p), u ~ U(0, 1),
    # with p ramping linearly from bias_start to bias_end over the first bias_ramp_frac of training.
    # p = 1 is uniform; p > 1 concentrates mass near the top of the range. Off (p = 1) for walking seeds.
    bias_start: float = 1.0
    bias_end: float = 1.0
    bias_ramp_frac: float = 0.95
    heading_free: bool = True  # yaw rate sampled directly (no heading controller)

    @staticmethod
    def growth(max_speed: float = 2.2) -> "CommandConfig":
        """GaitSpan's growth range: forward [0, max_speed] with the 1.0 -> 2.6 bias ramp."""
        return CommandConfig(
            lin_vel_x=(0.0, max_speed), lin_vel_y=(-0.3, 0.3), ang_vel_yaw=(-0.5, 0.5), bias_start=1.0, bias_end=2.6
        )


def bias_exponent(cfg: CommandConfig, progress: float) -> float:
    """Sampling-bias exponent at training progress in [0, 1]."""
    frac = min(max(progress / cfg.bias_ramp_frac, 0.0), 1.0) if cfg.bias_ramp_frac > 0 else 1.0
    return cfg.bias_start + (cfg.bias_end - cfg.bias_start) * frac


def sample_commands(cfg: CommandConfig, n: int, progress: float, generator: torch.Generator) -> torch.Tensor:
    """(n, 3) commands (vx, vy, yaw rate) on the generator's device; a ``standing_prob`` share is exactly zero."""
    u = torch.rand(n, 4, generator=generator)
    p = bias_exponent(cfg, progress)
    lo, hi = cfg.lin_vel_x
    vx = lo + (hi - lo) * u[:, 0] ** (1.0 / p)
    vy = cfg.lin_vel_y[0] + (cfg.lin_vel_y[1] - cfg.lin_vel_y[0]) * u[:, 1]
    yaw = cfg.ang_vel_yaw[0] + (cfg.ang_vel_yaw[1] - cfg.ang_vel_yaw[0]) * u[:, 2]
    cmd = torch.stack([vx, vy, yaw], dim=1)
    return cmd * (u[:, 3:4] >= cfg.standing_prob)
