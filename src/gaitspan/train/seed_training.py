"""Train a walking seed with FastSAC or PPO, and turn the trained actor into a `SeedPolicy` (checkpoint + ONNX).

The seed uses the released seeds' conventions (observation layout, gait clock, action scale, 50 Hz), so a
project seed is loaded and grown exactly like `fastsac_g1_29dof.onnx`.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import torch

from gaitspan.algos.fastsac import fastsac_preset
from gaitspan.algos.networks import GaussianActor
from gaitspan.envs.commands import CommandConfig
from gaitspan.envs.locomotion import EnvConfig, LocomotionEnv
from gaitspan.policies.seed import MLPSpec, SeedPolicy, save_seed_checkpoint
from gaitspan.rewards.task import TaskRewardConfig
from gaitspan.train import distributed as ddp
from gaitspan.train.offpolicy_runner import OffPolicyRunner
from gaitspan.train.runner_base import RunConfig, write_run_config
from gaitspan.config.train_seed import TrainSeed


def train_seed(cfg: TrainSeed) -> int:
    """Run `gaitspan train-seed`: FastSAC or PPO on the walking objective, then export the deterministic actor
    as seed.pt / seed.onnx. Returns the exit code (1: NaN guard, 130: interrupted, the files still written)."""
    cfg = cfg.resolved()
    env = LocomotionEnv(seed_env_config(cfg))
    if cfg.torch_threads:
        torch.set_num_threads(cfg.torch_threads)
    run_cfg = RunConfig(steps=cfg.steps, seconds=cfg.seconds, seed=cfg.seed, resume=cfg.resume,
                        checkpoint_every_minutes=cfg.checkpoint_minutes, progress_bar=cfg.progress)
    if cfg.algo == "ppo":
        from gaitspan.algos.ppo import ppo_preset
        from gaitspan.train.onpolicy_runner import OnPolicyRunner

        ppo_cfg = dataclasses.replace(ppo_preset(cfg.preset), init_noise_log_std=cfg.ppo_init_noise_log_std)
        runner = OnPolicyRunner(env, ppo_cfg, run_cfg, cfg.out)
    else:
        runner = OffPolicyRunner(env, fastsac_preset(cfg.preset), run_cfg, cfg.out)
    write_run_config(cfg.out, train_seed=dataclasses.asdict(cfg), env=dataclasses.asdict(env.cfg),
                     learner=dataclasses.asdict(runner.agent_cfg))
    result = runner.learn()
    if result.status == "nan":
        return 1
    if not ddp.is_main():
        return 0
    pt, onnx = export_seed(runner.agent, env, cfg.out / "seed")
    print(f"seed policy: {pt} and {onnx}")
    return 130 if result.status == "interrupted" else 0


def seed_env_config(cfg: TrainSeed) -> EnvConfig:
    """The env `gaitspan train-seed` trains on: the walking objective, commands in [-1, 1], the options of ``cfg``."""
    env_cfg = EnvConfig(
        robot=cfg.robot, num_envs=cfg.envs, nthread=cfg.threads, terrain=cfg.terrain, seed=ddp.rank_seed(cfg.seed),
        backend=cfg.backend, device=ddp.local_device(cfg.device),
        commands=CommandConfig(), rewards=TaskRewardConfig.walking(),
    )
    env_cfg.randomization.enabled = cfg.randomization
    return env_cfg


def actor_mlp(agent) -> tuple[MLPSpec, dict[str, torch.Tensor]]:
    """The deterministic actor (FastSAC's or PPO's plain `GaussianActor`: both act bias + scale tanh(mean)) as an
    `MLPSpec`: normalise -> trunk -> mean head -> tanh -> bounds."""
    actor = agent.actor
    if not isinstance(actor, GaussianActor):
        raise TypeError("only a plain GaussianActor exports as a seed")
    linears = [m for m in actor.trunk if isinstance(m, torch.nn.Linear)] + [actor.mean_head]
    norms = [m for m in actor.trunk if isinstance(m, torch.nn.LayerNorm)]
    state: dict[str, torch.Tensor] = {}
    for i, lin in enumerate(linears):
        state[f"layers.{i}.weight"], state[f"layers.{i}.bias"] = lin.weight, lin.bias
    for i, norm in enumerate(norms):
        state[f"norms.{i}.weight"], state[f"norms.{i}.bias"] = norm.weight, norm.bias
    normalise = agent.cfg.obs_normalization
    if normalise:
        # The learner normalises with std + eps (EmpiricalNormalizer); the seed graph divides by what it is given.
        # (Its +-clip at 10 std is left out: the released seeds' graph form has no clip.)
        norm = agent.obs_normalizer
        state["obs_mean"], state["obs_std"] = norm.mean, norm.std + norm.eps
    state["action_scale"], state["action_bias"] = agent.action_scale, agent.action_bias
    spec = MLPSpec(
        obs_dim=agent.num_obs, action_dim=agent.num_actions, hidden_dims=tuple(agent.cfg.actor_hidden_dims),
        activation="silu", layer_norm=bool(norms), tanh_output=True, normalize_obs=normalise, output_affine=True,
    )
    return spec, {k: v.detach().float().cpu() for k, v in state.items()}


def export_seed(agent, env: LocomotionEnv, stem: Path) -> tuple[Path, Path]:
    """``stem.pt`` (project seed checkpoint) and ``stem.onnx`` (same interface and metadata as the released seeds)."""
    spec, state = actor_mlp(agent)
    s = env.spec
    metadata = {
        "dof_names": list(s.joint_names), "kp": list(s.kp), "kd": list(s.kd),
        "command_ranges": {"lin_vel_x": list(env.cfg.commands.lin_vel_x), "lin_vel_y": list(env.cfg.commands.lin_vel_y),
                           "ang_vel_yaw": list(env.cfg.commands.ang_vel_yaw)},
        "robot": s.name, "default_pose": list(s.default_pose), "action_scale": s.action_scale,
    }
    pt = save_seed_checkpoint(stem.with_suffix(".pt"), spec, state, metadata, env.layout)
    seed = SeedPolicy.from_checkpoint(pt)
    onnx = seed.export_onnx(stem.with_suffix(".onnx"))
    return pt, onnx
