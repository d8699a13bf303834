"""Sim-to-sim: the same speed sweep on differently built simulations of the same robot.

The RL-ready sim the policies train on (Holosoma's model, Euler at 5 ms, Newton solver, pyramidal cone)
is compared with the manufacturer's own model integrated implicitly at 1 ms (20 physics steps per
50 Hz control step) and, optionally, another contact solver. Nothing else changes: same env, commands,
randomization, observation and PD gains, so a gap measures how much the policy leans on the training
simulator's particulars.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Callable, Mapping

import mujoco
import torch

from gaitspan.envs.locomotion import EnvConfig, LocomotionEnv
from gaitspan.errors import GaitSpanError
from gaitspan.eval.sweep import SweepConfig, run_sweep, sweep_env
from gaitspan.robots import build_model, get_robot

Policy = Callable[[torch.Tensor], torch.Tensor]
_SOLVERS = {"pgs": mujoco.mjtSolver.mjSOL_PGS, "cg": mujoco.mjtSolver.mjSOL_CG, "newton": mujoco.mjtSolver.mjSOL_NEWTON}
_CONES = {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL, "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC}


class UnknownSimVariantError(GaitSpanError, ValueError):
    """A sim-to-sim variant name that is not in VARIANTS."""


@dataclass(frozen=True)
class SimVariant:
    """How to build one simulation; ``None`` keeps the model's own option."""

    official: bool = False  # the manufacturer's model instead of the RL-ready one
    integrator: str = "euler"  # euler | implicitfast
    timestep: float = 0.005  # s; control_dt / timestep physics steps per control step
    solver: str | None = None  # newton | cg | pgs
    cone: str | None = None  # pyramidal | elliptic
    impratio: float | None = None  # frictional-to-normal impedance ratio (> 1 makes friction stiffer)
    noslip_iterations: int | None = None  # > 0 adds MuJoCo's post-solve no-slip pass

    def describe(self) -> str:
        parts = ["official model" if self.official else "RL-ready model", self.integrator, f"{self.timestep * 1e3:g} ms"]
        for name in ("solver", "cone", "impratio", "noslip_iterations"):
            value = getattr(self, name)
            if value is not None:
                parts.append(f"{name}={value}")
        return ", ".join(parts)


VARIANTS: dict[str, SimVariant] = {
    "rl-ready": SimVariant(),
    "rl-ready-1ms": SimVariant(integrator="implicitfast", timestep=0.001),
    "official": SimVariant(official=True, integrator="implicitfast", timestep=0.001),
    "official-cg-elliptic": SimVariant(official=True, integrator="implicitfast", timestep=0.001, solver="cg",
                                       cone="elliptic", impratio=10.0),
    "official-noslip": SimVariant(official=True, integrator="implicitfast", timestep=0.001, noslip_iterations=5),
}
DEFAULT_VARIANTS = ("rl-ready", "official", "official-cg-elliptic")


def get_variant(name: str) -> SimVariant:
    """The `SimVariant` named ``name``; UnknownSimVariantError naming the ones there are."""
    try:
        return VARIANTS[name]
    except KeyError:
        raise UnknownSimVariantError(f"unknown sim variant {name!r}: choose one of {', '.join(VARIANTS)}") from None


def substeps_for(variant: SimVariant, control_dt: float = EnvConfig.control_dt) -> int:
    """Physics steps per control period; ValueError unless the variant's timestep divides it."""
    n = round(control_dt / variant.timestep)
    if n < 1 or not math.isclose(n * variant.timestep, control_dt, rel_tol=1e-9):
        raise ValueError(f"timestep {variant.timestep:g} s does not divide the control period {control_dt:g} s")
    return n


def variant_model(robot: str, variant: SimVariant, terrain: str = "flat") -> mujoco.MjModel:
    """The robot's model compiled with the variant's timestep, integrator, solver and contact options."""
    model = build_model(
        get_robot(robot), terrain=terrain, timestep=variant.timestep, official=variant.official,
        integrator=variant.integrator,
    )
    opt = model.opt
    if variant.solver is not None:
        opt.solver = _SOLVERS[variant.solver]
    if variant.cone is not None:
        opt.cone = _CONES[variant.cone]
    if variant.impratio is not None:
        opt.impratio = variant.impratio
    if variant.noslip_iterations is not None:
        opt.noslip_iterations = variant.noslip_iterations
    return model


def variant_env(cfg: SweepConfig, variant: SimVariant) -> tuple[LocomotionEnv, SweepConfig]:
    """A sweep env on ``variant``, and the sweep config with its substeps."""
    run_cfg = dataclasses.replace(cfg, extra_env={**cfg.extra_env, "substeps": substeps_for(variant)})
    return sweep_env(run_cfg, model=variant_model(cfg.robot, variant, cfg.terrain)), run_cfg


def run_sim2sim(
    policy: Policy, cfg: SweepConfig, variants: tuple[str, ...] = DEFAULT_VARIANTS,
    baseline: Mapping[float, dict] | None = None, progress: bool = True,
) -> dict[str, dict[float, dict]]:
    """{variant name: {speed: metrics}}; ``baseline`` (a sweep of the RL-ready sim with ``cfg``) stands in
    for "rl-ready" so it is not run twice."""
    out: dict[str, dict[float, dict]] = {}
    for name in variants:
        variant = get_variant(name)
        if variant == VARIANTS["rl-ready"] and baseline is not None:
            out[name] = dict(baseline)
            continue
        env, run_cfg = variant_env(cfg, variant)
        out[name] = run_sweep(policy, run_cfg, env=env, progress=progress)["metrics"]
    return out


SIDE_BY_SIDE = (("mean_forward_velocity", "v_fwd"), ("tracking_error", "err"), ("fall_rate", "falls"),
                ("mean_power", "power"))


def format_side_by_side(results: Mapping[str, Mapping[float, Mapping[str, float]]], columns=SIDE_BY_SIDE) -> str:
    """One row per speed, a block of columns per variant (or terrain)."""
    names = list(results)
    speeds = sorted({s for per in results.values() for s in per})
    width = max(10, *(len(n) + 2 for n in names)) if names else 10
    block = max(width, 9 * len(columns))
    head1 = f"{'':>6}" + "".join(f"{n:>{block}}" for n in names)
    head2 = f"{'cmd':>6}" + "".join(
        " " * (block - 9 * len(columns)) + "".join(f"{label:>9}" for _, label in columns) for _ in names
    )
    lines = [head1, head2, "-" * len(head2)]
    for s in speeds:
        row = f"{s:>6.2f}"
        for n in names:
            m = results[n].get(s)
            cells = "".join(f"{m[key]:>9.3f}" if m else f"{'-':>9}" for key, _ in columns)
            row += " " * (block - 9 * len(columns)) + cells
        lines.append(row)
    return "\n".join(lines)
