"""Metrics on synthetic rollouts whose answers are known by hand."""

from __future__ import annotations

import numpy as np
import pytest

from gaitspan.eval.metrics import (
    GRAVITY,
    Rollout,
    cost_of_transport,
    duty_factor,
    fall_rate,
    flight_phases,
    flight_stats,
    mean_power,
    stride_frequency,
    summarize,
    touchdown_asymmetry,
    touchdowns,
    tracking_error,
    valid_mask,
)

DT = 0.02


def make_rollout(T: int, E: int = 1, D: int = 2, dt: float = DT, **arrays) -> Rollout:
    """Zero rollout (standing, both feet down, nothing fallen) with some arrays overridden."""
    base = dict(
        cmd=np.zeros((T, E, 3)),
        base_lin_vel=np.zeros((T, E, 3)),
        contact=np.ones((T, E, 2), dtype=bool),
        torque=np.zeros((T, E, D)),
        dof_vel=np.zeros((T, E, D)),
        fallen=np.zeros((T, E), dtype=bool),
        mass=np.full(E, 30.0),
    )
    base.update(arrays)
    return Rollout(dt=dt, **base)


def both_feet(pattern: list[int]) -> np.ndarray:
    """(T, 1, 2) contact where both feet follow the same 0/1 pattern."""
    c = np.array(pattern, dtype=bool)[:, None, None]
    return np.repeat(c, 2, axis=-1)


def gait_contact(T: int, period: int, stance: int, offset: int) -> np.ndarray:
    """(T, 1, 2) left foot in stance for steps [10, 10+stance) of each period, right shifted by offset."""
    t = np.arange(T)
    left = (t % period >= 10) & (t % period < 10 + stance)
    right = ((t + offset) % period >= 10) & ((t + offset) % period < 10 + stance)
    return np.stack([left, right], axis=-1)[:, None, :]


# ----------------------------------------------------------------------------- tracking


def test_perfect_tracking_has_zero_error():
    T = 50
    v = np.tile([1.2, -0.3, 0.4], (T, 2, 1))
    r = make_rollout(T, E=2, cmd=v, base_lin_vel=v.copy())
    m = summarize(r, warmup_s=0.0)
    assert m["tracking_error"] == pytest.approx(0.0, abs=1e-12)
    assert m["mean_forward_velocity"] == pytest.approx(1.2)


def test_constant_offset_gives_offset_norm():
    T = 40
    cmd = np.tile([1.0, 0.0, 0.7], (T, 1, 1))  # yaw command must not enter the planar error
    base = np.tile([1.0 - 0.18, 0.24, 0.0], (T, 1, 1))  # |(0.18, -0.24)| = 0.3
    assert summarize(make_rollout(T, cmd=cmd, base_lin_vel=base), warmup_s=0.0)["tracking_error"] == pytest.approx(0.3)
    base_x = np.tile([0.7, 0.0, 0.0], (T, 1, 1))
    valid = np.ones((T, 1), dtype=bool)
    assert tracking_error(cmd, base_x, valid) == pytest.approx(0.3)


# ----------------------------------------------------------------------------- flight


def test_aerial_runs_of_3_and_5_steps():
    pattern = [1, 1, 0, 0, 0, 1, 1, 1, 0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1, 1]
    r = make_rollout(len(pattern), contact=both_feet(pattern))
    m = summarize(r, warmup_s=0.0)
    assert m["mean_flight_time"] == pytest.approx(4 * DT)
    assert m["flight_fraction"] == pytest.approx(8 / 20)
    assert m["n_flight_phases"] == 2


def test_single_foot_contact_is_not_flight():
    # Left foot down only during the "aerial" steps of the other: never both feet up.
    T = 20
    contact = np.zeros((T, 1, 2), dtype=bool)
    contact[::2, 0, 0] = True
    contact[1::2, 0, 1] = True
    m = flight_stats(contact, np.ones((T, 1), dtype=bool), DT)
    assert m == {"mean_flight_time": 0.0, "flight_fraction": 0.0, "n_flight_phases": 0.0}


def test_runs_cut_by_window_edges_are_not_phases_but_count_as_flight_time():
    # Aerial at the recording start (0-1) and end (8-9) are incomplete; only 4-6 (3 steps) counts.
    pattern = [0, 0, 1, 1, 0, 0, 0, 1, 0, 0]
    m = summarize(make_rollout(len(pattern), contact=both_feet(pattern)), warmup_s=0.0)
    assert m["n_flight_phases"] == 1
    assert m["mean_flight_time"] == pytest.approx(3 * DT)
    assert m["flight_fraction"] == pytest.approx(7 / 10)


def test_walking_with_double_support_has_no_flight():
    contact = gait_contact(T=200, period=50, stance=30, offset=25)  # 60 % stance -> double support
    m = summarize(make_rollout(200, contact=contact), warmup_s=0.0)
    assert m["mean_flight_time"] == 0.0
    assert m["flight_fraction"] == 0.0
    assert m["n_flight_phases"] == 0


def test_flight_phases_reports_env_and_length():
    T = 12
    contact = np.ones((T, 3, 2), dtype=bool)
    contact[3:5, 0] = False  # env 0: 2 steps
    contact[2:8, 2] = False  # env 2: 6 steps
    contact[9:11, 2] = False  # env 2: 2 steps
    env, start, length = flight_phases(contact, np.ones((T, 3), dtype=bool))
    assert env.tolist() == [0, 2, 2]
    assert start.tolist() == [3, 2, 9]
    assert length.tolist() == [2, 6, 2]


# ----------------------------------------------------------------------------- stride / duty


def test_stride_frequency_one_hz_and_duty_factor_sixty_percent():
    # Period 50 steps = 1 s at dt 0.02: one touchdown per foot per second, 30/50 stance.
    T = 500
    r = make_rollout(T, contact=gait_contact(T, period=50, stance=30, offset=25))
    m = summarize(r, warmup_s=0.0)
    assert m["stride_frequency"] == pytest.approx(1.0)
    assert m["duty_factor"] == pytest.approx(0.6)
    # Same steps at half the control period is twice as fast.
    valid = np.ones((T, 1), dtype=bool)
    assert stride_frequency(r.contact, valid, dt=0.01) == pytest.approx(2.0)


def test_a_lift_shorter_than_0_05_s_inside_a_stance_is_chatter_not_a_touchdown():
    # 1 s period, 30-step stances; inside each left stance the foot leaves the ground for 1 step (chatter), inside
    # each right stance for 3 steps (0.06 s: a real lift, so the right foot lands twice per stride).
    T = 500
    contact = gait_contact(T, period=50, stance=30, offset=25)
    t = np.arange(T)
    contact[(t % 50) == 25, 0, 0] = False
    right_phase = (t + 25) % 50
    contact[(right_phase >= 20) & (right_phase < 23), 0, 1] = False
    valid = np.ones((T, 1), dtype=bool)
    left, right = touchdowns(contact, valid, DT)
    assert (left, right) == (10, 20)  # 10 strides in 10 s; the right foot's 3-step lifts count
    assert stride_frequency(contact, valid, DT) == pytest.approx(30 / (2 * 10.0))
    assert touchdown_asymmetry(contact, valid, DT) == pytest.approx(1 / 3)  # one foot lands twice: a skip
    # Every rising edge counted (the metric before session 12): the left chatter doubles its touchdowns.
    assert tuple(touchdowns(contact, valid, DT, min_lift_s=0.0)) == (20, 20)
    symmetric = gait_contact(T, period=50, stance=30, offset=25)
    assert touchdown_asymmetry(symmetric, valid, DT) == 0.0
    assert np.isnan(touchdown_asymmetry(np.ones((T, 1, 2), dtype=bool), valid, DT))  # never lifts


def test_window_start_is_not_a_touchdown():
    # Foot already down when the window opens: no rising edge, so no touchdown.
    contact = np.ones((100, 1, 2), dtype=bool)
    assert stride_frequency(contact, np.ones((100, 1), dtype=bool), DT) == 0.0
    assert duty_factor(contact, np.ones((100, 1), dtype=bool)) == 1.0


# ----------------------------------------------------------------------------- energy


def test_energy_uses_abs_power_and_cot_only_positive_work():
    T, mass, vx = 100, 10.0, 1.0
    torque = np.tile([2.0, -3.0, 4.0], (T, 1, 1))
    dof_vel = np.tile([5.0, 2.0, -1.0], (T, 1, 1))  # powers +10, -6, -4 W
    base = np.tile([vx, 0.0, 0.0], (T, 1, 1))
    r = make_rollout(T, D=3, torque=torque, dof_vel=dof_vel, base_lin_vel=base, mass=np.array([mass]))
    m = summarize(r, warmup_s=0.0)
    assert m["mean_power"] == pytest.approx(20.0)
    assert m["cost_of_transport"] == pytest.approx(10.0 / (mass * GRAVITY * vx))


def test_purely_negative_power_costs_energy_but_no_positive_work():
    T = 10
    torque, dof_vel = np.full((T, 1, 2), 3.0), np.full((T, 1, 2), -2.0)  # -6 W per joint
    base = np.tile([0.5, 0.0, 0.0], (T, 1, 1))
    valid = np.ones((T, 1), dtype=bool)
    assert mean_power(torque, dof_vel, valid) == pytest.approx(12.0)
    assert cost_of_transport(torque, dof_vel, base, np.array([30.0]), valid, DT) == 0.0
    # Not moving forward: undefined cost of transport.
    assert np.isnan(cost_of_transport(torque, dof_vel, np.zeros((T, 1, 3)), np.array([30.0]), valid, DT))


def test_cot_pools_work_and_distance_over_envs():
    T = 20
    power = np.array([10.0, 30.0])  # W, one joint per env
    torque, dof_vel = np.ones((T, 2, 1)) * power[None, :, None], np.ones((T, 2, 1))
    base = np.zeros((T, 2, 3))
    base[..., 0] = [1.0, 2.0]
    mass = np.array([10.0, 20.0])
    expected = (10.0 + 30.0) / (GRAVITY * (10.0 * 1.0 + 20.0 * 2.0))
    valid = np.ones((T, 2), dtype=bool)
    assert cost_of_transport(torque, dof_vel, base, mass, valid, DT) == pytest.approx(expected)


# ----------------------------------------------------------------------------- masking


def _fall_scenario(T: int = 10, k: int = 4, sticky: bool = True) -> Rollout:
    """Env 0 tracks perfectly; env 1 has error 0.3 before falling at step k, garbage after."""
    cmd = np.tile([1.0, 0.0, 0.0], (T, 2, 1))
    base = cmd.copy()
    base[:k, 1, 0] = 0.7
    base[k:, 1, 0] = 100.0
    torque = np.ones((T, 2, 1))
    torque[k:, 1] = 1e6
    contact = np.ones((T, 2, 2), dtype=bool)
    contact[k - 2:, 1] = False  # lifts off 2 steps before the fall: cut by the fall, not a phase
    fallen = np.zeros((T, 2), dtype=bool)
    if sticky:
        fallen[k:, 1] = True
    else:
        fallen[k, 1] = True  # one-step termination flag must also mask later steps
    return make_rollout(T, E=2, D=1, cmd=cmd, base_lin_vel=base, torque=torque, dof_vel=np.ones((T, 2, 1)),
                        contact=contact, fallen=fallen)


@pytest.mark.parametrize("sticky", [True, False])
def test_fallen_env_contributes_only_steps_before_fall(sticky):
    T, k = 10, 4
    m = summarize(_fall_scenario(T, k, sticky), warmup_s=0.0)
    assert m["tracking_error"] == pytest.approx(k * 0.3 / (T + k))
    assert m["mean_power"] == pytest.approx(1.0)
    assert m["fall_rate"] == 0.5
    assert m["n_flight_phases"] == 0
    assert m["flight_fraction"] == pytest.approx(2 / (T + k))
    assert m["valid_fraction"] == pytest.approx((T + k) / (2 * T))


def test_fall_during_warmup_still_counts_in_fall_rate():
    fallen = np.zeros((20, 4), dtype=bool)
    fallen[2:, 1] = True
    assert fall_rate(fallen) == 0.25
    valid = valid_mask(fallen, DT, warmup_s=5 * DT)
    assert not valid[:, 1].any()
    assert valid[5:, [0, 2, 3]].all() and not valid[:5].any()


def test_warmup_window_is_skipped():
    T, warmup_steps = 30, 10
    cmd = np.tile([1.0, 0.0, 0.0], (T, 1, 1))
    base = np.tile([0.7, 0.0, 0.0], (T, 1, 1))
    base[:warmup_steps, 0, 0] = -5.0  # start-up transient
    pattern = [1, 0, 0, 1] + [1] * 4 + [0, 0, 0, 1] + [1] * 18  # phases at 1-2 (warm-up), 8-10 (straddles)
    r = make_rollout(T, cmd=cmd, base_lin_vel=base, contact=both_feet(pattern))
    m = summarize(r, warmup_s=warmup_steps * DT)
    assert m["tracking_error"] == pytest.approx(0.3)
    assert m["mean_forward_velocity"] == pytest.approx(0.7)
    assert m["n_flight_phases"] == 0
    assert m["flight_fraction"] == pytest.approx(1 / 20)
    assert summarize(r, warmup_s=0.0)["n_flight_phases"] == 2


# ----------------------------------------------------------------------------- inputs


def test_summarize_accepts_dict_of_torch_tensors():
    torch = pytest.importorskip("torch")
    T = 20
    r = make_rollout(T, cmd=np.tile([1.0, 0.0, 0.0], (T, 1, 1)), base_lin_vel=np.tile([0.8, 0.0, 0.0], (T, 1, 1)))
    data = {k: torch.as_tensor(getattr(r, k)) for k in ("cmd", "base_lin_vel", "contact", "torque", "dof_vel",
                                                       "fallen", "mass")}
    m = summarize(data, warmup_s=0.0)
    assert m["tracking_error"] == pytest.approx(0.2)
    assert m["fall_rate"] == 0.0


def test_shape_mismatch_is_rejected():
    with pytest.raises(ValueError):
        make_rollout(10, E=2, cmd=np.zeros((10, 3, 3)))
