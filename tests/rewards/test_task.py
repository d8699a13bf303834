"""The general reward table: every term on hand-computed cases, and compute_reward's weighted sum."""

import math
from dataclasses import replace

import pytest
import torch

from gaitspan.config.rewards import HSlipConfig
from gaitspan.errors import ConfigError
from gaitspan.rewards.manager import RewardTerm, dynamic_gate
from gaitspan.rewards.state import RewardState, yaw_from_quat
from gaitspan.rewards.task import (
    TaskRewardConfig,
    alive,
    compute_reward,
    expected_foot_height,
    feet_lateral_distance,
    feet_phase,
    flight_time,
    penalty_action_rate,
    penalty_ang_vel_pitch,
    penalty_ankle_roll_action,
    penalty_base_height,
    penalty_close_feet,
    penalty_feet_orientation,
    penalty_orientation,
    penalty_original_pose,
    reward_terms,
    tracking_ang_vel,
    tracking_lin_vel,
)

N, D = 3, 4


def yaw_quat(yaw: float, n: int = N) -> torch.Tensor:
    return torch.tensor([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]).expand(n, 4).clone()


def test_tracking_lin_vel_is_one_when_perfect_and_exp_minus_one_at_sqrt_sigma():
    sigma = 0.25
    cmd = torch.tensor([[1.0, -0.5, 0.3]] * N)
    vel = torch.zeros(N, 3)
    vel[:, :2] = cmd[:, :2]
    vel[:, 2] = 0.7  # vertical velocity is not tracked
    assert torch.allclose(tracking_lin_vel(vel, cmd, sigma), torch.ones(N))
    off = vel.clone()
    off[:, 0] += math.sqrt(sigma) * 0.6
    off[:, 1] -= math.sqrt(sigma) * 0.8  # |error| = sqrt(sigma), split over x and y
    assert torch.allclose(tracking_lin_vel(off, cmd, sigma), torch.full((N,), math.exp(-1.0)))


def test_tracking_ang_vel_uses_yaw_rate_only():
    sigma = 0.25
    cmd = torch.tensor([[0.0, 0.0, 0.8]] * N)
    ang = torch.tensor([[2.0, -1.0, 0.8]] * N)  # roll/pitch rates are ignored
    assert torch.allclose(tracking_ang_vel(ang, cmd, sigma), torch.ones(N))
    ang[:, 2] = 0.8 + math.sqrt(sigma)
    assert torch.allclose(tracking_ang_vel(ang, cmd, sigma), torch.full((N,), math.exp(-1.0)))


def test_swing_template_grounded_at_stand_phase_apex_at_zero():
    h = 0.09
    phase = torch.tensor([-math.pi, -math.pi / 2, 0.0, math.pi / 2, math.pi])
    z = expected_foot_height(phase, h)
    assert torch.allclose(z, torch.tensor([0.0, h / 2, h, h / 2, 0.0]), atol=1e-7)
    rising = expected_foot_height(torch.linspace(-math.pi, 0.0, 50), h)
    assert torch.all(rising[1:] >= rising[:-1])


def test_feet_phase_one_on_template_and_penalises_a_grounded_swing_foot():
    h, sigma = 0.09, 0.008
    phase = torch.tensor([[0.0, -math.pi]] * N)  # left at apex, right grounded (Holosoma's anti-phase)
    on_template = torch.tensor([[h, 0.0]] * N)
    assert torch.allclose(feet_phase(on_template, phase, h, sigma), torch.ones(N))
    both_down = torch.zeros(N, 2)
    assert torch.allclose(feet_phase(both_down, phase, h, sigma), torch.full((N,), math.exp(-(h**2) / sigma)))


def test_flight_time_ratio_clamped():
    t = torch.tensor([0.0, 0.05, 0.1, 0.3])
    assert torch.allclose(flight_time(t, 0.1), torch.tensor([0.0, 0.5, 1.0, 1.0]))


def test_pitch_rate_penalty_reads_only_the_y_axis():
    ang = torch.tensor([[0.5, 2.0, 0.7], [3.0, 0.0, -1.0], [0.0, -0.5, 0.0]])
    assert torch.allclose(penalty_ang_vel_pitch(ang), torch.tensor([4.0, 0.0, 0.25]))


def test_orientation_penalty_zero_when_level_sin_squared_when_tilted():
    theta = 0.3
    g = torch.tensor([[0.0, 0.0, -1.0], [0.0, math.sin(theta), -math.cos(theta)]])
    assert torch.allclose(penalty_orientation(g), torch.tensor([0.0, math.sin(theta) ** 2]))


def test_base_height_penalty_zero_at_target():
    h = torch.tensor([0.7, 0.8, 0.6])
    assert torch.allclose(penalty_base_height(h, 0.7), torch.tensor([0.0, 0.01, 0.01]), atol=1e-7)


def test_original_pose_penalty_weighted_squared_deviation():
    q = torch.tensor([[0.1, 0.2, 0.0, -0.3]])
    q_def = torch.tensor([0.1, 0.0, 0.5, 0.0])
    w = torch.tensor([10.0, 1.0, 2.0, 0.5])
    expected = 1.0 * 0.2**2 + 2.0 * 0.5**2 + 0.5 * 0.3**2
    assert torch.allclose(penalty_original_pose(q, q_def, w), torch.tensor([expected]))
    assert penalty_original_pose(q_def.unsqueeze(0), q_def, w).item() == 0.0


def test_action_rate_penalty():
    a = torch.tensor([[1.0, 0.0, 2.0, 0.0]])
    last = torch.tensor([[0.0, 0.0, 1.0, -1.0]])
    assert torch.allclose(penalty_action_rate(a, last), torch.tensor([3.0]))


def test_close_feet_fires_only_under_threshold():
    s = RewardState.standing(2, D, stance_width=0.2)
    feet = s.foot_pos.clone()
    feet[1, 0, 1], feet[1, 1, 1] = 0.05, -0.05  # env 1: feet 0.1 m apart laterally
    feet[1, 0, 0] = 0.4  # a forward offset does not count as lateral distance
    assert torch.allclose(feet_lateral_distance(feet, s.root_quat), torch.tensor([0.2, 0.1]))
    assert torch.equal(penalty_close_feet(feet, s.root_quat, 0.15), torch.tensor([0.0, 1.0]))


def test_close_feet_is_measured_in_the_root_yaw_frame():
    q = yaw_quat(math.pi / 2, 2)  # robot faces world +y: its lateral axis is world -x
    feet = torch.zeros(2, 2, 3)
    feet[0, 0, 1] = 0.3  # env 0: feet 0.3 m apart along world y = the robot's forward axis
    feet[1, 0, 0] = -0.3  # env 1: feet 0.3 m apart along world x = the robot's lateral axis
    assert torch.allclose(feet_lateral_distance(feet, q), torch.tensor([0.0, 0.3]), atol=1e-6)
    assert torch.equal(penalty_close_feet(feet, q, 0.15), torch.tensor([1.0, 0.0]))


def test_yaw_from_quat():
    for yaw in (0.0, 0.7, -2.0, 3.0):
        assert yaw_from_quat(yaw_quat(yaw, 1)).item() == pytest.approx(yaw, abs=1e-6)


def test_feet_orientation_zero_when_flat():
    theta = 0.2
    flat, tilted = [0.0, 0.0, -1.0], [math.sin(theta), 0.0, -math.cos(theta)]
    g = torch.tensor([[flat, flat], [tilted, flat]])
    assert torch.allclose(penalty_feet_orientation(g), torch.tensor([0.0, math.sin(theta)]))


def test_ankle_roll_action_penalty_reads_the_ankle_roll_indices():
    a = torch.tensor([[0.5, -0.2, 3.0, 0.4]])
    assert torch.allclose(penalty_ankle_roll_action(a, torch.tensor([1, 3])), torch.tensor([0.6]))
    assert penalty_ankle_roll_action(a, torch.zeros(0, dtype=torch.long)).item() == 0.0


def test_alive_is_one():
    assert torch.equal(alive(N, torch.zeros(1)), torch.ones(N))


def _busy_state() -> RewardState:
    """A state where every table term is nonzero."""
    torch.manual_seed(0)
    s = RewardState.standing(N, D)
    return replace(
        s,
        base_lin_vel=torch.randn(N, 3),
        base_ang_vel=torch.randn(N, 3),
        projected_gravity=torch.nn.functional.normalize(torch.tensor([[0.1, -0.2, -1.0]] * N), dim=-1),
        base_height=s.base_height + 0.05,
        command=torch.tensor([[0.5, 0.1, 0.2]] * N),
        dof_pos=torch.randn(N, D),
        actions=torch.randn(N, D),
        last_actions=torch.randn(N, D),
        foot_projected_gravity=torch.nn.functional.normalize(torch.randn(N, 2, 3), dim=-1),
        gait_phase=torch.tensor([[0.0, -math.pi]] * N),
        ankle_roll_idx=torch.tensor([1, 3]),
        close_feet_threshold=0.25,
    )


def test_compute_reward_sums_w_dt_r_over_the_table():
    s, cfg = _busy_state(), TaskRewardConfig.walking()
    reward, terms = compute_reward(s, cfg)
    table = {name: term for name, term in reward_terms(cfg).items() if term.weight != 0.0}
    assert set(terms) == set(table) == {name for name in reward_terms(cfg) if name != "flight_time"}
    expected = torch.zeros(N)
    for name, term in table.items():
        assert term.gate == "always" and term.weight == getattr(cfg, name)
        r = term.func(s, **term.params)
        assert torch.allclose(terms[name], getattr(cfg, name) * s.dt * r)
        expected += getattr(cfg, name) * s.dt * r
        assert torch.any(r != 0), name  # the busy state exercises every term
    assert torch.allclose(reward, expected)
    reward_half_dt, _ = compute_reward(replace(s, dt=s.dt / 2), cfg)
    assert torch.allclose(reward_half_dt, reward / 2)


def test_table_weights():
    cfg = TaskRewardConfig()
    assert (cfg.tracking_lin_vel, cfg.tracking_ang_vel, cfg.feet_phase, cfg.alive) == (3.0, 0.15, 1.2, 0.2)
    assert (cfg.ang_vel_pitch, cfg.orientation, cfg.base_height, cfg.original_pose) == (-0.3, -0.1, -1.0, -0.05)
    assert (cfg.action_rate, cfg.close_feet, cfg.feet_orientation, cfg.ankle_roll_action) == (-0.2, -1.0, -0.5, -0.1)
    h = cfg.hslip
    assert (cfg.flight_time, h.global_slip, h.slip_up, h.slip_low) == (3.6, 4.8, 3.6, 3.6)


def test_walking_config_has_no_flight_or_slip_terms():
    s = replace(_busy_state(), flight_time=torch.full((N,), 0.05), foot_contact=torch.zeros(N, 2, dtype=torch.bool))
    s = replace(s, command=torch.tensor([[2.0, 0.0, 0.0]] * N))  # high speed: the H-SLIP gate is open
    walk_reward, walk_terms = compute_reward(s, TaskRewardConfig.walking())
    full_reward, full_terms = compute_reward(s, TaskRewardConfig())
    growth_names = set(full_terms) - set(walk_terms)
    assert {"flight_time", "global_slip_comp", "slip_up_reb", "slip_low_comp", "touchdown"} <= growth_names
    assert not any("slip" in name or "flight" in name for name in walk_terms)
    assert full_terms["flight_time"].min() > 0  # airborne for 0.05 s
    assert torch.allclose(full_reward - walk_reward, sum(full_terms[n] for n in growth_names))


def test_the_flight_time_row_stays_without_hslip():
    # The general table's row is not H-SLIP's: "without H-SLIP" (vanilla, gaitwave_only) keeps it, gated as in
    # the full method, and it pays the same there.
    s = replace(_busy_state(), flight_time=torch.full((N,), 0.05), foot_contact=torch.zeros(N, 2, dtype=torch.bool))
    s = replace(s, command=torch.tensor([[2.0, 0.0, 0.0]] * N))
    _, general = compute_reward(s, TaskRewardConfig.general())
    _, full = compute_reward(s, TaskRewardConfig())
    assert not any("slip" in name or name == "touchdown" for name in general)
    expected = s.dt * 3.6 * dynamic_gate(s.command) * 0.5  # clamp(0.05 / 0.1) = 0.5
    assert torch.allclose(general["flight_time"], expected) and torch.equal(general["flight_time"], full["flight_time"])


def test_a_term_is_switched_off_by_name_in_its_own_table():
    s = _busy_state()
    _, full = compute_reward(s, TaskRewardConfig())
    assert {"touchdown", "alive", "global_slip_comp", "tracking_lin_vel"} <= set(full)
    cfg = TaskRewardConfig(disabled=("alive",), hslip=HSlipConfig(disabled=("touchdown",)))
    reward, terms = compute_reward(s, cfg)
    assert set(full) - set(terms) == {"touchdown", "alive"}
    assert torch.allclose(reward, sum(full[name] for name in terms))
    # An unknown name is one line at config time, naming the table's terms; another table's name says where it is.
    with pytest.raises(ConfigError, match=r"^TaskRewardConfig.disabled: no task term named aliv; the task terms are "
                                          r"tracking_lin_vel, .*, flight_time$"):
        TaskRewardConfig(disabled=("aliv",))
    with pytest.raises(ConfigError, match=r"no task term named touchdown \(touchdown is in the H-SLIP table\)"):
        TaskRewardConfig(disabled=("touchdown",))
    with pytest.raises(ConfigError, match=r"^HSlipConfig.disabled: no H-SLIP term named touchdwn; the H-SLIP terms "
                                          r"are global_slip_comp, .*, stance_slip$"):
        HSlipConfig(disabled=("touchdwn",))
    # H-SLIP's names leave with H-SLIP: the general table (hslip None) or lambda_H 0 drops them, disabled or not.
    _, general = compute_reward(s, replace(TaskRewardConfig.general(), disabled=("alive",)))
    assert "alive" not in general and not any(name.startswith(("global_slip", "touchdown")) for name in general)
    _, no_hslip = compute_reward(s, TaskRewardConfig(hslip=HSlipConfig(lambda_hslip=0.0, disabled=("touchdown",))))
    assert set(no_hslip) == set(general) | {"alive"}


def test_an_hslip_term_is_added_through_config_alone_times_lambda_h():
    s = replace(_busy_state(), command=torch.tensor([[1.1, 0.0, 0.0], [2.0, 0.0, 0.0], [0.5, 0.0, 0.0]]))
    lifted = RewardTerm(lambda state: state.base_height, 2.0, "dyn")  # a user's term: the root height, running only
    cfg = TaskRewardConfig(hslip=HSlipConfig(lambda_hslip=0.5, extra={"root_height": lifted}))
    reward, terms = compute_reward(s, cfg)
    g_dyn = dynamic_gate(s.command)  # 0.5, ~1, ~0
    assert torch.allclose(terms["root_height"], 0.5 * 2.0 * s.dt * g_dyn * s.base_height)
    assert torch.allclose(reward, sum(terms.values()))
    _, off = compute_reward(s, replace(cfg, hslip=replace(cfg.hslip, disabled=("root_height",))))
    assert set(terms) - set(off) == {"root_height"}
    with pytest.raises(ConfigError, match="^extra H-SLIP terms touchdown: already terms of the H-SLIP table"):
        HSlipConfig(extra={"touchdown": lifted})
    with pytest.raises(ConfigError, match="^extra terms root_height are both task and H-SLIP terms"):
        TaskRewardConfig(extra={"root_height": lifted}, hslip=HSlipConfig(extra={"root_height": lifted}))


def test_zero_weight_terms_are_not_computed_and_extra_terms_are_added():
    s = _busy_state()
    cfg = replace(TaskRewardConfig.walking(), feet_phase=0.0, alive=0.0)
    reward, terms = compute_reward(s, cfg)
    assert "feet_phase" not in terms and "alive" not in terms
    extra = {"sa_seed_anchor": torch.full((N,), -0.5)}
    reward_extra, terms_extra = compute_reward(s, cfg, extra_terms=extra)
    assert torch.allclose(reward_extra, reward - 0.5)
    assert torch.equal(terms_extra["sa_seed_anchor"], extra["sa_seed_anchor"])
    with pytest.raises(KeyError):
        compute_reward(s, cfg, extra_terms={"tracking_lin_vel": torch.zeros(N)})


def test_standing_state_shapes():
    s = RewardState.standing(N, D)
    s.check()
    with pytest.raises(ValueError):
        replace(s, foot_contact=torch.ones(N, 2)).check()  # not bool


def test_relative_tracking_sigma_scales_with_the_command_above_the_reference_speed():
    cmd = torch.tensor([[0.5, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    vel = cmd.clone()
    vel[:, 0] -= 0.5  # every env 0.5 m/s short
    constant = tracking_lin_vel(vel, cmd, 0.25)
    relative = tracking_lin_vel(vel, cmd, 0.25, speed_ref=1.0)
    assert torch.allclose(constant, torch.full((3,), math.exp(-1.0)))
    # at or below the reference speed nothing changes; at 2 m/s sigma is 4x: exp(-0.25 / 1.0)
    assert torch.allclose(relative[:2], constant[:2])
    assert torch.isclose(relative[2], torch.tensor(math.exp(-0.25)))
    # 1 m/s short of 2 m/s keeps exp(-1) of the reward (the constant sigma leaves exp(-4))
    vel[2, 0] = 1.0
    assert torch.isclose(tracking_lin_vel(vel, cmd, 0.25, speed_ref=1.0)[2], torch.tensor(math.exp(-1.0)))


def test_seed_gated_feet_phase_holds_when_walking_and_fades_at_running_speed():
    s = replace(_busy_state(), command=torch.tensor([[0.3, 0.0, 0.0], [1.1, 0.0, 0.0], [2.0, 0.0, 0.0]]))
    _, plain = compute_reward(s, TaskRewardConfig())
    _, gated = compute_reward(s, TaskRewardConfig(feet_phase_seed_gated=True))
    ratio = gated["feet_phase"] / plain["feet_phase"]
    assert ratio[0] > 0.999  # g_dyn(0.3) ~ 3e-4
    assert torch.isclose(ratio[1], torch.tensor(0.5))  # the gate's centre
    assert ratio[2] < 1e-3
    for name in plain:  # nothing else moves
        if name != "feet_phase":
            assert torch.equal(plain[name], gated[name]), name
