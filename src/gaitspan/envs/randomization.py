"""Domain randomisation: the paper's table (Tab. "Domain randomization terms"), sampled per env at reset."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from gaitspan.config.env import RandomizationConfig
from gaitspan.sim.base import PhysicsParams


def _uniform(lo: float, hi: float, shape, gen: torch.Generator) -> torch.Tensor:
    return lo + (hi - lo) * torch.rand(shape, generator=gen, dtype=torch.float64)


@dataclass
class EnvRandomization:
    """Per-env randomised quantities the env keeps between resets (float64, CPU)."""

    action_delay: torch.Tensor  # (N,) long, control steps
    dof_bias: torch.Tensor  # (N, D) rad, added to the PD target
    friction: torch.Tensor  # (N,)
    torso_mass_add: torch.Tensor  # (N,)
    kp_scale: torch.Tensor  # (N, D)

    def to(self, device) -> "EnvRandomization":
        """A copy with every tensor on ``device``."""
        return EnvRandomization(*(getattr(self, f).to(device) for f in self.__dataclass_fields__))

    @staticmethod
    def nominal(n: int, d: int) -> "EnvRandomization":
        """No randomisation for ``n`` envs of ``d`` joints: no delay, no bias, friction 1, no added mass, kp scale 1."""
        f = torch.float64
        return EnvRandomization(
            torch.zeros(n, dtype=torch.long), torch.zeros(n, d, dtype=f), torch.ones(n, dtype=f),
            torch.zeros(n, dtype=f), torch.ones(n, d, dtype=f),
        )


def sample_physics(
    cfg: RandomizationConfig,
    ids: torch.Tensor,
    state: EnvRandomization,
    *,
    default_mass: torch.Tensor,  # (nbody,)
    default_ipos: torch.Tensor,  # (nbody, 3)
    kp: torch.Tensor,
    kd: torch.Tensor,  # (D,)
    root_body: int,
    torso_body: int,
    nominal_friction: float,
    gen: torch.Generator,
) -> PhysicsParams:
    """New physical parameters for envs ``ids``; records the per-env quantities in ``state``."""
    n, d = len(ids), kp.shape[0]
    dev = state.friction.device
    ids_dev = ids.to(dev)
    if not cfg.enabled:
        state.action_delay[ids_dev] = 0
        state.dof_bias[ids_dev] = 0.0
        state.friction[ids_dev] = nominal_friction
        state.torso_mass_add[ids_dev] = 0.0
        state.kp_scale[ids_dev] = 1.0
        return PhysicsParams(
            body_mass=default_mass.expand(n, -1).clone(), body_ipos=default_ipos.expand(n, -1, -1).clone(),
            kp=kp.expand(n, -1).clone(), kd=kd.expand(n, -1).clone(),
        )
    mass = default_mass * _uniform(*cfg.link_mass_scale, (n, default_mass.shape[0]), gen)
    torso_add = _uniform(*cfg.torso_mass_add, (n,), gen)
    mass[:, torso_body] += torso_add
    ipos = default_ipos.expand(n, -1, -1).clone()
    ipos[:, root_body] += _uniform(-cfg.base_com_offset, cfg.base_com_offset, (n, 3), gen)
    kp_scale = _uniform(*cfg.kp_kd_scale, (n, d), gen)
    kd_scale = _uniform(*cfg.kp_kd_scale, (n, d), gen)
    friction = _uniform(*cfg.friction, (n,), gen)
    lo, hi = cfg.action_delay_steps
    state.action_delay[ids_dev] = torch.randint(lo, hi + 1, (n,), generator=gen).to(dev)
    state.dof_bias[ids_dev] = _uniform(-cfg.dof_default_bias, cfg.dof_default_bias, (n, d), gen).to(dev, state.dof_bias.dtype)
    state.friction[ids_dev] = friction.to(dev, state.friction.dtype)
    state.torso_mass_add[ids_dev] = torso_add.to(dev, state.torso_mass_add.dtype)
    state.kp_scale[ids_dev] = kp_scale.to(dev, state.kp_scale.dtype)
    return PhysicsParams(body_mass=mass, body_ipos=ipos, friction=friction, kp=kp * kp_scale, kd=kd * kd_scale)


def sample_reset_joints(
    cfg: RandomizationConfig, default_pose: torch.Tensor, n: int, gen: torch.Generator
) -> tuple[torch.Tensor, torch.Tensor]:
    """Joint positions and velocities at reset, (n, D) each."""
    d = default_pose.shape[0]
    if not cfg.enabled:
        return default_pose.expand(n, -1).clone(), torch.zeros(n, d, dtype=torch.float64)
    q = default_pose * _uniform(*cfg.reset_joint_pos_scale, (n, d), gen)
    dq = _uniform(-cfg.reset_joint_vel, cfg.reset_joint_vel, (n, d), gen)
    return q, dq


def sample_push(cfg: RandomizationConfig, n: int, gen: torch.Generator) -> torch.Tensor:
    """(n, 2) planar velocity kicks with magnitude <= push_vel_xy_cap."""
    angle = _uniform(0.0, 2 * torch.pi, (n,), gen)
    mag = _uniform(0.0, cfg.push_vel_xy_cap, (n,), gen)
    return torch.stack([mag * torch.cos(angle), mag * torch.sin(angle)], dim=1)
