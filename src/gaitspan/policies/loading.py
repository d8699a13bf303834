"""Load any policy the project can run (released ONNX seeds, project seeds, grown checkpoints) for an env."""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import torch

from gaitspan.errors import GaitSpanError
from gaitspan.policies.seed import ObservationSizeError, SeedPolicy


class PolicyLoadError(GaitSpanError, ValueError):
    """A policy file that cannot be read or is not a policy."""


def parse_policy_args(args: tuple[str, ...] | list[str]) -> list[tuple[str, Path]]:
    """``PATH`` or ``NAME=PATH`` -> (name, path); the name defaults to the file stem."""
    out = []
    for arg in args:
        name, sep, path = arg.partition("=")
        if not sep:
            name, path = Path(arg).stem, arg
        p = Path(path)
        if not p.is_file():
            raise PolicyLoadError(f"policy file not found: {p}")
        out.append((name, p))
    names = [n for n, _ in out]
    if len(set(names)) != len(names):
        raise PolicyLoadError(f"policy names must be unique, got {names}: use NAME=PATH")
    return out


def _read_checkpoint(path: Path) -> dict:
    try:
        payload = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as err:  # corrupt or truncated file
        raise PolicyLoadError(f"{path}: not a readable checkpoint ({type(err).__name__}: {err})") from None
    if not isinstance(payload, dict):
        raise PolicyLoadError(f"{path}: not a GaitSpan checkpoint")
    return payload


def load_policy(path: str | Path, env) -> Callable[[torch.Tensor], torch.Tensor]:
    """A deterministic ``obs -> raw action`` callable for ``env``, checked against its robot and observation."""
    path = Path(path)
    if path.suffix == ".onnx":
        policy = SeedPolicy.from_onnx(path, layout=env.layout)
    elif path.suffix in (".pt", ".pth"):
        policy = _load_checkpoint(path)
    else:
        raise PolicyLoadError(f"{path}: unknown policy format (expected .onnx or a GaitSpan .pt checkpoint)")
    policy.check_robot(env.spec.joint_names, env.spec.name)
    env.set_wave_scales(tuple(getattr(policy, "wave_scales", ())))  # GaitSpan policies observe their phase block
    if policy.obs_dim != env.num_obs:
        raise ObservationSizeError(
            f"{path.name} expects observations of size {policy.obs_dim}, but robot {env.spec.name} "
            f"provides {env.num_obs} ({env.num_actions} joints, seed observation layout)"
        )
    policy.eval()
    return policy


def _load_checkpoint(path: Path):
    payload = _read_checkpoint(path)
    kind = payload.get("kind", "seed")
    if kind == "seed" or "actor_state_dict" in payload and kind != "gaitspan":
        return SeedPolicy.from_checkpoint(path)
    if kind == "gaitspan":
        from gaitspan.policies.gaitspan_actor import load_gaitspan_policy

        return load_gaitspan_policy(payload)
    raise PolicyLoadError(f"{path}: unknown checkpoint kind {kind!r}")
