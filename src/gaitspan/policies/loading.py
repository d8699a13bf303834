"""Load any policy the project can run (released ONNX seeds, project seeds, grown checkpoints) for an env.

A .pt policy is data, never code: it is read with weights_only=True (gaitspan.safe_io), and every way it
can be wrong (old pickled format, missing keys, wrong kind, other robot) is one PolicyLoadError-like line.

Reading a grown policy lives here, above the two modules it builds from: `policies.gaitspan_actor` (the actor, and
`gaitspan_payload`, the dict it is saved as) and `policies.grown_seed` (a grown policy frozen as a seed). A grown
policy's seed may itself be a grown policy, so the reader recurses through both (`load_gaitspan_policy` ->
`_seed_from_payload` -> `grown_seed_from_payload` -> `load_gaitspan_policy`), and neither of them imports the
other."""

from __future__ import annotations

import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any, Callable

import torch

from gaitspan.envs.observations import ObsLayout
from gaitspan.errors import GaitSpanError, input_file_problem
from gaitspan.policies.baselines import load_baseline_policy
from gaitspan.policies.gaitspan_actor import GaitSpanActor, GaitSpanActorConfig, GaitSpanPolicy
from gaitspan.policies.grown_seed import GrownSeed, GrownSeedError, no_trained_box
from gaitspan.policies.lineage import file_sha256, lineage_entry, seed_lineage, trained_command_ranges
from gaitspan.policies.seed import JointMismatchError, ObservationSizeError, SeedPolicy
from gaitspan.safe_io import PolicyLoadError, UnreadableFileError, load_plain

__all__ = ["PolicyLoadError", "check_policy_files", "grown_seed_from_payload", "load_gaitspan_actor",
           "load_gaitspan_policy", "load_grown_seed", "load_policy", "parse_policy_args"]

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
        try:
            policy = load_gaitspan_policy(payload)
        except GaitSpanError as err:
            raise type(err)(f"{path}: {err}") from None
        return policy, payload.get("robot")
    if kind in ("baseline", "multi_experts"):  # gaitspan compare's baselines (policies.baselines)
        try:
            policy = load_baseline_policy(payload)
        except GaitSpanError as err:
            raise type(err)(f"{path}: {err}") from None
        return policy, payload.get("robot")
    raise PolicyLoadError(f"{path}: unknown policy kind {kind!r} (expected 'seed', 'gaitspan', 'baseline' or "
                          "'multi_experts')")


# ------------------------------------------------------------------------------------------- grown policies
def _seed_from_payload(payload: Mapping[str, Any], layout: ObsLayout) -> SeedPolicy | GrownSeed:
    """Rebuild the seed through SeedPolicy's own loaders (via a temporary file, so validation is shared); a grown
    seed from its nested payload."""
    if payload.get("seed_gaitspan") is not None:
        try:
            return grown_seed_from_payload(payload["seed_gaitspan"], str(payload.get("seed_source", "seed.pt")),
                                           lineage=payload.get("lineage"))
        except GaitSpanError as err:
            raise PolicyLoadError(f"embedded grown seed: {err}") from None
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "seed"
        try:
            if payload.get("seed_onnx") is not None:
                source = str(payload.get("seed_source", "seed.onnx"))
                path = Path(tmp) / "seed.onnx"
                path.write_bytes(payload["seed_onnx"])
                seed = SeedPolicy.from_onnx(path, layout=layout)
                seed.metadata = replace(seed.metadata, source=source)
                return seed
            if payload.get("seed_checkpoint") is not None:
                path = Path(tmp) / "seed.pt"
                torch.save(payload["seed_checkpoint"], path)
                return SeedPolicy.from_checkpoint(path, layout=layout)
        except Exception as err:  # the message names the temporary file: say what it was instead
            raise PolicyLoadError(f"embedded seed: {str(err).replace(str(path), path.name)}") from None
    raise PolicyLoadError("GaitSpan checkpoint carries no seed ('seed_onnx', 'seed_checkpoint' or 'seed_gaitspan')")


def load_gaitspan_actor(payload: Mapping[str, Any]) -> GaitSpanActor:
    """The actor of a `gaitspan_payload` dict; PolicyLoadError (one line) if the dict does not describe one."""
    try:
        config = payload["actor_config"]
        layout = ObsLayout.from_dict(config["layout"])
        actor = GaitSpanActor(
            _seed_from_payload(payload, layout), layout, int(config["obs_dim"]), int(config["action_dim"]),
            GaitSpanActorConfig.from_dict(config["cfg"]),
        )
        # The frozen seed is rebuilt from its embedded file above; the state dict's copy of its buffers is
        # skipped, since their names depend on how the seed module stores them (ONNX graph or MLP).
        trained = {k: v for k, v in payload["actor_state_dict"].items() if not k.startswith("seed.")}
        missing, unexpected = actor.load_state_dict(trained, strict=False)
        missing = [k for k in missing if not k.startswith("seed.")]
        if missing or unexpected:
            raise PolicyLoadError(f"GaitSpan policy's actor_state_dict does not fit its actor_config: missing "
                                  f"{missing[:4]}, unexpected {unexpected[:4]}")
    except PolicyLoadError:
        raise
    except KeyError as err:
        raise PolicyLoadError(f"GaitSpan policy is missing key {err}") from None
    except (TypeError, ValueError, RuntimeError) as err:  # RuntimeError: a tensor of another shape
        what = " ".join(str(err).split()) or type(err).__name__  # one line
        raise PolicyLoadError(f"GaitSpan policy does not describe an actor ({what[:240]})") from None
    return actor


def load_gaitspan_policy(payload: Mapping[str, Any]) -> GaitSpanPolicy:
    """The deployable policy from a `gaitspan_payload` dict."""
    actor = load_gaitspan_actor(payload)
    norm = payload.get("obs_norm")
    mean = std = None
    eps, clip = 1e-2, 10.0
    try:
        if norm is not None:
            mean = torch.as_tensor(norm["mean"]).float()
            std = torch.as_tensor(norm["std"]).float() if "std" in norm else torch.as_tensor(norm["var"]).float().sqrt()
            eps, clip = float(norm.get("eps", eps)), float(norm.get("clip", clip))
        bounds = payload["bounds"]
        low, high = (bounds["low"], bounds["high"]) if isinstance(bounds, Mapping) else bounds
    except KeyError as err:
        raise PolicyLoadError(f"GaitSpan policy is missing key {err} (in obs_norm or bounds)") from None
    ranges, _ = trained_command_ranges(payload)
    lineage = payload.get("lineage")
    return GaitSpanPolicy(actor, mean, std, torch.as_tensor(low), torch.as_tensor(high), eps, clip,
                          command_ranges=ranges, lineage=list(lineage) if lineage is not None else None)


# ------------------------------------------------------------------------------------------- grown seeds
def grown_seed_from_payload(payload: Mapping[str, Any], source: str, sha256: str | None = None,
                            lineage: Sequence[Mapping[str, Any]] | None = None) -> GrownSeed:
    """The grown policy of a `gaitspan_payload` dict as a seed. ``lineage``: the chain ending at this seed (a
    stage's file records it); None derives it from the payload's own lineage plus an entry for this file."""
    if not isinstance(payload, Mapping) or payload.get("kind") != "gaitspan":
        raise GrownSeedError(f"{source}: not a grown GaitSpan policy")
    policy = load_gaitspan_policy(payload)
    if lineage is None:
        ancestors = payload.get("lineage")
        if ancestors is None:  # written before lineage existed: its embedded seed is the one ancestor
            ancestors = seed_lineage(policy.actor.seed, payload.get("robot"))
        own = lineage_entry("gaitspan", source, sha256, payload.get("robot"), policy.command_ranges)
        lineage = [*ancestors, own]
    return GrownSeed(policy, payload, source, lineage)


def load_grown_seed(path: str | Path) -> GrownSeed:
    """The grown policy file at ``path`` (a policy.pt `gaitspan grow` wrote) as a seed."""
    path = Path(path)
    payload = _read_checkpoint(path)  # plain data, weights_only=True; the keys a grown policy needs
    if trained_command_ranges(payload)[0] is None:
        raise GrownSeedError(no_trained_box(str(path), payload))
    try:
        return grown_seed_from_payload(payload, path.name, sha256=file_sha256(path))
    except GrownSeedError:
        raise
    except GaitSpanError as err:
        raise GrownSeedError(f"{path}: {err}") from None
