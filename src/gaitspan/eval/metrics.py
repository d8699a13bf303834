"""Per-speed locomotion metrics from a recorded rollout (pure numpy, no simulator).

A rollout holds T control steps of E envs at one commanded speed. Every metric is computed
over the *valid* samples only: steps after the warm-up window (``t * dt >= warmup_s``) of envs
that have not fallen yet (``fallen[t, e]`` is False). An env that falls at step k therefore
contributes steps ``warmup .. k-1``; its later data is ignored. Means are pooled over all
valid (step, env) samples, so every valid sample weighs the same.

Metrics (keys of :func:`summarize`):
    tracking_error         mean ||v_cmd_xy - v_base_xy||                               [m/s]
    tracking_error_std     std over envs of the per-env tracking error                  [m/s]
    mean_forward_velocity  mean root-frame vx                                           [m/s]
    mean_flight_time       mean duration of completed aerial phases (0 if none)         [s]
    flight_fraction        fraction of valid steps with no foot in contact              [-]
    n_flight_phases        number of completed aerial phases, all envs                  [-]
    stride_frequency       touchdowns per foot per second (lifts < 0.05 s are chatter)  [Hz]
    touchdown_asymmetry    |n_L - n_R| / (n_L + n_R) of the touchdowns (1/3: a skip)    [-]
    duty_factor            fraction of valid steps a foot is in contact (mean of feet)  [-]
    mean_power             mean sum_j |tau_j qdot_j|                                    [W]
    mean_power_std         std over envs of the per-env mean power                      [W]
    cost_of_transport      positive mechanical work / (m g distance)                    [-]
    fall_rate              fraction of envs that fell at any step of the rollout        [-]
    valid_fraction         fraction of all (step, env) samples that are valid           [-]
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, Mapping

import numpy as np

GRAVITY = 9.81  # m/s^2


def as_numpy(x: Any) -> np.ndarray:
    """numpy view of an array-like (torch tensors on any device included)."""
    if hasattr(x, "detach"):  # torch.Tensor without importing torch
        x = x.detach().cpu().numpy()
    return np.asarray(x)


@dataclass
class Rollout:
    """Recorded arrays of one commanded speed; T control steps, E envs, D joints."""

    cmd: np.ndarray  # (T, E, 3) commanded (vx, vy, yaw rate)
    base_lin_vel: np.ndarray  # (T, E, 3) root-frame linear velocity
    contact: np.ndarray  # (T, E, 2) bool, (left, right) foot contact
    torque: np.ndarray  # (T, E, D) applied joint torque per control step
    dof_vel: np.ndarray  # (T, E, D) joint velocity per control step
    fallen: np.ndarray  # (T, E) bool, terminated at or before step t
    mass: np.ndarray  # (E,) total robot mass [kg]
    foot_pos: np.ndarray | None = None  # (T, E, 2, 3) world foot positions (figures only)
    dt: float = 0.02  # control period [s]

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name != "dt" and value is not None:
                setattr(self, f.name, as_numpy(value))
        self.contact = self.contact.astype(bool)
        self.fallen = self.fallen.astype(bool)
        self.mass = np.broadcast_to(self.mass.astype(float), (self.fallen.shape[1],)).copy()
        T, E = self.fallen.shape
        for name in ("cmd", "base_lin_vel", "contact", "torque", "dof_vel"):
            if getattr(self, name).shape[:2] != (T, E):
                raise ValueError(f"{name} has shape {getattr(self, name).shape}, expected ({T}, {E}, ...)")

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], dt: float | None = None) -> "Rollout":
        names = {f.name for f in fields(cls)}
        kwargs = {k: v for k, v in data.items() if k in names}
        if dt is not None:
            kwargs["dt"] = dt
        return cls(**kwargs)


# ----------------------------------------------------------------------------- masks / helpers


def valid_mask(fallen: np.ndarray, dt: float, warmup_s: float = 5.0) -> np.ndarray:
    """(T, E) bool: inside the steady-state window and not fallen (yet).

    ``fallen`` is made sticky (cumulative over time) so a one-step termination flag also masks
    every later step of that env.
    """
    fallen = np.logical_or.accumulate(as_numpy(fallen).astype(bool), axis=0)
    warmup_steps = int(round(warmup_s / dt))
    in_window = (np.arange(fallen.shape[0]) >= warmup_steps)[:, None]
    return in_window & ~fallen


def _masked_mean(x: np.ndarray, valid: np.ndarray) -> float:
    n = valid.sum()
    return float((x * valid).sum() / n) if n > 0 else float("nan")


def _per_env_std(x: np.ndarray, valid: np.ndarray) -> float:
    """Std over envs of the per-env mean of x (envs without valid steps are skipped)."""
    n = valid.sum(axis=0)
    has_data = n > 0
    if not has_data.any():
        return float("nan")
    per_env = (x * valid).sum(axis=0)[has_data] / n[has_data]
    return float(per_env.std())


# ----------------------------------------------------------------------------- tracking


def tracking_error(cmd: np.ndarray, base_lin_vel: np.ndarray, valid: np.ndarray) -> float:
    """Mean over valid steps of the planar velocity error ||v_cmd_xy - v_base_xy|| [m/s]."""
    err = np.linalg.norm(cmd[..., :2] - base_lin_vel[..., :2], axis=-1)
    return _masked_mean(err, valid)


def mean_forward_velocity(base_lin_vel: np.ndarray, valid: np.ndarray) -> float:
    """Mean over valid steps of the root-frame forward velocity vx [m/s]."""
    return _masked_mean(base_lin_vel[..., 0], valid)


# ----------------------------------------------------------------------------- contacts


def flight_phases(contact: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Completed aerial phases: (env index, start step, length in steps) of each one.

    An aerial phase is a maximal run of consecutive steps with no foot in contact. Only
    *completed* runs are kept: the step right before the run and the step right after it must
    both be valid (and so are contact steps). Runs cut by the window start, by a fall or by the
    end of the recording are dropped because their true duration is unknown.
    """
    aerial = (~contact.any(axis=-1)) & valid  # (T, E)
    T, E = aerial.shape
    # Run edges per env along time; row-major nonzero keeps starts/ends of an env paired in order.
    padded = np.zeros((E, T + 2), dtype=np.int8)
    padded[:, 1:-1] = aerial.T
    edges = np.diff(padded, axis=1)  # +1 at run start, -1 one past run end
    env_s, start = np.nonzero(edges == 1)
    env_e, end = np.nonzero(edges == -1)  # exclusive end step
    assert np.array_equal(env_s, env_e)
    valid_before = np.zeros(start.shape, dtype=bool)
    ok = start > 0
    valid_before[ok] = valid[start[ok] - 1, env_s[ok]]
    valid_after = np.zeros(end.shape, dtype=bool)
    ok = end < T
    valid_after[ok] = valid[end[ok], env_e[ok]]
    keep = valid_before & valid_after
    return env_s[keep], start[keep], (end - start)[keep]


def flight_stats(contact: np.ndarray, valid: np.ndarray, dt: float) -> dict[str, float]:
    """mean_flight_time [s] over completed aerial phases (0 if none), flight_fraction of valid
    steps with no contact (every aerial step counts, completed phase or not), n_flight_phases."""
    _, _, lengths = flight_phases(contact, valid)
    aerial = ~contact.any(axis=-1)
    return {
        "mean_flight_time": float(lengths.mean() * dt) if lengths.size else 0.0,
        "flight_fraction": _masked_mean(aerial, valid),
        "n_flight_phases": float(lengths.size),
    }


# A foot off the ground for less than this does not end its stance: at 50 Hz a lift of one or two control steps is
# contact chatter inside a stance (35 % of the zoo G1's lifts at 2.0 m/s are one step), not a swing, which lasts
# 0.15 s or more even when running (notes/probes/contact_runs.py).
MIN_LIFT_S = 0.05


def touchdowns(contact: np.ndarray, valid: np.ndarray, dt: float, min_lift_s: float = MIN_LIFT_S) -> np.ndarray:
    """(2,) touchdowns per foot, pooled over envs.

    A touchdown is a contact rising edge at step t whose previous step t-1 is also valid (so the window start and
    re-contacts after a fall are not touchdowns) and which ends a lift of at least ``min_lift_s`` (`MIN_LIFT_S`):
    a shorter lift is chatter inside one stance.
    """
    T = contact.shape[0]
    off_run = np.zeros(contact.shape[1:], dtype=np.int64)  # (E, feet): consecutive steps off, up to t-1
    counts = np.zeros(contact.shape[-1], dtype=np.int64)
    min_steps = min_lift_s / dt - 1e-9
    for t in range(T):
        if t > 0:
            rising = contact[t] & ~contact[t - 1] & (valid[t] & valid[t - 1])[:, None]
            counts += (rising & (off_run >= min_steps)).sum(axis=0)
        off_run = np.where(contact[t], 0, off_run + 1)
    return counts


def stride_frequency(contact: np.ndarray, valid: np.ndarray, dt: float, min_lift_s: float = MIN_LIFT_S) -> float:
    """Touchdowns (`touchdowns`: lifts shorter than ``min_lift_s`` do not count) per foot per second [Hz], pooled
    over envs and divided by the feet x total valid time."""
    return _stride_frequency(touchdowns(contact, valid, dt, min_lift_s), valid, dt)


def _stride_frequency(counts: np.ndarray, valid: np.ndarray, dt: float) -> float:
    total_time = valid.sum() * dt
    return float(counts.sum() / (counts.size * total_time)) if total_time > 0 else float("nan")


def touchdown_asymmetry(contact: np.ndarray, valid: np.ndarray, dt: float, min_lift_s: float = MIN_LIFT_S) -> float:
    """|n_L - n_R| / (n_L + n_R) of the two feet's `touchdowns` [-]: 0 when both feet step equally often, 1/3 when
    one foot lands twice in each stride of the other (a skip); NaN without touchdowns."""
    return _touchdown_asymmetry(touchdowns(contact, valid, dt, min_lift_s))


def _touchdown_asymmetry(counts: np.ndarray) -> float:
    return float(abs(counts[0] - counts[-1]) / counts.sum()) if counts.sum() > 0 else float("nan")


def duty_factor(contact: np.ndarray, valid: np.ndarray) -> float:
    """Fraction of valid time a foot is in contact, averaged over both feet [-]."""
    return _masked_mean(contact.mean(axis=-1), valid)


# ----------------------------------------------------------------------------- energy


def joint_power(torque: np.ndarray, dof_vel: np.ndarray) -> np.ndarray:
    """(T, E, D) mechanical joint power tau_j * qdot_j [W] (negative = absorbed)."""
    return torque * dof_vel


def mean_power(torque: np.ndarray, dof_vel: np.ndarray, valid: np.ndarray) -> float:
    """Mean over valid steps of P_abs = sum_j |tau_j qdot_j| [W]."""
    return _masked_mean(np.abs(joint_power(torque, dof_vel)).sum(axis=-1), valid)


def cost_of_transport(
    torque: np.ndarray,
    dof_vel: np.ndarray,
    base_lin_vel: np.ndarray,
    mass: np.ndarray,
    valid: np.ndarray,
    dt: float,
    gravity: float = GRAVITY,
) -> float:
    """Mechanical cost of transport (dimensionless), pooled over envs:

        CoT = sum_e sum_t sum_j max(tau_j qdot_j, 0) dt  /  sum_e m_e g d_e,
        d_e = sum_t vx_e(t) dt   (distance = integral of root-frame forward speed),

    sums over valid steps only. Negative (absorbed) power is not credited back. Ratio of totals
    rather than a mean of per-env ratios, so envs that barely move cannot blow it up. NaN when
    the total distance is not positive.
    """
    positive_work = (np.maximum(joint_power(torque, dof_vel), 0.0).sum(axis=-1) * valid).sum() * dt
    distance = (base_lin_vel[..., 0] * valid).sum(axis=0) * dt  # (E,)
    weight_distance = float((mass * gravity * distance).sum())
    return float(positive_work / weight_distance) if weight_distance > 0 else float("nan")


# ----------------------------------------------------------------------------- falls / summary


def fall_rate(fallen: np.ndarray) -> float:
    """Fraction of envs that fell at any step of the rollout (warm-up included)."""
    return float(as_numpy(fallen).astype(bool).any(axis=0).mean())


def summarize(rollout: Rollout | Mapping[str, Any], warmup_s: float = 5.0) -> dict[str, float]:
    """All metrics of one rollout (see module docstring for keys and units)."""
    r = rollout if isinstance(rollout, Rollout) else Rollout.from_dict(rollout)
    valid = valid_mask(r.fallen, r.dt, warmup_s)
    err = np.linalg.norm(r.cmd[..., :2] - r.base_lin_vel[..., :2], axis=-1)
    p_abs = np.abs(joint_power(r.torque, r.dof_vel)).sum(axis=-1)
    counts = touchdowns(r.contact, valid, r.dt)  # once: both stride metrics read it
    out = {
        "tracking_error": tracking_error(r.cmd, r.base_lin_vel, valid),
        "tracking_error_std": _per_env_std(err, valid),
        "mean_forward_velocity": mean_forward_velocity(r.base_lin_vel, valid),
        **flight_stats(r.contact, valid, r.dt),
        "stride_frequency": _stride_frequency(counts, valid, r.dt),
        "touchdown_asymmetry": _touchdown_asymmetry(counts),
        "duty_factor": duty_factor(r.contact, valid),
        "mean_power": mean_power(r.torque, r.dof_vel, valid),
        "mean_power_std": _per_env_std(p_abs, valid),
        "cost_of_transport": cost_of_transport(r.torque, r.dof_vel, r.base_lin_vel, r.mass, valid, r.dt),
        "fall_rate": fall_rate(r.fallen),
        "valid_fraction": float(valid.mean()),
    }
    return out
