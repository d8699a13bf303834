"""Speed ramps: the forward command rises linearly (0 -> 2.5 m/s by default) over one rollout.

This is how the paper's transition figures are made (foot trajectories, contact timelines while the
command sweeps from standing to running). The command is written into ``env.command`` before every
step, so the policy sees it in its next observation and the gait clock follows it: a ramp that starts
at 0 holds the clock at standing for the first step and restarts it at (0, pi) once the command
leaves zero, exactly as a real operator's joystick would.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import mujoco
import numpy as np
import torch
from tqdm import tqdm

from gaitspan.envs.locomotion import LocomotionEnv
from gaitspan.errors import GaitSpanError
from gaitspan.eval.metrics import Rollout, summarize
from gaitspan.eval.sweep import SweepConfig, match_observation, record_step, sweep_env

Policy = Callable[[torch.Tensor], torch.Tensor]
StepHook = Callable[[int, LocomotionEnv], None]


class RampSyntaxError(GaitSpanError, ValueError):
    """A speed ramp that is not START:END."""


@dataclass
class RampConfig:
    robot: str = "g1_29dof"
    start_speed: float = 0.0  # m/s
    end_speed: float = 2.5  # m/s
    seconds: float = 20.0  # the ramp spans the whole rollout
    num_envs: int = 1
    randomization: bool = False
    terrain: str = "flat"
    nthread: int = 0
    seed: int = 0
    backend: str = "cpu"


@dataclass
class RampResult:
    """Per-step recordings of a ramp; T control steps, E envs."""

    time: np.ndarray  # (T,) s, time at the end of each step
    speed: np.ndarray  # (T,) commanded forward speed the policy acted on
    rollout: Rollout  # cmd, base velocity, contacts, torques, falls, foot positions (T, E, ...)

    @property
    def dt(self) -> float:
        return self.rollout.dt


def ramp_speeds(start: float, end: float, steps: int) -> np.ndarray:
    """(steps + 1,) commanded speed before step t: linear from ``start`` (t = 0) to ``end`` (t = steps)."""
    return np.linspace(start, end, steps + 1)


def parse_ramp(text: str) -> tuple[float, float]:
    """``"0:2.5"`` -> (0.0, 2.5); a single number is a constant command."""
    lo, sep, hi = text.partition(":")
    try:
        return (float(lo), float(hi)) if sep else (float(lo), float(lo))
    except ValueError:
        raise RampSyntaxError(f"speed ramp {text!r}: expected START:END in m/s, e.g. 0:2.5") from None


def ramp_env(cfg: RampConfig, model: mujoco.MjModel | None = None, extra_env: dict | None = None) -> LocomotionEnv:
    sweep_cfg = SweepConfig(
        robot=cfg.robot, speeds=(cfg.start_speed,), envs_per_speed=cfg.num_envs, seconds=cfg.seconds,
        randomization=cfg.randomization, terrain=cfg.terrain, nthread=cfg.nthread, seed=cfg.seed,
        backend=cfg.backend, extra_env=dict(extra_env or {}),
    )
    return sweep_env(sweep_cfg, model=model)


@torch.no_grad()
def run_ramp(
    policy: Policy, cfg: RampConfig, env: LocomotionEnv | None = None, on_step: StepHook | None = None,
    progress: bool = True,
) -> RampResult:
    """Roll ``policy`` out under a linear speed ramp; ``on_step(t, env)`` runs after every step (video)."""
    env = env or ramp_env(cfg)
    match_observation(env, policy)
    n = env.num_envs
    steps = int(round(cfg.seconds / env.dt))
    speeds = ramp_speeds(cfg.start_speed, cfg.end_speed, steps)
    start = torch.zeros(n, 3)
    start[:, 0] = cfg.start_speed
    env.set_fixed_command(start)  # what a fallen env restarts with; overwritten at the next step
    obs, _ = env.reset()
    rec: dict[str, list[torch.Tensor]] = {"cmd": []}
    fallen = torch.zeros(n, dtype=torch.bool)
    for t in tqdm(range(steps), desc="ramp", disable=not progress, leave=False):
        acting = env.command.clone()
        action = policy(obs)
        env.command[:, 0] = float(speeds[t + 1])  # in the next observation and the gait clock's next advance
        env.command[:, 1:] = 0.0
        obs, _, _, _, info = env.step(action)
        fallen |= info["fell"]
        rec["cmd"].append(acting)
        record_step(rec, env, fallen)
        if on_step is not None:
            on_step(t, env)
    arrays = {name: torch.stack(v).numpy() for name, v in rec.items()}
    rollout = Rollout(mass=np.full(n, env.total_mass), dt=env.dt, **arrays)
    return RampResult(time=(np.arange(steps) + 1) * env.dt, speed=speeds[:steps], rollout=rollout)


def ramp_band_metrics(result: RampResult, band: float = 0.5) -> dict[float, dict[str, float]]:
    """Metrics over the steps whose command lies in each ``band``-wide speed interval [lo, lo + band), keyed by
    its centre; the top interval also holds the ramp's end. Falls are sticky, so an env that fell earlier in
    the ramp contributes nothing to later bands.
    """
    r, speed = result.rollout, result.speed
    origin = math.floor(speed.min() / band + 1e-9) * band
    n_bands = max(1, math.ceil((speed.max() - origin) / band - 1e-9))
    which = np.clip(np.floor((speed - origin) / band + 1e-9).astype(int), 0, n_bands - 1)
    out: dict[float, dict[str, float]] = {}
    for k in range(n_bands):
        idx = np.nonzero(which == k)[0]
        if idx.size > 1:
            part = Rollout(
                cmd=r.cmd[idx], base_lin_vel=r.base_lin_vel[idx], contact=r.contact[idx], torque=r.torque[idx],
                dof_vel=r.dof_vel[idx], fallen=r.fallen[idx], mass=r.mass, dt=r.dt,
            )
            out[round(origin + (k + 0.5) * band, 6)] = summarize(part, warmup_s=0.0)
    return out
