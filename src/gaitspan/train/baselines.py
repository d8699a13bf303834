"""Training of `gaitspan compare`'s baselines: scratch, scratch_residual, finetune and energy-based multi-experts.

Each takes the method's resolved `Grow` config (the same preset, learner, envs, seed and budget as the
GaitSpan ablations: `--preset cpu` trains all with PPO's `OnPolicyRunner`, `--preset paper` with FastSAC's
`OffPolicyRunner`), then writes OUT/policy.pt (a plain-data 'baseline' or 'multi_experts' policy,
`gaitspan.policies.baselines`).

Objectives:
* scratch, scratch_residual, finetune: the growth objective's env terms, r_task + lambda_H r_H-SLIP over the
  growth command range (`Grow.env_config`). The self-anchored terms are not added: they anchor to a
  seed (or to GaitSpan's residual and memory), which scratch has none of; finetune gets the same objective as
  scratch, so the two differ only in where they start (the paper's "direct fine-tuning").
* multi_experts (after Fu et al. 2021): per band, the walking task table (no H-SLIP) with forward commands in
  the band, minus `energy_weight` * sum_j |tau_j qdot_j| * dt per step (`EnergyPenaltyEnv`). Each expert starts from scratch, as in
  Fu et al., and gets 1/len(bands) of the budget.
"""

from __future__ import annotations

import dataclasses
import json
import logging
from pathlib import Path

import torch

from gaitspan.config.env import CommandConfig, EnvConfig
from gaitspan.config.grow import Grow
from gaitspan.envs.locomotion import LocomotionEnv
from gaitspan.envs.observations import ObsLayout
from gaitspan.envs.vec_env import ActorParts
from gaitspan.envs.wrapper import EnvWrapper
from gaitspan.policies.baselines import (
    FinetuneActor,
    ResidualBound,
    ScratchResidualActor,
    ScratchResidualConfig,
    TrainableMLP,
    baseline_payload,
    finetune_config,
    gaussian_config,
    multi_experts_payload,
)
from gaitspan.policies.seed import FrozenMLP
from gaitspan.robots import get_robot
from gaitspan.safe_io import load_plain
from gaitspan.train.checkpoint import save_checkpoint, seed_everything
from gaitspan.train.grow import load_seed, rank_env_config, runner_class
from gaitspan.train.runner_base import RunConfig, write_run_config

log = logging.getLogger(__name__)

DEFAULT_LOG_STD_INIT = -2.5  # the middle of FastSAC's [-5, 0] log-std range, GaussianActor's initial value


def growth_env(cfg: Grow) -> LocomotionEnv:
    """The growth env without GaitWave's phase block: the seed observation layout."""
    return LocomotionEnv(rank_env_config(cfg))


def train_actor(env: LocomotionEnv | EnvWrapper, cfg: Grow, method: str, actor=None, arch: str = "gaussian",
                arch_config: dict | None = None) -> int:
    """Train ``actor`` (None: the learner's plain Gaussian actor) on ``env``'s reward and write cfg.out/policy.pt; 1
    if the NaN guard stopped the run."""
    if cfg.torch_threads:
        torch.set_num_threads(cfg.torch_threads)
    agent_cfg, runner_cls = cfg.learner, runner_class(cfg.algo)
    run_cfg = RunConfig(steps=cfg.steps, seconds=cfg.seconds, seed=cfg.seed, resume=cfg.resume,
                        checkpoint_every_minutes=cfg.checkpoint_minutes)
    runner = runner_cls(env, agent_cfg, run_cfg, cfg.out, actor=actor)
    write_run_config(cfg.out, method=method, grow=dataclasses.asdict(cfg), env=dataclasses.asdict(env.cfg),
                     learner=dataclasses.asdict(agent_cfg), arch=arch)
    result = runner.learn()
    if result.status == "nan":
        return 1
    agent = runner.agent
    if arch == "gaussian":
        layer_norm = agent_cfg.actor_layer_norm
        arch_config = gaussian_config(agent.actor, env.num_obs, env.num_actions, agent_cfg.actor_hidden_dims,
                                      layer_norm)
    payload = baseline_payload(agent.actor, arch, arch_config or {}, agent.obs_normalizer if
                               agent_cfg.obs_normalization else None, (agent.action_low, agent.action_high),
                               env.spec.joint_names, env.spec.name)
    payload["method"] = method
    payload["train"] = {"global_step": int(runner.global_step), "env_steps": int(runner.global_step * env.num_envs),
                        "wall_clock_s": float(runner.run_seconds()), "algo": runner.algo}
    save_checkpoint(cfg.out / "policy.pt", payload)
    print(f"{method} policy: {cfg.out / 'policy.pt'}")
    return 0


# ----------------------------------------------------------------------------------------------- methods
def train_scratch(cfg: Grow) -> int:
    """The scratch baseline: a plain Gaussian actor on the growth objective, no seed; returns the exit code."""
    return train_actor(growth_env(cfg), cfg, "scratch")


def scratch_residual_config(cfg: Grow, env: LocomotionEnv, hidden_dims: tuple[int, ...]) -> ScratchResidualConfig:
    """GaitSpan's residual (`Grow.actor_config`: walking and running bounds, log-std init, g_dyn gate) over a
    trainable base, its gate on the command columns of ``env``'s observation."""
    actor, lin = cfg.actor_config(), env.layout.slice("command_lin_vel")
    return ScratchResidualConfig(
        obs_dim=env.num_obs, action_dim=env.num_actions, hidden_dims=tuple(hidden_dims),
        residual_log_std_init=actor.residual_log_std_init, residual_range=actor.residual_range,
        residual_range_run=actor.residual_range_run, gate_center=actor.gate_center, gate_width=actor.gate_width,
        command_columns=(lin.start, lin.start + 1), command_scale=env.layout.scale("command_lin_vel"),
    )


def train_scratch_residual(cfg: Grow) -> int:
    """The scratch-residual baseline: a trainable base and GaitSpan's bounded residual, no seed; returns the exit
    code."""
    seed_everything(cfg.seed)  # before any actor is built: initial weights follow --seed
    env = growth_env(cfg)
    arch = scratch_residual_config(cfg, env, cfg.learner.actor_hidden_dims)
    actor = ScratchResidualActor(arch, *env.action_bounds)
    return train_actor(env, cfg, "scratch_residual", actor, arch="scratch_residual",
                       arch_config=dataclasses.asdict(arch))


def finetune_actor(cfg: Grow, env: LocomotionEnv) -> FinetuneActor:
    """The seed's network as a trainable FinetuneActor (exactly the seed at init, see policies.baselines)."""
    seed = load_seed(cfg.seed_policy, env)
    if not isinstance(seed.actor, FrozenMLP):
        raise TypeError(f"finetune needs an MLP seed, got {type(seed.actor).__name__}")
    log_std = cfg.actor.residual_log_std_init
    log_std = DEFAULT_LOG_STD_INIT if log_std is None else log_std
    return FinetuneActor(TrainableMLP.from_frozen(seed.actor), log_std, noise_bound(cfg, env))


def noise_bound(cfg: Grow, env: LocomotionEnv) -> ResidualBound | None:
    """GaitSpan's residual bound (`scratch_residual_config`'s) as finetune's noise scale (None where GaitSpan's
    residual has no bound)."""
    return scratch_residual_config(cfg, env, ()).residual_bound()


def train_finetune(cfg: Grow) -> int:
    """The finetune baseline: the seed's network unfrozen and trained on the growth objective; returns the exit code."""
    seed_everything(cfg.seed)  # before any actor is built: initial weights follow --seed
    env = growth_env(cfg)
    actor = finetune_actor(cfg, env)
    return train_actor(env, cfg, "finetune", actor, arch="finetune",
                       arch_config=finetune_config(actor, float(actor.log_std.detach()[0])))


class EnergyPenaltyEnv(EnvWrapper):
    """The env with reward -= weight * sum_j |tau_j qdot_j| * dt (mechanical energy of the step, J): multi-experts'
    objective. The penalty joins ``info["reward_terms"]`` as ``energy`` (so the named terms still sum to the
    reward); ``info["metrics"]["energy_power_w"]`` is the step's mean power. No state of its own."""

    def __init__(self, env: LocomotionEnv, weight: float):
        super().__init__(env)
        self.weight = weight

    @torch.no_grad()
    def step(self, actions: torch.Tensor, parts: ActorParts | None = None):
        """The wrapped env's step, its reward minus weight x dt x the step's mechanical power (W; 0 for envs that
        are done)."""
        obs, priv, reward, done, info = self.env.step(actions, parts)
        torque = self.env.sim.actuator_force.float()  # one substep behind the step's end, as the eval's power
        power = (torque * info["step_state"]["dof_vel"]).abs().sum(-1)
        power = torch.where(done, torch.zeros_like(power), power)  # an ended env's sim already holds its reset
        penalty = -self.weight * self.dt * power
        if "reward_terms" in info:
            info["reward_terms"] = {**info["reward_terms"], "energy": penalty}
        info["metrics"] = {**info.get("metrics", {}), "energy_power_w": power.mean()}
        return obs, priv, reward + penalty, done, info


def band_env_config(cfg: Grow, band: tuple[float, float]) -> EnvConfig:
    """The growth env with its general table and reward options (relative tracking sigma, faded feet phase, the
    flight-time row) but no H-SLIP, and forward commands in ``band`` (standing only in the first)."""
    env_cfg = rank_env_config(cfg)
    commands = dataclasses.replace(CommandConfig.growth(cfg.env.max_speed), lin_vel_x=tuple(band), bias_end=1.0,
                                   standing_prob=CommandConfig().standing_prob if band[0] <= 0.0 else 0.0)
    return dataclasses.replace(env_cfg, commands=commands, rewards=dataclasses.replace(env_cfg.rewards, hslip=None))


def train_multi_experts(cfg: Grow, bands: tuple[tuple[float, float], ...], energy_weight: float) -> int:
    """One expert per band into cfg.out/expert_K (each 1/len(bands) of the budget), then cfg.out/policy.pt.
    An expert whose budget is spent already (`budget_spent`) is not trained again."""
    seed_everything(cfg.seed)  # before any actor is built: initial weights follow --seed
    share = len(bands)
    steps = None if cfg.steps is None else max(cfg.steps // share, 1)
    seconds = None if cfg.seconds is None else cfg.seconds / share
    payloads = []
    for k, band in enumerate(bands):
        expert = dataclasses.replace(cfg, out=cfg.out / f"expert_{k}", steps=steps, seconds=seconds)
        if not budget_spent(expert.out, steps, seconds):
            log.info(f"[multi_experts] expert {k}: forward speed {band[0]:g}-{band[1]:g} m/s")
            env = EnergyPenaltyEnv(LocomotionEnv(band_env_config(expert, band)), energy_weight)
            code = train_actor(env, expert, f"multi_experts/expert_{k}")
            if code:
                return code
            if not budget_reached(load_plain(expert.out / "policy.pt")["train"], steps, seconds):
                return INTERRUPTED
            mark_budget(expert.out, steps, seconds)
        payloads.append(load_plain(expert.out / "policy.pt", what="expert policy"))
    spec = get_robot(cfg.env.robot)
    layout = ObsLayout.for_seed(spec.num_dof, spec.ang_vel_obs_scale, spec.dof_vel_obs_scale)  # the env's
    payload = multi_experts_payload(payloads, bands, layout.slice("command_lin_vel").start,
                                    layout.scale("command_lin_vel"), cfg.env.robot)
    trains = [p["train"] for p in payloads]
    payload["energy_weight"] = energy_weight
    payload["train"] = {"global_step": sum(t["global_step"] for t in trains),
                        "env_steps": sum(t["env_steps"] for t in trains),
                        "wall_clock_s": sum(t["wall_clock_s"] for t in trains), "algo": trains[0]["algo"]}
    save_checkpoint(cfg.out / "policy.pt", payload)
    print(f"multi_experts policy: {cfg.out / 'policy.pt'}")
    return 0


# ------------------------------------------------------------------------------------------- budget marks
BUDGET_FILE = "compare_budget.json"
INTERRUPTED = 130  # exit code of a run stopped before its budget (Ctrl-C)


def mark_budget(run: Path, steps: int | None, seconds: float | None) -> None:
    """Write ``<run>/compare_budget.json``: the budget the finished run was trained to."""
    (Path(run) / BUDGET_FILE).write_text(json.dumps({"steps": steps, "seconds": seconds}))


def budget_reached(train: dict, steps: int | None, seconds: float | None) -> bool:
    """Whether a policy's train entry shows its run stopped at its budget (not interrupted before it)."""
    return ((steps is not None and train.get("global_step", 0) >= steps)
            or (seconds is not None and train.get("wall_clock_s", 0.0) >= seconds))


def budget_spent(run: Path, steps: int | None, seconds: float | None) -> bool:
    """A finished run (policy.pt and its budget mark) whose budget covers ``steps`` and ``seconds``."""
    run = Path(run)
    if not (run / "policy.pt").is_file() or not (run / BUDGET_FILE).is_file():
        return False
    mark = json.loads((run / BUDGET_FILE).read_text())

    def covers(done, asked) -> bool:
        return asked is None or (done is not None and done >= asked - 1e-9)

    return covers(mark.get("steps"), steps) and covers(mark.get("seconds"), seconds)

