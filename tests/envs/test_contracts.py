"""Declared contracts: the envs implement `VecEnv`, and their observations' named blocks hold what they say."""

from __future__ import annotations

import pytest
import torch
from toy_envs import PointMassReach

from gaitspan.config.env import EnvConfig
from gaitspan.config.rewards import AnchorConfig
from gaitspan.envs.growth_env import GrowthEnv
from gaitspan.envs.gait import scaled_phases, wave_phase_features
from gaitspan.envs.locomotion import PRIVILEGED_TERMS, LocomotionEnv
from gaitspan.envs.observations import ObsBlocks
from gaitspan.envs.vec_env import MirroredEnv, VecEnv

SCALES = (1.0, 1.25, 1.5, 2.0)


@pytest.fixture(scope="module")
def wrapped(make_grow_setup):
    env, _, actor = make_grow_setup(envs=3, residual_hidden_dims=(16,))
    return GrowthEnv(env, actor, AnchorConfig())


def test_envs_implement_the_declared_protocols(wrapped):
    for env in (PointMassReach(2), wrapped.env, wrapped):
        assert isinstance(env, VecEnv) and isinstance(env, MirroredEnv)
    assert not isinstance(object(), VecEnv) and not isinstance(object(), MirroredEnv)


def test_stacked_blocks_follow_each_other():
    blocks = ObsBlocks.stacked(seed_dim=10, num_wave_scales=2, privileged_dim=3).with_wave_cache(6)
    assert (blocks.seed, blocks.wave_phase, blocks.actor) == (slice(0, 10), slice(10, 18), slice(0, 18))
    assert (blocks.wave_cache, blocks.privileged) == (slice(18, 24), slice(18, 21))
    assert (blocks.num_obs, blocks.num_privileged_obs) == (24, 21)


def test_env_blocks_hold_phases_state_and_the_actor_observation(wrapped):
    env = wrapped.env
    blocks = env.obs_blocks
    assert env.cfg.wave_scales == SCALES
    for _ in range(5):
        obs, priv, *_ = env.step(torch.zeros(env.num_envs, env.num_actions))
    assert obs.shape[1] == blocks.num_obs == env.num_obs and priv.shape[1] == blocks.num_privileged_obs
    assert torch.equal(priv[:, blocks.actor], obs)
    assert torch.equal(obs[:, blocks.seed][:, env.layout.slice("dof_pos")],
                       env.sim.qpos[:, env.qpos_idx].float() - env.default_pose_f32)
    phases = scaled_phases(env.gait.cycles, env.gait.standing, SCALES)
    assert torch.equal(obs[:, blocks.wave_phase], wave_phase_features(phases))
    extra = priv[:, blocks.privileged]
    assert torch.equal(extra[:, PRIVILEGED_TERMS.slice("base_height")], env.sim.qpos[:, 2:3].float())
    assert torch.equal(extra[:, PRIVILEGED_TERMS.slice("foot_contact")], env.foot_contact.float())


def test_mirrored_privileged_block_flips_lateral_velocity_and_swaps_feet(wrapped):
    env = wrapped.env
    priv = torch.randn(2, env.num_privileged_obs)
    mirrored = env.mirror_priv_obs(priv)[:, env.obs_blocks.privileged]
    extra = priv[:, env.obs_blocks.privileged]
    vel, feet = PRIVILEGED_TERMS.slice("base_lin_vel"), PRIVILEGED_TERMS.slice("foot_contact")
    assert torch.equal(mirrored[:, vel], extra[:, vel] * torch.tensor([1.0, -1.0, 1.0]))
    assert torch.equal(mirrored[:, feet], extra[:, feet].flip(-1))
    rest = [PRIVILEGED_TERMS.slice(n) for n in ("base_height", "friction", "torso_mass_add")]
    assert all(torch.equal(mirrored[:, s], extra[:, s]) for s in rest)


def test_wave_cache_block_holds_the_seed_waves_the_actor_reads(wrapped):
    actor, blocks = wrapped.actor, wrapped.obs_blocks
    assert (actor.obs_blocks.actor, actor.obs_blocks.wave_phase) == (blocks.actor, blocks.wave_phase)
    assert actor.obs_blocks.wave_cache == blocks.wave_cache and blocks.num_obs == wrapped.num_obs
    obs, _ = wrapped.reset()
    waves = actor.seed_waves(obs[:, blocks.actor])  # (K, N, A)
    cached = obs[:, blocks.wave_cache].reshape(obs.shape[0], len(SCALES), -1)
    assert torch.equal(cached, waves.movedim(0, 1))
    assert torch.equal(wrapped.env.obs, obs[:, blocks.actor])


def test_env_without_wave_scales_has_an_empty_wave_phase_block():
    env = LocomotionEnv(EnvConfig(robot="g1_29dof", num_envs=1, nthread=1))
    assert env.obs_blocks.wave_phase == slice(env.layout.dim, env.layout.dim) and env.num_obs == env.layout.dim
    env.set_wave_scales(SCALES)
    assert env.obs.shape[1] == env.num_obs == env.layout.dim + 4 * len(SCALES)
