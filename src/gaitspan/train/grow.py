"""`gaitspan grow`: expand a frozen walking seed into jogging and running (GaitWave + H-SLIP + self-anchoring).

FastSAC trains the composed actor a = clip(a_wave + a_res): the coefficient memory through the actor loss,
the residual as SAC's squashed Gaussian. The reward is the paper's total objective
r = r_task + lambda_H r_H-SLIP - lambda_SA L_SA; the L_SA terms depend on the policy's own outputs (seed
waves, residual), so a runner hook computes them per step from the actor. The coefficient anchor acts on the
memory's parameters directly and is the actor's auxiliary loss.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import torch

from gaitspan.algos.fastsac import fastsac_preset
from gaitspan.envs.commands import CommandConfig
from gaitspan.envs.locomotion import EnvConfig, LocomotionEnv
from gaitspan.policies.gaitspan_actor import (
    GaitSpanActor,
    GaitSpanActorConfig,
    gaitspan_payload,
)
from gaitspan.policies.seed import SeedPolicy
from gaitspan.rewards.anchor import (
    AnchorConfig,
    AnchorInputs,
    PhasePrototypes,
    self_anchored_loss,
    self_similarity_features,
)
from gaitspan.rewards.hslip import HSlipConfig, dynamic_gate
from gaitspan.rewards.task import TaskRewardConfig
from gaitspan.train import distributed as ddp
from gaitspan.train.runner import RunConfig, Runner, write_run_config

ABLATIONS = ("full", "vanilla", "gaitwave_only", "hslip_only")


@dataclass
class Grow:
    """Grow a walking seed into one policy spanning walking, jogging and running."""

    robot: str = "g1_29dof"
    seed: Path | None = None  # seed policy (.onnx or project .pt); default: the released seed of the robot
    preset: Literal["cpu", "paper"] = "cpu"
    seconds: float | None = 300.0  # wall-clock budget of the run, resumes included
    steps: int | None = None  # step budget of the run, resumes included
    envs: int = 64
    backend: Literal["cpu", "warp"] = "cpu"
    device: str | None = None  # warp backend: cuda / cuda:N / cpu (default: this rank's GPU, else CPU)
    threads: int = 0
    torch_threads: int = 0
    max_speed: float = 2.2
    ablation: Literal["full", "vanilla", "gaitwave_only", "hslip_only"] = "full"
    hslip_levels: tuple[Literal["global", "upper", "lower"], ...] = ("global", "upper", "lower")
    anchor: AnchorConfig = field(default_factory=AnchorConfig)  # set a weight to 0 to switch a term off
    residual_log_std_init: float = -4.0  # small first exploration around the seed waves (std 0.02 pre-tanh)
    # |a_res| bound, raw action units (x0.25 rad). With the full +-4 box, ~600 updates drove the G1 from no
    # falls to falling within 0.8 s (measured); GaitWave carries the rhythm, the residual corrects it.
    residual_range: float = 0.5
    # Critic-only updates first (FastSAC actor_warmup_updates): the residual moves once Q knows the seed's worth.
    actor_warmup_updates: int = 2000
    actor_lr: float = 1e-4  # below the paper's 3e-4: on a CPU-sized replay the critic extrapolates poorly and a
    # fast actor follows its errors (measured: residual at ~half its range and episodes of ~1.5 s within 200 steps)
    randomization: bool = True
    resume: bool = False
    checkpoint_minutes: float = 5.0
    run_seed: int = 0
    out: Path = Path("runs/grow")

    def run(self) -> int:
        if self.torch_threads:
            torch.set_num_threads(self.torch_threads)
        agent_cfg = dataclasses.replace(
            fastsac_preset(self.preset), actor_warmup_updates=self.actor_warmup_updates, actor_lr=self.actor_lr
        )
        actor_cfg = GaitSpanActorConfig(
            variant="vanilla" if self.ablation in ("vanilla", "hslip_only") else "gaitspan",
            residual_hidden_dims=agent_cfg.actor_hidden_dims, residual_log_std_init=self.residual_log_std_init,
            residual_range=self.residual_range,
        )
        env = LocomotionEnv(grow_env_config(self, actor_cfg.wave_scales))
        seed = load_seed(self.seed, env)
        actor = GaitSpanActor(seed, env.layout, env.num_obs, env.num_actions, actor_cfg)
        env = SeedWaveEnv(env, actor)
        anchor = self.anchor if self.ablation != "vanilla" else dataclasses.replace(self.anchor, coefficient=0.0)
        actor.auxiliary_loss = CoefficientAnchorLoss(actor, anchor, env.cfg.rewards.hslip)
        hook = SelfAnchorHook(actor, anchor, env)
        runner = Runner(
            env, agent_cfg,
            RunConfig(steps=self.steps, seconds=self.seconds, seed=self.run_seed, resume=self.resume,
                      checkpoint_every_minutes=self.checkpoint_minutes),
            self.out, actor=actor, hook=hook,
        )
        write_run_config(self.out, grow=dataclasses.asdict(self), env=dataclasses.asdict(env.cfg),
                         fastsac=dataclasses.asdict(runner.agent_cfg), actor=actor_cfg.to_dict())
        result = runner.learn()
        if result.status == "nan":
            return 1
        if not ddp.is_main():
            return 0
        path = save_policy(runner, actor, self.out / "policy.pt", seed_file=seed_file(self.seed, env))
        print(f"grown policy: {path}")
        return 0


def grow_env_config(cfg: Grow, wave_scales: tuple[float, ...]) -> EnvConfig:
    hslip = None
    if cfg.ablation in ("full", "hslip_only"):
        hslip = HSlipConfig(use_global="global" in cfg.hslip_levels, use_upper="upper" in cfg.hslip_levels,
                            use_lower="lower" in cfg.hslip_levels)
    rewards = dataclasses.replace(TaskRewardConfig(), hslip=hslip)
    env_cfg = EnvConfig(
        robot=cfg.robot, num_envs=cfg.envs, nthread=cfg.threads, seed=ddp.rank_seed(cfg.run_seed),
        backend=cfg.backend, device=ddp.local_device(cfg.device),
        commands=CommandConfig.growth(cfg.max_speed), rewards=rewards, wave_scales=wave_scales,
    )
    env_cfg.randomization.enabled = cfg.randomization
    return env_cfg


def _released_seed(robot: str) -> Path:
    from gaitspan.assets import find_asset

    return find_asset(f"seeds/holosoma/fastsac_{robot}.onnx")


def seed_file(path: Path | None, env: LocomotionEnv) -> Path:
    return Path(path) if path is not None else _released_seed(env.spec.name)


def load_seed(path: Path | None, env: LocomotionEnv) -> SeedPolicy:
    path = seed_file(path, env)
    seed = SeedPolicy.from_onnx(path, layout=env.layout) if path.suffix == ".onnx" else SeedPolicy.from_checkpoint(path)
    seed.check_robot(env.spec.joint_names, env.spec.name)
    return seed


class SeedWaveEnv:
    """The env with the seed's action waves appended to the actor observation (K * A columns).

    The frozen seed is queried once per env step (K * N rows) instead of inside every update on replayed
    batches (K * batch rows, three times per update): the replay buffer stores the waves with the
    observations. Everything else is the wrapped env's.
    """

    def __init__(self, env: LocomotionEnv, actor: GaitSpanActor):
        self.env, self.actor = env, actor
        self.num_obs = env.num_obs + actor.num_waves * env.num_actions

    def __getattr__(self, name):
        return getattr(self.env, name)

    @torch.no_grad()
    def _with_waves(self, obs: torch.Tensor) -> torch.Tensor:
        waves = self.actor.seed_waves(obs)  # (K, N, A)
        return torch.cat([obs, waves.movedim(0, 1).reshape(obs.shape[0], -1)], dim=1)

    def reset(self):
        obs, priv = self.env.reset()
        return self._with_waves(obs), priv

    def step(self, actions):
        obs, priv, reward, done, info = self.env.step(actions)
        if "observations_next" in info:
            final_obs, final_priv = info["observations_next"]
            info["observations_next"] = (self._with_waves(final_obs), final_priv)
        return self._with_waves(obs), priv, reward, done, info

    def mirror_obs(self, obs: torch.Tensor) -> torch.Tensor:
        # The mirrored state's waves are taken as the mirrored waves: exact for a left/right-symmetric seed.
        n, d, a = obs.shape[0], self.env.num_obs, self.env.num_actions
        waves = obs[:, d:].reshape(n, -1, a)
        mirrored = self.env.mirror_actions(waves.reshape(-1, a)).reshape(n, -1)
        return torch.cat([self.env.mirror_obs(obs[:, :d]), mirrored], dim=1)

    def mirror_priv_obs(self, priv: torch.Tensor) -> torch.Tensor:
        return self.env.mirror_priv_obs(priv)

    def mirror_actions(self, actions: torch.Tensor) -> torch.Tensor:
        return self.env.mirror_actions(actions)


class CoefficientAnchorLoss(torch.nn.Module):
    """Keeps alpha near beta, more strongly at low commanded speed (added to the actor loss)."""

    def __init__(self, actor: GaitSpanActor, cfg: AnchorConfig, hslip: HSlipConfig | None):
        super().__init__()
        self.cfg, self.hslip = cfg, hslip or HSlipConfig()
        self._actor = [actor]  # not a submodule: the actor owns this loss, not the other way round

    def forward(self, obs_norm: torch.Tensor, obs_raw: torch.Tensor) -> torch.Tensor:
        actor = self._actor[0]
        if self.cfg.coefficient == 0.0 or actor.memory is None:
            return obs_norm.new_zeros(())
        command = actor.command(obs_raw)
        parts = AnchorInputs(
            actions=obs_norm, seed_actions=obs_norm, residual=obs_norm, last_actions=obs_norm,
            last_seed_actions=obs_norm, alpha=actor.memory(actor.memory_state(obs_norm), command),
            g_dyn=dynamic_gate(command, self.hslip.gate_center, self.hslip.gate_width),
        )
        only = dataclasses.replace(self.cfg, seed_anchor=0.0, residual=0.0, self_similarity=0.0, temporal=0.0)
        loss, _ = self_anchored_loss(parts, only)
        return loss.mean()


class SelfAnchorHook:
    """Per-step self-anchored terms, subtracted from the env reward: -dt * lambda_SA * L_SA.

    Actions enter in joint-target radians (raw action x action scale) so the terms weigh a joint the same
    whatever the action scale. Prototypes of the phase-aware self-similarity are EMA buffers (no gradient).
    """

    def __init__(self, actor: GaitSpanActor, cfg: AnchorConfig, env: LocomotionEnv):
        self.actor, self.cfg, self.env = actor, dataclasses.replace(cfg, coefficient=0.0), env
        n, d = env.num_envs, env.num_actions
        self.scale = env.spec.action_scale
        self.hslip = env.cfg.rewards.hslip or HSlipConfig()
        self.prototypes = PhasePrototypes(cfg.num_phase_bins, 2 * d + 3, cfg.prototype_momentum)
        self.last_actions = torch.zeros(n, d, device=env.device)
        self.last_seed = torch.zeros(n, d, device=env.device)
        self.agent = None

    def bind(self, agent) -> None:
        self.agent = agent

    @torch.no_grad()
    def on_step(self, obs, actions, next_obs, reward, done, info):
        normaliser = self.agent.obs_normalizer
        parts = self.actor.forward_parts(normaliser(obs), obs)
        a_seed = parts["a_seed"][0] * self.scale
        a = actions * self.scale
        residual = a - parts["a_wave"] * self.scale
        k = self.env._kin  # the post-step state of every env (before any auto-reset of its observation)
        features = self_similarity_features(k["dof_pos"], k["dof_vel"], k["projected_gravity"],
                                            self.env.default_pose.float(), self.cfg.dof_vel_scale)
        phase = self.env.gait.phase[:, 0]
        inputs = AnchorInputs(
            actions=a, seed_actions=a_seed, residual=residual, last_actions=self.last_actions,
            last_seed_actions=self.last_seed, alpha=parts["alpha"],
            g_dyn=dynamic_gate(self.env.command, self.hslip.gate_center, self.hslip.gate_width),
            features=features, phase=phase,
        )
        loss, terms = self_anchored_loss(inputs, self.cfg, self.prototypes if self.cfg.self_similarity else None)
        if self.cfg.self_similarity:
            self.prototypes.update(features, phase)
        self.last_actions = torch.where(done[:, None], torch.zeros_like(a), a)
        self.last_seed = torch.where(done[:, None], torch.zeros_like(a_seed), a_seed)
        scalars = {f"sa_{name}": value.mean() for name, value in terms.items()}
        scalars["alpha_mean_wave1"] = parts["alpha"][:, 1:].mean() if parts["alpha"].shape[1] > 1 else loss.new_zeros(())
        return reward - self.env.dt * loss, scalars

    def on_log(self, writer, step: int) -> None:
        """The coefficient field: alpha per wave at a grid of commanded speeds (at the mean state)."""
        memory = self.actor.memory
        if memory is None:
            return
        speeds = torch.linspace(0.0, self.env.cfg.commands.lin_vel_x[1], 12)
        state = torch.zeros(1, memory.state_dim) if hasattr(memory, "state_dim") else None
        if state is None:
            return
        with torch.no_grad():
            alpha = memory.field(speeds, state)
        for k in range(alpha.shape[1]):
            for speed, value in zip(speeds.tolist(), alpha[:, k].tolist()):
                writer.add_scalar(f"coefficients/alpha{k}_v{speed:.1f}", value, step)

    def state_dict(self) -> dict:
        return {"prototypes": self.prototypes.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.prototypes.load_state_dict(state["prototypes"])


def save_policy(runner: Runner, actor: GaitSpanActor, path: Path, seed_file: Path) -> Path:
    """The deployable grown policy (normaliser + actor + embedded seed + bounds) as one checkpoint."""
    agent = runner.agent
    norm, d = agent.obs_normalizer, actor.obs_dim  # the cached-wave columns are training-only
    obs_norm = {"mean": norm.mean[:d], "var": norm.var[:d], "eps": norm.eps, "clip": norm.clip}
    payload = gaitspan_payload(actor, obs_norm, (agent.action_low, agent.action_high),
                               seed_file=seed_file if seed_file.suffix == ".onnx" else None)
    payload["robot"] = runner.env.spec.name
    payload["env"] = {"wave_scales": list(runner.env.cfg.wave_scales)}
    tmp = path.with_suffix(".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)
    return path
