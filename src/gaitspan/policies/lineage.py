"""What a grown policy file says about where it came from: the command box it was trained on and its lineage.

    payload["command_ranges"]       the box the grown policy was trained on (lin_vel_x, lin_vel_y, ang_vel_yaw):
                                    its R_seed when it becomes the seed of a new growth stage
    payload["seed_command_ranges"]  its own seed's box (R_seed of this stage)
    payload["lineage"]              [{kind, source, sha256, robot, command_ranges}, ...] from the original walking
                                    seed up to this policy's seed: one entry per frozen ancestor

Plain data only (lists, dicts, strings, floats), so a payload still loads with weights_only=True.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

COMMAND_KEYS = ("lin_vel_x", "lin_vel_y", "ang_vel_yaw")


def file_sha256(path: str | Path) -> str:
    """Hex sha256 of the file's bytes (what a lineage entry names a file by)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def bytes_sha256(data: bytes) -> str:
    """Hex sha256 of ``data`` (an embedded seed file)."""
    return hashlib.sha256(data).hexdigest()


def plain_ranges(ranges: Mapping[str, Any] | None) -> dict[str, list[float]] | None:
    """The (vx, vy, yaw rate) box of ``ranges`` as {key: [low, high]} floats; None when it names none of them."""
    if not ranges:
        return None
    out = {k: [float(ranges[k][0]), float(ranges[k][1])] for k in COMMAND_KEYS if k in ranges}
    return out or None


def trained_command_ranges(payload: Mapping[str, Any]) -> tuple[dict[str, list[float]] | None, str]:
    """(the box a grown policy was trained on, where it was read): payload["command_ranges"], else (files written
    before it existed) payload["env"]["commands"]; (None, reason) when the file records neither."""
    ranges = plain_ranges(payload.get("command_ranges"))
    if ranges is not None:
        return ranges, "command_ranges"
    env = payload.get("env")
    commands = env.get("commands") if isinstance(env, Mapping) else None
    ranges = plain_ranges(commands) if isinstance(commands, Mapping) else None
    if ranges is not None:
        return ranges, "env.commands"
    return None, "the file records neither command_ranges nor env.commands"


def lineage_entry(kind: str, source: str, sha256: str | None, robot: str | None,
                  command_ranges: Mapping[str, Any] | None) -> dict[str, Any]:
    """One frozen ancestor: its kind ('seed' or 'gaitspan'), file name, sha256 of that file, robot and the box it
    was trained on."""
    return {"kind": kind, "source": str(source), "sha256": sha256, "robot": robot,
            "command_ranges": plain_ranges(command_ranges)}


def seed_lineage(seed, robot: str | None) -> list[dict[str, Any]]:
    """The lineage a policy grown from ``seed`` records: a grown seed's own (its ancestors, then itself), or one
    entry for a walking seed (robot: the one its metadata names, else ``robot``, the one it was grown on)."""
    if seed.lineage is not None:
        return [dict(entry) for entry in seed.lineage]
    meta = seed.metadata
    return [lineage_entry("seed", meta.source, seed.sha256, meta.extra.get("robot") or robot,
                          meta.command_ranges)]
