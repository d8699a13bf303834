"""Weights of the objective r_task + lambda_H r_H-SLIP - lambda_SA L_SA: the task table, H-SLIP, self-anchoring.

The terms themselves are pure torch functions in ``gaitspan.rewards`` (task, hslip, anchor), which
re-export these configs. Sigmas and their sources: see ``gaitspan.rewards.task``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from gaitspan.errors import ConfigError

# Table names of the per-level weights, in LEG_LEVELS order.
LEVEL_WEIGHT_NAMES: tuple[str, str, str] = ("global_slip", "slip_up", "slip_low")

# The term names of each table, in the order the reward modules declare them (rewards.task.reward_terms,
# rewards.hslip.hslip_reward_terms, rewards.anchor.sa_reward_terms; tests/rewards check they agree): a config
# refuses an unknown name in `disabled` when it is made, without importing torch.
TASK_TERM_NAMES: tuple[str, ...] = (
    "tracking_lin_vel", "tracking_ang_vel", "feet_phase", "ang_vel_pitch", "orientation", "base_height",
    "original_pose", "action_rate", "close_feet", "feet_orientation", "ankle_roll_action", "alive", "flight_time")
HSLIP_TERM_NAMES: tuple[str, ...] = (
    *(f"{level}_{part}" for level in LEVEL_WEIGHT_NAMES for part in ("comp", "reb")),
    "touchdown", "flight", "stance_slip")
SA_TERM_NAMES: tuple[str, ...] = ("sa_seed_anchor", "sa_residual", "sa_self_similarity", "sa_temporal")
TERM_TABLES: dict[str, tuple[str, ...]] = {"task": TASK_TERM_NAMES, "H-SLIP": HSLIP_TERM_NAMES, "SA": SA_TERM_NAMES}


def check_term_names(table: str, where: str, disabled: Iterable[str], extra: Mapping[str, Any] | None = None) -> None:
    """One line of ConfigError for a term ``table`` ("task", "H-SLIP", "SA") cannot have: an ``extra`` name that is
    a table's own term (every table is summed into one total), or a name in ``disabled`` (``where``: the field or
    flag that gave it) that is neither the table's nor one of its extra terms."""
    extra = extra or {}
    builtin = {name: owner for owner, names in TERM_TABLES.items() for name in names}
    clash = [name for name in extra if name in builtin]
    if clash:
        raise ConfigError(f"extra {table} terms {', '.join(clash)}: already terms of the "
                          f"{', '.join(sorted({builtin[n] for n in clash}))} table; give a new name")
    known = (*TERM_TABLES[table], *extra)
    unknown = [name for name in disabled if name not in known]
    if unknown:
        elsewhere = [f"{name} is in the {builtin[name]} table" for name in unknown if name in builtin]
        hint = f" ({'; '.join(elsewhere)})" if elsewhere else ""
        raise ConfigError(f"{where}: no {table} term named {', '.join(unknown)}{hint}; the {table} terms are "
                          f"{', '.join(known)}")


@dataclass(frozen=True)
class GateConfig:
    """g_dyn = sigmoid((|v_cmd_xy| - center) / width), the regime gate every part shares: H-SLIP, the gated task
    rows (flight time, the faded feet phase), the SA terms (g_seed = 1 - g_dyn) and the residual bound.

    0.0025 at 0.5 m/s, 0.05 at 0.8, 0.27 at 1.0, 0.5 at 1.1, 0.98 at 1.5 (released seeds are trained on |v| <= 1).
    """

    center: float = 1.1  # m/s, g_dyn = 0.5 here
    width: float = 0.1  # m/s, sigmoid temperature


@dataclass
class HSlipConfig:
    """Weights and constants of the H-SLIP reward (eq. hslip_reward): the table's SLIP rows and H-SLIP's events.

    The table's Flight time row is a general term (TaskRewardConfig.flight_time), kept without H-SLIP.
    """

    global_slip: float = 4.8  # W_x of the global level (paper reward table)
    slip_up: float = 3.6  # W_x of the upper level
    slip_low: float = 3.6  # W_x of the lower level
    flight: float = 0.0  # w_flight of the indicator 1[no contact]; 0: the table's Flight time row is that term
    use_global: bool = True  # level switches for the 1-/2-/3-level ablation
    use_upper: bool = True
    use_lower: bool = True
    comp_share: float = 1.0  # split of W_x into compression / rebound weights (ours: both = W_x)
    reb_share: float = 1.0
    # Count a stance's compression and rebound only when the stance began from a flight phase (no foot on the
    # ground the step before its touchdown). Off = the paper's terms, which pay leg-length change in every stance,
    # so per second they pay cadence: a fast shuffle earns them like a run (DESIGN-NOTES, T1).
    stance_after_flight: bool = False
    touchdown: float = 2.0  # w_td (ours; the paper gives no number)
    stance_slip: float = -1.0  # w_slip, per m/s of command-orthogonal stance foot speed (ours)
    sigma_track: float = 0.5  # m/s, rebound tracking gate
    sigma_td: float = 0.5  # m/s, touchdown planar foot speed scale
    slip_command_eps: float = 0.1  # m/s, below this the command direction fades out (full planar slip)
    lambda_hslip: float = 1.0  # lambda_H-SLIP of the total objective
    disabled: tuple[str, ...] = ()  # H-SLIP term names switched off (HSLIP_TERM_NAMES or extra), e.g. ("touchdown",)
    # More H-SLIP terms declared in config alone: name -> rewards.manager.RewardTerm of RewardState, its weight
    # times lambda_hslip like the table's.
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        check_term_names("H-SLIP", "HSlipConfig.disabled", self.disabled, self.extra)

    def level_weights(self) -> tuple[float, float, float]:
        """W_x per level (global, upper, lower), 0 for a switched-off level."""
        on = (self.use_global, self.use_upper, self.use_lower)
        w = [getattr(self, name) if enabled else 0.0 for name, enabled in zip(LEVEL_WEIGHT_NAMES, on)]
        return (w[0], w[1], w[2])

    @classmethod
    def single_level(cls) -> HSlipConfig:
        """The global virtual leg only (the slip1 ablation)."""
        return cls(use_upper=False, use_lower=False)

    @classmethod
    def double_level(cls) -> HSlipConfig:
        """The upper and lower legs (the slip2 ablation)."""
        return cls(use_global=False)


@dataclass
class TaskRewardConfig:
    """Weights w_i of the reward table (0 = term off, not computed) and the constants they need.

    Robot constants (h*, d*, default pose, pose weights, ankle-roll joints) come with the RewardState.
    """

    tracking_lin_vel: float = 3.0
    tracking_ang_vel: float = 0.15
    feet_phase: float = 1.2
    flight_time: float = 3.6  # clamp(t_f / t_max, 0, 1), inside the g_dyn gate (as in the full method)
    ang_vel_pitch: float = -0.3
    orientation: float = -0.1
    base_height: float = -1.0
    original_pose: float = -0.05
    action_rate: float = -0.2
    close_feet: float = -1.0
    feet_orientation: float = -0.5
    ankle_roll_action: float = -0.1
    alive: float = 0.2
    lin_vel_sigma: float = 0.25  # Holosoma value, as the three below (see gaitspan.rewards.task)
    ang_vel_sigma: float = 0.25
    feet_phase_sigma: float = 0.008
    swing_height: float = 0.09  # m
    flight_time_max: float = 0.1  # t_max (s) of the flight-time row
    # CPU-budget options (off = the paper's table; `gaitspan grow --preset cpu` turns both on, see DESIGN-NOTES):
    # relative tracking: sigma_eff = lin_vel_sigma * max(1, |v_cmd_xy| / ref)^2 for ref > 0, so a command of
    # 2 m/s that is 1 m/s short still earns exp(-1) instead of exp(-4) and keeps its gradient.
    lin_vel_sigma_speed_ref: float = 0.0  # m/s; 0 = constant sigma
    # Fade the feet-phase template with g_seed = 1 - g_dyn: its fixed-clock swing profile (stance foot at
    # height 0) contradicts flight and a faster cadence, so it holds the walking structure only.
    feet_phase_seed_gated: bool = False
    # Global SLIP, SLIP-Up, SLIP-Low and H-SLIP's event terms; None = off
    hslip: HSlipConfig | None = field(default_factory=HSlipConfig)
    gate: GateConfig = field(default_factory=GateConfig)
    disabled: tuple[str, ...] = ()  # task term names switched off (TASK_TERM_NAMES or extra), e.g. ("alive",)
    # More terms declared in config alone: name -> rewards.manager.RewardTerm (a pure function of RewardState,
    # weight, gate, params); summed, logged and switched off like the table's.
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        check_term_names("task", "TaskRewardConfig.disabled", self.disabled, self.extra)
        if self.hslip is not None:  # the env sums both tables: an extra name in both is one name twice
            clash = sorted(set(self.extra) & set(self.hslip.extra))
            if clash:
                raise ConfigError(f"extra terms {', '.join(clash)} are both task and H-SLIP terms; give one a new name")

    @classmethod
    def general(cls) -> TaskRewardConfig:
        """The general table alone (flight time included), without H-SLIP: the methods "without H-SLIP"."""
        return cls(hslip=None)

    @classmethod
    def walking(cls) -> TaskRewardConfig:
        """The standard walking objective for seed training: the table without flight and SLIP terms."""
        return cls(hslip=None, flight_time=0.0)


@dataclass
class AnchorConfig:
    """Weights of the SA terms (0 = off, not computed) and their constants; terms switched off by name, and
    terms added in config alone."""

    lambda_sa: float = 1.0
    """lambda_SA: weight of the whole self-anchored loss in the objective."""
    seed_anchor: float = 0.5
    """Weight of ||a - a_seed||^2, strongest at low commanded speed."""
    residual: float = 0.1
    """Weight of ||a_res||^2 (residual compactness)."""
    self_similarity: float = 0.1
    """Weight of the phase-aware self-similarity term."""
    temporal: float = 1.0
    """Weight of the temporal-consistency term (no less smooth than the seed)."""
    coefficient: float = 1.0
    """Weight of the coefficient anchor (alpha near its rest value: 0 = the seed for the additive composition,
    beta for the normalised one), added to the actor loss."""
    num_phase_bins: int = 16
    """N_phi, phase bins of the self-similarity prototypes."""
    prototype_momentum: float = 0.01
    """mu of the EMA prototype update."""
    coefficient_beta: tuple[float, ...] = (1.0, 0.25, 0.10, 0.05)
    """beta, the anchor of the normalised composition's coefficients (one per wave scale)."""
    coefficient_w_min: float = 0.1
    """Floor of the coefficient anchor's speed-dependent weight."""
    similarity_eps: float = 1e-6
    """eps of the cosine similarities."""
    dof_vel_scale: float = 0.05
    """Joint velocities in the self-similarity feature, scaled as in the seed observation."""
    disabled: tuple[str, ...] = ()
    """SA terms switched off by name: sa_seed_anchor, sa_residual, sa_self_similarity, sa_temporal (or an extra
    term's name)."""
    extra: dict[str, Any] = field(default_factory=dict)
    """More SA terms declared in config alone (not a flag): name -> rewards.manager.RewardTerm of
    rewards.anchor.AnchorInputs, its weight (the reward's: negative for a penalty) times lambda_sa like the
    table's."""

    def __post_init__(self) -> None:
        check_term_names("SA", "--anchor.disabled", self.disabled, self.extra)
