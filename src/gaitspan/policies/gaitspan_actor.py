"""The composed GaitSpan actor (paper Sec. 3.1-3.2) and its deployable, checkpointable wrapper.

    a_seed^(k) = pi_seed(s^(k), R_seed(v))          frozen seed, K phase scales, one batched call, no gradient
    alpha      = memory(s, v)                        hierarchical coefficient memory (gaitwave.CoefficientMemory)
    a_wave     = a_seed^(0) + sum_k delta_k a_seed^(k)   ('additive', default: delta = alpha, starts at 0)
               | sum_k alpha_k a_seed^(k) / sum_k alpha_k  ('normalised': the convex blend)
    a          = clip(a_wave + r(v) * tanh(u), low, high),  u ~ N(mean, exp(log_std)) from the residual head
    r(v)       = r_walk + (r_run - r_walk) g_dyn(v)  the residual's bound grows with the commanded speed

The actor observation is the seed's observation (its `ObsLayout`, first `layout.dim` columns) followed by the
env's "wave_phase" block (`gaitwave.wave_phase_features`, 4 per scale); `obs_blocks` names where each block
sits (in training a wave_cache block of the seed's waves follows, `envs.growth_env.GrowthEnv`). The seed reads
the *raw* observation with its phase features replaced per scale and its command clamped into its trained box
(R_seed); the memory and the residual read the *normalised* observation and the true command.

The seed may itself be a grown policy (`policies.grown_seed.GrownSeed`) that observes its own wave_phase block
for its scales sigma_k (sigma_0 = 1). Query j at rho_j then needs that block at rho_j * sigma_k, so the env
encodes the composite scales [rho_j * sigma_k for j for k] (`config.actor.composite_scales`, `wave_scales`) and
query j reads the base layout with the phase of (j, k=0) followed by slab j. For a plain seed sigma = (1,) and
the composite list is rho: the layout and every result are those of a plain seed.

Why additive: the normalised blend is a convex combination of walking waves and cannot make a stride longer
than the seed's; the paper's a_seed + sum_{k>=1} alpha_k a^(k) falls at once at alpha = beta (the measurements:
notes/DESIGN-NOTES.md, "Composition is additive"). The additive form with every coefficient (including a gain
delta_0 on the seed's own wave) starting at 0 is the seed exactly at initialisation, and signed coefficients can
lengthen or shorten each wave's contribution.

Variants (`GaitSpanActorConfig.variant`): gaitspan (full); vanilla (seed-residual, Sec. 3.1: one seed query at
its own phase, alpha = 1, no memory, no wave_phase block); single_scale_16 (one resolution of 16 bins, the
supplement's "learned single-scale variant with 16 bins"); global (one unit over the whole speed range, the
supplement's "single global mapping"); hard_partition (8 bins, one-hot retrieval); hardcoded_phase_scaling
(no memory: the wave weights follow a fixed speed schedule rho(v), see `phase_schedule_weights`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict
from pathlib import Path
from typing import Any

import torch
from torch import nn

from gaitspan.algos.networks import GaussianActor
from gaitspan.config.actor import COMPOSITIONS, VARIANTS, GaitSpanActorConfig  # noqa: F401 (re-exported)
from gaitspan.envs.gait import split_wave_phase_features
from gaitspan.envs.observations import WAVE_PHASE_PER_SCALE, ObsBlocks, ObsLayout, ObsTerm
from gaitspan.errors import ObservationSizeError
from gaitspan.policies.gaitwave import CoefficientMemory
from gaitspan.policies.lineage import plain_ranges, seed_lineage
from gaitspan.policies.seed import FrozenMLP, SeedPolicy, export_onnx
from gaitspan.rewards.manager import dynamic_gate
from gaitspan.safe_io import check_plain, load_plain

PAYLOAD_FORMAT = "gaitspan-policy-v1"
def phase_schedule_weights(speed: torch.Tensor, scales: tuple[float, ...], walk_speed: float = 1.0,
                           top_speed: float = 2.2) -> torch.Tensor:
    """(N, K) wave weights of the hard-coded phase-scaling baseline: rho(v) = 1 up to walk_speed, then linear to
    the largest scale at top_speed (the actor passes its memory's speed_max, i.e. --max-speed); the weight is the linear blend of the two scales around rho (one-hot at a
    scale). A fixed schedule with nothing learned: what GaitWave's memory replaces."""
    rho_max = max(scales)
    frac = ((speed - walk_speed) / max(top_speed - walk_speed, 1e-6)).clamp(0.0, 1.0)
    rho = 1.0 + (rho_max - 1.0) * frac
    grid = torch.tensor(scales, dtype=speed.dtype, device=speed.device)
    upper = torch.searchsorted(grid, rho.contiguous(), right=False).clamp(1, len(scales) - 1)
    lo, hi = grid[upper - 1], grid[upper]
    lam = ((rho - lo) / (hi - lo)).clamp(0.0, 1.0)
    weights = torch.zeros(*speed.shape, len(scales), dtype=speed.dtype, device=speed.device)
    weights.scatter_(-1, (upper - 1)[..., None], (1.0 - lam)[..., None])
    weights.scatter_add_(-1, upper[..., None], lam[..., None])
    return weights


def speed_gated_bound(walk: float | None, run: float | None, g_dyn: torch.Tensor,
                      action_dim: int) -> torch.Tensor | None:
    """(N, action_dim) residual bound r(v) = r_walk + (r_run - r_walk) g_dyn(v) in raw action units: r_walk at every
    speed where ``run`` is None, None (the whole action box) where ``walk`` is None. GaitSpan's residual and the
    baselines that borrow it (`policies.baselines.ResidualBound`) compute it here."""
    if walk is None:
        return None
    bound = torch.full((g_dyn.shape[0], action_dim), walk, device=g_dyn.device)
    if run is None:
        return bound
    return bound + (run - walk) * g_dyn[:, None]


class GaitSpanActor(nn.Module):
    """forward(obs_norm, obs_raw) -> (mean, log_std, base_action): FastSAC's composed-actor contract."""

    reads_wave_cache = False  # whether the observations carry the seed's waves (expect_wave_cache)

    def __init__(
        self, seed: SeedPolicy, layout: ObsLayout | None, obs_dim: int, action_dim: int,
        cfg: GaitSpanActorConfig | None = None,
    ) -> None:
        super().__init__()
        self.cfg = cfg = cfg or GaitSpanActorConfig()
        self.seed = seed  # frozen: buffers only, always eval
        self.layout = layout = layout if layout is not None else seed.layout
        # sigma_k: the scales whose wave_phase block the seed itself reads after its layout (none for a plain seed,
        # a grown seed's own); the seed's width says the same, so a mismatch is an error, not a guess.
        self.seed_scales = tuple(float(s) for s in seed.wave_scales)
        seed_width = layout.dim + WAVE_PHASE_PER_SCALE * len(self.seed_scales)
        if seed_width != seed.obs_dim:
            raise ObservationSizeError(f"seed layout has width {layout.dim} and the seed's own wave_phase block "
                                       f"{seed_width - layout.dim}, but the seed expects {seed.obs_dim}")
        if action_dim != seed.action_dim:
            raise ValueError(f"actor has {action_dim} actions but the seed outputs {seed.action_dim}")
        self.obs_dim, self.action_dim = obs_dim, action_dim
        self.scales = cfg.wave_scales  # rho_j: the waves the memory weighs (none for vanilla)
        self.query_scales = self.scales or ((1.0,) if self.seed_scales else ())  # where the seed is queried
        self.wave_scales = cfg.observed_wave_scales(self.seed_scales)  # the env's wave_phase block
        self.num_waves = max(len(self.scales), 1)
        wave_start = layout.dim if cfg.wave_phase_start is None else cfg.wave_phase_start
        wave_end = wave_start + WAVE_PHASE_PER_SCALE * len(self.wave_scales)
        if obs_dim < max(layout.dim, wave_end):
            raise ObservationSizeError(
                f"actor observation of width {obs_dim} cannot hold the seed layout ({layout.dim}) and the "
                f"wave_phase block ({wave_end - wave_start} columns at {wave_start})"
            )
        # The actor sees no privileged columns; in training the seed's waves ride along after its observation.
        self.obs_blocks = ObsBlocks(
            actor=slice(0, obs_dim), seed=slice(0, layout.dim), wave_phase=slice(wave_start, wave_end),
            wave_cache=slice(obs_dim, obs_dim + self.num_waves * action_dim), privileged=slice(obs_dim, obs_dim),
        )

        # R_seed: the seed's trained command box; +-default for vx, vy where its metadata does not say.
        bounds = seed.metadata.command_bounds()
        fallback = torch.tensor([[-cfg.default_command_bound] * 2, [cfg.default_command_bound] * 2])
        bounds[:, :2] = torch.where(bounds[:, :2].isinf(), fallback, bounds[:, :2])
        self.register_buffer("command_low", bounds[0], persistent=False)
        self.register_buffer("command_high", bounds[1], persistent=False)
        lin, yaw = layout.slice("command_lin_vel"), layout.slice("command_ang_vel")
        command_cols = [*range(lin.start, lin.stop), *range(yaw.start, yaw.stop)]
        self.register_buffer("command_columns", torch.tensor(command_cols), persistent=False)  # vx, vy, yaw
        obs_scale = [layout.scale("command_lin_vel")] * 2 + [layout.scale("command_ang_vel")]
        self.register_buffer("command_obs_scale", torch.tensor(obs_scale), persistent=False)
        # The memory's state features: the normalised observation without the command (it gets the true one).
        state_cols = sorted(set(range(obs_dim)) - set(command_cols))
        self.register_buffer("memory_state_columns", torch.tensor(state_cols), persistent=False)

        memory_cfg = cfg.memory_config()
        self.memory = CoefficientMemory(len(state_cols), len(self.scales), memory_cfg) if memory_cfg else None
        self.residual = GaussianActor(
            obs_dim + action_dim, action_dim, cfg.residual_hidden_dims, cfg.layer_norm, cfg.log_std_min, cfg.log_std_max
        )  # zero mean head: a = a_wave at start
        if cfg.residual_log_std_init is not None:
            unit = 2 * (cfg.residual_log_std_init - cfg.log_std_min) / (cfg.log_std_max - cfg.log_std_min) - 1
            with torch.no_grad():
                self.residual.log_std_head.bias.fill_(float(torch.atanh(torch.tensor(unit).clamp(-0.999, 0.999))))

    # -------------------------------------------------------------------------------------------- inputs
    def command(self, obs_raw: torch.Tensor) -> torch.Tensor:
        """(N, 3) true (vx, vy, yaw rate) command, read from the raw observation."""
        return obs_raw[..., self.command_columns] / self.command_obs_scale

    def memory_state(self, obs_norm: torch.Tensor) -> torch.Tensor:
        """(N, F) state features of the memory (for `memory.field` heatmaps, pass one such row)."""
        return obs_norm[..., self.memory_state_columns]

    def seed_observations(self, obs_raw: torch.Tensor) -> torch.Tensor:
        """(K, N, D) what the seed sees per query scale: its raw observation, command clamped, the phase features
        of the query and, for a grown seed, the query's slab of the composite wave_phase block."""
        seed_cmd = torch.maximum(torch.minimum(self.command(obs_raw), self.command_high), self.command_low)
        obs = self.layout.with_command(obs_raw[..., self.obs_blocks.seed], seed_cmd)
        if not self.wave_scales:
            return obs[None]
        queries, per_query = len(self.query_scales), max(len(self.seed_scales), 1)
        block = obs_raw[..., self.obs_blocks.wave_phase]  # (N, 4 * queries * per_query), query-major
        sin, cos = split_wave_phase_features(block, queries * per_query)  # (N, queries * per_query, 2)
        # The seed's own rhythm in query j is composite scale (j, k=0) = rho_j * 1.
        sin, cos = sin[..., ::per_query, :], cos[..., ::per_query, :]  # (N, queries, 2)
        # Written as features, not through with_phase(atan2(sin, cos)): at rho = 1 the seed then sees its own
        # observation bit for bit.
        out = obs[None].expand(queries, *obs.shape).clone()
        for name, value in (("sin_phase", sin), ("cos_phase", cos)):
            out[..., self.layout.slice(name)] = value.transpose(0, 1) * self.layout.scale(name)
        if self.seed_scales:  # a grown seed reads its own block after its layout: slab j, its scales times rho_j
            out = torch.cat([out, block.unflatten(-1, (queries, -1)).transpose(0, 1)], dim=-1)
        return out

    def seed_waves(self, obs_raw: torch.Tensor) -> torch.Tensor:
        """(K, N, A) canonical action waves: the frozen seed on all K * N observations in one call."""
        with torch.no_grad(), torch.autocast(device_type=obs_raw.device.type, enabled=False):
            obs = self.seed_observations(obs_raw.float())
            return self.seed(obs.reshape(-1, self.seed.obs_dim)).reshape(*obs.shape[:-1], self.action_dim)

    # ------------------------------------------------------------------------------------------- outputs
    def expect_wave_cache(self, enabled: bool = True) -> None:
        """Whether `forward_parts`' observations carry the seed's waves in the ``obs_blocks.wave_cache`` block after
        the actor observation (training: `envs.growth_env.GrowthEnv` appends them once per env step, so updates
        on replayed batches never run the seed again) or not (the default: deployment and evaluation, where the
        seed runs inside `forward_parts`)."""
        self.reads_wave_cache = enabled

    def forward_parts(self, obs_norm: torch.Tensor, obs_raw: torch.Tensor) -> dict[str, torch.Tensor]:
        """a_seed (K, N, A), alpha (N, K), a_wave (N, A), mean and log_std (N, A) of the residual head.

        The observations are the actor's (width obs_dim), followed by the wave_cache block when the actor was told
        it gets one (`expect_wave_cache`); another width is an ObservationSizeError."""
        blocks = self.obs_blocks
        width = blocks.num_obs if self.reads_wave_cache else self.obs_dim
        if obs_raw.shape[-1] != width or obs_norm.shape[-1] != width:
            cache = "with" if self.reads_wave_cache else "without"
            raise ObservationSizeError(
                f"GaitSpan actor expects observations of width {width} ({cache} cached seed waves), got "
                f"{obs_norm.shape[-1]} (normalised) and {obs_raw.shape[-1]} (raw)"
            )
        if self.reads_wave_cache:
            n = obs_raw.shape[:-1]
            a_seed = obs_raw[..., blocks.wave_cache].reshape(*n, self.num_waves, self.action_dim).movedim(-2, 0)
            obs_raw, obs_norm = obs_raw[..., blocks.actor], obs_norm[..., blocks.actor]
        else:
            a_seed = self.seed_waves(obs_raw)
        command = self.command(obs_raw)
        if self.cfg.variant == "hardcoded_phase_scaling":
            speed = torch.linalg.vector_norm(command[..., :2], dim=-1)
            alpha = phase_schedule_weights(speed, self.scales, top_speed=self.cfg.memory.speed_max).to(a_seed.dtype)
            a_wave = torch.einsum("nk,kna->na", alpha, a_seed)
        elif self.memory is None:
            alpha = torch.ones(obs_raw.shape[0], 1, dtype=a_seed.dtype, device=a_seed.device)
            a_wave = a_seed[0]
        elif self.cfg.composition == "additive":
            alpha = self.memory(self.memory_state(obs_norm), command)
            a_wave = a_seed[0] + torch.einsum("nk,kna->na", alpha.to(a_seed.dtype), a_seed)
        else:
            alpha = self.memory(self.memory_state(obs_norm), command)
            # Normalised blend: beta = (1, .25, .1, .05) read as relative weights. The clamp only guards a
            # degenerate memory output.
            weights = alpha / alpha.sum(-1, keepdim=True).clamp(min=0.1)
            a_wave = torch.einsum("nk,kna->na", weights.to(a_seed.dtype), a_seed)
        residual_in = torch.cat([obs_norm, (a_seed[0] * self.cfg.seed_action_input_scale).to(obs_norm.dtype)], -1)
        mean, log_std = self.residual(residual_in)
        return {"a_seed": a_seed, "alpha": alpha, "a_wave": a_wave, "mean": mean, "log_std": log_std,
                "g_dyn": self.dynamic_gate(command), "residual_scale": self.residual_bound(command)}

    def dynamic_gate(self, command: torch.Tensor) -> torch.Tensor:
        """(N,) g_dyn of the command the actor sees (`rewards.manager.dynamic_gate`, the one gate of every part)."""
        return dynamic_gate(command, self.cfg.gate)

    def residual_bound(self, command: torch.Tensor) -> torch.Tensor | None:
        """(N, A) |a_res| bound r(v) in raw units (`speed_gated_bound`), or None (the whole action box)."""
        return speed_gated_bound(self.cfg.residual_range, self.cfg.residual_range_run, self.dynamic_gate(command),
                                 self.action_dim)

    def forward(self, obs_norm: torch.Tensor, obs_raw: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(mean, log_std, a_wave)`` of `forward_parts`: FastSAC's composed-actor contract."""
        parts = self.forward_parts(obs_norm, obs_raw)
        return parts["mean"], parts["log_std"], parts["a_wave"]

    def deterministic_action(
        self, obs_norm: torch.Tensor, obs_raw: torch.Tensor, bounds: tuple[torch.Tensor, torch.Tensor]
    ) -> torch.Tensor:
        """clip(a_wave + (high - low) / 2 * tanh(mean), low, high), as FastSAC acts deterministically."""
        low, high = bounds
        parts = self.forward_parts(obs_norm, obs_raw)
        scale = (high - low) / 2
        if parts["residual_scale"] is not None:
            scale = torch.minimum(parts["residual_scale"], scale)
        return torch.maximum(torch.minimum(parts["a_wave"] + scale * torch.tanh(parts["mean"]), high), low)

    def obs_layout(self) -> ObsLayout:
        """The full actor observation as a layout (seed terms, then wave_phase), for export metadata."""
        terms, wave = list(self.layout.terms), self.obs_blocks.wave_phase
        if self.wave_scales and wave.start == self.obs_blocks.seed.stop:
            terms.append(ObsTerm("wave_phase", wave.stop - wave.start))
        return ObsLayout(tuple(terms))

    def config_dict(self) -> dict[str, Any]:
        """Everything besides the weights needed to rebuild this actor around the same seed."""
        return {"cfg": self.cfg.to_dict(), "obs_dim": self.obs_dim, "action_dim": self.action_dim,
                "layout": self.layout.to_dict()}


# ------------------------------------------------------------------------------------ deployable policy
class GaitSpanPolicy(nn.Module):
    """obs_raw (N, obs_dim) -> deterministic raw action: normaliser + actor + bounds in one graph."""

    def __init__(
        self, actor: GaitSpanActor, obs_mean: torch.Tensor | None, obs_std: torch.Tensor | None,
        action_low: torch.Tensor, action_high: torch.Tensor, obs_eps: float = 1e-2, obs_clip: float = 10.0,
        command_ranges: Mapping[str, Any] | None = None, lineage: list[dict[str, Any]] | None = None,
    ) -> None:
        super().__init__()
        self.actor = actor
        # The box this policy was trained on (None: not recorded) and its frozen ancestors (policies.lineage).
        self.command_ranges = dict(command_ranges) if command_ranges is not None else None
        self.lineage = lineage
        self.normalize_obs = obs_mean is not None
        size = actor.obs_dim
        self.register_buffer("obs_mean", torch.zeros(size) if obs_mean is None else torch.as_tensor(obs_mean).float())
        self.register_buffer("obs_std", torch.ones(size) if obs_std is None else torch.as_tensor(obs_std).float())
        self.register_buffer("action_low", torch.as_tensor(action_low).float().reshape(actor.action_dim))
        self.register_buffer("action_high", torch.as_tensor(action_high).float().reshape(actor.action_dim))
        self.obs_eps, self.obs_clip = obs_eps, obs_clip
        self.eval()

    @property
    def obs_dim(self) -> int:
        """Width of the observation the policy reads (its actor's)."""
        return self.actor.obs_dim

    @property
    def action_dim(self) -> int:
        """Number of actions (the seed's joints)."""
        return self.actor.action_dim

    @property
    def metadata(self):
        """The embedded seed's `SeedMetadata` (joints, gains, command ranges)."""
        return self.actor.seed.metadata

    @torch.no_grad()
    def coefficient_field(self, speeds: torch.Tensor) -> torch.Tensor:
        """(S, K) blend weights of the waves against commanded forward speed, at the mean state (normalised
        state features 0): the coefficient heatmap. The vanilla variant has one wave at weight 1."""
        memory = self.actor.memory
        if memory is None:
            return torch.ones(len(speeds), 1)
        alpha = memory.field(speeds.float(), torch.zeros(1, memory.state_dim))
        if self.actor.cfg.composition == "additive":  # each wave's coefficient: the seed's own wave has 1 + alpha_0
            return alpha + torch.nn.functional.one_hot(torch.tensor(0), alpha.shape[1]).to(alpha.dtype)
        return alpha / alpha.sum(-1, keepdim=True).clamp(min=0.1)

    @property
    def wave_scales(self) -> tuple[float, ...]:
        """The phase scales whose wave_phase block this policy observes (empty for the vanilla variant of a plain
        seed; the composite rho_j * sigma_k over a grown seed)."""
        return tuple(self.actor.wave_scales)

    @property
    def coefficient_scales(self) -> tuple[float, ...]:
        """rho_k of the waves `coefficient_field` weighs (one column each; the vanilla variant's one wave: 1)."""
        return tuple(self.actor.scales) or (1.0,)

    def check_robot(self, joint_names, robot_name: str = "robot") -> None:
        """JointMismatchError unless ``joint_names`` is the seed's joint order."""
        self.actor.seed.check_robot(joint_names, robot_name)  # the grown policy keeps the seed's joint order

    def normalize(self, obs: torch.Tensor) -> torch.Tensor:
        """As EmpiricalNormalizer.forward: (x - mean) / (std + eps), clipped."""
        if not self.normalize_obs:
            return obs
        return ((obs - self.obs_mean) / (self.obs_std + self.obs_eps)).clamp(-self.obs_clip, self.obs_clip)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """The deterministic raw action (N, A) for raw observations (N, obs_dim), normalised as in training and
        clipped into the action box; ObservationSizeError for another width."""
        if obs.shape[-1] != self.obs_dim:
            raise ObservationSizeError(
                f"GaitSpan policy expects observations of size {self.obs_dim}, got {obs.shape[-1]}"
            )
        obs = obs.float()
        return self.actor.deterministic_action(self.normalize(obs), obs, (self.action_low, self.action_high))

    def export_onnx(self, path: str | Path, extra_metadata: Mapping[str, Any] | None = None, **kwargs: Any) -> Path:
        """One ONNX graph obs [N, obs_dim] -> action, with the seed's metadata and the full obs layout."""
        metadata = {**self.metadata.to_dict(), "obs_layout": self.actor.obs_layout().to_dict(),
                    "gaitspan_actor_config": self.actor.cfg.to_dict(), **(extra_metadata or {})}
        return export_onnx(self, path, self.obs_dim, metadata, **kwargs)


# --------------------------------------------------------------------------------------- checkpoint
def gaitspan_payload(
    actor: GaitSpanActor, obs_norm: Mapping[str, torch.Tensor] | nn.Module | None,
    bounds: tuple[torch.Tensor, torch.Tensor], seed_file: str | Path | None = None,
    command_ranges: Mapping[str, Any] | None = None, robot: str | None = None,
) -> dict[str, Any]:
    """The checkpoint dict `policies.loading.load_gaitspan_policy` reads: plain data only (tensors, numbers, strings,
    bytes, lists, dicts), so it is torch.save'd and read back with weights_only=True (gaitspan.safe_io).

    Keys: format, kind='gaitspan', actor_config (GaitSpanActor.config_dict()), actor_state_dict (includes
    the seed's buffers; loading rebuilds the seed from its embedded file instead), obs_norm ({'mean', 'var', 'eps',
    'clip'} or None), bounds ({'low', 'high'}), and the seed's structure: 'seed_onnx' (the ONNX file's bytes) +
    'seed_source', 'seed_checkpoint' (the dict `save_seed_checkpoint` writes), or for a grown seed
    'seed_gaitspan' (its own policy payload, nested) + 'seed_source'. `seed_file` is the seed's file; needed for an
    ONNX seed, optional for a project (MLP) seed, which is described from the module itself.
    Then what the file says about itself (`policies.lineage`): command_ranges (the box it was trained on, when
    given), seed_command_ranges (its seed's box, R_seed), lineage (its frozen ancestors) and robot (when given).
    """
    if isinstance(obs_norm, nn.Module):  # an EmpiricalNormalizer
        obs_norm = {"mean": obs_norm.mean, "var": obs_norm.var, "eps": obs_norm.eps, "clip": obs_norm.clip}
    payload: dict[str, Any] = {
        "format": PAYLOAD_FORMAT,
        "kind": "gaitspan",
        "actor_config": actor.config_dict(),
        "actor_state_dict": {k: v.detach().cpu().clone() for k, v in actor.state_dict().items()},
        "obs_norm": None if obs_norm is None else {k: (v.detach().cpu().clone() if torch.is_tensor(v) else v)
                                                   for k, v in obs_norm.items()},
        "bounds": {"low": torch.as_tensor(bounds[0]).detach().cpu().float(),
                   "high": torch.as_tensor(bounds[1]).detach().cpu().float()},
    }
    seed = actor.seed
    if seed.payload is not None:  # a grown seed (policies.grown_seed.GrownSeed)
        payload["seed_gaitspan"], payload["seed_source"] = seed.payload, seed.metadata.source
    elif seed_file is not None and Path(seed_file).suffix == ".onnx":
        payload["seed_onnx"], payload["seed_source"] = Path(seed_file).read_bytes(), Path(seed_file).name
    elif seed_file is not None:
        payload["seed_checkpoint"] = load_plain(seed_file, what="seed policy")
    elif isinstance(seed.actor, FrozenMLP):
        spec = seed.actor.spec
        payload["seed_checkpoint"] = {
            "format": "gaitspan-seed-v1", "kind": "seed", "actor_state_dict": seed.actor.actor_state_dict(),
            "metadata": {**seed.metadata.to_dict(), "mlp": asdict(spec)},
            "obs_layout": seed.layout.to_dict() if seed.has_layout else actor.layout.to_dict(),
        }
    else:
        raise ValueError("an ONNX seed cannot be described from the module: pass seed_file (the .onnx path)")
    if command_ranges is not None:
        payload["command_ranges"] = plain_ranges(command_ranges)
    payload["seed_command_ranges"] = plain_ranges(seed.metadata.command_ranges)
    payload["lineage"] = seed_lineage(seed, robot)
    if robot is not None:
        payload["robot"] = robot
    check_plain(payload, "GaitSpan policy")  # fail here, not when someone loads the file
    return payload
