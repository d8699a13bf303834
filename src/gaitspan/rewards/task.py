"""The paper's general reward table (appendix, Tab. reward_terms): one pure function per term.

Per-step reward r_t = sum_i w_i * dt * r_i, as reward terms (:func:`reward_terms`, summed by
``rewards.manager.RewardManager``). The SLIP rows of the table (Global SLIP, SLIP-Up, SLIP-Low) are
H-SLIP's (:class:`~gaitspan.rewards.hslip.HSlipConfig`, nested as ``TaskRewardConfig.hslip``;
``hslip=None`` switches H-SLIP off and keeps the flight-time row, :meth:`TaskRewardConfig.general`).
The standard walking objective used to train seeds drops flight too (:meth:`TaskRewardConfig.walking`).

Sigmas (the paper omits them), from Holosoma (amazon-far/holosoma, managers/reward/terms/locomotion.py
and config_values/loco/{g1,h1,t1}/reward.py):

* tracking_lin_vel / tracking_ang_vel: tracking_sigma = 0.25 (every Holosoma loco preset).
* feet_phase: tracking_sigma = 0.008 and swing_height = 0.09 m (Holosoma G1 / T1 presets; H1 uses
  0.10, the function default is 0.08 / 0.25). Template: Holosoma's cubic (smoothstep) swing profile
  over the whole cycle, see :func:`expected_foot_height`.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from gaitspan.config.rewards import TaskRewardConfig
from gaitspan.rewards.hslip import hslip_reward_terms
from gaitspan.rewards.manager import (
    RewardTerm,
    active_terms,
    assemble_objective,
    dynamic_gate,
    regime_gates,
    weighted_terms,
)
from gaitspan.rewards.state import RewardState, yaw_from_quat

# ---------------------------------------------------------------------------------------------
# Command tracking
# ---------------------------------------------------------------------------------------------


def tracking_lin_vel(base_lin_vel: Tensor, command: Tensor, sigma: float, speed_ref: float = 0.0) -> Tensor:
    """exp(-||v_cmd_xy - v_xy||^2 / sigma), v in the root frame.

    speed_ref > 0: sigma grows as (|v_cmd_xy| / speed_ref)^2 above speed_ref, i.e. a relative error scale.
    """
    sigma_eff: Tensor | float = sigma
    if speed_ref > 0.0:
        sigma_eff = sigma * torch.clamp(command[:, :2].norm(dim=-1) / speed_ref, min=1.0).square()
    return torch.exp(-(command[:, :2] - base_lin_vel[:, :2]).square().sum(-1) / sigma_eff)


def tracking_ang_vel(base_ang_vel: Tensor, command: Tensor, sigma: float) -> Tensor:
    """exp(-(w_cmd_z - w_z)^2 / sigma)."""
    return torch.exp(-(command[:, 2] - base_ang_vel[:, 2]).square() / sigma)


# ---------------------------------------------------------------------------------------------
# Gait & running (the H-SLIP rows are in hslip.py)
# ---------------------------------------------------------------------------------------------


def expected_foot_height(phase: Tensor, swing_height: float) -> Tensor:
    """Swing-height template zhat(phi) of Holosoma's feet-phase reward (from MuJoCo Playground).

    x = (phi + pi) / (2 pi) in [0, 1): the foot rises along a smoothstep 3t^2 - 2t^3 from 0 at
    phi = -pi to the apex ``swing_height`` at phi = 0 and falls back symmetrically to 0 at phi -> pi.
    The standing phase value pi (Holosoma's stand_phase_value) therefore asks for a grounded foot.
    """
    x = (phase + math.pi) / (2.0 * math.pi)
    t = torch.where(x <= 0.5, 2.0 * x, 2.0 - 2.0 * x).clamp(0.0, 1.0)
    return swing_height * t * t * (3.0 - 2.0 * t)


def feet_phase(foot_height: Tensor, gait_phase: Tensor, swing_height: float, sigma: float) -> Tensor:
    """exp(-sum_f (z_f - zhat(phi_f))^2 / sigma); foot_height, gait_phase (N,2)."""
    err = (foot_height - expected_foot_height(gait_phase, swing_height)).square().sum(-1)
    return torch.exp(-err / sigma)


def flight_time(flight_time_s: Tensor, t_max: float) -> Tensor:
    """clamp(t_f / t_max, 0, 1), t_f the current aerial duration (s; 0 while a foot touches)."""
    return torch.clamp(flight_time_s / t_max, 0.0, 1.0)


# ---------------------------------------------------------------------------------------------
# Posture & stability
# ---------------------------------------------------------------------------------------------


def penalty_ang_vel_pitch(base_ang_vel: Tensor) -> Tensor:
    """w_y^2, root-frame pitch rate."""
    return base_ang_vel[:, 1].square()


def penalty_orientation(projected_gravity: Tensor) -> Tensor:
    """||g_xy||^2 of the root-frame gravity direction (0 when level)."""
    return projected_gravity[:, :2].square().sum(-1)


def penalty_base_height(base_height: Tensor, target: float) -> Tensor:
    """(h - h*)^2."""
    return (base_height - target).square()


def penalty_original_pose(dof_pos: Tensor, default_pose: Tensor, pose_weights: Tensor) -> Tensor:
    """sum_j w_j (q_j - q_def_j)^2."""
    return ((dof_pos - default_pose).square() * pose_weights).sum(-1)


# ---------------------------------------------------------------------------------------------
# Regularization & survival
# ---------------------------------------------------------------------------------------------


def penalty_action_rate(actions: Tensor, last_actions: Tensor) -> Tensor:
    """||a_t - a_{t-1}||^2."""
    return (actions - last_actions).square().sum(-1)


def feet_lateral_distance(foot_pos: Tensor, root_quat: Tensor) -> Tensor:
    """(N,) |lateral separation of the feet| along the root's yaw-frame y axis, m."""
    yaw = yaw_from_quat(root_quat)
    d = foot_pos[:, 0, :2] - foot_pos[:, 1, :2]
    return torch.abs(-torch.sin(yaw) * d[:, 0] + torch.cos(yaw) * d[:, 1])


def penalty_close_feet(foot_pos: Tensor, root_quat: Tensor, threshold: float) -> Tensor:
    """1[d_perp < d*], d_perp the lateral foot distance in the root's yaw frame."""
    return (feet_lateral_distance(foot_pos, root_quat) < threshold).to(foot_pos.dtype)


def penalty_feet_orientation(foot_projected_gravity: Tensor) -> Tensor:
    """sum_f ||g_xy,f|| of gravity in each foot frame (0 for flat feet)."""
    return torch.linalg.vector_norm(foot_projected_gravity[..., :2], dim=-1).sum(-1)


def penalty_ankle_roll_action(actions: Tensor, ankle_roll_idx: Tensor) -> Tensor:
    """sum_f |a_ankle_roll,f|; zero for a robot without ankle-roll joints (empty index)."""
    if ankle_roll_idx.numel() == 0:
        return actions.new_zeros(actions.shape[0])
    return actions[:, ankle_roll_idx].abs().sum(-1)


def alive(num_envs: int, like: Tensor) -> Tensor:
    """1 per env."""
    return like.new_ones(num_envs)


# ---------------------------------------------------------------------------------------------
# Config and the weighted sum
# ---------------------------------------------------------------------------------------------


def reward_terms(cfg: TaskRewardConfig) -> dict[str, RewardTerm]:
    """The env's part of the objective as reward terms: the general table (config.rewards.TASK_TERM_NAMES), then
    H-SLIP's (cfg.hslip not None, its extra included), then ``cfg.extra``; zero weights included (the manager drops
    them, and the names in `disabled_terms`).

    Gated rows: flight time in g_dyn (as in the full method, with or without H-SLIP); feet phase in
    g_seed = 1 - g_dyn when ``feet_phase_seed_gated``.
    """
    c = cfg
    terms: dict[str, RewardTerm] = {
        "tracking_lin_vel": RewardTerm(lambda s, sigma, speed_ref: tracking_lin_vel(s.base_lin_vel, s.command, sigma,
                                                                                     speed_ref),
                                       c.tracking_lin_vel, params={"sigma": c.lin_vel_sigma,
                                                                   "speed_ref": c.lin_vel_sigma_speed_ref}),
        "tracking_ang_vel": RewardTerm(lambda s, sigma: tracking_ang_vel(s.base_ang_vel, s.command, sigma),
                                       c.tracking_ang_vel, params={"sigma": c.ang_vel_sigma}),
        "feet_phase": RewardTerm(lambda s, swing_height, sigma: feet_phase(s.feet_height, s.gait_phase, swing_height,
                                                                           sigma),
                                 c.feet_phase, "seed" if c.feet_phase_seed_gated else "always",
                                 {"swing_height": c.swing_height, "sigma": c.feet_phase_sigma}),
        "ang_vel_pitch": RewardTerm(lambda s: penalty_ang_vel_pitch(s.base_ang_vel), c.ang_vel_pitch),
        "orientation": RewardTerm(lambda s: penalty_orientation(s.projected_gravity), c.orientation),
        "base_height": RewardTerm(lambda s: penalty_base_height(s.base_height, s.base_height_target), c.base_height),
        "original_pose": RewardTerm(lambda s: penalty_original_pose(s.dof_pos, s.default_pose, s.pose_weights),
                                    c.original_pose),
        "action_rate": RewardTerm(lambda s: penalty_action_rate(s.actions, s.last_actions), c.action_rate),
        "close_feet": RewardTerm(lambda s: penalty_close_feet(s.foot_pos, s.root_quat, s.close_feet_threshold),
                                 c.close_feet),
        "feet_orientation": RewardTerm(lambda s: penalty_feet_orientation(s.foot_projected_gravity),
                                       c.feet_orientation),
        "ankle_roll_action": RewardTerm(lambda s: penalty_ankle_roll_action(s.actions, s.ankle_roll_idx),
                                        c.ankle_roll_action),
        "alive": RewardTerm(lambda s: alive(s.num_envs, s.base_height), c.alive),
        "flight_time": RewardTerm(lambda s, t_max: flight_time(s.flight_time, t_max), c.flight_time, "dyn",
                                  {"t_max": c.flight_time_max}),
    }
    if hslip_included(c):
        terms.update(hslip_reward_terms(c.hslip))
    terms.update(c.extra)  # names checked by TaskRewardConfig (config.rewards.check_term_names)
    return terms


def hslip_included(cfg: TaskRewardConfig) -> bool:
    """Whether the env's table holds H-SLIP's terms (cfg.hslip given, lambda_H not 0)."""
    return cfg.hslip is not None and cfg.hslip.lambda_hslip != 0.0


def disabled_terms(cfg: TaskRewardConfig) -> tuple[str, ...]:
    """The names switched off in the env's table: the task config's, then H-SLIP's (when its terms are there)."""
    return (*cfg.disabled, *(cfg.hslip.disabled if hslip_included(cfg) else ()))


def step_gates(state: RewardState, cfg: TaskRewardConfig) -> dict[str, Tensor]:
    """The gates of one env step, from its command (one g_dyn for every term of the step)."""
    return regime_gates(dynamic_gate(state.command, cfg.gate))


def compute_reward(state: RewardState, cfg: TaskRewardConfig,
                   extra_terms: dict[str, Tensor] | None = None) -> tuple[Tensor, dict[str, Tensor]]:
    """Per-step reward (N,) and its parts name -> (N,) (weight x dt x gate x term), which sum to it exactly.

    The env's RewardManager does the same and keeps episode sums; this is the stateless form (tests, probes).
    ``extra_terms``: already weighted per-step contributions added as given; a name clash raises KeyError.
    """
    active = active_terms(reward_terms(cfg), disabled_terms(cfg))
    terms = weighted_terms(active, state, state.dt, step_gates(state, cfg))
    if not terms and not extra_terms:
        return state.base_height.new_zeros(state.num_envs), terms
    return assemble_objective(terms, extra_terms or {})
