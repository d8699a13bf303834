"""Env throughput against raw MuJoCo, measured in the same run.

    python benchmarks/env_throughput.py --robot g1_29dof --envs 256 --threads 2

Prints the full env's control steps/s (observations, rewards, randomisation, resets included), raw
``mujoco.batch`` physics steps/s / substeps on the same model, envs and threads, and their ratio. Both
hold the default pose under PD (the env gets zero actions), so they simulate the same contacts.
The two are interleaved in several rounds and the best round of each is kept, because these machines
are noisy.
"""

from __future__ import annotations

import argparse
import json
import time

import mujoco
import mujoco.batch
import torch

from gaitspan.envs.locomotion import EnvConfig, LocomotionEnv


def env_rate(env: LocomotionEnv, steps: int) -> float:
    actions = torch.zeros(env.num_envs, env.num_actions)
    t = time.perf_counter()
    for _ in range(steps):
        env.step(actions)
    return env.num_envs * steps / (time.perf_counter() - t)


def raw_rate(env: LocomotionEnv, batch: mujoco.batch.Batch, steps: int) -> float:
    """Raw physics: the env's own model and start state, ctrl at the default pose, nothing else."""
    batch.state[:] = env.sim.batch.state
    batch.ctrl[:] = env.default_pose.numpy()
    sub = env.cfg.substeps
    t = time.perf_counter()
    for _ in range(steps):
        batch.step(nstep=sub)
    return env.num_envs * steps * sub / (time.perf_counter() - t)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robot", default="g1_29dof")
    p.add_argument("--envs", type=int, default=256)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--steps", type=int, default=100, help="control steps per round")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--no-randomization", action="store_true")
    p.add_argument("--json", help="also write the figures to this file")
    a = p.parse_args()
    torch.set_num_threads(1)  # the env's torch work is small; physics owns the threads
    cfg = EnvConfig(robot=a.robot, num_envs=a.envs, nthread=a.threads)
    cfg.randomization.enabled = not a.no_randomization
    env = LocomotionEnv(cfg)
    batch = mujoco.batch.Batch(env.model, a.envs, nthread=a.threads)
    env_rate(env, 10)
    raw_rate(env, batch, 10)
    env_best, raw_best = 0.0, 0.0
    for _ in range(a.rounds):
        env_best = max(env_best, env_rate(env, a.steps))
        raw_best = max(raw_best, raw_rate(env, batch, a.steps))
    raw_ctrl = raw_best / cfg.substeps
    result = {
        "robot": a.robot, "envs": a.envs, "threads": a.threads, "randomization": not a.no_randomization,
        "env_control_steps_per_s": round(env_best, 1), "raw_physics_steps_per_s": round(raw_best, 1),
        "raw_physics_steps_per_s_div_substeps": round(raw_ctrl, 1), "ratio": round(env_best / raw_ctrl, 3),
    }
    for k, v in result.items():
        print(f"{k:>38}: {v}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(result, f, indent=2)


if __name__ == "__main__":
    main()
