"""The env's configs: velocity commands, domain randomisation and the env itself (50 Hz over 200 Hz physics).

Run by ``gaitspan.envs`` (``commands``, ``randomization``, ``locomotion``), which re-export them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from gaitspan.config.rewards import TaskRewardConfig


@dataclass
class CommandConfig:
    """Velocity commands: the box they are sampled from, how often, and the high-speed bias of growth."""

    lin_vel_x: tuple[float, float] = (-1.0, 1.0)  # m/s
    lin_vel_y: tuple[float, float] = (-1.0, 1.0)  # m/s
    ang_vel_yaw: tuple[float, float] = (-1.0, 1.0)  # rad/s
    resample_s: float = 10.0
    standing_prob: float = 0.2
    # High-speed bias (paper, General Training Setup): forward speed = lo + (hi - lo) * u**(1/p), u ~ U(0, 1),
    # with p ramping linearly from bias_start to bias_end over the first bias_ramp_frac of training.
    # p = 1 is uniform; p > 1 concentrates mass near the top of the range. Off (p = 1) for walking seeds.
    bias_start: float = 1.0
    bias_end: float = 1.0
    bias_ramp_frac: float = 0.95
    heading_free: bool = True  # yaw rate sampled directly (no heading controller)

    @staticmethod
    def growth(max_speed: float = 2.2) -> "CommandConfig":
        """GaitSpan's growth range: forward [0, max_speed] with the 1.0 -> 2.6 bias ramp."""
        return CommandConfig(
            lin_vel_x=(0.0, max_speed), lin_vel_y=(-0.3, 0.3), ang_vel_yaw=(-0.5, 0.5), bias_start=1.0, bias_end=2.6
        )


@dataclass
class RandomizationConfig:
    """Domain randomisation: the paper's table (Tab. "Domain randomization terms"), sampled per env at reset."""

    enabled: bool = True
    push_interval_s: tuple[float, float] = (12.0, 20.0)
    push_vel_xy_cap: float = 0.22  # m/s, magnitude of the added planar root velocity
    action_delay_steps: tuple[int, int] = (0, 1)
    dof_default_bias: float = 0.004  # rad, +-
    kp_kd_scale: tuple[float, float] = (0.9, 1.1)
    link_mass_scale: tuple[float, float] = (0.93, 1.07)
    torso_mass_add: tuple[float, float] = (-0.35, 1.5)  # kg
    friction: tuple[float, float] = (0.65, 1.1)
    base_com_offset: float = 0.008  # m, +- per axis
    reset_joint_pos_scale: tuple[float, float] = (0.94, 1.06)
    reset_joint_vel: float = 0.08  # rad/s, +-


@dataclass
class EnvConfig:
    """The locomotion env: robot, batch, physics, timing, observation blocks, commands, randomisation, reward and
    termination (`gaitspan.envs.locomotion.LocomotionEnv`)."""

    robot: str = "g1_29dof"
    num_envs: int = 64
    nthread: int = 0  # physics threads; 0 = all cores
    backend: str = "cpu"  # cpu | warp
    device: str | None = None  # warp backend: "cuda", "cuda:1", "cpu" (None: CUDA if Warp finds one)
    terrain: str = "flat"  # flat | rough | mixed (flat and uneven 2 m squares, robots/model.py mixed_heights)
    episode_s: float = 20.0
    control_dt: float = 0.02
    substeps: int = 4  # physics steps per control step (200 Hz)
    gait_period: float = 1.0  # s
    gait_period_range: tuple[float, float] | None = None  # sampled per command resample when set
    # GaitWave phase scales: when set, the actor observation gets a wave_phase block (sin/cos of one phase
    # accumulator per scale and foot) after the seed-layout terms, for the composed GaitSpan actor.
    wave_scales: tuple[float, ...] = ()
    commands: CommandConfig = field(default_factory=CommandConfig)
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)
    rewards: TaskRewardConfig = field(default_factory=TaskRewardConfig.walking)
    min_base_height_frac: float = 0.5  # terminate when the root falls below this share of h*
    max_tilt_cos: float = 0.5  # terminate when projected gravity z rises above -this (tilt > 60 deg)
    # Clip the per-step total at zero (legged_gym's only_positive_rewards). Off: measured with FastSAC on
    # g1_23dof, clipping zeroed every early reward (exploration penalties outweigh the task terms), the critic
    # went flat and the actor only maximised entropy; unclipped, the penalties teach smooth actions first.
    only_positive_rewards: bool = False
    # Cap on the joint-limit-aware action bounds, in raw action units (x action_scale = rad). Holosoma bounds each
    # joint by max |limit - default| / scale (up to ~13 units, 3 rad, for a G1 hip); on a CPU budget that lets
    # early exploration jump between extremes (action-rate penalty ~600 per step measured), so we cap it.
    action_bound_cap: float = 4.0
    seed: int = 0
