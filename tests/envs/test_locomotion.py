"""The locomotion env: shapes, clocks, commands, randomisation, terminations, symmetry."""

from __future__ import annotations

import math

import pytest
import torch

from gaitspan.envs.commands import CommandConfig, bias_exponent, sample_commands
from gaitspan.envs.gait import GaitClock
from gaitspan.envs.locomotion import EnvConfig, LocomotionEnv
from gaitspan.envs.randomization import RandomizationConfig


@pytest.fixture(scope="module")
def env() -> LocomotionEnv:
    return LocomotionEnv(EnvConfig(robot="g1_29dof", num_envs=4, nthread=1, seed=3))


def test_shapes_and_step(env):
    obs, priv = env.reset()
    assert obs.shape == (4, 100) and priv.shape == (4, env.num_privileged_obs)
    obs, priv, rew, done, info = env.step(torch.zeros(4, env.num_actions))
    assert obs.dtype == torch.float32 and rew.shape == (4,) and done.dtype == torch.bool
    assert torch.isfinite(obs).all() and torch.isfinite(rew).all()
    assert set(info) >= {"time_outs", "fell"}


def test_observation_holds_state(env):
    env.reset()
    obs, *_ = env.step(torch.full((4, env.num_actions), 0.5))
    s = env.layout.slices
    assert torch.allclose(obs[:, s["actions"]], torch.full((4, env.num_actions), 0.5))
    assert torch.allclose(obs[:, s["command_lin_vel"]], env.command[:, :2])
    g = obs[:, s["projected_gravity"]]
    assert torch.allclose(g.norm(dim=1), torch.ones(4), atol=1e-5) and (g[:, 2] < -0.9).all()


def test_time_out_and_auto_reset():
    cfg = EnvConfig(robot="g1_29dof", num_envs=2, nthread=1, episode_s=0.1)
    cfg.randomization.enabled = False
    env = LocomotionEnv(cfg)
    env.reset()
    for i in range(5):
        _, _, _, done, info = env.step(torch.zeros(2, env.num_actions))
        assert done.all() == (i == 4)
    assert info["time_outs"].all() and not info["fell"].any()
    assert "episode" in info and "rew_alive" in info["episode"]
    assert (env.episode_step == 0).all()  # reset happened
    assert abs(env.sim.qpos[0, 2].item() - env.spec.spawn_height) < 1e-9


def test_fall_terminates():
    cfg = EnvConfig(robot="g1_29dof", num_envs=2, nthread=1)
    cfg.randomization.enabled = False
    env = LocomotionEnv(cfg)
    env.reset()
    env.sim.qpos[0, 3:7] = torch.tensor([math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0])  # lying on its side
    env.sim.batch.forward()
    _, _, _, done, info = env.step(torch.zeros(2, env.num_actions))
    assert done[0] and info["fell"][0] and not info["time_outs"][0]


def test_gait_clock_convention():
    clock = GaitClock(3, 0.02, "cpu", period=1.0)
    cmd = torch.tensor([[0.5, 0, 0], [0.0, 0, 0], [1.0, 0, 0]])
    clock.reset(torch.arange(3), cmd)
    assert torch.allclose(torch.sin(clock.phase[0]), torch.tensor([0.0, 0.0]), atol=1e-6)
    assert torch.allclose(torch.cos(clock.phase[0]), torch.tensor([1.0, -1.0]))
    assert torch.allclose(clock.phase[1], torch.full((2,), math.pi))  # standing: held at pi
    clock.advance(cmd)
    assert torch.allclose(clock.phase[0, 0], torch.tensor(2 * math.pi * 0.02))
    for _ in range(24):
        clock.advance(cmd)  # half a cycle (25 steps of 0.02 s): left at -pi/pi, right back at 0
    assert torch.allclose(torch.cos(clock.phase[0]), torch.tensor([-1.0, 1.0]), atol=1e-5)
    moving = cmd.clone()
    moving[1, 0] = 0.3
    clock.advance(moving)  # motion resumes: restart at (0, pi)
    assert torch.allclose(torch.cos(clock.phase[1]), torch.tensor([1.0, -1.0]))
    stop = torch.zeros(3, 3)
    clock.advance(stop)
    assert torch.allclose(clock.phase, torch.full((3, 2), math.pi))


def test_command_sampling_bias_and_standing():
    cfg = CommandConfig.growth(2.2)
    assert bias_exponent(cfg, 0.0) == 1.0
    assert bias_exponent(cfg, 0.95) == pytest.approx(2.6) and bias_exponent(cfg, 1.0) == pytest.approx(2.6)
    assert bias_exponent(cfg, 0.475) == pytest.approx(1.8)
    g = torch.Generator().manual_seed(0)
    early = sample_commands(cfg, 20000, 0.0, g)
    late = sample_commands(cfg, 20000, 1.0, g)
    assert (early[:, 0] == 0).float().mean() == pytest.approx(0.2, abs=0.02)
    moving_early, moving_late = early[early[:, 0] > 0, 0], late[late[:, 0] > 0, 0]
    assert moving_early.mean() == pytest.approx(1.1, abs=0.03)  # uniform on [0, 2.2]
    assert moving_late.mean() == pytest.approx(2.2 * 2.6 / 3.6, abs=0.03)  # E[u^(1/p)] = p / (p + 1)
    assert moving_late.max() <= 2.2


def test_randomization_ranges_and_switch():
    cfg = EnvConfig(robot="g1_29dof", num_envs=16, nthread=1, seed=1)
    env = LocomotionEnv(cfg)
    rc = RandomizationConfig()
    assert ((env.rand.friction >= rc.friction[0]) & (env.rand.friction <= rc.friction[1])).all()
    assert env.rand.friction.std() > 0.01
    assert (env.rand.dof_bias.abs() <= rc.dof_default_bias).all()
    assert set(env.rand.action_delay.tolist()) <= {0, 1}
    mass = torch.from_numpy(env.sim.batch.expand("body_mass")[:, env.torso_body].copy())
    nominal = env.default_mass[env.torso_body]
    lo, hi = nominal * 0.93 - 0.35, nominal * 1.07 + 1.5
    assert ((mass >= lo) & (mass <= hi)).all() and mass.std() > 0.1
    off = EnvConfig(robot="g1_29dof", num_envs=4, nthread=1)
    off.randomization.enabled = False
    env_off = LocomotionEnv(off)
    assert (env_off.rand.action_delay == 0).all() and (env_off.rand.dof_bias == 0).all()
    q = env_off.sim.qpos[:, env_off.qpos_idx]
    assert torch.allclose(q, env_off.default_pose.expand(4, -1))


def test_mirror_is_involution(env):
    obs, priv = env.reset()
    obs, priv, *_ = env.step(torch.randn(4, env.num_actions))
    assert torch.allclose(env.mirror_obs(env.mirror_obs(obs)), obs)
    assert torch.allclose(env.mirror_priv_obs(env.mirror_priv_obs(priv)), priv)
    a = torch.randn(4, env.num_actions)
    assert torch.allclose(env.mirror_actions(env.mirror_actions(a)), a)
    s = env.layout.slices
    m = env.mirror_obs(obs)
    assert torch.allclose(m[:, s["sin_phase"]], obs[:, s["sin_phase"]].flip(-1))
    assert torch.allclose(m[:, s["command_lin_vel"]][:, 1], -obs[:, s["command_lin_vel"]][:, 1])


def test_same_seed_same_rollout():
    def rollout(seed):
        env = LocomotionEnv(EnvConfig(robot="g1_29dof", num_envs=2, nthread=1, seed=seed))
        g = torch.Generator().manual_seed(0)
        for _ in range(10):
            obs, *_ = env.step(0.3 * torch.randn(2, env.num_actions, generator=g))
        return obs

    assert torch.equal(rollout(5), rollout(5))
    assert not torch.equal(rollout(5), rollout(6))
