"""What `gaitspan report` will simulate, and roughly how long it takes, said before it starts.

Light (no simulator): the cost is counted in env-seconds of simulation (envs x seconds of every rollout, summed
over the sweep, the ramp, the terrain and sim-to-sim tables and the policies) and turned into wall-clock with one
measured rate. Rough by design: the rate was measured for the default report on the 2-core CPU, and batching,
threads and other load move it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from gaitspan.config.eval import QUICK_REPORT, ReportConfig

# Env-seconds of simulation per wall-clock second of a report on the 2-core CPU: the default report of a grown
# policy and its seed (3,240 env-s by `report_parts`) took about 12 min (issue 24).
REPORT_SIM_RATE = 4.5
BASE_TIMESTEP = 0.005  # s, the RL-ready model's; a sim-to-sim variant at 1 ms steps its physics 5x as often
VARIANT_TIMESTEPS = {"rl-ready": 0.005, "rl-ready-1ms": 0.001, "official": 0.001, "official-cg-elliptic": 0.001,
                     "official-noslip": 0.001}  # tests/eval/test_plan.py checks these against sim2sim.VARIANTS


@dataclass(frozen=True)
class Part:
    """One piece of a report's simulation for one policy."""

    label: str  # e.g. "sweep 6 speeds x 4 envs x 20 s"
    env_seconds: float  # envs x seconds (x the physics cost of a finer timestep)


def report_parts(cfg: ReportConfig) -> list[Part]:
    """What `gaitspan.eval.report.evaluate` runs for each policy: the sweep, the ramp, the terrains (flat is the
    sweep's own rows when the terrain speeds are among its speeds) and the sim-to-sim variants (rl-ready likewise)."""
    sw = cfg.sweep
    n, e = len(sw.speeds), sw.envs_per_speed
    parts = [Part(f"sweep {n} speed{'s' * (n != 1)} x {e} env{'s' * (e != 1)} x {sw.seconds:g} s", n * e * sw.seconds),
             Part(f"ramp 1 env x {cfg.ramp_seconds:g} s", cfg.ramp_seconds)]
    reused = set(cfg.terrain_speeds) <= set(sw.speeds)  # flat and rl-ready rows come from the sweep then
    k = len(cfg.terrain_speeds)
    terrains = [t for t in cfg.terrains if not (reused and t.strip().partition(":")[0] == "flat")]
    if terrains:
        parts.append(Part(f"terrains {len(terrains)} x {k} speed{'s' * (k != 1)} x {e} envs x {sw.seconds:g} s",
                          len(terrains) * k * e * sw.seconds))
    variants = [v for v in cfg.sim2sim if not (reused and v == "rl-ready")]
    if variants:
        cost = sum(BASE_TIMESTEP / VARIANT_TIMESTEPS.get(v, BASE_TIMESTEP) for v in variants)
        parts.append(Part(f"sim2sim {len(variants)} x {k} speed{'s' * (k != 1)} x {e} envs x {sw.seconds:g} s"
                          f"{' (1 ms physics: x5)' if cost > len(variants) else ''}", cost * k * e * sw.seconds))
    return parts


def report_env_seconds(cfg: ReportConfig, policies: int) -> float:
    return policies * sum(p.env_seconds for p in report_parts(cfg))


def duration_words(seconds: float) -> str:
    """'about 40 s', 'about 3 min', 'about 1.5 h'."""
    if seconds < 90:
        return f"about {max(10, round(seconds, -1)):.0f} s"
    if seconds < 90 * 60:
        return f"about {round(seconds / 60):.0f} min"
    return f"about {seconds / 3600:.1f} h"


def report_plan(cfg: ReportConfig, names: list[str]) -> list[str]:
    """The lines `gaitspan report` prints before it starts: what runs, per policy and in all, in env-seconds and
    roughly in minutes; for a full report, what --quick would cost instead."""
    parts = report_parts(cfg)
    total = report_env_seconds(cfg, len(names))
    body = " + ".join(f"{p.label}" for p in parts)
    lines = [f"plan: {len(names)} polic{'ies' if len(names) != 1 else 'y'} ({', '.join(names)}) x [{body}] = "
             f"{total:,.0f} env-s of simulation, {duration_words(total / REPORT_SIM_RATE)} on a 2-core CPU (rough)"]
    if not cfg.quick:
        quick = dataclasses.replace(cfg, quick=True).profiled()
        lines.append(f"  for a quick look first: --quick ({', '.join(p.label for p in report_parts(quick))}; "
                     f"{duration_words(report_env_seconds(quick, len(names)) / REPORT_SIM_RATE)})")
    return lines


__all__ = ["QUICK_REPORT", "REPORT_SIM_RATE", "Part", "duration_words", "report_env_seconds", "report_parts",
           "report_plan"]
