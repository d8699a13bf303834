"""H-SLIP: hierarchical virtual-leg dynamic shaping (paper Sec. 3, eq. hslip_reward).

    r = g_dyn [ sum_x (w_comp^x r_comp^x + g_track w_reb^x r_reb^x) + w_td r_td + w_flight r_flight ]
        + w_slip r_slip

Levels x: global (root->foot), upper (hip->knee), lower (knee->foot), see state.leg_lengths().
All functions are pure and batched over envs; :func:`hslip_reward_terms` declares the equation's terms from
a :class:`HSlipConfig` for the reward manager (``rewards.manager``), which applies weight x dt x g_dyn.

Choices the paper leaves open (ours, documented here and in HSlipConfig):

* one table weight per level (Global SLIP 4.8, SLIP-Up 3.6, SLIP-Low 3.6) for both compression and
  rebound: w_comp^x = comp_share * W_x, w_reb^x = reb_share * W_x, shares 1.0 by default. Over one
  stance in which a leg returns to its length, compression and rebound then pay equally.
* flight: the general table's "Flight time" row clamp(t_f / t_max, 0, 1) (3.6, inside the g_dyn gate) is a
  task term (``task.reward_terms``), so every method that uses the table keeps it, H-SLIP or not. H-SLIP's own
  indicator w_flight 1[no contact] has no weight in the paper: 0 by default (HSlipConfig.flight), since
  t_f is 0 whenever a foot touches and the row already pays the indicator, graded by aerial duration.
* sigma_track = 0.5 m/s, so g_track = exp(-err^2 / 0.25) equals the task tracking_lin_vel term with
  Holosoma's tracking_sigma 0.25; sigma_td = 0.5 m/s; w_td = 2.0; w_slip = -1.0 (per m/s of slip).
* g_dyn: one gate for every part (config.rewards.GateConfig, rewards.manager.dynamic_gate).
* ablation presets: single_level() = global only; double_level() = upper + lower (the paper's
  double-level variant "adds local structure to knee and foot" without the whole-body leg).
"""

from __future__ import annotations

from dataclasses import replace

import torch
from torch import Tensor

from gaitspan.config.rewards import LEVEL_WEIGHT_NAMES, HSlipConfig
from gaitspan.rewards.manager import RewardTerm, dynamic_gate
from gaitspan.rewards.state import RewardState, yaw_from_quat

__all__ = ["HSlipConfig", "compression", "dynamic_gate", "flight", "hslip_reward_terms", "leg_length_rate",
           "rebound", "stance_slip", "touchdown", "tracking_gate"]


def leg_length_rate(leg_len: Tensor, prev_leg_len: Tensor, dt: float) -> Tensor:
    """(N,3,2) finite-difference virtual-leg speed dl/dt = (l_t - l_{t-1}) / dt, m/s (> 0: lengthening)."""
    return (leg_len - prev_leg_len) / dt


def compression(leg_rate: Tensor, foot_contact: Tensor) -> Tensor:
    """(N,3) per level: sum_i c_i ReLU(-dl_i/dt), stance legs that shorten."""
    return (torch.relu(-leg_rate) * foot_contact.unsqueeze(1)).sum(-1)


def rebound(leg_rate: Tensor, foot_contact: Tensor) -> Tensor:
    """(N,3) per level: sum_i c_i ReLU(dl_i/dt), stance legs that lengthen."""
    return (torch.relu(leg_rate) * foot_contact.unsqueeze(1)).sum(-1)


def tracking_gate(base_lin_vel: Tensor, command: Tensor, sigma_track: float) -> Tensor:
    """(N,) g_track = exp(-||v_base_xy - v_cmd_xy||^2 / sigma_track^2)."""
    err = (base_lin_vel[:, :2] - command[:, :2]).square().sum(-1)
    return torch.exp(-err / sigma_track**2)


def touchdown(foot_contact: Tensor, last_foot_contact: Tensor, foot_vel: Tensor, sigma_td: float) -> Tensor:
    """(N,) sum_i d_i exp(-||v_foot_i,xy||^2 / sigma_td^2), d_i = 1 on the first contact step of foot i."""
    first_contact = foot_contact & ~last_foot_contact
    planar_speed_sq = foot_vel[..., :2].square().sum(-1)
    return (first_contact * torch.exp(-planar_speed_sq / sigma_td**2)).sum(-1)


def flight(foot_contact: Tensor, flight_time: Tensor, t_max: float) -> Tensor:
    """(N,) 1[no foot in contact] * clamp(t_f / t_max, 0, 1); the pure indicator when t_max <= 0.

    ``flight_time`` is the duration of the current aerial phase (the env adds dt on every step with
    no contact, so the first aerial step has t_f = dt).
    """
    airborne = (~foot_contact.any(-1)).to(flight_time.dtype)
    if t_max <= 0.0:
        return airborne
    return airborne * torch.clamp(flight_time / t_max, 0.0, 1.0)


def stance_slip(
    foot_vel: Tensor, foot_contact: Tensor, command: Tensor, root_quat: Tensor, command_eps: float = 0.1
) -> Tensor:
    """(N,) sum_i c_i ||v_foot_i,xy projected orthogonal to the commanded direction||, m/s (a penalty).

    The command (heading frame) is rotated to world by the root yaw. Its along-direction component is
    removed with a factor s = clamp(|v_cmd_xy| / command_eps, 0, 1), so that for a zero command the
    full planar stance-foot speed counts, continuously in the command.
    """
    yaw = yaw_from_quat(root_quat)
    cos, sin = torch.cos(yaw), torch.sin(yaw)
    cx, cy = command[:, 0], command[:, 1]
    cmd_world = torch.stack((cos * cx - sin * cy, sin * cx + cos * cy), dim=-1)  # (N,2)
    speed = torch.linalg.vector_norm(cmd_world, dim=-1, keepdim=True)
    direction = cmd_world / speed.clamp_min(1e-6)
    along_scale = torch.clamp(speed / command_eps, 0.0, 1.0)
    v = foot_vel[..., :2]  # (N,2,2)
    along = (v * direction.unsqueeze(1)).sum(-1, keepdim=True) * direction.unsqueeze(1)
    orthogonal = v - along_scale.unsqueeze(1) * along
    return (torch.linalg.vector_norm(orthogonal, dim=-1) * foot_contact).sum(-1)


def next_stance_after_flight(flags: Tensor, foot_contact: Tensor, last_foot_contact: Tensor,
                             last_flight_time: Tensor) -> Tensor:
    """(N,2) bool per foot: its current stance began from flight. Set at touchdown when the step before had no foot
    on the ground (last_flight_time > 0), held through the stance, cleared at lift-off."""
    touchdown = foot_contact & ~last_foot_contact
    was_airborne = (last_flight_time > 0).unsqueeze(1).expand_as(touchdown)
    return torch.where(touchdown, was_airborne, flags & foot_contact)


def _stance(s: RewardState, after_flight: bool) -> Tensor:
    """The feet whose stance counts: every foot in contact, or (after_flight) those whose stance began from flight."""
    if not after_flight:
        return s.foot_contact
    if s.stance_after_flight is None:
        return torch.zeros_like(s.foot_contact)
    return s.foot_contact & s.stance_after_flight


def _compression_at(s: RewardState, level: int, after_flight: bool = False) -> Tensor:
    return compression(s.leg_rate[:, level : level + 1], _stance(s, after_flight))[:, 0]  # this level's legs only


def _tracked_rebound_at(s: RewardState, level: int, sigma_track: float, after_flight: bool = False) -> Tensor:
    rate = s.leg_rate[:, level : level + 1]
    return tracking_gate(s.base_lin_vel, s.command, sigma_track) * rebound(rate, _stance(s, after_flight))[:, 0]


def _touchdown(s: RewardState, sigma_td: float) -> Tensor:
    return touchdown(s.foot_contact, s.last_foot_contact, s.foot_vel, sigma_td)


def _airborne(s: RewardState) -> Tensor:
    return flight(s.foot_contact, s.flight_time, 0.0)


def _stance_slip(s: RewardState, command_eps: float) -> Tensor:
    return stance_slip(s.foot_vel, s.foot_contact, s.command, s.root_quat, command_eps)


def hslip_reward_terms(cfg: HSlipConfig) -> dict[str, RewardTerm]:
    """lambda_H r^H-SLIP as reward terms (zero weights included; the manager drops them, and the names in
    ``cfg.disabled``).

    Names (config.rewards.HSLIP_TERM_NAMES): {global_slip,slip_up,slip_low}_{comp,reb} (a switched-off level has
    weight 0), touchdown, flight (H-SLIP's indicator, weight 0 by default: see HSlipConfig.flight), stance_slip
    (outside the g_dyn gate: orthogonal slip is unwanted at every speed); then ``cfg.extra``, weights times lambda_H.
    """
    lam = cfg.lambda_hslip
    terms: dict[str, RewardTerm] = {}
    for i, (name, w) in enumerate(zip(LEVEL_WEIGHT_NAMES, cfg.level_weights())):
        terms[f"{name}_comp"] = RewardTerm(_compression_at, lam * cfg.comp_share * w, "dyn",
                                           {"level": i, "after_flight": cfg.stance_after_flight})
        terms[f"{name}_reb"] = RewardTerm(_tracked_rebound_at, lam * cfg.reb_share * w, "dyn",
                                          {"level": i, "sigma_track": cfg.sigma_track,
                                           "after_flight": cfg.stance_after_flight})
    terms["touchdown"] = RewardTerm(_touchdown, lam * cfg.touchdown, "dyn", {"sigma_td": cfg.sigma_td})
    terms["flight"] = RewardTerm(_airborne, lam * cfg.flight, "dyn")
    terms["stance_slip"] = RewardTerm(_stance_slip, lam * cfg.stance_slip, "always",
                                      {"command_eps": cfg.slip_command_eps})
    for name, term in cfg.extra.items():  # names checked by HSlipConfig (config.rewards.check_term_names)
        terms[name] = replace(term, weight=lam * term.weight)
    return terms
