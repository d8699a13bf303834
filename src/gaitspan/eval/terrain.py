"""Evaluation terrains the policies never trained on, and the robustness table over them.

A terrain is written ``KIND:VALUE``:

    flat            the training floor (the baseline row)
    rough:0.04      height field with 4 cm peak-to-peak bumps (training's "rough" is 2.5 cm)
    slope:10        a plane tilted 10 deg uphill along +x (the walking direction); uphill only, because
                    the env's fall test compares the root's *world* height with h*
    friction:0.3    sliding friction mu = 0.3 on every contact (training samples 0.65 .. 1.1)
    push:0.6        planar pushes up to 0.6 m/s every 4 .. 6 s (training: 0.22 m/s every 12 .. 20 s)

Geometry changes are MjSpec edits of the RL-ready model (the floor keeps its name "floor", so contact
sensors and the G1's explicit contact pairs still find it); friction and pushes go through the env's
randomization config, so they hold across resets with randomization on or off.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass
from typing import Callable, Mapping

import mujoco
import numpy as np
import torch

from gaitspan.envs.locomotion import EnvConfig, LocomotionEnv
from gaitspan.envs.randomization import RandomizationConfig
from gaitspan.errors import GaitSpanError
from gaitspan.eval.sweep import SweepConfig, run_sweep, sweep_env
from gaitspan.robots import RobotSpec, build_spec, get_robot
from gaitspan.robots.model import FLOOR, compile_with_home, rough_heights

log = logging.getLogger(__name__)

KINDS = ("flat", "rough", "slope", "friction", "push")
DEFAULT_TERRAINS = ("flat", "rough:0.02", "rough:0.04", "rough:0.06", "slope:5", "slope:10", "friction:0.3", "push:0.6")
PUSH_INTERVAL_S = (4.0, 6.0)

Policy = Callable[[torch.Tensor], torch.Tensor]


class TerrainSyntaxError(GaitSpanError, ValueError):
    """A terrain name that is not KIND or KIND:VALUE."""


@dataclass(frozen=True)
class Terrain:
    """An eval terrain: its kind (flat, rough, slope, friction, push) and value."""
    kind: str = "flat"
    value: float = 0.0

    @property
    def name(self) -> str:
        """KIND:VALUE as the command line spells it ('flat' alone)."""
        return self.kind if self.kind == "flat" else f"{self.kind}:{self.value:g}"

    @property
    def label(self) -> str:
        """The terrain in words with its unit, for tables and figures."""
        units = {"rough": (100, " cm bumps"), "slope": (1, " deg uphill"), "friction": (1, " mu"), "push": (1, " m/s pushes")}
        if self.kind == "flat":
            return "flat"
        scale, unit = units[self.kind]
        return f"{self.kind} {self.value * scale:g}{unit}"


def parse_terrain(text: str) -> Terrain:
    """The `Terrain` of KIND:VALUE (or 'flat'); TerrainSyntaxError in one line for anything else."""
    kind, sep, value = text.strip().partition(":")
    if kind not in KINDS:
        raise TerrainSyntaxError(f"terrain {text!r}: kind must be one of {', '.join(KINDS)} (e.g. rough:0.04, slope:5)")
    if kind == "flat":
        return Terrain()
    try:
        v = float(value)
    except ValueError:
        raise TerrainSyntaxError(f"terrain {text!r}: expected {kind}:NUMBER") from None
    if not sep or v <= 0 or (kind == "slope" and v >= 45):
        raise TerrainSyntaxError(f"terrain {text!r}: {kind} needs a positive value" + (" below 45 deg" if kind == "slope" else ""))
    return Terrain(kind, v)


# ----------------------------------------------------------------------------- models


def _make_rough(mjs: mujoco.MjSpec, amplitude: float, seed: int, half_size: float) -> None:
    heights, half_size, _ = rough_heights(seed, amplitude=amplitude, half_size=half_size)
    n = heights.shape[0]
    hfield = mjs.add_hfield(name=f"{FLOOR}_eval", nrow=n, ncol=n, size=[half_size, half_size, amplitude, 0.1])
    hfield.userdata = (heights / amplitude).astype(np.float32).ravel().tolist()
    floor = mjs.geom(FLOOR)
    floor.type = mujoco.mjtGeom.mjGEOM_HFIELD
    floor.hfieldname = hfield.name
    floor.pos = [0.0, 0.0, -0.5 * amplitude]  # heights in [-a/2, a/2] around z = 0, as build_model's rough


def _make_slope(mjs: mujoco.MjSpec, degrees: float) -> None:
    # A rotation by -theta about y tips the plane's normal back, so the ground rises along +x.
    half = -0.5 * math.radians(degrees)
    mjs.geom(FLOOR).quat = [math.cos(half), 0.0, math.sin(half), 0.0]


def terrain_spec(
    spec: RobotSpec, terrain: Terrain, *, timestep: float = 0.005, seed: int = 0, extent: float = 10.0
) -> mujoco.MjSpec:
    """The RL-ready MjSpec with the floor geometry of ``terrain`` (friction and pushes are not geometry).

    ``extent``: half-width [m] of a height field around the spawn point; a robot that walks off it falls.
    """
    mjs = build_spec(spec, terrain="flat", timestep=timestep)
    if terrain.kind == "rough":
        _make_rough(mjs, terrain.value, seed, half_size=extent)
    elif terrain.kind == "slope":
        _make_slope(mjs, terrain.value)
    return mjs


def set_friction(model: mujoco.MjModel, mu: float) -> None:
    """Sliding friction ``mu`` on every geom and explicit pair (MuJoCo takes the max over a geom pair)."""
    model.geom_friction[:, 0] = mu
    if model.npair:
        model.pair_friction[:, 0:2] = mu


def terrain_model(
    spec: RobotSpec, terrain: Terrain, *, timestep: float = 0.005, seed: int = 0, extent: float = 10.0
) -> mujoco.MjModel:
    model = compile_with_home(terrain_spec(spec, terrain, timestep=timestep, seed=seed, extent=extent), spec)
    if terrain.kind == "friction":
        set_friction(model, terrain.value)
    return model


def floor_friction(model: mujoco.MjModel) -> float:
    """The sliding friction the env treats as nominal (explicit pairs override the floor geom's)."""
    return float(model.pair_friction[0, 0]) if model.npair else float(model.geom_friction[model.geom(FLOOR).id, 0])


def terrain_randomization(terrain: Terrain, randomize: bool, nominal_friction: float) -> RandomizationConfig:
    """The env randomization for ``terrain``. Pushes need it enabled even when ``randomize`` is off (the env
    only pushes with randomization on): then every other term is pinned to nominal."""
    rc = RandomizationConfig(enabled=randomize)
    if terrain.kind == "friction":
        rc.friction = (terrain.value, terrain.value)  # what randomized resets sample
    if terrain.kind == "push":
        rc.push_interval_s, rc.push_vel_xy_cap = PUSH_INTERVAL_S, terrain.value
        if not randomize:
            rc = dataclasses.replace(
                rc, enabled=True, action_delay_steps=(0, 0), dof_default_bias=0.0, kp_kd_scale=(1.0, 1.0),
                link_mass_scale=(1.0, 1.0), torso_mass_add=(0.0, 0.0), base_com_offset=0.0,
                reset_joint_pos_scale=(1.0, 1.0), reset_joint_vel=0.0, friction=(nominal_friction,) * 2,
            )
    return rc


def terrain_env(cfg: SweepConfig, terrain: Terrain) -> tuple[LocomotionEnv, SweepConfig]:
    """A sweep env (``cfg.speeds`` x ``cfg.envs_per_speed``) on ``terrain``, and the config it was made from."""
    spec = get_robot(cfg.robot)
    control_dt = cfg.extra_env.get("control_dt", EnvConfig.control_dt)
    substeps = cfg.extra_env.get("substeps", EnvConfig.substeps)
    reach = 1.2 * max(abs(s) for s in cfg.speeds) * cfg.seconds + 2.0  # how far the fastest env can get
    model = terrain_model(spec, terrain, timestep=control_dt / substeps, seed=cfg.seed, extent=max(10.0, reach))
    rc = terrain_randomization(terrain, cfg.randomization, floor_friction(model))
    run_cfg = dataclasses.replace(cfg, randomization=rc.enabled, extra_env={**cfg.extra_env, "randomization": rc})
    return sweep_env(run_cfg, model=model), run_cfg


# ----------------------------------------------------------------------------- table


def run_terrain_table(
    policy: Policy, cfg: SweepConfig, terrains: tuple[Terrain, ...],
    baseline: Mapping[float, dict] | None = None, progress: bool = True,
) -> dict[str, dict[float, dict]]:
    """{terrain name: {speed: metrics}}; ``baseline`` (a flat sweep with the same cfg) stands in for "flat"."""
    out: dict[str, dict[float, dict]] = {}
    for terrain in terrains:
        if terrain.kind == "flat" and baseline is not None:
            out[terrain.name] = dict(baseline)
            continue
        env, run_cfg = terrain_env(cfg, terrain)
        out[terrain.name] = run_sweep(policy, run_cfg, env=env, progress=progress)["metrics"]
        if progress:
            log.info(f"  terrain {terrain.name}: done")
    return out


def format_terrain_table(table: Mapping[str, Mapping[float, Mapping[str, float]]]) -> str:
    """Rows: terrain; per speed a (fall rate, tracking error) pair."""
    speeds = sorted({s for per in table.values() for s in per})
    head = f"{'terrain':<14}" + "".join(f"{f'falls@{s:g}':>11}{f'err@{s:g}':>10}" for s in speeds)
    lines = [head, "-" * len(head)]
    for name, per in table.items():
        cells = "".join(
            f"{per[s]['fall_rate']:>11.2f}{per[s]['tracking_error']:>10.3f}" if s in per else f"{'-':>11}{'-':>10}"
            for s in speeds
        )
        lines.append(f"{name:<14}{cells}")
    return "\n".join(lines)
