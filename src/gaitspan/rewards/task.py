"""The paper's general reward table (appendix, Tab. reward_terms): one pure function per term.

Per-step reward r_t = sum_i w_i * dt * r_i. The H-SLIP rows of the table (Flight time, Global SLIP,
SLIP-Up, SLIP-Low) live in :class:`~gaitspan.rewards.hslip.HSlipConfig`, nested here as
``TaskRewardConfig.hslip``; ``hslip=None`` switches the whole H-SLIP block off, which is the
standard walking objective used to train seeds (:meth:`TaskRewardConfig.walking`).

Sigmas (the paper omits them), from Holosoma (amazon-far/holosoma, managers/reward/terms/locomotion.py
and config_values/loco/{g1,h1,t1}/reward.py):

* tracking_lin_vel / tracking_ang_vel: tracking_sigma = 0.25 (every Holosoma loco preset).
* feet_phase: tracking_sigma = 0.008 and swing_height = 0.09 m (Holosoma G1 / T1 presets; H1 uses
  0.10, the function default is 0.08 / 0.25). Template: Holosoma's cubic (smoothstep) swing profile
  over the whole cycle, see :func:`expected_foot_height`.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch
from torch import Tensor

from gaitspan.config.rewards import TaskRewardConfig
from gaitspan.rewards.hslip import HSlipConfig, dynamic_gate, hslip_reward
from gaitspan.rewards.objective import assemble_objective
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
    """clamp(t_f / t_max, 0, 1), t_f the current aerial duration (s). In compute_reward this row is
    the H-SLIP flight term (hslip.flight, weighted by HSlipConfig.flight_time, inside the g_dyn gate)."""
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


_TermFn = Callable[[RewardState, TaskRewardConfig], Tensor]

# config field -> raw term; the key is also the term's name in compute_reward's output.
TASK_TERMS: dict[str, _TermFn] = {
    "tracking_lin_vel": lambda s, c: tracking_lin_vel(s.base_lin_vel, s.command, c.lin_vel_sigma,
                                                      c.lin_vel_sigma_speed_ref),
    "tracking_ang_vel": lambda s, c: tracking_ang_vel(s.base_ang_vel, s.command, c.ang_vel_sigma),
    "feet_phase": lambda s, c: feet_phase(s.feet_height, s.gait_phase, c.swing_height, c.feet_phase_sigma),
    "ang_vel_pitch": lambda s, c: penalty_ang_vel_pitch(s.base_ang_vel),
    "orientation": lambda s, c: penalty_orientation(s.projected_gravity),
    "base_height": lambda s, c: penalty_base_height(s.base_height, s.base_height_target),
    "original_pose": lambda s, c: penalty_original_pose(s.dof_pos, s.default_pose, s.pose_weights),
    "action_rate": lambda s, c: penalty_action_rate(s.actions, s.last_actions),
    "close_feet": lambda s, c: penalty_close_feet(s.foot_pos, s.root_quat, s.close_feet_threshold),
    "feet_orientation": lambda s, c: penalty_feet_orientation(s.foot_projected_gravity),
    "ankle_roll_action": lambda s, c: penalty_ankle_roll_action(s.actions, s.ankle_roll_idx),
    "alive": lambda s, c: alive(s.num_envs, s.base_height),
}


def compute_reward(
    state: RewardState,
    cfg: TaskRewardConfig,
    extra_terms: dict[str, Tensor] | None = None,
    diagnostics: dict[str, Tensor] | None = None,
) -> tuple[Tensor, dict[str, Tensor]]:
    """Per-step reward (N,) and its parts name -> (N,), which sum to it exactly.

    * table terms: w_i * dt * r_i, named after their TaskRewardConfig field;
    * H-SLIP (cfg.hslip not None): dt * lambda_H-SLIP * (weighted H-SLIP parts), named as in
      hslip.hslip_contributions (global_slip_comp, ..., flight_time, stance_slip);
    * extra_terms: added as given, i.e. already weighted per-step contributions (for example the
      self-anchored penalty, see anchor.as_reward_terms); a name clash raises KeyError.

    The sum is `objective.assemble_objective`'s, the one the training loop's objective uses.

    If ``diagnostics`` is a dict, the raw H-SLIP terms and gates (g_dyn, g_track, ...) are put in it.
    """
    dt = state.dt
    terms: dict[str, Tensor] = {}
    for name, term in TASK_TERMS.items():
        weight = getattr(cfg, name)
        if weight != 0.0:
            terms[name] = (weight * dt) * term(state, cfg)
    hslip_on = cfg.hslip is not None and cfg.hslip.lambda_hslip != 0.0
    parts, raw = hslip_reward(state, cfg.hslip)[1:] if hslip_on else ({}, {})
    if "feet_phase" in terms and cfg.feet_phase_seed_gated:  # H-SLIP's g_dyn when it has one: one gate per step
        gate = cfg.hslip if cfg.hslip is not None else HSlipConfig()
        g_dyn = raw["g_dyn"] if "g_dyn" in raw else dynamic_gate(state.command, gate.gate_center, gate.gate_width)
        terms["feet_phase"] = terms["feet_phase"] * (1.0 - g_dyn)
    for name, value in parts.items():
        terms[name] = dt * value
    if diagnostics is not None:
        diagnostics.update(raw)
    if not terms and not extra_terms:
        return state.base_height.new_zeros(state.num_envs), terms
    return assemble_objective(terms, extra_terms or {})
