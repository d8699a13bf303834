"""H-SLIP terms on physically obvious cases: virtual legs, compression/rebound, events, slip, gates."""

import math
from dataclasses import replace

import torch

from gaitspan.rewards.hslip import (
    HSlipConfig,
    compression,
    dynamic_gate,
    flight,
    hslip_reward_terms,
    leg_length_rate,
    next_stance_after_flight,
    rebound,
    stance_slip,
    touchdown,
    tracking_gate,
)
from gaitspan.rewards.manager import active_terms, regime_gates, weighted_terms
from gaitspan.rewards.state import LEG_LEVELS, RewardState, leg_lengths

N, D = 2, 4


def cmd(vx: float, vy: float = 0.0, n: int = N) -> torch.Tensor:
    return torch.tensor([[vx, vy, 0.0]] * n)


def test_leg_lengths_levels_root_foot_root_knee_knee_foot():
    root = torch.tensor([[0.0, 0.0, 1.0]])
    knee = torch.tensor([[[0.0, 0.1, 0.5], [0.0, -0.1, 0.6]]])
    sole = torch.tensor([[[0.0, 0.1, 0.0], [0.0, -0.1, 0.2]]])
    lengths = leg_lengths(root, knee, sole)
    assert lengths.shape == (1, 3, 2)
    expected = torch.tensor([[[math.sqrt(0.01 + 1.0), math.sqrt(0.01 + 0.64)],
                              [math.sqrt(0.01 + 0.25), math.sqrt(0.01 + 0.16)], [0.5, 0.4]]])
    assert torch.allclose(lengths, expected)


def test_compression_counts_only_stance_legs_that_shorten():
    # levels x feet; foot 0 in contact, foot 1 in swing
    rate = torch.tensor([[[-1.0, -2.0], [0.5, -3.0], [-0.25, 4.0]]])
    contact = torch.tensor([[True, False]])
    assert torch.allclose(compression(rate, contact), torch.tensor([[1.0, 0.0, 0.25]]))
    assert torch.allclose(rebound(rate, contact), torch.tensor([[0.0, 0.5, 0.0]]))


def test_leg_length_rate_is_a_finite_difference():
    now, prev = torch.full((1, 3, 2), 0.80), torch.full((1, 3, 2), 0.82)
    assert torch.allclose(leg_length_rate(now, prev, 0.02), torch.full((1, 3, 2), -1.0))


def hslip_parts(s: RewardState, cfg: HSlipConfig) -> dict[str, torch.Tensor]:
    """lambda_H r^H-SLIP's weighted parts without dt (dt = 1), as the reward manager computes them."""
    return weighted_terms(active_terms(hslip_reward_terms(cfg)), s, 1.0, regime_gates(dynamic_gate(s.command)))


def raw_levels(s: RewardState) -> dict[str, torch.Tensor]:
    comp, reb = compression(s.leg_rate, s.foot_contact), rebound(s.leg_rate, s.foot_contact)
    return {**{f"comp_{lv}": comp[:, i] for i, lv in enumerate(LEG_LEVELS)},
            **{f"reb_{lv}": reb[:, i] for i, lv in enumerate(LEG_LEVELS)}}


def _moving_legs(delta: float) -> RewardState:
    """Standing robot whose every virtual leg changed by ``delta`` m since the last step, high-speed command."""
    s = RewardState.standing(N, D)
    s = replace(s, prev_leg_len=s.leg_lengths() - delta, command=cmd(2.0))
    return replace(s, base_lin_vel=s.command.clone())  # perfect tracking: g_track = 1


def test_state_level_compression_and_rebound():
    dt = 0.02
    shortening = raw_levels(_moving_legs(-0.01))  # each leg 1 cm shorter: -0.5 m/s
    lengthening = raw_levels(_moving_legs(+0.01))
    for level in ("global", "upper", "lower"):
        assert torch.allclose(shortening[f"comp_{level}"], torch.full((N,), 2 * 0.01 / dt))  # both feet
        assert torch.allclose(shortening[f"reb_{level}"], torch.zeros(N))
        assert torch.allclose(lengthening[f"reb_{level}"], torch.full((N,), 2 * 0.01 / dt))
        assert torch.allclose(lengthening[f"comp_{level}"], torch.zeros(N))
    airborne = replace(_moving_legs(-0.01), foot_contact=torch.zeros(N, 2, dtype=torch.bool))
    assert torch.allclose(raw_levels(airborne)["comp_global"], torch.zeros(N))


def test_stance_after_flight_counts_only_stances_that_began_in_the_air():
    """With stance_after_flight, a foot's compression and rebound count only while its stance began from flight;
    off (the paper's terms), every stance counts."""
    shortening, lengthening = _moving_legs(-0.01), _moving_legs(+0.01)
    from_flight = torch.tensor([[True, False], [False, False]])  # env 0: left stance began in the air
    on, off = HSlipConfig(stance_after_flight=True), HSlipConfig()
    for s, term in ((shortening, "global_slip_comp"), (lengthening, "global_slip_reb")):
        one_leg = hslip_parts(replace(s, stance_after_flight=from_flight), on)[term]
        both_legs = hslip_parts(replace(s, stance_after_flight=from_flight), off)[term]
        assert torch.allclose(one_leg, torch.tensor([0.5, 0.0]) * both_legs)  # env 0: one of two legs; env 1: none
        assert torch.allclose(hslip_parts(s, on)[term], torch.zeros(N))  # no flag recorded: no stance counts


def test_stance_after_flight_flag_set_at_touchdown_from_the_air_held_cleared_at_lift_off():
    b = lambda *rows: torch.tensor(rows, dtype=torch.bool)
    flags = torch.zeros(1, 2, dtype=torch.bool)
    # (contact now, contact before, flight time before): left lands from the air, then holds, then lifts off;
    # right lands from a walk (left still on the ground the step before): never flagged.
    steps = [(b([True, False]), b([False, False]), 0.04, [True, False]),
             (b([True, False]), b([True, False]), 0.0, [True, False]),
             (b([True, True]), b([True, False]), 0.0, [True, False]),
             (b([False, True]), b([True, True]), 0.0, [False, False])]
    for contact, last, t_air, expected in steps:
        flags = next_stance_after_flight(flags, contact, last, torch.tensor([t_air]))
        assert flags.tolist() == [expected]


def test_rebound_is_scaled_by_the_tracking_gate():
    cfg = HSlipConfig()
    s = _moving_legs(+0.01)
    err = torch.tensor([0.0, cfg.sigma_track])  # env 1 lags the command by sigma_track
    s = replace(s, base_lin_vel=s.command - torch.stack((err, torch.zeros(N), torch.zeros(N)), dim=-1))
    g_track = tracking_gate(s.base_lin_vel, s.command, cfg.sigma_track)
    assert torch.allclose(g_track, torch.tensor([1.0, math.exp(-1.0)]))
    parts = hslip_parts(s, cfg)
    expected = cfg.global_slip * dynamic_gate(s.command) * g_track * raw_levels(s)["reb_global"]
    assert torch.allclose(parts["global_slip_reb"], expected)
    assert parts["global_slip_reb"][1] < parts["global_slip_reb"][0]
    # compression is not gated by tracking
    shortening = replace(s, prev_leg_len=s.leg_lengths() + 0.01)
    parts_c = hslip_parts(shortening, cfg)
    assert torch.allclose(parts_c["global_slip_comp"][0], parts_c["global_slip_comp"][1])


def test_tracking_gate_values():
    v = torch.tensor([[1.0, 0.0, 0.3], [1.0 + 0.3, 0.4, 0.0]])  # error 0.5 in env 1
    assert torch.allclose(tracking_gate(v, cmd(1.0), 0.5), torch.tensor([1.0, math.exp(-1.0)]))


def test_dynamic_gate_off_in_seed_range_on_well_above():
    g = dynamic_gate(torch.tensor([[0.5, 0.0, 0.0], [1.1, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, -2.0, 1.0]]))
    assert g[0] < 0.01 and g[2] > 0.99 and g[3] > 0.99  # lateral speed counts, yaw rate does not
    assert abs(g[1].item() - 0.5) < 1e-6
    speeds = torch.linspace(0.0, 2.5, 30)
    ramp = dynamic_gate(torch.stack((speeds, torch.zeros(30), torch.zeros(30)), dim=-1))
    assert torch.all(ramp[1:] > ramp[:-1])


def test_touchdown_only_on_the_first_contact_step():
    sigma = 0.5
    vel = torch.zeros(4, 2, 3)
    vel[:, 0, 0], vel[:, 0, 2] = 0.5, -1.0  # left foot: 0.5 m/s planar, vertical speed ignored
    contact = torch.tensor([[True, False], [True, True], [False, False], [True, False]])
    last = torch.tensor([[False, False], [True, True], [True, True], [True, False]])
    r = touchdown(contact, last, vel, sigma)
    # env 0: new left contact; 1: already in stance; 2: lift-off; 3: stance continues
    assert torch.allclose(r, torch.tensor([math.exp(-1.0), 0.0, 0.0, 0.0]))
    both_new = torch.ones(1, 2, dtype=torch.bool)
    both = touchdown(both_new, ~both_new, torch.zeros(1, 2, 3), sigma)
    assert both.item() == 2.0


def test_flight_only_without_contact():
    contact = torch.tensor([[False, False], [True, False], [False, False]])
    t_f = torch.tensor([0.05, 0.05, 0.5])
    assert torch.allclose(flight(contact, t_f, 0.0), torch.tensor([1.0, 0.0, 1.0]))
    assert torch.allclose(flight(contact, t_f, 0.1), torch.tensor([0.5, 0.0, 1.0]))


def test_stance_slip_penalises_orthogonal_not_along_command():
    q = torch.tensor([[1.0, 0.0, 0.0, 0.0]] * 4)
    vel = torch.zeros(4, 2, 3)
    vel[0, 0, 0] = 0.8  # along the command
    vel[1, 0, 1] = 0.3  # orthogonal
    vel[2, 1, 1] = 0.3  # orthogonal, but the right foot is in swing
    vel[3, 0, :2] = torch.tensor([0.6, 0.3])  # mixed: only 0.3 counts
    contact = torch.tensor([[True, True], [True, True], [True, False], [True, False]])
    r = stance_slip(vel, contact, cmd(1.0, n=4), q)
    assert torch.allclose(r, torch.tensor([0.0, 0.3, 0.0, 0.3]), atol=1e-6)


def test_stance_slip_full_planar_speed_at_zero_command():
    q = torch.tensor([[1.0, 0.0, 0.0, 0.0]])
    vel = torch.zeros(1, 2, 3)
    vel[0, 0, :2] = torch.tensor([0.3, 0.4])
    contact = torch.ones(1, 2, dtype=torch.bool)
    assert torch.allclose(stance_slip(vel, contact, cmd(0.0, n=1), q), torch.tensor([0.5]))


def test_stance_slip_command_follows_the_root_heading():
    yaw = math.pi / 2  # robot faces world +y, so a forward command points along world +y
    q = torch.tensor([[math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]] * 2)
    vel = torch.zeros(2, 2, 3)
    vel[0, 0, 1] = 0.5  # world y: along the command
    vel[1, 0, 0] = 0.5  # world x: orthogonal
    contact = torch.tensor([[True, False], [True, False]])
    assert torch.allclose(stance_slip(vel, contact, cmd(1.0), q), torch.tensor([0.0, 0.5]), atol=1e-6)


def test_dynamic_gate_silences_shaping_at_walking_speed_but_not_slip():
    cfg = HSlipConfig()
    s = _moving_legs(-0.01)
    vel = torch.zeros(N, 2, 3)
    vel[:, 0, 1] = 0.2  # orthogonal stance slip
    slow = replace(s, command=cmd(0.5), base_lin_vel=cmd(0.5), foot_vel=vel)
    fast = replace(s, command=cmd(2.0), base_lin_vel=cmd(2.0), foot_vel=vel)
    slow_parts, fast_parts = hslip_parts(slow, cfg), hslip_parts(fast, cfg)
    assert torch.all(slow_parts["global_slip_comp"] < 0.01 * fast_parts["global_slip_comp"])
    assert torch.allclose(slow_parts["stance_slip"], torch.full((N,), cfg.stance_slip * 0.2))
    assert torch.allclose(fast_parts["stance_slip"], slow_parts["stance_slip"])


def test_level_switches_for_the_ablation():
    s = _moving_legs(-0.01)
    full = hslip_parts(s, HSlipConfig())
    single = hslip_parts(s, HSlipConfig.single_level())
    double = hslip_parts(s, HSlipConfig.double_level())
    assert {"global_slip_comp", "slip_up_comp", "slip_low_comp"} <= set(full)
    assert not any(name.startswith(("slip_up", "slip_low")) for name in single) and "global_slip_comp" in single
    assert not any(name.startswith("global_slip") for name in double) and {"slip_up_comp", "slip_low_comp"} <= set(double)


def test_hslip_reward_parts_sum_and_lambda_scales():
    s = replace(_moving_legs(+0.01), foot_contact=torch.tensor([[True, False]] * N))
    s = replace(s, last_foot_contact=torch.zeros(N, 2, dtype=torch.bool))
    cfg = HSlipConfig()
    parts = hslip_parts(s, cfg)
    total = sum(parts.values())
    assert torch.all(parts["touchdown"] > 0)
    doubled = sum(hslip_parts(s, replace(cfg, lambda_hslip=2.0)).values())
    assert torch.allclose(doubled, 2 * total)
    # the table's single level weight splits into compression and rebound weights
    parts_half = hslip_parts(s, replace(cfg, reb_share=0.5))
    assert torch.allclose(parts_half["global_slip_reb"], 0.5 * parts["global_slip_reb"])
