"""Policy snapshots written during training, for the learning-speed yardstick (benchmarks/learning_speed.py).

A snapshot is ``RUN_DIR/snapshots/step_{global_step:09d}.pt``: the deployable grown-policy dict that
``grow.save_policy`` writes (kind 'gaitspan', loadable by ``gaitspan.policies.loading.load_policy``) plus a
``"train"`` entry saying when it was taken:

    {"global_step": int, "env_steps": int, "wall_clock_s": float, "algo": str}

``wall_clock_s`` is the training time summed over resumes, so snapshots of a resumed run line up on one axis.
Every entry is plain data (tensors, numbers, strings, bytes): ``torch.load(weights_only=True)`` reads it.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import torch

from gaitspan.train.checkpoint import save_checkpoint

SNAPSHOT_DIR = "snapshots"
_PREFIX, _SUFFIX = "step_", ".pt"


def snapshot_path(run_dir: str | os.PathLike, global_step: int) -> Path:
    """``<run_dir>/snapshots/step_<global_step, 9 digits>.pt``."""
    return Path(run_dir) / SNAPSHOT_DIR / f"{_PREFIX}{int(global_step):09d}{_SUFFIX}"


def write_snapshot(
    run_dir: str | os.PathLike, payload: dict[str, Any], *, global_step: int, env_steps: int,
    wall_clock_s: float, algo: str,
) -> Path:
    """Write ``payload`` + its "train" entry atomically (a reader never sees a partial file); returns the path.

    ``payload`` itself is not modified. Writing the same step twice replaces the earlier snapshot.
    """
    train = {"global_step": int(global_step), "env_steps": int(env_steps), "wall_clock_s": float(wall_clock_s),
             "algo": str(algo)}
    return save_checkpoint(snapshot_path(run_dir, global_step), {**payload, "train": train})


def _step_of(path: Path) -> int | None:
    digits = path.name[len(_PREFIX):-len(_SUFFIX)]
    return int(digits) if digits.isdigit() else None


def list_snapshots(run_dir: str | os.PathLike) -> list[Path]:
    """The run's snapshot files, sorted by global step (temporary files of a write in progress excluded)."""
    folder = Path(run_dir) / SNAPSHOT_DIR
    if not folder.is_dir():
        return []
    found = [(step, p) for p in folder.glob(f"{_PREFIX}*{_SUFFIX}") if (step := _step_of(p)) is not None]
    return [p for _, p in sorted(found)]


def read_snapshot(path: str | os.PathLike) -> dict[str, Any]:
    """The whole snapshot dict (policy payload + "train")."""
    payload = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(payload, dict) or "train" not in payload:
        raise ValueError(f"{path} is not a training snapshot (no 'train' entry)")
    return payload


def read_snapshot_train(path: str | os.PathLike) -> dict[str, Any]:
    """The snapshot's "train" entry: global_step, env_steps, wall_clock_s, algo."""
    return dict(read_snapshot(path)["train"])
