"""The throughput benchmark's raw side repeats exactly the env's physics calls (same state, same parameters)."""

from pathlib import Path

import numpy as np
import torch
from scripts import load_script

from gaitspan.envs.locomotion import EnvConfig, LocomotionEnv

BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "env_throughput.py"


def _bench():
    return load_script(BENCH, "env_throughput")


def test_raw_replay_reproduces_the_env_physics_bit_for_bit():
    bench = _bench()
    env = LocomotionEnv(EnvConfig(robot="g1_29dof", num_envs=4, nthread=1))
    raw = bench.RawReplay(env.sim, nthread=1)
    env.sim.step = raw
    zeros = torch.zeros(env.num_envs, env.num_actions)
    for _ in range(80):  # long enough that robots fall and are reset with new randomised parameters
        before = env.episode_step.clone()
        env.step(zeros)
        # envs not reset this step: the env's new state is what the raw batch computed from the same start
        kept = (env.episode_step == before + 1).numpy()
        assert np.array_equal(env.sim.batch.state[kept], raw.batch.state[kept])
    assert raw.calls == 80 and raw.raw_seconds > 0
    assert env.sim.batch.expanded("body_mass") is not None  # randomisation was on: parameters were copied
    assert np.array_equal(raw.batch.expand("body_mass"), env.sim.batch.expand("body_mass"))


def test_measure_reports_rates_and_physics_share():
    bench = _bench()
    env = LocomotionEnv(EnvConfig(robot="g1_29dof", num_envs=4, nthread=1))
    raw = bench.RawReplay(env.sim, nthread=1)
    zeros = torch.zeros(env.num_envs, env.num_actions)
    env_rate, raw_rate, share = bench.measure(env, raw, 5, lambda obs: zeros)
    assert env_rate > 0 and raw_rate > 0 and 0.0 < share < 1.0
    assert env.sim.step == raw.env_step  # the wrapper is removed again
