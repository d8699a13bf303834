"""Atomic checkpoints and RNG state capture."""

from __future__ import annotations

import os
import random
import tempfile
from pathlib import Path

import numpy as np
import torch

from gaitspan.errors import GaitSpanError


def save_checkpoint(path: str | os.PathLike, state: dict) -> Path:
    """Write `state` with torch.save to a temporary file in the same folder, then os.replace it onto `path`.

    A crash or an exception mid-write leaves any previous checkpoint at `path` untouched and no partial
    file behind (the temporary file is removed).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        torch.save(state, tmp_name)
        os.replace(tmp_name, path)  # atomic on POSIX when on the same filesystem
    except BaseException:
        Path(tmp_name).unlink(missing_ok=True)
        raise
    return path


class CorruptCheckpointError(GaitSpanError, ValueError):
    """A checkpoint file that cannot be read back (truncated, overwritten, not a checkpoint)."""


def load_checkpoint(path: str | os.PathLike, map_location: torch.device | str = "cpu") -> dict:
    # weights_only=False: the checkpoint holds configs (dicts) and numpy/python RNG states.
    try:
        state = torch.load(path, map_location=map_location, weights_only=False)
    except Exception as err:
        raise CorruptCheckpointError(
            f"cannot read checkpoint {path} ({type(err).__name__}); start without --resume or use another run folder"
        ) from None
    if not isinstance(state, dict):
        raise CorruptCheckpointError(f"{path} is not a GaitSpan checkpoint")
    return state


def seed_everything(seed: int) -> None:
    """Fix python, numpy and torch (CPU and all CUDA devices) RNGs."""
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def rng_state() -> dict:
    state = {"python": random.getstate(), "numpy": np.random.get_state(), "torch": torch.get_rng_state()}
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["torch_cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict) -> None:
    random.setstate(state["python"])
    np.random.set_state(state["numpy"])
    torch.set_rng_state(state["torch"].cpu())
    if "torch_cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all([s.cpu() for s in state["torch_cuda"]])
