"""`gaitspan grow`: expand a frozen walking seed into jogging and running (GaitWave + H-SLIP + self-anchoring).

`run_grow(cfg)` builds the growth env (`envs.growth_env.GrowthEnv`: the locomotion env, the seed's waves and the
whole reward), the composed actor around the seed, the coefficient anchor (`train.objective`) and the learner
(FastSAC or PPO), trains, and writes the deployable policy. The config is `gaitspan.config.grow.Grow` (light, for
the CLI): its parts give the env, actor and learner configs built here (`Grow.env_config`, `Grow.actor_config`,
`Grow.learner`).

Training sits below evaluation and imports none of it: what `gaitspan grow` prints about a policy file (the speed
each snapshot reaches, the closing table of grown vs seed) is `gaitspan.eval.summary`'s, and the command puts the
two together (`gaitspan.commands.grow.grow`): the snapshot probe comes in as ``probe``.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable
from pathlib import Path

import torch

from gaitspan.config.env import EnvConfig
from gaitspan.config.grow import Grow
from gaitspan.errors import GaitSpanError
from gaitspan.envs.growth_env import GrowthEnv
from gaitspan.envs.locomotion import LocomotionEnv
from gaitspan.policies.gaitspan_actor import GaitSpanActor, GaitSpanActorConfig, gaitspan_payload
from gaitspan.policies.grown_seed import GrownSeed, is_grown_policy_file
from gaitspan.policies.loading import load_grown_seed
from gaitspan.policies.seed import SeedPolicy
from gaitspan.train import distributed as ddp
from gaitspan.train.checkpoint import seed_everything
from gaitspan.train.objective import CoefficientAnchorLoss, CoefficientLog
from gaitspan.train.offpolicy_runner import OffPolicyRunner
from gaitspan.train.runner_base import RunConfig, write_run_config
from gaitspan.train.snapshots import write_snapshot

log = logging.getLogger(__name__)

__all__ = ["Grow", "grow_command", "run_grow", "rank_env_config", "runner_class", "save_policy", "load_seed",
           "observe_seed_scales"]


def rank_env_config(cfg: Grow, wave_scales: tuple[float, ...] = ()) -> EnvConfig:
    """`Grow.env_config` on this rank: its seed offset and its device (`train.distributed`)."""
    env_cfg = cfg.env_config(wave_scales)
    return dataclasses.replace(env_cfg, seed=ddp.rank_seed(cfg.seed), device=ddp.local_device(cfg.env.device))


def runner_class(algo: str) -> type:
    """The runner of a learner: PPO's on-policy runner, FastSAC's off-policy one."""
    if algo == "ppo":
        from gaitspan.train.onpolicy_runner import OnPolicyRunner

        return OnPolicyRunner
    return OffPolicyRunner


SnapshotProbe = Callable[[Path], str]  # a snapshot's policy file -> the line printed beside it


def grow_command(cfg: Grow, probe: SnapshotProbe | None = None) -> int:
    """The training of `gaitspan grow` with ``cfg`` as parsed, its backend settled
    (`gaitspan.commands.grow.settled_backend`): prints the preset's notes (`Grow.preset_notes`), then
    `run_grow(cfg.resolved(), probe)`; returns its exit code."""
    for note in cfg.preset_notes():
        log.info(note)
    return run_grow(cfg.resolved(), probe)


def run_grow(cfg: Grow, probe: SnapshotProbe | None = None) -> int:
    """Train with a resolved config (backend settled, `gaitspan.commands.grow.settled_backend`; budget filled,
    `Grow.resolved`) and write OUT/policy.pt; returns the exit code: 0, 1 if the NaN guard stopped the run, 130 if it was
    interrupted (checkpoint and policy saved). ``probe``: called on each periodic snapshot, its line printed
    (`gaitspan.eval.summary.snapshot_probe`); None prints nothing."""
    if cfg.torch_threads:
        torch.set_num_threads(cfg.torch_threads)
    seed_everything(cfg.seed)  # before the actor is built, so its initial weights follow --seed, not the process's past
    agent_cfg, runner_cls = cfg.learner, runner_class(cfg.algo)
    actor_cfg = cfg.actor_config()
    loco = LocomotionEnv(rank_env_config(cfg, actor_cfg.wave_scales))
    seed_path = seed_file(cfg.seed_policy, cfg.env.robot)
    seed = load_seed(seed_path, loco)
    observe_seed_scales(loco, actor_cfg, seed)
    actor = GaitSpanActor(seed, loco.layout, loco.num_obs, loco.num_actions, actor_cfg)
    env = GrowthEnv(loco, actor, cfg.anchor)  # seed waves + the reward r_task + lambda_H r_H-SLIP - lambda_SA L_SA
    run_cfg = RunConfig(steps=cfg.steps, seconds=cfg.seconds, seed=cfg.seed, resume=cfg.resume,
                        checkpoint_every_minutes=cfg.checkpoint_minutes, progress_bar=cfg.progress)
    snapshots = Snapshots(cfg, actor, seed_path, probe)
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
    return 0


class NoSeedError(GaitSpanError, ValueError):
    """A robot with no released walking seed and no --seed-policy."""


def released_seed(robot: str) -> Path:
    """The robot's released Holosoma seed (found or fetched as an asset); NoSeedError naming what to do instead
    for a robot that has none."""
    from gaitspan.assets import find_asset, released_seed_asset, zoo_seeds

    rel = released_seed_asset(robot)
    if rel is None:
        zoo = zoo_seeds(robot)
        hint = f" (the zoo has {', '.join(map(str, zoo))})" if zoo else ""
        raise NoSeedError(f"{robot} has no released walking seed: pass --seed-policy SEED.onnx|seed.pt{hint}, or "
                          f"train one with `gaitspan train-seed --robot {robot} --out runs/seed_{robot}`")
    return find_asset(rel)


def seed_file(path: Path | None, robot: str) -> Path:
    """``path``, or ``robot``'s released seed when it is None (`released_seed`)."""
    return Path(path) if path is not None else released_seed(robot)


def load_seed(path: Path | None, env: LocomotionEnv) -> SeedPolicy | GrownSeed:
    """The frozen seed from ``path`` (.onnx, a project seed .pt, or a grown policy.pt, which is frozen whole as the
    seed of a new stage; None: the released one), checked to drive ``env``'s joints. A grown policy's ONNX export is
    refused in one line naming its .pt (`onnx_mlp.GrownOnnxPolicyError`)."""
    path = seed_file(path, env.spec.name)
    if path.suffix == ".onnx":
        seed = SeedPolicy.from_onnx(path, layout=env.layout)
    elif is_grown_policy_file(path):
        seed = load_grown_seed(path)
    else:
        seed = SeedPolicy.from_checkpoint(path)
    seed.check_robot(env.spec.joint_names, env.spec.name)
    return seed


def observe_seed_scales(env: LocomotionEnv, actor_cfg: GaitSpanActorConfig, seed: SeedPolicy | GrownSeed) -> None:
    """Give ``env`` the wave_phase block the actor needs over ``seed``: for a grown seed the composite scales
    rho_j * sigma_k (`GaitSpanActorConfig.observed_wave_scales`); a plain seed's are the config's, left as built."""
    scales = actor_cfg.observed_wave_scales(tuple(seed.wave_scales))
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
    prints ``probe``'s line for it (`gaitspan grow`'s: the speed the snapshot reaches at the run's running target,
    `gaitspan.eval.summary.SpeedProbe`), so growth shows while it happens."""

    def __init__(self, cfg: Grow, actor: GaitSpanActor, seed_path: Path, probe: SnapshotProbe | None = None):
        self.out, self.actor, self.seed_path, self.probe = cfg.out, actor, seed_path, probe
        self.every_s = 60.0 * cfg.snapshot_minutes
        self.last = time.perf_counter()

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
