"""Observation layout of the walking seeds: named terms concatenated in alphabetical order of their names.

This is the convention of the released Holosoma seeds (see shared/seeds/README.md); the project's own seeds
and grown policies use it too, so any of them can be the seed of another. The env builds observations with
it and GaitWave uses it to substitute phase features and commands.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from functools import cached_property
from typing import Any

import torch

from gaitspan.errors import ObservationSizeError

WAVE_PHASE_PER_SCALE = 4  # GaitWave phase features per scale: sin and cos of the (left, right) phases


@dataclass(frozen=True)
class ObsTerm:
    """One observation term: its name, width and the scale it is multiplied by."""
    name: str
    dim: int
    scale: float = 1.0


@dataclass(frozen=True)
class ObsLayout:
    """Observation = concatenation of `terms` in this order, each multiplied by its scale."""

    terms: tuple[ObsTerm, ...]

    def __post_init__(self) -> None:
        names = [t.name for t in self.terms]
        if len(set(names)) != len(names):
            raise ValueError(f"duplicate observation terms in {names}")

    @classmethod
    def for_seed(cls, num_dof: int, ang_vel_scale: float, dof_vel_scale: float) -> ObsLayout:
        """The released seeds' convention: history 1, terms in alphabetical order of their names."""
        terms = [
            ObsTerm("actions", num_dof),
            ObsTerm("base_ang_vel", 3, ang_vel_scale),
            ObsTerm("command_ang_vel", 1),
            ObsTerm("command_lin_vel", 2),
            ObsTerm("cos_phase", 2),
            ObsTerm("dof_pos", num_dof),
            ObsTerm("dof_vel", num_dof, dof_vel_scale),
            ObsTerm("projected_gravity", 3),
            ObsTerm("sin_phase", 2),
        ]
        return cls(tuple(sorted(terms, key=lambda t: t.name)))

    @property
    def dim(self) -> int:
        """Width of the whole observation (the terms' widths summed)."""
        return sum(t.dim for t in self.terms)

    @cached_property
    def slices(self) -> dict[str, slice]:
        """{term name: its columns}, in layout order."""
        out, start = {}, 0
        for term in self.terms:
            out[term.name] = slice(start, start + term.dim)
            start += term.dim
        return out

    def slice(self, name: str) -> slice:
        """The columns of term ``name``; KeyError naming the terms there are."""
        if name not in self.slices:
            raise KeyError(f"observation has no term '{name}' (terms: {', '.join(self.slices)})")
        return self.slices[name]

    def scale(self, name: str) -> float:
        """The scale term ``name`` is multiplied by."""
        return next(t.scale for t in self.terms if t.name == name)

    def build(
        self,
        actions: torch.Tensor,
        base_ang_vel: torch.Tensor,
        command: torch.Tensor,
        phase: torch.Tensor,
        dof_pos_rel: torch.Tensor,
        dof_vel: torch.Tensor,
        projected_gravity: torch.Tensor,
        **extra_terms: torch.Tensor,
    ) -> torch.Tensor:
        """(N, dim) observation. `command` is (N, 3) = (vx, vy, yaw rate); `phase` is (N, 2) radians (left, right)."""
        values = {
            "actions": actions,
            "base_ang_vel": base_ang_vel,
            "command_ang_vel": command[..., 2:3],
            "command_lin_vel": command[..., 0:2],
            "cos_phase": torch.cos(phase),
            "dof_pos": dof_pos_rel,
            "dof_vel": dof_vel,
            "projected_gravity": projected_gravity,
            "sin_phase": torch.sin(phase),
            **extra_terms,
        }
        pieces = []
        for term in self.terms:
            if term.name not in values:
                raise KeyError(f"no value given for observation term '{term.name}'")
            value = values[term.name]
            if value.shape[-1] != term.dim:
                raise ObservationSizeError(
                    f"observation term '{term.name}' has width {value.shape[-1]}, expected {term.dim}"
                )
            pieces.append(value if term.scale == 1.0 else value * term.scale)
        return torch.cat(pieces, dim=-1)

    def _replace(self, obs: torch.Tensor, updates: Sequence[tuple[str, torch.Tensor]]) -> torch.Tensor:
        """A new observation (leading dims broadcast, e.g. obs (N, D) with phases (K, N, 2)) with terms replaced."""
        if obs.shape[-1] != self.dim:
            raise ObservationSizeError(f"observation has width {obs.shape[-1]}, layout expects {self.dim}")
        batch = torch.broadcast_shapes(obs.shape[:-1], *(v.shape[:-1] for _, v in updates))
        out = obs.expand(*batch, self.dim).clone(memory_format=torch.contiguous_format)
        for name, value in updates:
            out[..., self.slice(name)] = value * self.scale(name)
        return out

    def with_phase(self, obs: torch.Tensor, phase: torch.Tensor) -> torch.Tensor:
        """Replace sin_phase / cos_phase by those of `phase` (..., 2) radians."""
        return self._replace(obs, [("sin_phase", torch.sin(phase)), ("cos_phase", torch.cos(phase))])

    def with_command(self, obs: torch.Tensor, command: torch.Tensor) -> torch.Tensor:
        """Replace the command terms by `command` (..., 3) = (vx, vy, yaw rate)."""
        return self._replace(obs, [("command_lin_vel", command[..., 0:2]), ("command_ang_vel", command[..., 2:3])])

    def to_dict(self) -> dict[str, Any]:
        """Plain data (a list of {name, dim, scale}) that `from_dict` reads back."""
        return {"terms": [asdict(t) for t in self.terms]}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ObsLayout:
        """The layout `to_dict` wrote (a missing scale is 1)."""
        return cls(tuple(ObsTerm(str(t["name"]), int(t["dim"]), float(t.get("scale", 1.0))) for t in data["terms"]))


# --------------------------------------------------------------------------------------------------- metadata

    def mirror(self, obs: torch.Tensor, perm: torch.Tensor, sign: torch.Tensor) -> torch.Tensor:
        """Left/right mirror image: joint terms permuted and sign-flipped, lateral axes negated, phases swapped."""
        out = obs.clone()
        for name in ("actions", "dof_pos", "dof_vel"):
            sl = self.slice(name)
            out[..., sl] = obs[..., sl][..., perm] * sign
        flips = {"base_ang_vel": (-1.0, 1.0, -1.0), "command_ang_vel": (-1.0,), "command_lin_vel": (1.0, -1.0),
                 "projected_gravity": (1.0, -1.0, 1.0)}
        for name, flip in flips.items():
            sl = self.slice(name)
            out[..., sl] = obs[..., sl] * obs.new_tensor(flip)
        for name in ("sin_phase", "cos_phase"):
            sl = self.slice(name)
            out[..., sl] = obs[..., sl].flip(-1)
        return out


@dataclass(frozen=True)
class ObsBlocks:
    """Named column blocks of the env's observations, so code slices them by name, not by widths and offsets.

        observation            = [actor | wave_cache]       actor = [seed | wave_phase]
        privileged observation = [actor | privileged]

    seed: the seed's `ObsLayout` terms. wave_phase: GaitWave's phase features (`gait.wave_phase_features`,
    4 per scale; empty without wave scales). wave_cache: the frozen seed's action waves, appended in training
    by `envs.growth_env.GrowthEnv` (empty on the bare env). privileged: the critic-only state.
    """

    actor: slice
    seed: slice
    wave_phase: slice
    wave_cache: slice
    privileged: slice

    @classmethod
    def stacked(cls, seed_dim: int, num_wave_scales: int = 0, privileged_dim: int = 0) -> ObsBlocks:
        """The env's blocks: seed, then wave_phase, then (privileged observation) the privileged block."""
        actor_dim = seed_dim + WAVE_PHASE_PER_SCALE * num_wave_scales
        return cls(actor=slice(0, actor_dim), seed=slice(0, seed_dim), wave_phase=slice(seed_dim, actor_dim),
                   wave_cache=slice(actor_dim, actor_dim), privileged=slice(actor_dim, actor_dim + privileged_dim))

    def with_wave_cache(self, width: int) -> ObsBlocks:
        """These blocks with a wave_cache of ``width`` columns right after the actor observation."""
        return replace(self, wave_cache=slice(self.actor.stop, self.actor.stop + width))

    @property
    def num_obs(self) -> int:
        """Width of the observation (actor and wave cache)."""
        return max(self.actor.stop, self.wave_cache.stop)

    @property
    def num_privileged_obs(self) -> int:
        """Width of the privileged observation (actor and privileged)."""
        return max(self.actor.stop, self.privileged.stop)
