"""The frozen walking seed: a batched torch actor plus what GaitSpan must know about its interface.

`SeedPolicy` maps the seed observation to the raw action (before the +-100 clip and the 0.25 scale). It is
frozen by construction: it owns no `nn.Parameter` (weights are buffers), so no optimiser or
`requires_grad_(True)` on an enclosing actor can reach it, and `train()` leaves it in eval mode.

`ObsLayout` says where each observation term sits, so GaitWave can swap in its own phase features
(`with_phase`) and the clamped command (`with_command`) without knowing the seed's internals.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from gaitspan.envs.observations import ObsLayout, ObsTerm
from gaitspan.errors import GaitSpanError, ObservationSizeError
from gaitspan.policies.lineage import file_sha256
from gaitspan.policies.onnx_mlp import OnnxPolicyError, UnsupportedOnnxOpError, export_onnx, read_onnx_mlp

__all__ = [
    "JointMismatchError", "MLPSpec", "FrozenMLP", "ObsLayout", "ObsTerm", "ObservationSizeError", "OnnxPolicyError",
    "SeedMetadata", "SeedPolicy", "UnsupportedOnnxOpError", "export_onnx", "save_seed_checkpoint",
]

CHECKPOINT_FORMAT = "gaitspan-seed-v1"


class JointMismatchError(GaitSpanError, ValueError):
    """The policy's joint order does not match the robot's."""


class SeedCheckpointError(GaitSpanError, ValueError):
    """A seed .pt that cannot be read, is another kind of file, or lacks what a seed needs."""


@dataclass(frozen=True)
class SeedMetadata:
    """What the policy file says about itself. Per-joint tuples follow `dof_names` (the obs/action order)."""

    source: str  # file name, for messages
    obs_dim: int
    action_dim: int
    dof_names: tuple[str, ...] | None = None
    kp: tuple[float, ...] | None = None
    kd: tuple[float, ...] | None = None
    command_ranges: dict[str, tuple[float, float]] | None = None  # lin_vel_x, lin_vel_y, ang_vel_yaw, ...
    extra: dict[str, Any] = field(default_factory=dict)  # every other metadata key, JSON-decoded

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str, obs_dim: int, action_dim: int) -> SeedMetadata:
        """Metadata from a policy file's dict: per-joint entries checked against ``action_dim``, the rest kept in
        ``extra``."""
        known = {"dof_names", "kp", "kd", "command_ranges", "obs_layout", "source", "obs_dim", "action_dim", "mlp"}
        for key in ("dof_names", "kp", "kd"):
            if data.get(key) is not None and len(data[key]) != action_dim:
                raise ValueError(
                    f"{source}: metadata '{key}' has {len(data[key])} entries but the policy outputs {action_dim}"
                )
        ranges = data.get("command_ranges")
        return cls(
            source=source,
            obs_dim=obs_dim,
            action_dim=action_dim,
            dof_names=tuple(str(n) for n in data["dof_names"]) if data.get("dof_names") is not None else None,
            kp=tuple(float(v) for v in data["kp"]) if data.get("kp") is not None else None,
            kd=tuple(float(v) for v in data["kd"]) if data.get("kd") is not None else None,
            command_ranges={k: (float(v[0]), float(v[1])) for k, v in ranges.items()} if ranges else None,
            extra={k: v for k, v in data.items() if k not in known},
        )

    def to_dict(self) -> dict[str, Any]:
        """Metadata props in the released files' shape (lists and dicts, JSON-able)."""
        out: dict[str, Any] = dict(self.extra)
        for key in ("dof_names", "kp", "kd"):
            if getattr(self, key) is not None:
                out[key] = list(getattr(self, key))
        if self.command_ranges is not None:
            out["command_ranges"] = {k: list(v) for k, v in self.command_ranges.items()}
        return out

    def command_bounds(self) -> torch.Tensor:
        """(2, 3) low/high of (vx, vy, yaw rate) the seed was trained on; +-inf where the file does not say."""
        keys = ("lin_vel_x", "lin_vel_y", "ang_vel_yaw")
        ranges = self.command_ranges or {}
        return torch.tensor([[ranges.get(k, (-math.inf, math.inf))[i] for k in keys] for i in (0, 1)])


# -------------------------------------------------------------------------------- project checkpoint actor
@dataclass(frozen=True)
class MLPSpec:
    """An MLP seed actor: [normalise] -> (Linear [-> LayerNorm] -> act) per hidden -> Linear [-> tanh] [* s + b].

    State dict keys: layers.{i}.weight/bias (i = 0..len(hidden_dims)), norms.{i}.weight/bias when layer_norm,
    obs_mean/obs_std when normalize_obs, action_scale/action_bias when output_affine.
    """

    obs_dim: int
    action_dim: int
    hidden_dims: tuple[int, ...]
    activation: str = "silu"  # silu | elu | relu | tanh
    layer_norm: bool = True
    layer_norm_eps: float = 1e-5
    tanh_output: bool = True
    normalize_obs: bool = False
    output_affine: bool = False


_ACTIVATIONS = {"silu": F.silu, "elu": F.elu, "relu": F.relu, "tanh": torch.tanh}


class FrozenMLP(nn.Module):
    """`MLPSpec` evaluated functionally over buffers (no parameters)."""

    def __init__(self, spec: MLPSpec, state_dict: Mapping[str, torch.Tensor]) -> None:
        super().__init__()
        if spec.activation not in _ACTIVATIONS:
            raise ValueError(f"unknown activation '{spec.activation}' (known: {', '.join(_ACTIVATIONS)})")
        self.spec = spec
        dims = [spec.obs_dim, *spec.hidden_dims, spec.action_dim]
        shapes: dict[str, tuple[int, ...]] = {}
        for i in range(len(dims) - 1):
            shapes[f"layers.{i}.weight"], shapes[f"layers.{i}.bias"] = (dims[i + 1], dims[i]), (dims[i + 1],)
            if spec.layer_norm and i < len(dims) - 2:
                shapes[f"norms.{i}.weight"], shapes[f"norms.{i}.bias"] = (dims[i + 1],), (dims[i + 1],)
        if spec.normalize_obs:
            shapes["obs_mean"], shapes["obs_std"] = (spec.obs_dim,), (spec.obs_dim,)
        if spec.output_affine:
            shapes["action_scale"], shapes["action_bias"] = (spec.action_dim,), (spec.action_dim,)
        missing, unexpected = sorted(set(shapes) - set(state_dict)), sorted(set(state_dict) - set(shapes))
        if missing or unexpected:
            raise ValueError(
                f"seed actor state dict does not match its MLPSpec: missing {missing}, unexpected {unexpected}"
            )
        self._tensors: dict[str, str] = {}  # state-dict key -> buffer name (buffer names cannot contain '.')
        for key, shape in shapes.items():
            value = torch.as_tensor(state_dict[key]).detach().float().clone()
            if tuple(value.shape) != shape:
                raise ValueError(f"seed actor '{key}' has shape {tuple(value.shape)}, expected {shape}")
            self.register_buffer(key.replace(".", "_"), value)
            self._tensors[key] = key.replace(".", "_")
        self._num_layers = len(dims) - 1

    def tensor(self, key: str) -> torch.Tensor:
        """The buffer of state-dict key ``key`` (e.g. 'layers.0.weight')."""
        return self._buffers[self._tensors[key]]

    def actor_state_dict(self) -> dict[str, torch.Tensor]:
        """A copy of the weights under their state-dict keys (what the constructor takes)."""
        return {key: self.tensor(key).clone() for key in self._tensors}

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """The MLP's output (N, action_dim) for observations (N, obs_dim)."""
        spec, x = self.spec, obs
        if spec.normalize_obs:
            x = (x - self.tensor("obs_mean")) / self.tensor("obs_std")
        act = _ACTIVATIONS[spec.activation]
        for i in range(self._num_layers - 1):
            x = F.linear(x, self.tensor(f"layers.{i}.weight"), self.tensor(f"layers.{i}.bias"))
            if spec.layer_norm:
                weight, bias = self.tensor(f"norms.{i}.weight"), self.tensor(f"norms.{i}.bias")
                x = F.layer_norm(x, weight.shape, weight, bias, spec.layer_norm_eps)
            x = act(x)
        last = self._num_layers - 1
        x = F.linear(x, self.tensor(f"layers.{last}.weight"), self.tensor(f"layers.{last}.bias"))
        if spec.tanh_output:
            x = torch.tanh(x)
        if spec.output_affine:
            x = x * self.tensor("action_scale") + self.tensor("action_bias")
        return x


def save_seed_checkpoint(
    path: str | Path, spec: MLPSpec, actor_state_dict: Mapping[str, torch.Tensor],
    metadata: Mapping[str, Any], obs_layout: ObsLayout,
) -> Path:
    """Write a project seed: {'format', 'kind': 'seed', 'actor_state_dict', 'metadata' (incl. 'mlp'), 'obs_layout'},
    plain data only (read back with weights_only=True), atomically."""
    from gaitspan.safe_io import save_plain

    FrozenMLP(spec, actor_state_dict)  # validate before writing
    return save_plain(
        path,
        {
            "format": CHECKPOINT_FORMAT,
            "kind": "seed",
            "actor_state_dict": {k: torch.as_tensor(v).detach().float().cpu() for k, v in actor_state_dict.items()},
            "metadata": {**dict(metadata), "mlp": asdict(spec)},
            "obs_layout": obs_layout.to_dict(),
        },
    )


# -------------------------------------------------------------------------------------------------- the seed
def _freeze(module: nn.Module) -> None:
    """Turn every parameter into a buffer, so nothing outside can make the seed trainable."""
    for sub in module.modules():
        for name, param in list(sub._parameters.items()):
            del sub._parameters[name]
            if param is not None:
                sub.register_buffer(name, param.detach().clone())
    for buffer in module.buffers():
        buffer.requires_grad_(False)


class SeedPolicy(nn.Module):
    """Frozen seed actor: forward(obs (..., obs_dim)) -> raw action (..., action_dim)."""

    # What both seed kinds declare (`policies.grown_seed.GrownSeed` has its own values), read as plain attributes:
    wave_scales: tuple[float, ...] = ()  # observes its own layout only, no GaitWave phase block (as the baselines)
    sha256: str | None = None  # of the file it was loaded from (a grown policy's lineage names its seed by it)
    lineage: list[dict[str, Any]] | None = None  # a walking seed records none (`policies.lineage.seed_lineage`)
    payload: Mapping[str, Any] | None = None  # a grown seed's plain data, embedded as is into the next stage's file

    def __init__(self, actor: nn.Module, metadata: SeedMetadata, layout: ObsLayout | None = None) -> None:
        super().__init__()
        _freeze(actor)
        self.actor = actor
        self.metadata = metadata
        if layout is not None and layout.dim != metadata.obs_dim:
            raise ObservationSizeError(
                f"observation layout has width {layout.dim} but policy {metadata.source} expects {metadata.obs_dim}"
            )
        self._layout = layout
        super().train(False)

    # ---------------------------------------------------------------------------------------------- loading
    @classmethod
    def from_onnx(cls, path: str | Path, layout: ObsLayout | None = None) -> SeedPolicy:
        """An ONNX MLP actor (the released seeds, project exports): input [1 or N, obs_dim], output [1 or N, num_dof].

        Its weights are lifted into a `FrozenMLP` (see `onnx_mlp`); any other graph raises `OnnxPolicyError`.
        """
        mlp = read_onnx_mlp(path)
        spec = MLPSpec(**mlp.spec)
        if layout is None and isinstance(mlp.metadata.get("obs_layout"), dict):
            layout = ObsLayout.from_dict(mlp.metadata["obs_layout"])
        metadata = SeedMetadata.from_dict(mlp.metadata, Path(path).name, spec.obs_dim, spec.action_dim)
        seed = cls(FrozenMLP(spec, mlp.state_dict), metadata, layout)
        seed.sha256 = file_sha256(path)
        return seed

    @classmethod
    def from_checkpoint(cls, path: str | Path, layout: ObsLayout | None = None) -> SeedPolicy:
        """A project seed written by `save_seed_checkpoint` (plain data read with weights_only=True: no
        TorchScript, no pickled classes). Every way the file can be wrong is one SeedCheckpointError line."""
        from gaitspan.safe_io import UnreadableFileError, load_plain

        try:
            data = load_plain(path, what="seed policy")  # OldFormatError (pickled objects) passes through
        except UnreadableFileError as err:
            raise SeedCheckpointError(str(err)) from None
        if not isinstance(data, dict) or data.get("format") != CHECKPOINT_FORMAT:
            kind = data.get("kind") if isinstance(data, dict) else None
            found = f" (it is a {kind!r} file)" if kind else ""
            raise SeedCheckpointError(f"{path}: not a GaitSpan seed checkpoint (format {CHECKPOINT_FORMAT}){found}")
        try:
            meta = dict(data["metadata"])
            mlp = dict(meta["mlp"])
            spec = MLPSpec(**{**mlp, "hidden_dims": tuple(mlp["hidden_dims"])})
            actor = FrozenMLP(spec, data["actor_state_dict"])
            if layout is None and data.get("obs_layout") is not None:
                layout = ObsLayout.from_dict(data["obs_layout"])
        except KeyError as err:
            raise SeedCheckpointError(f"{path}: seed checkpoint is missing key {err}") from None
        except (TypeError, ValueError) as err:
            raise SeedCheckpointError(f"{path}: {err}") from None
        seed = cls(actor, SeedMetadata.from_dict(meta, Path(path).name, spec.obs_dim, spec.action_dim), layout)
        seed.sha256 = file_sha256(path)
        return seed

    # ---------------------------------------------------------------------------------------------- interface
    @property
    def obs_dim(self) -> int:
        """Width of the observation the seed reads."""
        return self.metadata.obs_dim

    @property
    def action_dim(self) -> int:
        """Number of actions (joints) the seed outputs."""
        return self.metadata.action_dim

    @property
    def has_layout(self) -> bool:
        """Whether the seed carries its observation layout."""
        return self._layout is not None

    @property
    def layout(self) -> ObsLayout:
        """The seed's observation layout; ValueError naming how to give one when it carries none."""
        if self._layout is None:
            raise ValueError(
                f"policy {self.metadata.source} carries no observation layout: load it with "
                "layout=ObsLayout.for_seed(num_dof, ang_vel_scale, dof_vel_scale)"
            )
        return self._layout

    def train(self, mode: bool = True) -> SeedPolicy:
        """Stays in eval mode whatever ``mode`` is (the seed is frozen); returns self."""
        return super().train(False)  # frozen: always in eval mode

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """The raw action (..., action_dim) for observations (..., obs_dim); ObservationSizeError for another width."""
        if obs.shape[-1] != self.obs_dim:
            raise ObservationSizeError(
                f"policy {self.metadata.source} expects observations of size {self.obs_dim}, got {obs.shape[-1]}"
            )
        if obs.dtype != torch.float32:
            obs = obs.float()
        if obs.dim() == 2:
            return self.actor(obs)
        return self.actor(obs.reshape(-1, self.obs_dim)).reshape(*obs.shape[:-1], self.action_dim)

    def check_robot(self, joint_names: Sequence[str], robot_name: str = "robot") -> None:
        """Raise if the policy's joints are not the robot's, in the same order; adopt the robot's if unknown."""
        names, source = tuple(joint_names), self.metadata.source
        if len(names) != self.action_dim:
            listed = ", ".join(self.metadata.dof_names) if self.metadata.dof_names else "no names given"
            raise JointMismatchError(
                f"policy {source} expects {self.action_dim} joints ({listed}) but robot {robot_name} has {len(names)}"
            )
        if self.metadata.dof_names is None:
            warnings.warn(
                f"policy {source} has no dof_names metadata: assuming robot {robot_name}'s joint order", stacklevel=2
            )
            self.metadata = replace(self.metadata, dof_names=names)
            return
        if names != self.metadata.dof_names:
            i = next(k for k, (a, b) in enumerate(zip(self.metadata.dof_names, names)) if a != b)
            hint = " (same joints, different order)" if set(names) == set(self.metadata.dof_names) else ""
            raise JointMismatchError(
                f"policy {source} joint {i} is '{self.metadata.dof_names[i]}' but robot {robot_name} joint {i} "
                f"is '{names[i]}'{hint}"
            )

    def export_onnx(self, path: str | Path, extra_metadata: Mapping[str, Any] | None = None, **kwargs: Any) -> Path:
        """This policy as an ONNX file like the released ones (metadata and layout included)."""
        metadata = {**self.metadata.to_dict(), **(extra_metadata or {})}
        if self._layout is not None:
            metadata["obs_layout"] = self._layout.to_dict()
        return export_onnx(self.actor, path, self.obs_dim, metadata, **kwargs)  # the actor is [N, obs] -> [N, A]
