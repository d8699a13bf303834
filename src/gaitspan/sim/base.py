"""The backend protocol the env is written against: CPU (MuJoCo C threads) or GPU (MuJoCo Warp).

State is exposed as live torch tensors (float64 on CPU, views of MuJoCo's own arrays), so the env
reads them after every ``step`` without copies. Writes go through the methods below.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import torch


@dataclass
class PhysicsParams:
    """Per-env physical parameters a reset may randomise. ``None`` fields are left as they are."""

    body_mass: torch.Tensor | None = None  # (n, nbody)
    body_ipos: torch.Tensor | None = None  # (n, nbody, 3)
    friction: torch.Tensor | None = None  # (n,) sliding friction of every contact
    kp: torch.Tensor | None = None  # (n, nu)
    kd: torch.Tensor | None = None  # (n, nu)


class SimBackend(Protocol):
    """What the env reads and writes of a physics backend (`sim.cpu.CpuBackend`, `sim.warp.WarpBackend`)."""
    num_envs: int
    device: torch.device

    # live state, (num_envs, ...)
    qpos: torch.Tensor
    qvel: torch.Tensor
    # live derived quantities, as mj_step leaves them: computed at the start of the last substep (so one
    # substep, 5 ms, behind qpos/qvel after ``step``; at the state itself after ``set_state``)
    xpos: torch.Tensor  # body positions, world
    xquat: torch.Tensor  # body orientations, world, wxyz
    sensordata: torch.Tensor
    actuator_force: torch.Tensor  # PD torque of each actuator at the last substep

    def set_ctrl(self, targets: torch.Tensor) -> None:
        """Joint-position targets of every env's PD actuators, (num_envs, nu)."""

    def step(self, substeps: int) -> None:
        """Advance every env by ``substeps`` physics steps with the current targets."""

    def set_state(self, env_ids: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor) -> None:
        """Overwrite the state of selected envs (resets) and recompute their derived quantities."""

    def set_params(self, env_ids: torch.Tensor, params: PhysicsParams) -> None:
        """Per-env physical parameters (domain randomisation)."""

    def add_base_velocity(self, env_ids: torch.Tensor, dv_xy: torch.Tensor) -> None:
        """Push: add a planar velocity to the root of selected envs."""
