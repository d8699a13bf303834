"""Option checks: values no run can use are refused in one line before anything heavy is imported (`check_options`),
and a training command's seed is read as data before its run folder is made (`check_seed_first`)."""

from __future__ import annotations

import dataclasses
import math
import typing
from pathlib import Path
from typing import Annotated

import tyro
from tyro.conf import OmitArgPrefixes

from gaitspan.commands.evaluation import Report
from gaitspan.commands.grow import settled_backend
from gaitspan.config.grow import Grow
from gaitspan.errors import UsageError, input_file_problem

POSITIVE = {"envs", "num-envs", "steps", "seconds", "ramp-seconds", "contact-window", "checkpoint-minutes",
            "max-speed", "width", "height", "fps"}
NON_NEGATIVE = {"warmup", "threads", "torch-threads", "snapshot-minutes"}
NON_EMPTY = {"policy", "speeds"}
INPUT_FILES = {"policy", "seed-policy"}
INPUT_DIRS = {"log-dir"}
SPEED_LISTS = {"speeds", "terrain-speeds"}
MAX_COMMAND_SPEED = 6.0  # m/s: no humanoid here runs faster; beyond the trained range a speed is OOD, not refused
MAX_ENVS = 65536  # per batched env: larger is a typo, not a run
# Memory of one env in an eval rollout on the CPU backend: ~25 kB of physics state plus the recorded rollout,
# ~0.8 kB per control step (measured on G1-29: 8 and 128 envs x 2 speeds x 6 s peaked at 851 and 909 MB). A run needs about the physics part.
ENV_STATE_BYTES = 25_000
ROLLOUT_BYTES_PER_STEP = 800


def _available_memory() -> int | None:
    """MemAvailable of /proc/meminfo in bytes (None where there is none)."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def _check_memory(opts: dict[str, object]) -> None:
    """Refuse a size whose estimated memory exceeds what the machine has free (CPU backend)."""
    envs = opts.get("--envs", opts.get("--num-envs"))
    if not isinstance(envs, int) or opts.get("--backend", "cpu") != "cpu":
        return
    speeds = opts.get("--speeds")
    total = envs * (len(speeds) if isinstance(speeds, tuple) and "--policy" in opts else 1)
    per_env = ENV_STATE_BYTES
    seconds = opts.get("--seconds")
    if "--policy" in opts and isinstance(seconds, (int, float)):  # eval/report: the rollout is recorded
        per_env += int(seconds / 0.02) * ROLLOUT_BYTES_PER_STEP
    need, free = total * per_env, _available_memory()
    if free is not None and need > 0.8 * free:
        raise UsageError(f"--envs {envs}: about {need / 1e9:.1f} GB for {total} envs, but {free / 1e9:.1f} GB is "
                         f"free; pass fewer --envs")


def options(cmd, prefix: str = "") -> dict[str, object]:
    """{flag: value} of a parsed command, flags named as tyro names them (nested prefixes, renames)."""
    hints = typing.get_type_hints(type(cmd), include_extras=True)
    out: dict[str, object] = {}
    for f in dataclasses.fields(cmd):
        hint = hints[f.name]
        meta = typing.get_args(hint)[1:] if typing.get_origin(hint) is Annotated else ()
        renamed = [m.name for m in meta if isinstance(m, type(tyro.conf.arg())) and m.name]
        name = (renamed[-1] if renamed else f.name).replace("_", "-")
        value = getattr(cmd, f.name)
        if dataclasses.is_dataclass(value):
            out.update(options(value, prefix if OmitArgPrefixes in meta else f"{prefix}{name}."))
        else:
            out[f"--{prefix}{name}"] = value
    return out


def _policy_paths(value) -> list[Path]:
    """The files of ``PATH`` / ``NAME=PATH`` arguments (as ``gaitspan.policies.loading.parse_policy_args``)."""
    items = value if isinstance(value, (tuple, list)) else (value,)
    return [Path(str(v).partition("=")[2] if "=" in str(v) else str(v)) for v in items]


def check_options(cmd) -> None:
    """Raise UsageError for the first value no run can use: counts <= 0, non-positive durations, a rollout no
    longer than its warm-up, a missing input file (BackendUnavailableError: a backend not installed here)."""
    if isinstance(cmd, Grow):
        cmd, _ = settled_backend(cmd)  # the memory check is the CPU backend's
    opts = options(cmd.resolved() if isinstance(cmd, (Grow, Report)) else cmd)  # --preset / --quick values filled in
    for flag, value in opts.items():
        key = flag.rsplit(".", 1)[-1].removeprefix("--")
        if value is None or isinstance(value, bool):
            continue
        if key in POSITIVE and isinstance(value, (int, float)) and not value > 0:
            raise UsageError(f"{flag} must be positive, got {value:g}")
        if key in NON_NEGATIVE and isinstance(value, (int, float)) and value < 0:
            raise UsageError(f"{flag} must be 0 or more, got {value:g}")
        if key in NON_EMPTY and isinstance(value, tuple) and not value:
            raise UsageError(f"{flag} needs at least one value")
        if key in INPUT_FILES:
            for path in _policy_paths(value) if key == "policy" else [Path(value)]:
                if (problem := input_file_problem(path)) is not None:  # missing, a folder, unreadable
                    raise UsageError(f"{flag}: {problem}")
        if key in INPUT_DIRS and not Path(value).is_dir():
            raise UsageError(f"{flag}: {value} is a file, not a folder" if Path(value).exists()
                             else f"{flag}: folder not found: {value}")
        if key == "backend":
            from gaitspan.sim.backends import require_backend

            require_backend(value)  # --backend warp without MuJoCo Warp: one line, before any env is built
        if key in ("envs", "num-envs") and isinstance(value, int) and value > MAX_ENVS:
            raise UsageError(f"{flag} {value} is more than {MAX_ENVS} envs in one batch; pass fewer")
        if isinstance(value, float) and not math.isfinite(value):
            raise UsageError(f"{flag} must be a finite number, got {value}")
        if key in SPEED_LISTS and isinstance(value, tuple):
            for speed in value:
                if not (math.isfinite(speed) and 0.0 <= speed <= MAX_COMMAND_SPEED):
                    raise UsageError(f"{flag}: {speed:g} m/s is not a forward speed in [0, {MAX_COMMAND_SPEED:g}]")
        if key == "max-speed" and isinstance(value, (int, float)) and value > MAX_COMMAND_SPEED:
            raise UsageError(f"{flag} {value:g} m/s is beyond {MAX_COMMAND_SPEED:g} m/s, faster than any humanoid runs")
    seconds, warmup = opts.get("--seconds"), opts.get("--warmup")
    if isinstance(seconds, (int, float)) and isinstance(warmup, (int, float)) and seconds <= warmup:
        raise UsageError(f"--seconds {seconds:g} leaves nothing to measure after the {warmup:g} s warm-up: "
                         f"pass --seconds above {warmup:g}, or a shorter --warmup")
    if "--steps" in opts and "--seconds" in opts and opts["--steps"] is None and opts["--seconds"] is None:
        raise UsageError("no budget: give --seconds or --steps (or both)")
    _check_memory(opts)


def check_seed_first(cmd) -> None:
    """A training command's seed, read as data before its run folder or env is made: an unreadable
    --seed-policy, or a robot without a released seed, is refused in a second (compare checks its own)."""
    if not isinstance(cmd, Grow):
        return
    from gaitspan.policies.loading import check_policy_files

    if cmd.seed_policy is not None:
        check_policy_files([("seed", Path(cmd.seed_policy))])
    else:
        from gaitspan.train.grow import released_seed

        released_seed(cmd.env.robot)  # NoSeedError names --seed-policy and train-seed
