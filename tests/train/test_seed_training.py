"""`gaitspan train-seed` with either learner: a short run exports a seed whose deterministic action is the
learner's, through both the .pt and the ONNX file."""

from __future__ import annotations

import dataclasses
import json
import math

import onnxruntime as ort
import pytest
import torch

from gaitspan.cli import main
from gaitspan.config.train_seed import SEED_PPO_INIT_NOISE_LOG_STD, TrainSeed
from gaitspan.policies.seed import SeedPolicy

pytestmark = pytest.mark.usefixtures("single_thread", "assets")


@pytest.mark.parametrize("algo", ["ppo", "fastsac"])
def test_a_short_seed_run_exports_the_learners_actor(algo, tmp_path):
    out = tmp_path / algo
    args = ["train-seed", "--robot", "k1_22dof", "--algo", algo, "--envs", "4", "--steps", "48", "--seconds", "None",
            "--threads", "1", "--torch-threads", "1", "--no-randomization", "--out", str(out)]
    assert main(args) == 0
    config = (out / "config.json").read_text()
    assert f'"algo": "{algo}"' in config
    if algo == "ppo":  # the seed's own initial noise reaches the learner (grow keeps PPOConfig's -2)
        assert json.loads(config)["learner"]["init_noise_log_std"] == SEED_PPO_INIT_NOISE_LOG_STD != -2.0
    seed = SeedPolicy.from_checkpoint(out / "seed.pt")
    obs = torch.randn(5, seed.obs_dim)
    with torch.no_grad():
        actions = seed(obs)
    session = ort.InferenceSession(str(out / "seed.onnx"))
    (name,) = [i.name for i in session.get_inputs()]
    for row in range(len(obs)):  # batch 1, as the released seeds' graphs
        onnx_action = session.run(None, {name: obs[row : row + 1].numpy()})[0]
        torch.testing.assert_close(torch.from_numpy(onnx_action)[0], actions[row], atol=1e-5, rtol=1e-5)
    assert torch.isfinite(actions).all() and actions.shape == (5, 22)


@pytest.mark.parametrize("algo", ["ppo", "fastsac"])
def test_the_exported_seed_acts_as_the_learners_deterministic_policy(algo, tmp_path):
    from gaitspan.algos.fastsac import FastSAC, fastsac_preset
    from gaitspan.algos.ppo import PPO, ppo_preset
    from gaitspan.envs.locomotion import LocomotionEnv
    from gaitspan.train.seed_training import export_seed, seed_env_config

    env = LocomotionEnv(seed_env_config(TrainSeed(robot="k1_22dof", envs=4, threads=1)))
    torch.manual_seed(0)
    agent = (PPO.from_env(env, ppo_preset("cpu")) if algo == "ppo" else FastSAC.from_env(env, fastsac_preset("cpu")))
    obs, priv = env.reset()
    agent.observe(obs, priv)
    with torch.no_grad():
        for p in agent.actor.parameters():  # away from the zero/near-zero init, so the check has teeth
            p.add_(0.1 * torch.randn_like(p))
    pt, _ = export_seed(agent, env, tmp_path / "seed")
    seed = SeedPolicy.from_checkpoint(pt)
    with torch.no_grad():
        torch.testing.assert_close(seed(obs), agent.act(obs, deterministic=True), atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("robot", ["k1_22dof", "g1_23dof"])
def test_the_seed_ppo_noise_leaves_a_still_robot_under_a_walking_command_a_positive_reward(robot):
    """Issue #21: the walking objective's action-rate row charges i.i.d. noise |w| * E||a_t - a_t-1||^2 =
    |w| * 2 sum_j sigma_j^2 per second. A robot holding still under a 0.5 m/s command earns alive + tracking
    exp(-0.5^2 / sigma_track); at grow's noise (-2) the noise costs more than that (falling is free for PPO), at
    the seed's it costs under half. The env's own penalty, measured on sampled actions, matches the formula."""
    from gaitspan.algos.ppo import PPO, ppo_preset
    from gaitspan.envs.locomotion import LocomotionEnv
    from gaitspan.train.seed_training import seed_env_config

    env = LocomotionEnv(seed_env_config(TrainSeed(robot=robot, envs=8, threads=1, randomization=False)))
    w = env.cfg.rewards
    earned = w.alive + w.tracking_lin_vel * math.exp(-0.5**2 / w.lin_vel_sigma)
    obs, priv = env.reset()
    costs = {}
    for log_std in (-2.0, SEED_PPO_INIT_NOISE_LOG_STD):
        torch.manual_seed(0)
        agent = PPO.from_env(env, dataclasses.replace(ppo_preset("cpu"), init_noise_log_std=log_std))
        sigma = agent.distribution(agent.normalize(obs), obs)[1][0].detach()
        costs[log_std] = -w.action_rate * 2 * float(sigma.square().sum())
    assert costs[-2.0] > earned and costs[SEED_PPO_INIT_NOISE_LOG_STD] < 0.5 * earned
    # measured: sampled actions of the untrained seed actor (mean 0) for 0.4 s, before any robot falls
    env.reset()
    rate, steps = 0.0, 20
    with torch.no_grad():
        for step in range(steps + 1):
            obs, priv, _, done, info = env.step(agent.explore(obs, priv)[0])
            assert not done.any()
            if step:  # the first step's rate is against the zero action of the reset
                rate += float(info["reward_terms"]["action_rate"].mean()) / env.dt / steps
    assert -rate == pytest.approx(costs[SEED_PPO_INIT_NOISE_LOG_STD], rel=0.2)
