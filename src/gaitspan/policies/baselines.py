"""The baselines of `gaitspan compare`: their trainable actors, and their deployable plain-data policies.

Actors (FastSAC's contracts, ``gaitspan.algos.networks``):
* ``GaussianActor`` (scratch, amp, each multi-expert): the plain FastSAC actor.
* `ScratchResidualActor` (scratch_residual): GaitSpan's residual architecture over a *trainable* base instead of
  the frozen seed: a_base = c + h tanh(MLP(obs_norm)) (random trunk, zero output layer: the box centre at init,
  like the plain actor), a = clip(a_base + r(v) tanh(u)), u from a residual head on (obs_norm, a_base).
* `FinetuneActor` (finetune): the seed's own network (`TrainableMLP`, its weights and its input normalisation
  copied from the seed, then trained) as the base a_base = seed_net(obs_raw), with exploration noise around it:
  a = clip(a_base + h tanh(u)), u ~ N(0, exp(log_std)). Its deterministic action is clip(seed(obs), box) at
  init: exactly the seed wherever the seed acts inside the training box (the box every grown policy acts in).

Policy files (read with weights_only=True, as every policy): kind 'baseline' (one actor + its normaliser and
bounds) and kind 'multi_experts' (several 'baseline' payloads and the speed bands that switch between them).
Both act as FastSAC acts deterministically.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from gaitspan.algos.networks import ComposedActor, GaussianActor, mlp
from gaitspan.config.rewards import GateConfig
from gaitspan.errors import GaitSpanError
from gaitspan.policies.gaitspan_actor import speed_gated_bound
from gaitspan.policies.seed import FrozenMLP, JointMismatchError, MLPSpec
from gaitspan.rewards.manager import dynamic_gate
from gaitspan.safe_io import PolicyLoadError, check_plain

BASELINE_FORMAT = "gaitspan-baseline-v1"
MULTI_EXPERTS_FORMAT = "gaitspan-multi-experts-v1"
ARCHS = ("gaussian", "scratch_residual", "finetune")
_ACTIVATIONS = {"silu": F.silu, "elu": F.elu, "relu": F.relu, "tanh": torch.tanh}


# ------------------------------------------------------------------------------------------------ actors
class TrainableMLP(nn.Module):
    """An `MLPSpec` network with trainable Linear / LayerNorm layers; the same function as `FrozenMLP`.
    Input normalisation and output affine stay fixed buffers (the seed's)."""

    def __init__(self, spec: MLPSpec) -> None:
        super().__init__()
        self.spec = spec
        dims = [spec.obs_dim, *spec.hidden_dims, spec.action_dim]
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(dims[:-1], dims[1:]))
        widths = spec.hidden_dims if spec.layer_norm else ()
        self.norms = nn.ModuleList(nn.LayerNorm(w, eps=spec.layer_norm_eps) for w in widths)
        self.register_buffer("obs_mean", torch.zeros(spec.obs_dim))
        self.register_buffer("obs_std", torch.ones(spec.obs_dim))
        self.register_buffer("action_scale", torch.ones(spec.action_dim))
        self.register_buffer("action_bias", torch.zeros(spec.action_dim))

    @classmethod
    def from_frozen(cls, frozen: FrozenMLP) -> TrainableMLP:
        """A trainable copy of a frozen seed network, with the same weights."""
        net = cls(frozen.spec)
        _, unexpected = net.load_state_dict(frozen.actor_state_dict(), strict=False)
        if unexpected:
            raise ValueError(f"seed network has tensors the trainable copy lacks: {unexpected}")
        return net

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """The network's output (N, action_dim), computed as `FrozenMLP.forward`."""
        spec, x = self.spec, obs
        if spec.normalize_obs:
            x = (x - self.obs_mean) / self.obs_std
        act = _ACTIVATIONS[spec.activation]
        for i, layer in enumerate(self.layers[:-1]):
            x = layer(x)
            if spec.layer_norm:
                x = self.norms[i](x)
            x = act(x)
        x = self.layers[-1](x)
        if spec.tanh_output:
            x = torch.tanh(x)
        if spec.output_affine:
            x = x * self.action_scale + self.action_bias
        return x


@dataclass
class ResidualBound:
    """GaitSpan's speed-gated residual bound r(v) = r_walk + (r_run - r_walk) g_dyn(v) (`speed_gated_bound`, with
    the g_dyn gate of `rewards.manager.dynamic_gate`) on the command an observation holds; r_run None: r_walk at
    every speed. Saved flat in a baseline's arch_config."""

    walk: float
    run: float | None = None
    gate_center: float = GateConfig.center
    gate_width: float = GateConfig.width
    command_columns: tuple[int, int] = (0, 1)  # observation columns of the (vx, vy) command
    command_scale: float = 1.0

    def __call__(self, obs_raw: torch.Tensor, action_dim: int) -> torch.Tensor:
        """(N, action_dim) bound for raw observations (N, obs_dim)."""
        command = obs_raw[..., list(self.command_columns)] / self.command_scale
        g_dyn = dynamic_gate(command, GateConfig(self.gate_center, self.gate_width))
        return speed_gated_bound(self.walk, self.run, g_dyn, action_dim)


class FinetuneActor(nn.Module):
    """ComposedActor: the seed's network, unfrozen, with state-independent exploration noise around it.
    ``noise_bound`` (optional): the residual_scale that scales the noise as GaitSpan's residual bound scales
    GaitSpan's (so finetune explores as much as GaitSpan at every speed); None: the whole action box."""

    def __init__(self, net: TrainableMLP, log_std_init: float = -2.5, noise_bound: ResidualBound | None = None) -> None:
        super().__init__()
        self.net, self.noise_bound = net, noise_bound
        self.obs_dim, self.action_dim = net.spec.obs_dim, net.spec.action_dim
        self.log_std = nn.Parameter(torch.full((self.action_dim,), float(log_std_init)))

    def forward_parts(self, obs_norm: torch.Tensor, obs_raw: torch.Tensor) -> dict[str, torch.Tensor | None]:
        """The seed network's action as a_wave, a zero mean, the learned log-std and the noise bound (or None)."""
        a_base = self.net(obs_raw.float())  # the seed's input: raw observations, its own normalisation
        scale = None if self.noise_bound is None else self.noise_bound(obs_raw, self.action_dim)
        return {"a_wave": a_base, "mean": torch.zeros_like(a_base), "log_std": self.log_std.expand_as(a_base),
                "residual_scale": scale}


@dataclass
class ScratchResidualConfig:
    """The scratch-residual baseline's architecture: a trainable base MLP and GaitSpan's residual settings."""
    obs_dim: int
    action_dim: int
    hidden_dims: tuple[int, ...] = (256, 128, 64)
    layer_norm: bool = True
    log_std_min: float = -5.0
    log_std_max: float = 0.0
    residual_log_std_init: float | None = None
    residual_range: float | None = None  # |a_res| bound while walking (None: the half box)
    residual_range_run: float | None = None  # ... at running speed, through g_dyn (None: residual_range)
    gate_center: float = GateConfig.center
    gate_width: float = GateConfig.width
    base_input_scale: float = 0.25  # a_base enters the residual as joint-target radians, as GaitSpan's seed wave
    command_columns: tuple[int, int] = (0, 1)  # observation columns of the (vx, vy) command
    command_scale: float = 1.0

    def residual_bound(self) -> ResidualBound | None:
        """The residual's speed-gated bound (None: the whole action box)."""
        if self.residual_range is None:
            return None
        return ResidualBound(self.residual_range, self.residual_range_run, self.gate_center, self.gate_width,
                             self.command_columns, self.command_scale)


class ScratchResidualActor(nn.Module):
    """ComposedActor: trainable base + bounded residual (see the module docstring)."""

    def __init__(self, cfg: ScratchResidualConfig, action_low: torch.Tensor, action_high: torch.Tensor) -> None:
        super().__init__()
        self.cfg = cfg
        self.obs_dim, self.action_dim = cfg.obs_dim, cfg.action_dim
        self.base = mlp(cfg.obs_dim, cfg.hidden_dims, cfg.action_dim, cfg.layer_norm)
        nn.init.zeros_(self.base[-1].weight)  # like GaussianActor's mean head: the box centre at init
        nn.init.zeros_(self.base[-1].bias)
        low, high = torch.as_tensor(action_low).float(), torch.as_tensor(action_high).float()
        self.register_buffer("box_centre", (high + low) / 2, persistent=False)
        self.register_buffer("box_half", (high - low) / 2, persistent=False)
        self.bound = cfg.residual_bound()
        self.residual = GaussianActor(cfg.obs_dim + cfg.action_dim, cfg.action_dim, cfg.hidden_dims, cfg.layer_norm,
                                      cfg.log_std_min, cfg.log_std_max)
        if cfg.residual_log_std_init is not None:  # as GaitSpanActor: the tanh-bounded head's bias
            unit = 2 * (cfg.residual_log_std_init - cfg.log_std_min) / (cfg.log_std_max - cfg.log_std_min) - 1
            with torch.no_grad():
                self.residual.log_std_head.bias.fill_(float(torch.atanh(torch.tensor(unit).clamp(-0.999, 0.999))))

    def residual_bound(self, obs_raw: torch.Tensor) -> torch.Tensor | None:
        """(N, A) residual bound r(v) for raw observations (None: the whole action box)."""
        return None if self.bound is None else self.bound(obs_raw, self.action_dim)

    def forward_parts(self, obs_norm: torch.Tensor, obs_raw: torch.Tensor) -> dict[str, torch.Tensor | None]:
        """The base's action as a_wave and the residual's mean, log-std and bound, as GaitSpanActor's parts."""
        a_base = self.box_centre + self.box_half * torch.tanh(self.base(obs_norm))
        mean, log_std = self.residual(torch.cat([obs_norm, self.cfg.base_input_scale * a_base.detach()], -1))
        return {"a_wave": a_base, "mean": mean, "log_std": log_std, "residual_scale": self.residual_bound(obs_raw)}


# ------------------------------------------------------------------------------------------ policies
def deterministic_action(actor: nn.Module, obs_norm: torch.Tensor, obs_raw: torch.Tensor, low: torch.Tensor,
                         high: torch.Tensor) -> torch.Tensor:
    """FastSAC's deterministic action (noise 0) for a plain or a composed actor."""
    half, centre = (high - low) / 2, (high + low) / 2
    if not isinstance(actor, ComposedActor):
        mean = actor(obs_norm)[0]
        return centre + half * torch.tanh(mean)
    parts = actor.forward_parts(obs_norm, obs_raw)
    scale = half if parts["residual_scale"] is None else torch.minimum(parts["residual_scale"], half)
    return torch.maximum(torch.minimum(parts["a_wave"] + scale * torch.tanh(parts["mean"]), high), low)


class BaselinePolicy(nn.Module):
    """obs_raw (N, obs_dim) -> deterministic raw action: FastSAC's normaliser + actor + bounds."""

    wave_scales: tuple[float, ...] = ()  # observes the seed layout only

    def __init__(self, actor: nn.Module, obs_norm: Mapping[str, Any] | None, low: torch.Tensor, high: torch.Tensor,
                 dof_names: Sequence[str]) -> None:
        super().__init__()
        self.actor, self.dof_names = actor, tuple(dof_names)
        self.obs_dim, self.action_dim = int(actor.obs_dim), int(actor.action_dim)
        self.normalize_obs = obs_norm is not None
        norm = obs_norm or {"mean": torch.zeros(self.obs_dim), "var": torch.ones(self.obs_dim), "eps": 0.0,
                            "clip": float("inf")}
        self.register_buffer("obs_mean", torch.as_tensor(norm["mean"]).float())
        self.register_buffer("obs_std", torch.as_tensor(norm["var"]).float().sqrt())
        self.obs_eps, self.obs_clip = float(norm["eps"]), float(norm["clip"])
        self.register_buffer("action_low", torch.as_tensor(low).float())
        self.register_buffer("action_high", torch.as_tensor(high).float())
        self.eval()

    def check_robot(self, joint_names: Sequence[str], robot_name: str = "robot") -> None:
        """JointMismatchError unless ``joint_names`` is the order the policy was trained on."""
        if tuple(joint_names) != self.dof_names:
            raise JointMismatchError(f"baseline policy drives joints {list(self.dof_names)[:3]}... "
                                     f"({len(self.dof_names)}), not robot {robot_name}'s")

    @torch.no_grad()
    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """The deterministic raw action (N, A) for raw observations, normalised as in training."""
        obs = obs.float()
        norm = obs
        if self.normalize_obs:  # as EmpiricalNormalizer.forward
            norm = ((obs - self.obs_mean) / (self.obs_std + self.obs_eps)).clamp(-self.obs_clip, self.obs_clip)
        return deterministic_action(self.actor, norm, obs, self.action_low, self.action_high)


class MultiExpertPolicy(nn.Module):
    """One expert per forward-speed band; each env acts with the expert of its commanded forward speed."""

    wave_scales: tuple[float, ...] = ()

    def __init__(self, experts: Sequence[BaselinePolicy], bands: Sequence[Sequence[float]], command_column: int,
                 command_scale: float) -> None:
        super().__init__()
        if len(experts) != len(bands) or not experts:
            raise PolicyLoadError(f"multi-experts policy has {len(experts)} experts for {len(bands)} bands")
        self.experts = nn.ModuleList(experts)
        self.bands = [tuple(float(v) for v in b) for b in bands]
        self.register_buffer("inner_edges", torch.tensor([b[1] for b in self.bands[:-1]]))
        self.command_column, self.command_scale = int(command_column), float(command_scale)
        self.obs_dim, self.action_dim = experts[0].obs_dim, experts[0].action_dim
        self.eval()

    def check_robot(self, joint_names: Sequence[str], robot_name: str = "robot") -> None:
        """Every expert's `check_robot`."""
        for expert in self.experts:
            expert.check_robot(joint_names, robot_name)

    def expert_index(self, obs: torch.Tensor) -> torch.Tensor:
        """(N,) band of each row's commanded forward speed (below the first band: the first; above: the last)."""
        speed = obs[:, self.command_column] / self.command_scale
        return torch.bucketize(speed.contiguous(), self.inner_edges, right=True)

    @torch.no_grad()
    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Each row's action from the expert of its commanded forward speed (every expert runs on every row)."""
        actions = torch.stack([expert(obs) for expert in self.experts])  # (K, N, A): a few experts, all rows
        index = self.expert_index(obs.float())
        return actions.gather(0, index[None, :, None].expand(1, *actions.shape[1:]))[0]


# ------------------------------------------------------------------------------------------ payloads
def baseline_payload(actor: nn.Module, arch: str, arch_config: Mapping[str, Any], obs_norm: nn.Module | None,
                     bounds: tuple[torch.Tensor, torch.Tensor], dof_names: Sequence[str], robot: str) -> dict:
    """The plain-data policy file of one trained baseline actor (`load_baseline_policy` reads it)."""
    if arch not in ARCHS:
        raise ValueError(f"unknown baseline architecture {arch!r} (choose from {', '.join(ARCHS)})")
    norm = None
    if obs_norm is not None:  # an EmpiricalNormalizer
        norm = {"mean": obs_norm.mean.detach().cpu().clone(), "var": obs_norm.var.detach().cpu().clone(),
                "eps": float(obs_norm.eps), "clip": float(obs_norm.clip)}
    payload = {
        "format": BASELINE_FORMAT, "kind": "baseline", "arch": arch, "arch_config": _plain_config(arch_config),
        "actor_state_dict": {k: v.detach().cpu().clone() for k, v in actor.state_dict().items()},
        "obs_norm": norm, "bounds": {"low": torch.as_tensor(bounds[0]).detach().cpu().float(),
                                     "high": torch.as_tensor(bounds[1]).detach().cpu().float()},
        "dof_names": list(dof_names), "robot": robot,
    }
    check_plain(payload, "baseline policy")
    return payload


def multi_experts_payload(experts: Sequence[Mapping[str, Any]], bands: Sequence[Sequence[float]],
                          command_column: int, command_scale: float, robot: str) -> dict:
    """The 'multi_experts' policy file: each band's 'baseline' payload and the bands, switched by the forward command
    at ``command_column`` of the raw observation (divided by ``command_scale``)."""
    payload = {"format": MULTI_EXPERTS_FORMAT, "kind": "multi_experts", "experts": [dict(e) for e in experts],
               "bands": [[float(lo), float(hi)] for lo, hi in bands], "command_column": int(command_column),
               "command_scale": float(command_scale), "robot": robot}
    check_plain(payload, "multi-experts policy")
    return payload


def _plain_config(config: Mapping[str, Any]) -> dict:
    return {k: list(v) if isinstance(v, tuple) else (_plain_config(v) if isinstance(v, Mapping) else v)
            for k, v in config.items()}


def _tuples(config: Mapping[str, Any]) -> dict:
    return {k: tuple(v) if isinstance(v, list) else v for k, v in config.items()}


def build_actor(arch: str, config: Mapping[str, Any], bounds: tuple[torch.Tensor, torch.Tensor]) -> nn.Module:
    """An untrained actor of the architecture a payload names (its weights are loaded after)."""
    config = _tuples(config)
    if arch == "gaussian":
        actor = GaussianActor(config["obs_dim"], config["action_dim"], config["hidden_dims"], config["layer_norm"],
                              config["log_std_min"], config["log_std_max"])
        actor.obs_dim, actor.action_dim = int(config["obs_dim"]), int(config["action_dim"])
        return actor
    if arch == "scratch_residual":
        return ScratchResidualActor(ScratchResidualConfig(**config), *bounds)
    if arch == "finetune":
        spec = _tuples(config["spec"])
        bound = config.get("noise_bound")  # absent in files written before it existed
        return FinetuneActor(TrainableMLP(MLPSpec(**spec)), config["log_std_init"],
                             None if bound is None else ResidualBound(**_tuples(bound)))
    raise PolicyLoadError(f"unknown baseline architecture {arch!r} (expected one of {', '.join(ARCHS)})")


def gaussian_config(actor: GaussianActor, obs_dim: int, action_dim: int, hidden_dims, layer_norm: bool) -> dict:
    """The plain-data architecture of a Gaussian actor, as `build_actor` reads it."""
    return {"obs_dim": obs_dim, "action_dim": action_dim, "hidden_dims": list(hidden_dims), "layer_norm": layer_norm,
            "log_std_min": actor.log_std_min, "log_std_max": actor.log_std_max}


def finetune_config(actor: FinetuneActor, log_std_init: float) -> dict:
    """The plain-data architecture of a FinetuneActor (spec, initial log-std, noise bound), as `build_actor` reads
    it."""
    bound = None if actor.noise_bound is None else asdict(actor.noise_bound)
    return {"spec": asdict(actor.net.spec), "log_std_init": float(log_std_init), "noise_bound": bound}


def load_baseline_policy(payload: Mapping[str, Any]) -> BaselinePolicy | MultiExpertPolicy:
    """The policy of a 'baseline' or 'multi_experts' payload; PolicyLoadError (one line) if it describes none."""
    try:
        if payload.get("kind") == "multi_experts":
            experts = [load_baseline_policy(e) for e in payload["experts"]]
            return MultiExpertPolicy(experts, payload["bands"], payload["command_column"], payload["command_scale"])
        bounds = (torch.as_tensor(payload["bounds"]["low"]), torch.as_tensor(payload["bounds"]["high"]))
        actor = build_actor(str(payload["arch"]), payload["arch_config"], bounds)
        actor.load_state_dict(payload["actor_state_dict"])
        return BaselinePolicy(actor, payload.get("obs_norm"), *bounds, payload["dof_names"])
    except GaitSpanError:
        raise
    except KeyError as err:
        raise PolicyLoadError(f"baseline policy is missing key {err}") from None
    except (TypeError, ValueError, RuntimeError) as err:  # RuntimeError: a tensor of another shape
        what = " ".join(str(err).split()) or type(err).__name__
        raise PolicyLoadError(f"baseline policy does not describe an actor ({what[:240]})") from None
