"""The composed GaitSpan actor's config and its coefficient memory's: light (no torch), saved with every grown policy
(`GaitSpanActorConfig.to_dict`, in policy.pt and in the ONNX metadata).

Run by ``gaitspan.policies.gaitspan_actor`` and ``gaitspan.policies.gaitwave``, which re-export these. `gaitspan
grow` builds one from its actor options (`config.grow.Grow.actor_config`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Literal, get_args

from gaitspan.config.rewards import GateConfig
from gaitspan.errors import ConfigError

Variant = Literal["gaitspan", "vanilla", "single_scale_16", "global", "hard_partition", "hardcoded_phase_scaling"]
Composition = Literal["additive", "normalised"]
Retrieval = Literal["linear", "softmax", "hard"]
VARIANTS: tuple[str, ...] = get_args(Variant)
COMPOSITIONS: tuple[str, ...] = get_args(Composition)
RETRIEVALS: tuple[str, ...] = get_args(Retrieval)
DEFAULT_SCALES = (1.0, 1.25, 1.5, 2.0)  # rho_k, the phase scales of the seed's waves
DEFAULT_BETA = (1.0, 0.25, 0.10, 0.05)  # the normalised composition's anchor coefficients
_VARIANT_MEMORY = {"single_scale_16": dict(resolutions=(16,)), "global": dict(resolutions=(1,)),
                   "hard_partition": dict(resolutions=(8,), retrieval="hard")}


def composite_scales(query_scales: Sequence[float], seed_scales: Sequence[float] = (1.0,)) -> tuple[float, ...]:
    """The wave_phase scales an env must encode when a seed that itself observes scales sigma_k is queried at
    rho_j: [rho_j * sigma_k for j for k], j-major (slab j holds the seed's whole block for query j).

    A plain seed observes no block (sigma = (1,)): the list is rho itself, bit for bit (x * 1.0 == x)."""
    if seed_scales and seed_scales[0] != 1.0:
        raise ValueError(f"a seed's own phase scales must start with 1.0 (its own rhythm), got {tuple(seed_scales)}")
    return tuple(float(r) * float(s) for r in query_scales for s in (seed_scales or (1.0,)))


@dataclass
class MemoryConfig:
    """The coefficient memory: resolutions, speed range, retrieval within and across resolutions, init."""
    resolutions: tuple[int, ...] = (2, 4, 8)
    speed_max: float = 2.2  # m/s: the commanded-speed interval [0, speed_max] the bins cover
    temperature: float = 0.08  # tau: of the resolution softmax (and of the 'softmax' retrieval, in bin widths)
    retrieval: str = "linear"  # linear (paper) | softmax | hard (one-hot bin: the hard-partition ablation)
    resolution_weights: str = "head"  # head: omega_t = softmax(h(s, v) / tau) | constant: learned logits
    resolution_hidden_dims: tuple[int, ...] = (32,)
    hidden_dims: tuple[int, ...] = (64,)
    init: str = "beta"  # beta: alpha ~= beta at start | seed: alpha ~= (1, 0, ..., 0)
    beta: tuple[float, ...] = DEFAULT_BETA
    init_output_weight_scale: float = 1e-2  # last layer ~ U(+-scale / sqrt(fan_in)): alpha starts ~ constant

    def __post_init__(self) -> None:
        if self.retrieval not in RETRIEVALS:
            raise ConfigError(f"unknown memory retrieval {self.retrieval!r} (choose from {', '.join(RETRIEVALS)})")
        if self.resolution_weights not in ("head", "constant"):
            raise ConfigError(f"unknown resolution_weights {self.resolution_weights!r} (head or constant)")
        if self.init not in ("beta", "seed", "zero"):
            raise ConfigError(f"unknown memory init {self.init!r} (beta, seed or zero)")
        if self.temperature < 5e-3:  # keeps exp(-0.25 / tau) (a bin edge) inside float32; hard is the limit
            raise ConfigError(f"memory temperature must be >= 5e-3 (use retrieval='hard'), got {self.temperature}")
        if not self.resolutions or min(self.resolutions) < 1:
            raise ConfigError(f"memory resolutions must be positive bin counts, got {self.resolutions}")


@dataclass
class GaitSpanActorConfig:
    """The composed actor's architecture and bounds; saved with a grown policy (`to_dict` / `from_dict`)."""
    variant: str = "gaitspan"
    scales: tuple[float, ...] = DEFAULT_SCALES  # rho_k; rho_0 = 1 is the seed's own rhythm
    memory: MemoryConfig = field(default_factory=lambda: MemoryConfig(init="zero", init_output_weight_scale=0.0))
    """Coefficient memory; the variant fixes resolutions / retrieval. 'zero' init: the additive form starts as
    the seed exactly."""
    composition: str = "additive"
    """additive: a_seed^(0) + sum_k alpha_k a^(k), alpha starts at 0 | normalised: the convex blend."""
    residual_hidden_dims: tuple[int, ...] = (512, 256, 128)
    layer_norm: bool = True
    log_std_min: float = -5.0
    log_std_max: float = 0.0
    residual_log_std_init: float | None = None  # None: mid-range, as GaussianActor
    residual_range: float | None = None
    """|a_res| bound while walking, raw action units (None: half the action box)."""
    residual_range_run: float | None = None
    """|a_res| bound at running speed, reached as g_dyn -> 1 (None: residual_range at every speed)."""
    gate_center: float = GateConfig.center
    """g_dyn = sigmoid((|v_cmd| - center) / width): `config.rewards.GateConfig`, the gate of H-SLIP and the SA terms."""
    gate_width: float = GateConfig.width
    seed_action_input_scale: float = 0.25  # a_seed^(0) enters the residual as joint-target radians
    default_command_bound: float = 1.0  # |vx|, |vy| box for R_seed where the seed's metadata gives none
    wave_phase_start: int | None = None  # column of the wave_phase block; None: right after the seed layout

    def __post_init__(self) -> None:
        if self.variant not in VARIANTS:
            raise ConfigError(f"unknown GaitSpan variant {self.variant!r} (choose from {', '.join(VARIANTS)})")
        if not self.scales or self.scales[0] != 1.0:
            raise ConfigError(f"scales must start with 1.0 (the seed's own rhythm), got {self.scales}")
        if self.composition not in COMPOSITIONS:
            raise ConfigError(f"unknown composition {self.composition!r} (choose from {', '.join(COMPOSITIONS)})")

    @property
    def gate(self) -> GateConfig:
        """The g_dyn gate of the residual bound and the coefficient anchor (stored flat, as policy files hold it)."""
        return GateConfig(self.gate_center, self.gate_width)

    @property
    def wave_scales(self) -> tuple[float, ...]:
        """The scales the actor queries its seed at, and what the env encodes for a plain seed (none for vanilla)."""
        return () if self.variant == "vanilla" else tuple(self.scales)

    def observed_wave_scales(self, seed_scales: tuple[float, ...] = ()) -> tuple[float, ...]:
        """The scales the env must encode for a seed that observes its own block at ``seed_scales`` (sigma; empty
        for a plain seed): the composite [rho_j * sigma_k] (`composite_scales`). A vanilla actor queries a
        grown seed once, at rho = 1, so it needs the seed's own block."""
        if not seed_scales:
            return self.wave_scales
        return composite_scales(self.wave_scales or (1.0,), seed_scales)

    def memory_config(self) -> MemoryConfig | None:
        """The coefficient memory's config with the variant's resolutions and retrieval; None for variants without
        one."""
        if self.variant in ("vanilla", "hardcoded_phase_scaling"):
            return None
        return replace(self.memory, **_VARIANT_MEMORY.get(self.variant, {}))

    def to_dict(self) -> dict[str, Any]:
        """The config as plain data (`from_dict` reads it back)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> GaitSpanActorConfig:
        """The config `to_dict` wrote (lists back to tuples); a missing field takes its default here."""
        data = dict(data)
        memory = dict(data.pop("memory", {}))
        memory = MemoryConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in memory.items()})
        data = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
        return cls(**data, memory=memory)
