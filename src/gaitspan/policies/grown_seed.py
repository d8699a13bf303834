"""A grown GaitSpan policy frozen whole as the seed of a new growth stage (recursive growth).

`GrownSeed` gives a grown policy (`GaitSpanPolicy`: its own seed, waves, memory, residual, normaliser and action
bounds) the interface `GaitSpanActor` expects of a seed, `SeedPolicy`'s: ``forward(obs (N, obs_dim)) -> raw
action``, frozen (every parameter turned into a buffer, always in eval mode), ``metadata`` whose command_ranges is
R_seed, ``layout`` (the base seed layout) and ``wave_scales``: the scales sigma_k of the wave_phase block it reads
after that layout (sigma_0 = 1). The new stage queries it at rho_j on the composite block [rho_j * sigma_k]
(`config.actor.composite_scales`); at rho = 1 it sees exactly the observation it was trained on.

R_seed of a grown seed is the command box the grown policy was trained on (`policies.lineage`), not its own seed's
[-1, 1]: the grown policy runs there. A file that records no box is refused (one line naming the fix).

Read from a file by `policies.loading.load_grown_seed` (from a payload: `grown_seed_from_payload`): reading
a grown policy recurses through its seeds, so it lives above both this module and `policies.gaitspan_actor`.

Only the policy.pt is accepted, not its ONNX export: the .pt holds the exact weights and structure as plain data
(the grown seed at rho = 1 then acts bit for bit as the stage-1 policy), its lineage and its trained box, with no
new dependency; the ONNX graph is a deployment artefact made from that .pt (notes/DESIGN-NOTES.md, "Recursive
growth").
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import torch
from torch import nn

from gaitspan.envs.observations import ObsLayout
from gaitspan.errors import GaitSpanError, ObservationSizeError
from gaitspan.policies.gaitspan_actor import GaitSpanPolicy
from gaitspan.policies.lineage import trained_command_ranges
from gaitspan.policies.seed import JointMismatchError, _freeze

FIX_RANGES = "notes/probes/record_trained_command_ranges.py"  # writes command_ranges into an older policy.pt


class GrownSeedError(GaitSpanError, ValueError):
    """A grown policy that cannot be the seed of a new growth stage."""


class GrownSeed(nn.Module):
    """A grown policy as a frozen seed: forward(obs (..., obs_dim)) -> the policy's deterministic raw action.
    ``payload``: the dict ``policy`` was read from; ``lineage``: its ancestors, then itself."""

    def __init__(self, policy: GaitSpanPolicy, payload: Mapping[str, Any], source: str,
                 lineage: Sequence[Mapping[str, Any]]) -> None:
        super().__init__()
        if policy.command_ranges is None:
            raise GrownSeedError(no_trained_box(source, payload))
        _freeze(policy)
        self.policy = policy
        self.payload = payload  # plain data, embedded as it was read into the next stage's file ('seed_gaitspan')
        self.lineage = [dict(entry) for entry in lineage]  # its ancestors, then itself
        self.wave_scales = tuple(float(s) for s in policy.wave_scales)  # sigma_k of the block it observes
        ranges = {k: (float(v[0]), float(v[1])) for k, v in policy.command_ranges.items()}
        # Joints and gains are the walking seed's (the grown policy keeps them); R_seed is the trained box.
        self.metadata = replace(policy.metadata, source=source, obs_dim=policy.obs_dim, command_ranges=ranges)
        super().train(False)

    # ---------------------------------------------------------------------------------------------- interface
    @property
    def obs_dim(self) -> int:
        """Width of the observation it reads: the base layout, then its own wave_phase block."""
        return self.policy.obs_dim

    @property
    def action_dim(self) -> int:
        """Number of actions (joints)."""
        return self.policy.action_dim

    @property
    def has_layout(self) -> bool:
        """A grown policy always carries its base layout."""
        return True

    @property
    def layout(self) -> ObsLayout:
        """The base seed layout (the wave_phase block of `wave_scales` follows it)."""
        return self.policy.actor.layout

    @property
    def robot(self) -> str | None:
        """The robot the policy was grown on (None where its file does not say)."""
        return self.payload.get("robot")

    @property
    def sha256(self) -> str | None:
        """sha256 of the file it was read from, as its lineage entry records it."""
        return self.lineage[-1].get("sha256") if self.lineage else None

    def train(self, mode: bool = True) -> GrownSeed:
        """Stays in eval mode whatever ``mode`` is (the seed is frozen); returns self."""
        return super().train(False)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """The grown policy's deterministic raw action (..., action_dim) for raw observations (..., obs_dim)."""
        if obs.shape[-1] != self.obs_dim:
            raise ObservationSizeError(
                f"grown seed {self.metadata.source} expects observations of size {self.obs_dim}, got {obs.shape[-1]}"
            )
        if obs.dim() == 2:
            return self.policy(obs)
        return self.policy(obs.reshape(-1, self.obs_dim)).reshape(*obs.shape[:-1], self.action_dim)

    def check_robot(self, joint_names: Sequence[str], robot_name: str = "robot") -> None:
        """JointMismatchError unless the policy was grown on ``robot_name`` and keeps its joint order."""
        if self.robot is not None and self.robot != robot_name:
            raise JointMismatchError(f"grown seed {self.metadata.source} was grown on robot {self.robot}, not "
                                     f"{robot_name} (pass --robot {self.robot})")
        self.policy.check_robot(joint_names, robot_name)


def no_trained_box(where: str, payload: Mapping[str, Any]) -> str:
    """The refusal of a grown seed whose file does not record the box it was trained on (its R_seed)."""
    _, why = trained_command_ranges(payload)
    return (f"grown seed {where} does not say which command box it was trained on ({why}): record it with "
            f"`python {FIX_RANGES} {where} --config RUN/config.json`")


def is_grown_policy_file(path: str | Path) -> bool:
    """Whether ``path`` is a grown GaitSpan policy .pt (kind 'gaitspan'); other files: False (their own loaders
    then say what is wrong with them)."""
    from gaitspan.safe_io import load_plain

    if Path(path).suffix not in (".pt", ".pth"):
        return False
    try:
        payload = load_plain(path, what="seed policy")
    except GaitSpanError:
        return False
    return isinstance(payload, dict) and payload.get("kind") == "gaitspan"
