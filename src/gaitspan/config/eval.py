"""Configs of the evaluations: the constant-command speed sweep and the report built on it.

Run by ``gaitspan.eval.sweep`` and ``gaitspan.eval.report``, which re-export them. The ``tyro`` annotations
give the CLI its option names (``--envs``, ``--warmup``, ``--threads``, the same in every command) while the
fields keep their library names.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Annotated, Literal

from tyro.conf import OmitArgPrefixes, Suppress, arg

from gaitspan.config.robots import RobotName

IN_DISTRIBUTION_MAX = 2.2  # m/s, the top of GaitSpan's training command range
# Copies of gaitspan.eval.sim2sim.VARIANTS / DEFAULT_VARIANTS and gaitspan.eval.terrain.DEFAULT_TERRAINS, so
# parsing the command line imports no simulator (tests/eval/test_report.py checks they agree).
SimVariantName = Literal["rl-ready", "rl-ready-1ms", "official", "official-cg-elliptic", "official-noslip"]
DEFAULT_VARIANTS: tuple[str, ...] = ("rl-ready", "official", "official-cg-elliptic")
DEFAULT_TERRAINS: tuple[str, ...] = (
    "flat", "rough:0.02", "rough:0.04", "rough:0.06", "slope:5", "slope:10", "friction:0.3", "push:0.6",
)


@dataclass
class SweepConfig:
    """Every commanded speed held for a whole rollout, all speeds in one batched env."""

    robot: RobotName = "g1_29dof"
    """Robot to simulate."""
    speeds: tuple[float, ...] = (0.5, 1.0, 1.5, 2.0)
    """Commanded forward speeds [m/s]."""
    envs_per_speed: Annotated[int, arg(name="envs")] = 8
    """Envs per commanded speed."""
    seconds: float = 20.0
    """Rollout length [s] of every env."""
    warmup_s: Annotated[float, arg(name="warmup")] = 5.0
    """Seconds skipped before metrics are taken; --seconds must be longer."""
    randomization: bool = True
    """Domain randomisation as in training (masses, friction, gains, delays, pushes)."""
    terrain: Literal["flat", "rough"] = "flat"
    """Ground of the sweep (eval terrains such as slopes: see --terrains)."""
    nthread: Annotated[int, arg(name="threads")] = 0
    """Physics threads (0: all cores; 1 on a shared 2-core CPU)."""
    seed: int = 0
    """RNG seed of the envs (randomisation, resets)."""
    backend: Literal["cpu", "warp"] = "cpu"
    """Physics backend (warp needs the gpu extra)."""
    extra_env: Annotated[dict, Suppress] = field(default_factory=dict)  # EnvConfig overrides (sim-to-sim, terrains)


REPORT_SPEEDS = (0.5, 1.0, 1.5, 2.0, 2.2, 2.5)  # above IN_DISTRIBUTION_MAX is marked OOD
# `gaitspan report --quick`: the same page in about a minute on 2 cores for a grown policy and its seed (the full
# report takes about 12): fewer speeds (one OOD), 2 envs x 8 s, a shorter ramp, two terrains at 1 m/s. Each value
# replaces the full report's default only where that option was left at its default, so a given option wins.
QUICK_REPORT: dict[str, object] = {
    "speeds": (0.5, 1.0, 1.5, 2.0, 2.5), "envs_per_speed": 2, "seconds": 8.0, "warmup_s": 3.0,
    "ramp_seconds": 10.0, "terrains": ("rough:0.04", "push:0.6"), "terrain_speeds": (1.0,),
}


@dataclass
class ReportConfig:
    """A speed sweep over in-distribution and OOD speeds, a speed ramp, terrains and optionally sim-to-sim."""

    sweep: Annotated[SweepConfig, OmitArgPrefixes] = field(
        default_factory=lambda: SweepConfig(speeds=REPORT_SPEEDS, envs_per_speed=4)
    )
    ramp_to: float = 2.5
    """The ramp runs 0 -> this speed [m/s] over --ramp-seconds (nominal physics, 1 env)."""
    ramp_seconds: float = 20.0
    """Length [s] of the speed ramp."""
    contact_window_s: Annotated[float, arg(name="contact-window")] = 4.0
    """Seconds of steady state per speed the contact timelines show."""
    terrains: tuple[str, ...] = DEFAULT_TERRAINS
    """Eval terrains of the robustness table, KIND:VALUE; --terrains with nothing after it skips the table."""
    terrain_speeds: tuple[float, ...] = (0.5, 1.0)
    """Commanded speeds [m/s] of the terrain and sim-to-sim tables."""
    sim2sim: tuple[SimVariantName, ...] = ()
    """Also compare these simulations at --terrain-speeds, e.g. --sim2sim rl-ready official."""
    include_seed: bool = True
    """Report a grown policy's seed (carried in its checkpoint) beside it, unless that seed is given too."""
    quick: bool = False
    """A quick look, about 1 min for a grown policy and its seed on 2 cores (the full report: about 12): the
    speeds 0.5, 1, 1.5, 2 and 2.5 m/s with 2 envs x 8 s each (3 s warm-up), a 10 s ramp, the terrains rough:0.04
    and push:0.6 at 1 m/s. An option given beside --quick keeps its value."""

    def profiled(self) -> ReportConfig:
        """This config with `QUICK_REPORT` filled into the options left at their default, when ``quick``."""
        if not self.quick:
            return self
        full = ReportConfig()
        in_sweep = {f.name for f in dataclasses.fields(SweepConfig)}
        sweep = {k: v for k, v in QUICK_REPORT.items() if k in in_sweep and getattr(self.sweep, k) == getattr(full.sweep, k)}
        top = {k: v for k, v in QUICK_REPORT.items() if k not in in_sweep and getattr(self, k) == getattr(full, k)}
        return dataclasses.replace(self, sweep=dataclasses.replace(self.sweep, **sweep), **top)
