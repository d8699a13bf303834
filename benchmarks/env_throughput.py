"""Env throughput against raw MuJoCo on the same states, measured in the same run.

    python benchmarks/env_throughput.py --robot g1_29dof --envs 256 --threads 2
    python benchmarks/env_throughput.py --robot g1_29dof --policy ../shared/seeds/holosoma/fastsac_g1_29dof.onnx

Prints the full env's control steps/s (observations, rewards, randomisation, resets included), raw
``mujoco.batch`` physics steps/s / substeps, and their ratio.

The raw figure is a plain batch (``Batch(model, envs, nthread)``, ``step(nstep=substeps)``, nothing bound)
that repeats every physics call of the env from the same integration state (controls included) with the
same per-env parameters, timed right after the env's step. Physics cost depends on the contacts and the
parameters, so a baseline left to run on its own measures something else: with zero actions its robots
fall and lie with a fifth of the contacts, while the env resets its fallen robots to standing.

Actions are zeros by default (robots sag and fall under PD, so resets are frequent: a worst case for
reset cost); ``--policy`` drives the env with a policy instead, its inference left out of the timing.
The figures printed last are those of the median round (by ratio).
"""

from __future__ import annotations

import argparse
import json
import time

import mujoco
import mujoco.batch
import numpy as np
import torch

from gaitspan.envs.locomotion import EnvConfig, LocomotionEnv
from gaitspan.sim.cpu import CONST_FIELDS, PARAM_FIELDS


class RawReplay:
    """A plain batch that repeats each env physics call: same state, same per-env parameters.

    Installed as the env backend's ``step``: it records the state and parameters the env's physics call
    starts from (that bookkeeping is timed and subtracted), lets the env step, then loads them into the
    plain batch and times one ``step(nstep=substeps)`` there. Env and raw run back to back at every
    control step, so the machine's noise hits both alike.
    """

    def __init__(self, sim, nthread: int):
        self.sim, self.env_step = sim, sim.step
        self.batch = mujoco.batch.Batch(sim.model, sim.num_envs, nthread=nthread)
        self.reset_counters()

    def reset_counters(self) -> None:
        self.raw_seconds = self.wrapper_seconds = self.physics_seconds = 0.0
        self.calls = 0

    def __call__(self, substeps: int) -> None:
        t0 = time.perf_counter()
        state = self.sim.batch.state.copy()
        params = {f: v.copy() for f in PARAM_FIELDS if (v := self.sim.batch.expanded(f)) is not None}
        t1 = time.perf_counter()
        self.env_step(substeps)
        t2 = time.perf_counter()
        self._load(state, params)
        t3 = time.perf_counter()
        self.batch.step(nstep=substeps)
        t4 = time.perf_counter()
        self.raw_seconds += t4 - t3
        self.physics_seconds += t2 - t1
        self.wrapper_seconds += (t4 - t0) - (t2 - t1)  # all but the env's own physics call
        self.calls += 1

    def _load(self, state: np.ndarray, params: dict[str, np.ndarray]) -> None:
        b = self.batch
        changed_const = np.zeros(b.nsim, bool)
        for f, v in params.items():
            dst = b.expand(f)
            changed = (dst != v).reshape(b.nsim, -1).any(axis=1)
            dst[changed] = v[changed]
            if f in CONST_FIELDS:
                changed_const |= changed
        if changed_const.any():
            b.set_const(np.flatnonzero(changed_const))
        b.state[:] = state


def measure(env: LocomotionEnv, raw: RawReplay, steps: int, act) -> tuple[float, float, float]:
    """(env control steps/s, raw physics steps/s, share of env time in its physics call) over ``steps``."""
    env.sim.step = raw
    raw.reset_counters()
    try:
        env_seconds, obs = 0.0, env.obs
        for _ in range(steps):
            actions = act(obs)
            t = time.perf_counter()
            obs, *_ = env.step(actions)
            env_seconds += time.perf_counter() - t
    finally:
        env.sim.step = raw.env_step
    n = env.num_envs  # the wrapper's work (recording, the raw call) sits inside env.step's time: taken out
    env_seconds -= raw.wrapper_seconds
    return n * steps / env_seconds, n * raw.calls * env.cfg.substeps / raw.raw_seconds, raw.physics_seconds / env_seconds


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robot", default="g1_29dof")
    p.add_argument("--envs", type=int, default=256)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--steps", type=int, default=100, help="control steps per round")
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--no-randomization", action="store_true")
    p.add_argument("--policy", help="drive the env with this policy (ONNX seed or checkpoint) instead of zeros")
    p.add_argument("--json", help="also write the figures to this file")
    a = p.parse_args()
    torch.set_num_threads(1)  # the env's torch work is small; physics owns the threads
    cfg = EnvConfig(robot=a.robot, num_envs=a.envs, nthread=a.threads)
    cfg.randomization.enabled = not a.no_randomization
    env = LocomotionEnv(cfg)
    if a.policy:
        from gaitspan.policies.loading import load_policy

        policy = load_policy(a.policy, env)
        act = lambda obs: policy(obs)  # noqa: E731
    else:
        zeros = torch.zeros(env.num_envs, env.num_actions)
        act = lambda obs: zeros  # noqa: E731
    env.reset()
    raw = RawReplay(env.sim, a.threads)
    rounds = []
    with torch.inference_mode():
        measure(env, raw, 10, act)  # warm-up
        for i in range(a.rounds):
            env_rate, raw_rate, physics_share = measure(env, raw, a.steps, act)
            rounds.append((env_rate / (raw_rate / cfg.substeps), env_rate, raw_rate, physics_share))
            print(f"round {i}: env {env_rate:9.1f} control steps/s, raw {raw_rate:9.1f} physics steps/s, "
                  f"ratio {rounds[-1][0]:.3f} (env time in its physics call: {physics_share:.1%})")
    ratio, env_rate, raw_rate, physics_share = sorted(rounds)[len(rounds) // 2]  # the median round
    result = {
        "robot": a.robot, "envs": a.envs, "threads": a.threads, "randomization": not a.no_randomization,
        "actions": a.policy or "zeros", "rounds": a.rounds, "steps_per_round": a.steps,
        "env_control_steps_per_s": round(env_rate, 1), "raw_physics_steps_per_s": round(raw_rate, 1),
        "raw_physics_steps_per_s_div_substeps": round(raw_rate / cfg.substeps, 1), "ratio": round(ratio, 3),
        "env_physics_share": round(physics_share, 3),
        "ratio_per_round": [round(r[0], 3) for r in rounds],
    }
    for k, v in result.items():
        print(f"{k:>38}: {v}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(result, f, indent=2)


if __name__ == "__main__":
    main()
