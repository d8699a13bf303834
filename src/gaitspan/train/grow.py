"""`gaitspan grow`: expand a frozen walking seed into jogging and running (GaitWave + H-SLIP + self-anchoring).

`run_grow(cfg)` builds the growth env (`envs.growth_env.GrowthEnv`: the locomotion env, the seed's waves and the
whole reward), the composed actor around the seed, the coefficient anchor (`train.objective`) and the learner
(FastSAC or PPO), trains, and writes the deployable policy. The config is `gaitspan.config.grow.Grow` (light, for
the CLI).
"""

from __future__ import annotations

import dataclasses
import logging
import time
from pathlib import Path

import torch

from gaitspan.config.env import CommandConfig, EnvConfig
from gaitspan.config.grow import Grow, running_target, summary_speeds
from gaitspan.config.rewards import GateConfig, HSlipConfig, TaskRewardConfig
from gaitspan.errors import GaitSpanError
from gaitspan.envs.growth_env import GrowthEnv
from gaitspan.envs.locomotion import LocomotionEnv
from gaitspan.policies.gaitspan_actor import GaitSpanActor, GaitSpanActorConfig, gaitspan_payload
from gaitspan.policies.gaitwave import MemoryConfig
from gaitspan.policies.grown_seed import GrownSeed, is_grown_policy_file
from gaitspan.policies.seed import SeedPolicy
from gaitspan.train import distributed as ddp
from gaitspan.train.objective import CoefficientAnchorLoss, CoefficientLog
from gaitspan.train.offpolicy_runner import OffPolicyRunner
from gaitspan.train.runner_base import RunConfig, write_run_config
from gaitspan.train.snapshots import write_snapshot

log = logging.getLogger(__name__)

__all__ = ["Grow", "grow_command", "run_grow", "actor_config", "grow_env_config", "save_policy", "load_seed",
           "observe_seed_scales"]


def actor_config(cfg: Grow, residual_hidden_dims: tuple[int, ...]) -> GaitSpanActorConfig:
    """The composed actor the config asks for (variant, composition, retrieval, residual bounds)."""
    variant = "vanilla" if cfg.ablation == "hslip_only" else cfg.variant
    memory = MemoryConfig(speed_max=cfg.max_speed, retrieval=cfg.retrieval, resolution_weights=cfg.resolution_weights,
                          init="zero" if cfg.composition == "additive" else "beta",
                          init_output_weight_scale=0.0 if cfg.composition == "additive" else 1e-2)
    gate = GateConfig()
    return GaitSpanActorConfig(
        variant=variant, memory=memory, composition=cfg.composition, residual_hidden_dims=residual_hidden_dims,
        residual_log_std_init=cfg.residual_log_std_init, residual_range=cfg.residual_range,
        residual_range_run=cfg.residual_range_run, gate_center=gate.center, gate_width=gate.width,
    )


def grow_env_config(cfg: Grow, wave_scales: tuple[float, ...]) -> EnvConfig:
    """The growth env's config for ``cfg`` (a resolved Grow): robot, envs, backend, terrain, growth commands up to
    max_speed, the task table with H-SLIP at the levels asked for and the preset's reward options, and the
    wave_phase block for ``wave_scales``; the seed is offset per rank."""
    hslip = None
    if cfg.ablation in ("full", "hslip_only"):
        hslip = HSlipConfig(use_global="global" in cfg.hslip_levels, use_upper="upper" in cfg.hslip_levels,
                            use_lower="lower" in cfg.hslip_levels)
    rewards = dataclasses.replace(TaskRewardConfig(), hslip=hslip,
                                  lin_vel_sigma_speed_ref=cfg.tracking_sigma_speed_ref or 0.0,
                                  feet_phase_seed_gated=cfg.feet_phase == "walking")
    env_cfg = EnvConfig(
        robot=cfg.robot, num_envs=cfg.envs, nthread=cfg.threads, seed=ddp.rank_seed(cfg.seed),
        backend=cfg.backend, device=ddp.local_device(cfg.device), terrain=cfg.terrain,
        commands=CommandConfig.growth(cfg.max_speed), rewards=rewards, wave_scales=wave_scales,
    )
    env_cfg.randomization.enabled = cfg.randomization
    return env_cfg


def learner(cfg: Grow):
    """(algo config, runner class) for cfg.algo, with the preset's learning rates."""
    if cfg.algo == "ppo":
        from gaitspan.algos.ppo import ppo_preset
        from gaitspan.train.onpolicy_runner import OnPolicyRunner

        ppo_cfg = dataclasses.replace(ppo_preset(cfg.preset), noise_reference=cfg.ppo_noise)
        if cfg.ppo_noise_log_std is not None:
            ppo_cfg.init_noise_log_std = cfg.ppo_noise_log_std
        if cfg.ppo_desired_kl is not None:
            ppo_cfg.desired_kl = cfg.ppo_desired_kl
        symmetry = cfg.ppo_symmetry or "off"
        ppo_cfg.symmetry_augmentation = symmetry in ("augment", "both")
        ppo_cfg.symmetry_loss_coef = 1.0 if symmetry in ("loss", "both") else 0.0
        return ppo_cfg, OnPolicyRunner
    from gaitspan.algos.fastsac import fastsac_preset

    agent_cfg = dataclasses.replace(
        fastsac_preset(cfg.preset), actor_warmup_updates=cfg.actor_warmup_updates, actor_lr=cfg.actor_lr,
        critic_lr=cfg.critic_lr, alpha_lr=cfg.alpha_lr,
    )
    if cfg.batch_size is not None:
        agent_cfg.batch_size = cfg.batch_size
    if cfg.updates_per_step is not None:
        agent_cfg.num_updates_per_step = cfg.updates_per_step
    return agent_cfg, OffPolicyRunner


def grow_command(cfg: Grow) -> int:
    """`gaitspan grow` with ``cfg`` as parsed: prints the preset's notes (`Grow.preset_notes`), then
    `run_grow(cfg.resolved())`; returns its exit code."""
    for note in cfg.preset_notes():
        log.info(note)
    return run_grow(cfg.resolved())


def run_grow(cfg: Grow) -> int:
    """Train with a resolved config (`Grow.resolved`: preset values filled in) and write OUT/policy.pt; returns the
    exit code: 0, 1 if the NaN guard stopped the run, 130 if it was interrupted (checkpoint and policy saved)."""
    if cfg.torch_threads:
        torch.set_num_threads(cfg.torch_threads)
    agent_cfg, runner_cls = learner(cfg)
    actor_cfg = actor_config(cfg, agent_cfg.actor_hidden_dims)
    loco = LocomotionEnv(grow_env_config(cfg, actor_cfg.wave_scales))
    seed_path = seed_file(cfg.seed_policy, loco)
    seed = load_seed(seed_path, loco)
    observe_seed_scales(loco, actor_cfg, seed)
    actor = GaitSpanActor(seed, loco.layout, loco.num_obs, loco.num_actions, actor_cfg)
    env = GrowthEnv(loco, actor, cfg.anchor)  # seed waves + the reward r_task + lambda_H r_H-SLIP - lambda_SA L_SA
    run_cfg = RunConfig(steps=cfg.steps, seconds=cfg.seconds, seed=cfg.seed, resume=cfg.resume,
                        checkpoint_every_minutes=cfg.checkpoint_minutes, progress_bar=cfg.progress)
    snapshots = Snapshots(cfg, actor, seed_path)
    # The coefficient anchor is an actor loss: it acts on the memory's parameters, not through the reward.
    anchor = CoefficientAnchorLoss(actor, cfg.anchor)
    runner = runner_cls(env, agent_cfg, run_cfg, cfg.out, actor=actor, auxiliary_loss=anchor, callbacks=[snapshots],
                        loggers=[CoefficientLog(actor, anchor, loco.cfg.commands.lin_vel_x[1])])
    write_run_config(cfg.out, grow=dataclasses.asdict(cfg), env=dataclasses.asdict(env.cfg),
                     learner=dataclasses.asdict(runner.agent_cfg), actor=actor_cfg.to_dict())
    result = runner.learn()
    if result.status == "nan":
        return 1
    if not ddp.is_main():
        return 0
    path = save_policy(runner, actor, cfg.out / "policy.pt", seed_file=seed_path)
    snapshots(runner, force=True)
    print(f"grown policy: {path}")
    if result.status == "interrupted":  # Ctrl-C: checkpoint and policy saved; --resume continues the run
        return 130
    if cfg.summary:
        from gaitspan.eval.summary import grow_summary

        print(grow_summary(cfg.robot, path, seed_path, speeds=summary_speeds(cfg.max_speed), threads=max(cfg.threads, 1)))
    return 0


class NoSeedError(GaitSpanError, ValueError):
    """A robot with no released walking seed and no --seed-policy."""


def released_seed(robot: str) -> Path:
    """The robot's released Holosoma seed (found or fetched as an asset); NoSeedError naming what to do instead
    for a robot that has none."""
    from gaitspan.assets import find_asset, manifest

    rel = f"seeds/holosoma/fastsac_{robot}.onnx"
    if rel not in manifest():
        zoo = sorted(Path("zoo").glob(f"{robot}_seed*/seed.onnx")) if Path("zoo").is_dir() else []
        hint = f" (the zoo has {', '.join(map(str, zoo))})" if zoo else ""
        raise NoSeedError(f"{robot} has no released walking seed: pass --seed-policy SEED.onnx|seed.pt{hint}, or "
                          f"train one with `gaitspan train-seed --robot {robot} --out runs/seed_{robot}`")
    return find_asset(rel)


def seed_file(path: Path | None, env: LocomotionEnv) -> Path:
    """``path``, or the robot's released seed when it is None (`released_seed`)."""
    return Path(path) if path is not None else released_seed(env.spec.name)


def load_seed(path: Path | None, env: LocomotionEnv) -> SeedPolicy | GrownSeed:
    """The frozen seed from ``path`` (.onnx, a project seed .pt, or a grown policy.pt, which is frozen whole as the
    seed of a new stage; None: the released one), checked to drive ``env``'s joints. A grown policy's ONNX export is
    refused in one line naming its .pt (`onnx_mlp.GrownOnnxPolicyError`)."""
    path = seed_file(path, env)
    if path.suffix == ".onnx":
        seed = SeedPolicy.from_onnx(path, layout=env.layout)
    elif is_grown_policy_file(path):
        seed = GrownSeed.from_file(path)
    else:
        seed = SeedPolicy.from_checkpoint(path)
    seed.check_robot(env.spec.joint_names, env.spec.name)
    return seed


def observe_seed_scales(env: LocomotionEnv, actor_cfg: GaitSpanActorConfig, seed: SeedPolicy | GrownSeed) -> None:
    """Give ``env`` the wave_phase block the actor needs over ``seed``: for a grown seed the composite scales
    rho_j * sigma_k (`GaitSpanActorConfig.observed_wave_scales`); a plain seed's are the config's, left as built."""
    scales = actor_cfg.observed_wave_scales(tuple(getattr(seed, "wave_scales", ())))
    if scales != tuple(env.cfg.wave_scales):
        env.set_wave_scales(scales)


def policy_payload(runner, actor: GaitSpanActor, seed_file: Path) -> dict:
    """The deployable grown policy (normaliser + actor + embedded seed + bounds) as one plain-data dict."""
    agent = runner.agent
    norm, cols = agent.obs_normalizer, actor.obs_blocks.actor  # the wave_cache columns are training-only
    obs_norm = {"mean": norm.mean[cols], "var": norm.var[cols], "eps": norm.eps, "clip": norm.clip}
    env_cfg = runner.env.cfg
    # command_ranges: the box this policy is trained on, R_seed should it become a seed (policies.lineage).
    payload = gaitspan_payload(actor, obs_norm, (agent.action_low, agent.action_high),
                               seed_file=seed_file if seed_file.suffix == ".onnx" else None,
                               command_ranges=dataclasses.asdict(env_cfg.commands), robot=runner.env.spec.name)
    # What a deployer needs to know of the training env (gaitspan export writes it into the ONNX metadata).
    payload["env"] = {"wave_scales": list(env_cfg.wave_scales), "commands": dataclasses.asdict(env_cfg.commands),
                      "control_dt": env_cfg.control_dt, "substeps": env_cfg.substeps,
                      "gait_period": env_cfg.gait_period, "gait_period_range": env_cfg.gait_period_range,
                      "min_base_height_frac": env_cfg.min_base_height_frac, "max_tilt_cos": env_cfg.max_tilt_cos}
    return payload


def save_policy(runner, actor: GaitSpanActor, path: Path, seed_file: Path) -> Path:
    """Write the deployable grown policy (`policy_payload` plus its train entry) to ``path`` atomically; returns
    ``path``."""
    payload = policy_payload(runner, actor, seed_file)
    payload["train"] = _train_entry(runner)
    tmp = path.with_suffix(".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)
    return path


def _train_entry(runner) -> dict:
    return {"global_step": int(runner.global_step), "env_steps": int(runner.global_step * runner.env.num_envs),
            "wall_clock_s": float(runner.run_seconds()), "algo": type(runner.agent).__name__.lower()}


class Snapshots:
    """Writes OUT/snapshots/step_N.pt every `snapshot_minutes` of training (for benchmarks/learning_speed.py), and
    prints the speed the snapshot reaches at the run's running target (`SpeedProbe` at `config.grow.running_target`,
    cmd 2.0 at the default --max-speed 2.2), so growth shows while it happens."""

    def __init__(self, cfg: Grow, actor: GaitSpanActor, seed_path: Path):
        self.out, self.actor, self.seed_path = cfg.out, actor, seed_path
        self.every_s = 60.0 * cfg.snapshot_minutes
        self.last = time.perf_counter()
        self.probe = SpeedProbe(cfg.robot, running_target(cfg.max_speed)) if cfg.snapshot_probe else None

    def __call__(self, runner, force: bool = False) -> None:
        if not ddp.is_main() or (self.every_s <= 0 and not force):
            return
        now = time.perf_counter()
        if not force and now - self.last < self.every_s:
            return
        entry = _train_entry(runner)
        path = write_snapshot(self.out, policy_payload(runner, self.actor, self.seed_path),
                              global_step=entry["global_step"], env_steps=entry["env_steps"],
                              wall_clock_s=entry["wall_clock_s"], algo=entry["algo"])
        if self.probe is not None and not force:
            from tqdm import tqdm

            tqdm.write(f"[grow] {entry['wall_clock_s'] / 3600:.2f} h, {entry['env_steps'] / 1e6:.1f} M env steps: "
                       f"{self.probe(path)}")
        self.last = time.perf_counter()  # the probe's seconds do not shorten the next interval


class SpeedProbe:
    """Forward speed and falls of a policy file at one commanded speed: 4 envs, 6 s, no randomisation (~1 s on
    one core). A glance for the progress line; the learning-speed yardstick is the measurement."""

    def __init__(self, robot: str, speed: float):
        from gaitspan.config.eval import SweepConfig

        self.cfg = SweepConfig(robot=robot, speeds=(speed,), envs_per_speed=4, seconds=6.0, warmup_s=2.0,
                               randomization=False, nthread=1)
        self.env = None

    def __call__(self, path: Path) -> str:
        from gaitspan.eval.sweep import run_sweep, sweep_env
        from gaitspan.policies.loading import load_policy

        self.env = self.env or sweep_env(self.cfg)
        policy = load_policy(path, self.env)
        (speed, m), = run_sweep(policy, self.cfg, self.env, progress=False)["metrics"].items()
        return f"{m['mean_forward_velocity']:.2f} m/s at cmd {speed:g} ({m['fall_rate']:.0%} falls, 4 envs, 6 s)"
