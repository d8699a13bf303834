"""Load any policy the project can run (released ONNX seeds, project seeds, grown checkpoints) for an env.

A .pt policy is data, never code: it is read with weights_only=True (gaitspan.safe_io), and every way it
can be wrong (old pickled format, missing keys, wrong kind, other robot) is one PolicyLoadError-like line."""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import torch

from gaitspan.errors import GaitSpanError, input_file_problem
from gaitspan.policies.seed import JointMismatchError, ObservationSizeError, SeedPolicy
from gaitspan.safe_io import PolicyLoadError, UnreadableFileError, load_plain

__all__ = ["PolicyLoadError", "check_policy_files", "load_policy", "parse_policy_args"]

# Keys a grown policy must carry besides its seed (one of SEED_KEYS), and in its actor_config.
GAITSPAN_KEYS = ("actor_config", "actor_state_dict", "bounds")
ACTOR_CONFIG_KEYS = ("layout", "obs_dim", "action_dim", "cfg")
SEED_KEYS = ("seed_onnx", "seed_checkpoint", "seed_gaitspan")  # a walking seed's file, or a grown seed's payload


def parse_policy_args(args: tuple[str, ...] | list[str]) -> list[tuple[str, Path]]:
    """``PATH`` or ``NAME=PATH`` -> (name, path); the name defaults to the file stem."""
    out = []
    for arg in args:
        name, sep, path = arg.partition("=")
        if not sep:
            name, path = Path(arg).stem, arg
        p = Path(path)
        problem = input_file_problem(p)
        if problem is not None:
            raise PolicyLoadError(f"policy {problem}")
        out.append((name, p))
    names = [n for n, _ in out]
    if len(set(names)) != len(names):
        raise PolicyLoadError(f"policy names must be unique, got {names}: use NAME=PATH")
    return out


def check_policy_files(policies: list[tuple[str, Path]]) -> None:
    """Read each policy file once as data, with no env built: a corrupt, truncated or foreign file (or a .pt of
    the wrong kind) is refused in a second, before a results folder is made or a robot model compiled."""
    from gaitspan.policies.onnx_mlp import read_onnx_mlp

    for _, path in policies:
        path = Path(path)
        if path.suffix == ".onnx":
            read_onnx_mlp(path)
        elif path.suffix in (".pt", ".pth"):
            _read_checkpoint(path)
        else:
            raise PolicyLoadError(f"{path}: unknown policy format (expected .onnx or a GaitSpan .pt checkpoint)")


def _read_checkpoint(path: Path) -> dict:
    """The policy file's dict (plain data only), checked for the keys its kind needs."""
    try:
        payload = load_plain(path, what="policy")
    except UnreadableFileError as err:  # corrupt or truncated file (OldFormatError passes through)
        raise PolicyLoadError(str(err)) from None
    if not isinstance(payload, dict):
        raise PolicyLoadError(f"{path}: not a GaitSpan policy (a {type(payload).__name__}, not a dict)")
    if "agent" in payload and "global_step" in payload:
        raise PolicyLoadError(f"{path} is a training checkpoint, not a policy: use the policy.pt the run wrote "
                              "(or resume training from it with --resume)")
    if payload.get("kind") == "gaitspan":
        missing = [k for k in GAITSPAN_KEYS if k not in payload]
        if all(payload.get(key) is None for key in SEED_KEYS):
            missing.append(" or ".join(SEED_KEYS))
        config = payload.get("actor_config")
        if isinstance(config, dict):
            missing += [f"actor_config.{k}" for k in ACTOR_CONFIG_KEYS if k not in config]
        elif config is not None:
            missing.append("actor_config (a dict)")
        if missing:
            raise PolicyLoadError(f"{path}: GaitSpan policy file is missing {', '.join(missing)}")
    return payload


def load_policy(path: str | Path, env) -> Callable[[torch.Tensor], torch.Tensor]:
    """A deterministic ``obs -> raw action`` callable for ``env``, checked against its robot and observation."""
    path = Path(path)
    if path.suffix == ".onnx":
        policy = SeedPolicy.from_onnx(path, layout=env.layout)
    elif path.suffix in (".pt", ".pth"):
        policy, robot = _load_checkpoint(path)
        if robot is not None and robot != env.spec.name:
            raise PolicyLoadError(f"{path}: a policy for robot {robot}, not {env.spec.name} (pass --robot {robot})")
    else:
        raise PolicyLoadError(f"{path}: unknown policy format (expected .onnx or a GaitSpan .pt checkpoint)")
    try:
        policy.check_robot(env.spec.joint_names, env.spec.name)
    except JointMismatchError as err:
        raise JointMismatchError(f"{path}: {err}") from None
    env.set_wave_scales(tuple(policy.wave_scales))  # GaitSpan policies observe their phase block, the others none
    if policy.obs_dim != env.num_obs:
        raise ObservationSizeError(
            f"{path.name} expects observations of size {policy.obs_dim}, but robot {env.spec.name} "
            f"provides {env.num_obs} ({env.num_actions} joints, seed observation layout)"
        )
    policy.eval()
    return policy


def _load_checkpoint(path: Path) -> tuple[torch.nn.Module, str | None]:
    """The policy and the robot its file names (None if it names none)."""
    payload = _read_checkpoint(path)
    kind = payload.get("kind")
    if kind in ("seed", None):  # files from before 'kind' are seeds
        metadata = payload.get("metadata")
        return SeedPolicy.from_checkpoint(path), metadata.get("robot") if isinstance(metadata, dict) else None
    if kind == "gaitspan":
        from gaitspan.policies.gaitspan_actor import load_gaitspan_policy

        try:
            policy = load_gaitspan_policy(payload)
        except GaitSpanError as err:
            raise type(err)(f"{path}: {err}") from None
        return policy, payload.get("robot")
    if kind in ("baseline", "multi_experts"):  # gaitspan compare's baselines (policies.baselines)
        from gaitspan.policies.baselines import load_baseline_policy

        try:
            policy = load_baseline_policy(payload)
        except GaitSpanError as err:
            raise type(err)(f"{path}: {err}") from None
        return policy, payload.get("robot")
    raise PolicyLoadError(f"{path}: unknown policy kind {kind!r} (expected 'seed', 'gaitspan', 'baseline' or "
                          "'multi_experts')")
