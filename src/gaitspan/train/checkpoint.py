"""Atomic checkpoints and RNG state capture, as plain data (tensors, numbers, strings, lists, dicts) that
`torch.load(..., weights_only=True)` reads back: a checkpoint never holds a pickled object (see gaitspan.safe_io).
`RunCheckpoints` is the save/resume both runners share."""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import random
import re
from pathlib import Path

import numpy as np
import torch

from gaitspan.envs.vec_env import REWARD_STATE_KEY, CheckpointedEnv
from gaitspan.errors import GaitSpanError
from gaitspan.safe_io import UnreadableFileError, load_plain
from gaitspan.safe_io import save_plain as save_checkpoint  # the atomic plain-data writer, under its training name

log = logging.getLogger(__name__)

CHECKPOINT_NAME = "last.pt"
NAN_CHECKPOINT_NAME = "nan_guard.pt"


class CorruptCheckpointError(GaitSpanError, ValueError):
    """A checkpoint file that cannot be read back (truncated, overwritten, not a checkpoint)."""


RESTART_HINT = "pass --overwrite to start the run again there, or another --out"


def load_checkpoint(path: str | os.PathLike, map_location: torch.device | str = "cpu", hint: str = RESTART_HINT) -> dict:
    """A checkpoint dict, loaded as plain data only (weights_only=True); OldFormatError for a pickled one. An
    unreadable file is a CorruptCheckpointError that ends with ``hint`` (what to do; "" for none)."""
    try:
        state = load_plain(path, map_location, what="checkpoint")  # OldFormatError passes through
    except UnreadableFileError as err:
        raise CorruptCheckpointError(f"{err}; {hint}" if hint else str(err)) from None
    if not isinstance(state, dict):
        raise CorruptCheckpointError(f"{path} is not a GaitSpan checkpoint")
    return state


def mismatch_words(err: BaseException) -> str:
    """A state dict that does not load, in a few words of our own: which tensors differ in size, which keys are
    missing or unexpected (torch's message runs to many lines of shapes)."""
    message = str(err)
    sizes = re.findall(r"size mismatch for ([\w.]+)", message)
    missing = re.search(r"Missing key\(s\) in state_dict: ([^\n]*)", message)
    unexpected = re.search(r"Unexpected key\(s\) in state_dict: ([^\n]*)", message)

    def keys(found) -> list[str]:
        return re.findall(r'"([^"]+)"', found.group(1)) if found else []

    parts = []
    if sizes:
        parts.append(f"{len(sizes)} tensor{'s' if len(sizes) > 1 else ''} of another size, e.g. {sizes[0]}: networks "
                     "of another size than this run's")
    for label, names in (("missing", keys(missing)), ("unexpected", keys(unexpected))):
        if names:
            parts.append(f"{len(names)} {label} key{'s' if len(names) > 1 else ''}, e.g. {names[0]}")
    if parts:
        return "; ".join(parts)
    first = message.strip().splitlines()[0] if message.strip() else ""
    return first if first and len(first) <= 160 else type(err).__name__


def seed_everything(seed: int) -> None:
    """Fix python, numpy and torch (CPU and all CUDA devices) RNGs."""
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def numpy_rng_to_plain(state: tuple) -> dict:
    """numpy's legacy RNG state tuple (its key is an ndarray, which weights_only refuses) as plain data."""
    name, key, pos, has_gauss, cached_gaussian = state
    return {"bit_generator": str(name), "key": torch.from_numpy(np.asarray(key, dtype=np.int64)), "pos": int(pos),
            "has_gauss": int(has_gauss), "cached_gaussian": float(cached_gaussian)}


def rng_state() -> dict:
    """Python, numpy and torch RNG states as plain data."""
    version, internal, gauss_next = random.getstate()
    state = {
        "python": {"version": version, "state": list(internal), "gauss_next": gauss_next},
        "numpy": numpy_rng_to_plain(np.random.get_state()),
        "torch": torch.get_rng_state(),
    }
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["torch_cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict) -> None:
    """Restore the python, numpy and torch (and CUDA, where saved and present) RNGs from `rng_state()`."""
    py = state["python"]
    random.setstate((py["version"], tuple(py["state"]), py["gauss_next"]))
    npy = state["numpy"]
    np.random.set_state((npy["bit_generator"], np.asarray(npy["key"].cpu().numpy(), dtype=np.uint32), npy["pos"],
                         npy["has_gauss"], npy["cached_gaussian"]))
    torch.set_rng_state(state["torch"].cpu())
    if "torch_cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all([s.cpu() for s in state["torch_cuda"]])


def plain_config(cfg) -> dict:
    """A config dataclass as JSON-like plain data (tuples become lists; other objects, e.g. paths, strings)."""
    return json.loads(json.dumps(dataclasses.asdict(cfg), default=str))


LEGACY_HOOK_KEY = "hook"  # where checkpoints written before issue #23 kept the reward state (a runner hook's)


def checkpoint_env_state(state: dict) -> dict | None:
    """The env state_dict a checkpoint resumes (None if it saved none).

    Before issue #23 a runner hook owned the per-step reward state (a growth run's SA prototypes and last actions,
    AMP's discriminator) and the checkpoint kept it under "hook" beside "env"; that state is the env wrapper's now,
    under `REWARD_STATE_KEY`, so an old checkpoint's non-empty "hook" entry is handed over there (the no-op hook
    of every other run saved {}). The run then resumes as the same run."""
    env_state = state.get("env")
    legacy = state.get(LEGACY_HOOK_KEY)
    if legacy:
        env_state = {**(env_state or {}), REWARD_STATE_KEY: legacy}
    return env_state


class RunCheckpoints:
    """Save and resume, shared by both runners.

    `<log_dir>/last.pt` holds ``algo``, the agent, the global step, the training wall-clock (the curriculum's
    clock), RNG states, the env's state_dict (a reward wrapper's reward state included, `checkpoint_env_state`)
    and both configs, plus what a runner adds in `_extra_checkpoint_state(path)` and reads back in
    `_load_extra_checkpoint_state(state)`. A checkpoint without ``algo`` is FastSAC's (written before the key
    existed). Expects ``agent``, ``env``, ``agent_cfg``, ``run_cfg``, ``log_dir``, ``device``, ``global_step``,
    ``wall_seconds``, ``run_seconds()`` and the class attributes ``algo`` and ``log_prefix``.
    """

    algo = "fastsac"
    log_prefix = "[runner]"
    resumed_from: Path | None = None

    @property
    def checkpoint_path(self) -> Path:
        """``<log_dir>/last.pt``, the run's resumable checkpoint."""
        return Path(self.log_dir) / CHECKPOINT_NAME

    def checkpoint_state(self) -> dict:
        """The checkpoint's common part as plain data (see the class docstring); the env's only if it has state_dict."""
        state = {
            "format": 1, "algo": self.algo, "agent": self.agent.state_dict(), "global_step": self.global_step,
            "wall_seconds": self.run_seconds(), "rng": rng_state(),
            "agent_cfg": plain_config(self.agent_cfg), "run_cfg": plain_config(self.run_cfg),
        }
        if isinstance(self.env, CheckpointedEnv):  # optional: a toy env may keep none
            state["env"] = self.env.state_dict()
        return state

    def _extra_checkpoint_state(self, path: Path) -> dict:
        """What this runner adds to the checkpoint at ``path`` (it may write files of its own first)."""
        return {}

    def _load_extra_checkpoint_state(self, state: dict) -> None:
        """Read back what `_extra_checkpoint_state` added."""

    def save(self, path: Path | None = None) -> Path:
        """Write the checkpoint atomically to ``path`` (default last.pt; the NaN guard writes its own file)."""
        path = Path(path) if path is not None else self.checkpoint_path
        state = self.checkpoint_state()
        state.update(self._extra_checkpoint_state(path))
        save_checkpoint(path, state)
        return path

    def _resume(self) -> None:
        path = self.checkpoint_path
        if not path.exists():
            log.info(f"{self.log_prefix} resume: no checkpoint at {path}, starting a fresh run")
            return
        state = load_checkpoint(path, map_location=self.device)
        algo = state.get("algo", "fastsac")
        if algo != self.algo:
            raise CorruptCheckpointError(
                f"{path} is not a {type(self.agent).__name__} checkpoint (algo {algo!r}); resume it with the "
                "algorithm that wrote it or use another run folder")
        try:
            self.agent.load_state_dict(state["agent"])
            self.global_step = int(state["global_step"])
            self.wall_seconds = float(state.get("wall_seconds", 0.0))
            env_state = checkpoint_env_state(state)
            if env_state is not None and isinstance(self.env, CheckpointedEnv):
                self.env.load_state_dict(env_state)
            set_rng_state(state["rng"])
            self._load_extra_checkpoint_state(state)
        except KeyError as err:
            raise CorruptCheckpointError(f"checkpoint {path} is missing key {err}; {RESTART_HINT}") from None
        except (RuntimeError, ValueError, TypeError) as err:  # e.g. networks of another size than this run's
            raise CorruptCheckpointError(f"checkpoint {path} does not fit this run ({mismatch_words(err)}); "
                                         f"{RESTART_HINT}") from None
        self.resumed_from = path
        log.info(f"{self.log_prefix} resumed from {path} at global step {self.global_step}")
