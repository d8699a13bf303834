"""Speed sweeps: run a policy at constant forward commands and record what the metrics need.

All speeds run in one batched env (``envs_per_speed`` envs per speed), so a sweep costs one rollout.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Callable

import mujoco
import numpy as np
import torch
from tqdm import tqdm

from gaitspan.config.eval import IN_DISTRIBUTION_MAX, SweepConfig
from gaitspan.envs.commands import CommandConfig
from gaitspan.envs.locomotion import EnvConfig, LocomotionEnv
from gaitspan.errors import GaitSpanError
from gaitspan.eval.metrics import Rollout, summarize


def sweep_env(cfg: SweepConfig, model: mujoco.MjModel | None = None) -> LocomotionEnv:
    """An env whose env i holds speed ``speeds[i // envs_per_speed]`` for the whole rollout.

    ``model``: simulate this compiled model instead of the RL-ready one (sim-to-sim, eval terrains);
    its own timestep is used, so ``extra_env["substeps"]`` must make ``timestep * substeps = control_dt``.
    """
    env_cfg = EnvConfig(
        robot=cfg.robot, num_envs=len(cfg.speeds) * cfg.envs_per_speed, nthread=cfg.nthread, terrain=cfg.terrain,
        episode_s=cfg.seconds + 1.0, seed=cfg.seed, backend=cfg.backend,
        commands=CommandConfig(resample_s=math.inf, standing_prob=0.0),
        **cfg.extra_env,
    )
    env_cfg.randomization.enabled = cfg.randomization
    if model is not None and not math.isclose(model.opt.timestep * env_cfg.substeps, env_cfg.control_dt):
        raise ValueError(
            f"model timestep {model.opt.timestep:g} s x {env_cfg.substeps} substeps != control dt {env_cfg.control_dt:g} s"
        )
    return LocomotionEnv(env_cfg, model=model)


Policy = Callable[[torch.Tensor], torch.Tensor]


def record_step(rec: dict[str, list[torch.Tensor]], env: LocomotionEnv, fallen: torch.Tensor) -> None:
    """Append this step's values of what the metrics read (gaitspan.eval.metrics.Rollout) to ``rec``."""
    k = env._kin
    for name, value in (("base_lin_vel", k["base_lin_vel"]), ("contact", env.foot_contact),
                        ("torque", env.sim.actuator_force.float()), ("dof_vel", k["dof_vel"]),
                        ("foot_pos", k["foot_pos"]), ("fallen", fallen)):
        rec.setdefault(name, []).append(value.clone())


def trained_top_speed(policy) -> float:
    """The top forward command a policy was trained on, above which a sweep speed is OOD: a grown policy's recorded
    box (its --max-speed), else GaitSpan's default growth range (`IN_DISTRIBUTION_MAX`)."""
    ranges = getattr(policy, "command_ranges", None)
    if isinstance(ranges, dict) and "lin_vel_x" in ranges:
        return float(ranges["lin_vel_x"][1])
    return IN_DISTRIBUTION_MAX


def match_observation(env: LocomotionEnv, policy) -> None:
    """A GaitSpan policy observes the GaitWave phase block of its scales; seeds observe none."""
    env.set_wave_scales(tuple(getattr(policy, "wave_scales", ())))


@torch.no_grad()
def run_sweep(policy: Policy, cfg: SweepConfig, env: LocomotionEnv | None = None, progress: bool = True) -> dict:
    """Roll ``policy`` out at every speed; returns {speed: metrics dict} plus the raw rollouts."""
    env = env or sweep_env(cfg)
    match_observation(env, policy)
    e = cfg.envs_per_speed
    speed_of_env = torch.tensor(cfg.speeds, dtype=torch.float32).repeat_interleave(e)
    command = torch.zeros(env.num_envs, 3)
    command[:, 0] = speed_of_env
    env.set_fixed_command(command)
    obs, _ = env.reset()
    steps = int(round(cfg.seconds / env.dt))
    if steps <= int(round(cfg.warmup_s / env.dt)):
        raise GaitSpanError(f"a {cfg.seconds:g} s sweep leaves nothing to measure after its {cfg.warmup_s:g} s warm-up")
    rec: dict[str, list[torch.Tensor]] = {}
    fallen = torch.zeros(env.num_envs, dtype=torch.bool)
    for _ in tqdm(range(steps), desc="eval", disable=not progress, leave=False):
        obs, _, _, done, info = env.step(policy(obs))
        fallen |= info["fell"]
        record_step(rec, env, fallen)
    arrays = {name: torch.stack(v).numpy() for name, v in rec.items()}
    cmd = np.broadcast_to(command.numpy(), (steps, env.num_envs, 3))
    results, rollouts = {}, {}
    top = trained_top_speed(policy)
    for i, speed in enumerate(cfg.speeds):
        sl = slice(i * e, (i + 1) * e)
        rollout = Rollout(
            cmd=cmd[:, sl], base_lin_vel=arrays["base_lin_vel"][:, sl], contact=arrays["contact"][:, sl],
            torque=arrays["torque"][:, sl], dof_vel=arrays["dof_vel"][:, sl], fallen=arrays["fallen"][:, sl],
            mass=np.full(e, env.total_mass), foot_pos=arrays["foot_pos"][:, sl], dt=env.dt,
        )
        metrics = summarize(rollout, warmup_s=cfg.warmup_s)
        metrics["ood"] = bool(speed > top)
        results[float(speed)] = metrics
        rollouts[float(speed)] = rollout
    return {"metrics": results, "rollouts": rollouts}


TABLE_COLUMNS = (
    ("mean_forward_velocity", "v_fwd"), ("tracking_error", "track_err"), ("fall_rate", "falls"),
    ("mean_flight_time", "flight_s"), ("flight_fraction", "flight_frac"), ("mean_power", "power_W"),
)


def format_table(results: dict[str, dict[float, dict]]) -> str:
    """Plain-text table: one row per (policy, speed)."""
    head = f"{'policy':<22}{'cmd':>6}" + "".join(f"{label:>12}" for _, label in TABLE_COLUMNS)
    lines = [head, "-" * len(head)]
    for name, per_speed in results.items():
        for speed, m in per_speed.items():
            row = f"{name:<22}{speed:>6.2f}" + "".join(f"{m[key]:>12.3f}" for key, _ in TABLE_COLUMNS)
            lines.append(row + ("  (OOD)" if m.get("ood") else ""))
    return "\n".join(lines)


def write_metrics(out_dir: Path, results: dict[str, dict[float, dict]], cfg: SweepConfig, command: str) -> Path:
    """``metrics.json`` (and ``metrics.csv``) with the per-policy, per-speed metrics and the exact command."""
    out_dir.mkdir(parents=True, exist_ok=True)
    payload = {
        "command": command,
        "config": dataclasses.asdict(cfg),
        "policies": {name: {f"{s:g}": m for s, m in per.items()} for name, per in results.items()},
    }
    path = out_dir / "metrics.json"
    path.write_text(json.dumps(_finite_or_null(payload), indent=2, allow_nan=False))
    keys = sorted({k for per in results.values() for m in per.values() for k in m})
    rows = [",".join(["policy", "speed", *keys])]
    for name, per in results.items():
        for s, m in per.items():
            rows.append(",".join([name, f"{s:g}", *(str(m.get(k, "")) for k in keys)]))
    (out_dir / "metrics.csv").write_text("\n".join(rows) + "\n")
    return path


def _finite_or_null(value):
    """JSON has no NaN: a metric undefined for a rollout (e.g. tracking error when every env fell) is null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite_or_null(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_or_null(v) for v in value]
    return value
