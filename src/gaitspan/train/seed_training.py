"""Train a walking seed with FastSAC, and turn the trained actor into a `SeedPolicy` (checkpoint + ONNX).

The seed uses the released seeds' conventions (observation layout, gait clock, action scale, 50 Hz), so a
project seed is loaded and grown exactly like `fastsac_g1_29dof.onnx`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import torch

from gaitspan.algos.fastsac import FastSAC, fastsac_preset
from gaitspan.algos.networks import GaussianActor
from gaitspan.envs.commands import CommandConfig
from gaitspan.envs.locomotion import EnvConfig, LocomotionEnv
from gaitspan.policies.seed import MLPSpec, SeedPolicy, save_seed_checkpoint
from gaitspan.rewards.task import TaskRewardConfig
from gaitspan.train import distributed as ddp
from gaitspan.train.runner import RunConfig, Runner, write_run_config


@dataclass
class TrainSeed:
    """Train a walking seed (the standard walking objective, commands in [-1, 1], randomisation on)."""

    robot: str = "g1_23dof"
    preset: Literal["cpu", "paper"] = "cpu"
    seconds: float | None = 600.0  # wall-clock budget of the run, resumes included
    steps: int | None = None  # total vectorised env steps (over resumes)
    envs: int = 128
    backend: Literal["cpu", "warp"] = "cpu"
    device: str | None = None  # warp backend: cuda / cuda:N / cpu (default: this rank's GPU, else CPU)
    threads: int = 0  # physics threads (0: all cores)
    torch_threads: int = 0  # 0: torch's default
    seed: int = 0
    randomization: bool = True
    terrain: Literal["flat", "rough"] = "flat"
    resume: bool = False
    checkpoint_minutes: float = 5.0
    out: Path = Path("runs/seed")

    def run(self) -> int:
        env = LocomotionEnv(seed_env_config(self))
        if self.torch_threads:
            torch.set_num_threads(self.torch_threads)
        runner = Runner(
            env, fastsac_preset(self.preset),
            RunConfig(steps=self.steps, seconds=self.seconds, seed=self.seed, resume=self.resume,
                      checkpoint_every_minutes=self.checkpoint_minutes),
            self.out,
        )
        write_run_config(self.out, train_seed=dataclasses.asdict(self), env=dataclasses.asdict(env.cfg),
                         fastsac=dataclasses.asdict(runner.agent_cfg))
        result = runner.learn()
        if result.status == "nan":
            return 1
        if not ddp.is_main():
            return 0
        pt, onnx = export_seed(runner.agent, env, self.out / "seed")
        print(f"seed policy: {pt} and {onnx}")
        return 0


def seed_env_config(cfg: TrainSeed) -> EnvConfig:
    env_cfg = EnvConfig(
        robot=cfg.robot, num_envs=cfg.envs, nthread=cfg.threads, terrain=cfg.terrain, seed=ddp.rank_seed(cfg.seed),
        backend=cfg.backend, device=ddp.local_device(cfg.device),
        commands=CommandConfig(), rewards=TaskRewardConfig.walking(),
    )
    env_cfg.randomization.enabled = cfg.randomization
    return env_cfg


def actor_mlp(agent: FastSAC) -> tuple[MLPSpec, dict[str, torch.Tensor]]:
    """The deterministic FastSAC actor as an `MLPSpec`: normalise -> trunk -> mean head -> tanh -> bounds."""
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
        state["obs_mean"], state["obs_std"] = agent.obs_normalizer.mean, agent.obs_normalizer.std
    state["action_scale"], state["action_bias"] = agent.action_scale, agent.action_bias
    spec = MLPSpec(
        obs_dim=agent.num_obs, action_dim=agent.num_actions, hidden_dims=tuple(agent.cfg.actor_hidden_dims),
        activation="silu", layer_norm=bool(norms), tanh_output=True, normalize_obs=normalise, output_affine=True,
    )
    return spec, {k: v.detach().float().cpu() for k, v in state.items()}


def export_seed(agent: FastSAC, env: LocomotionEnv, stem: Path) -> tuple[Path, Path]:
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
