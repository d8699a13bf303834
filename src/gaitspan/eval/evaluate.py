"""`gaitspan eval`: the speed sweep of one or more policies side by side (``metrics.json`` / ``metrics.csv`` and
a table), and optionally the same sweep on other simulations and on eval terrains, and a speed ramp per
policy (``extras.json`` and foot / contact figures)."""

from __future__ import annotations

import json
import logging
from pathlib import Path

from gaitspan.config.eval import SweepConfig
from gaitspan.eval import figures
from gaitspan.eval.ramp import RampConfig, ramp_band_metrics, run_ramp
from gaitspan.eval.sim2sim import format_side_by_side, get_variant, run_sim2sim
from gaitspan.eval.sweep import format_table, run_sweep, sweep_env, write_metrics
from gaitspan.eval.terrain import format_terrain_table, parse_terrain, run_terrain_table
from gaitspan.policies.loading import load_policy

log = logging.getLogger(__name__)


def run_eval(
    policies: list[tuple[str, Path]], cfg: SweepConfig, out_dir: Path, command: str, *,
    sim2sim: tuple[str, ...] = (), terrains: tuple[str, ...] = (), ramp_to: float | None = None,
    progress: bool = True,
) -> Path:
    """Run everything into ``out_dir``; returns the path of ``metrics.json``."""
    for v in sim2sim:
        get_variant(v)  # fail before any rollout
    eval_terrains = tuple(parse_terrain(t) for t in terrains)
    env = sweep_env(cfg)
    sweeps, loaded = {}, {}
    for name, path in policies:
        loaded[name] = policy = load_policy(path, env)
        log.info(f"evaluating {name} ({path}) on {cfg.robot}: speeds {list(cfg.speeds)}, {cfg.envs_per_speed} envs each")
        sweeps[name] = run_sweep(policy, cfg, env=env, progress=progress)["metrics"]
    metrics_path = write_metrics(out_dir, sweeps, cfg, command)
    print(format_table(sweeps))
    print(f"wrote {metrics_path}")
    if not (sim2sim or eval_terrains or ramp_to is not None):
        return metrics_path

    extras: dict = {}
    for name, policy in loaded.items():
        base = sweeps[name]  # this sweep = the RL-ready sim on cfg.terrain
        flat = base if cfg.terrain == "flat" else None
        extras[name] = {}
        if sim2sim:
            table = run_sim2sim(policy, cfg, sim2sim, baseline=base, progress=progress)
            print(f"\nsim-to-sim, {name}:\n{format_side_by_side(table)}")
            extras[name]["sim2sim"] = table
        if eval_terrains:
            table = run_terrain_table(policy, cfg, eval_terrains, baseline=flat, progress=progress)
            print(f"\nterrains, {name} (fall rate, tracking error [m/s]):\n{format_terrain_table(table)}")
            extras[name]["terrain"] = table
        if ramp_to is not None:
            ramp = run_ramp(policy, RampConfig(robot=cfg.robot, end_speed=ramp_to, seconds=cfg.seconds,
                                               nthread=cfg.nthread, seed=cfg.seed, backend=cfg.backend),
                            progress=progress)
            stem = out_dir / f"ramp_{name}"
            figures.plot_foot_trajectories(ramp.rollout.foot_pos[:, 0], ramp.speed, f"{stem}_feet")
            figures.plot_contact_timeline(ramp.rollout.contact[:, 0], ramp.dt, f"{stem}_contacts")
            extras[name]["ramp_bands"] = {"ramp": ramp_band_metrics(ramp)}
            print(f"wrote {stem}_feet.png, {stem}_contacts.png")
    payload = {n: {k: {a: {f"{s:g}": m for s, m in b.items()} for a, b in t.items()} for k, t in e.items()}
               for n, e in extras.items()}
    path = out_dir / "extras.json"
    path.write_text(json.dumps({"command": command, "policies": payload}, indent=2))
    print(f"wrote {path}")
    return metrics_path
