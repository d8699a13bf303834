"""Output folders of the commands: checked writable before any work, and a training run's folder claimed.

A training command (grow, train-seed, compare) claims its ``--out`` for the whole run:

* a folder that already holds a run is refused unless ``--resume`` (continue it) or ``--overwrite`` (delete it
  and start over) is given, so two runs never mix their checkpoints, logs and snapshots;
* ``--resume`` on a folder without a checkpoint is refused (a mistyped folder would silently start afresh);
* a lock file (``.gaitspan.lock``, holding the PID) refuses a second process on the same folder; a lock
  left by a process that no longer runs is taken over.

Every refusal is a `RunFolderError` (one line, exit code 2) raised before the folder is touched. Bad input found
only after a command made its folder (a seed that does not load, a robot without a seed) takes the folder back
with it (`discarded_when_refused`), so a refused command leaves nothing behind.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path

from gaitspan.errors import GaitSpanError

LOCK_NAME = ".gaitspan.lock"
# Files that say "a run lives here" (TensorBoard event files too, matched by prefix).
RUN_MARKERS = ("last.pt", "replay.pt", "policy.pt", "seed.pt", "config.json", "compare.json")
EVENTS_PREFIX = "events.out.tfevents"


class RunFolderError(GaitSpanError, ValueError):
    """An output folder a command may not use as asked."""


class FolderLockedError(RunFolderError):
    """Another live process holds the folder's lock."""


def ensure_writable(folder: Path) -> Path:
    """Create ``folder`` (and its parents) and prove a file can be written there; RunFolderError otherwise."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".write-test-"):
            pass
    except OSError as err:
        raise RunFolderError(f"cannot write to {folder}: {err.strerror or err}; pass another --out") from None
    return folder


def new_folders(folder: Path) -> list[Path]:
    """``folder`` and those of its parents that do not exist yet, deepest first: what creating it would make."""
    made, path = [], Path(folder).absolute()
    while not path.exists() and path != path.parent:
        made.append(path)
        path = path.parent
    return made


@contextlib.contextmanager
def discarded_when_refused(folder: Path, spare: Sequence[str] = ()) -> Iterator[None]:
    """``with discarded_when_refused(out):`` when the body raises a GaitSpanError (bad input found after ``out``
    was made), remove the folders this command created for ``out``, each only while it holds nothing but names
    matching ``spare`` (globs: what the command wrote before any work, e.g. a report's extracted seed): a file
    written by a run, or anything that was there before, keeps its folder."""
    made = new_folders(folder)
    try:
        yield
    except GaitSpanError:
        for path in made:  # deepest first: a parent goes once its new child has gone
            if not path.is_dir() or any(
                    p.name != LOCK_NAME and not p.name.startswith(".write-test-") and not any(p.match(g) for g in spare)
                    for p in path.iterdir()):
                break
            shutil.rmtree(path)
        raise


def run_marker(folder: Path) -> str | None:
    """The first file in ``folder`` that belongs to a run (see RUN_MARKERS), or None."""
    folder = Path(folder)
    if not folder.is_dir():
        return None
    for name in RUN_MARKERS:
        if (folder / name).exists():
            return name
    return next((p.name for p in folder.glob(f"{EVENTS_PREFIX}*")), None)


def _pid_alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive
        return True
    return True


def _take_lock(folder: Path) -> Path:
    lock = folder / LOCK_NAME
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            try:
                pid = int(lock.read_text().strip() or 0)
            except (OSError, ValueError):
                pid = 0
            if _pid_alive(pid) and pid != os.getpid():
                raise FolderLockedError(f"another gaitspan process (pid {pid}) is using {folder} ({lock}); wait for "
                                     f"it, stop it, or pass another --out") from None
            lock.unlink(missing_ok=True)  # stale: its process is gone
            continue
        except OSError as err:
            raise RunFolderError(f"cannot write to {folder}: {err.strerror or err}; pass another --out") from None
        with os.fdopen(fd, "w") as f:
            f.write(f"{os.getpid()}\n")
        return lock
    raise RunFolderError(f"could not take the lock {lock}")


@contextlib.contextmanager
def folder_lock(folder: Path) -> Iterator[Path]:
    """``with folder_lock(out):`` only this process trains in ``out`` (RunFolderError if another does)."""
    lock = _take_lock(ensure_writable(folder))
    try:
        yield lock
    finally:
        lock.unlink(missing_ok=True)


@contextlib.contextmanager
def claimed_run_folder(folder: Path, *, resume: bool, overwrite: bool, checkpoints: Sequence[str] = ("last.pt",),
                       lock: bool = True) -> Iterator[Path]:
    """``with claimed_run_folder(out, resume=..., overwrite=...):`` the run. ``checkpoints``: glob patterns
    (relative to the folder) of which one must match for ``--resume``. ``lock=False`` leaves locking to the
    caller (compare locks each method's folder, so two processes can train different methods of one comparison)."""
    folder = Path(folder)
    if resume and overwrite:
        raise RunFolderError("--resume continues the run in --out and --overwrite deletes it: pass one of them")
    marker = run_marker(folder)
    if resume and not any(any(folder.glob(pattern)) for pattern in checkpoints):
        raise RunFolderError(f"--resume: {folder} holds no checkpoint ({', '.join(checkpoints)}); drop --resume "
                             f"to start a new run there, or pass the run's folder as --out")
    if not resume and marker is not None and not overwrite:
        raise RunFolderError(f"{folder} already holds a run ({marker}): pass --resume to continue it, --overwrite "
                             f"to replace it, or another --out")
    with folder_lock(folder) if lock else contextlib.nullcontext(ensure_writable(folder)) as held:
        if overwrite and marker is not None:
            for path in folder.iterdir():
                if path != held and path.name != LOCK_NAME:
                    shutil.rmtree(path) if path.is_dir() and not path.is_symlink() else path.unlink()
        yield folder


# ----------------------------------------------------------------------------------------- resumed options
# Options a resumed run may change: its budget, where it logs, how it shows progress and the threads or device it
# runs on. Anything else changes what the run learns, so `--resume` with another value is refused.
RUNTIME_OPTIONS = frozenset({
    "seconds", "steps", "resume", "overwrite", "checkpoint_minutes", "snapshot_minutes", "progress", "snapshot_probe",
    "summary", "out", "torch_threads", "threads", "backend", "device", "env.threads", "env.backend", "env.device",
})
# The value an option had, in effect, before it existed: a run folder written by older code lacks the option, and
# is compared as if it held this value (`changed_options`).
VALUES_BEFORE_OPTION = {"rewards.hslip_comp_share": 1.0, "rewards.hslip_stance_after_flight": False}


def _flat(config: dict, prefix: str = "") -> dict[str, object]:
    out: dict[str, object] = {}
    for key, value in config.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flat(value, name + "."))
        else:
            out[name] = value
    return out


def changed_options(saved: dict, now: dict) -> list[tuple[str, object, object]]:
    """(option, saved value, value now) for every option outside `RUNTIME_OPTIONS` that differs, in config.json's
    JSON form (``now`` is converted the same way). An option the saved run lacks is compared with
    `VALUES_BEFORE_OPTION`, else skipped (it did not exist, and what it does now cannot be told)."""
    import json

    saved_flat, now_flat = _flat(saved), _flat(json.loads(json.dumps(now, default=str)))
    changes = []
    for name, value in now_flat.items():
        if name in RUNTIME_OPTIONS:
            continue
        if name in saved_flat:
            before = saved_flat[name]
        elif name in VALUES_BEFORE_OPTION:
            before = VALUES_BEFORE_OPTION[name]
        else:
            continue
        if before != value:
            changes.append((name, before, value))
    return changes


def check_resumed_options(folder: Path, section: str, now: dict) -> None:
    """RunFolderError when ``--resume`` would continue the run in ``folder`` under other options than it started
    with (config.json's ``section``: "grow" or "train_seed"), e.g. after a preset's default changed: the message
    names each option and the run's own command. Nothing to compare (no config.json, another command's): no check."""
    import json

    path = Path(folder) / "config.json"
    try:
        saved = json.loads(path.read_text())
    except (OSError, ValueError):
        return
    if not isinstance(saved.get(section), dict):
        return
    changes = changed_options(saved[section], now)
    if changes:
        listed = "; ".join(f"{name.replace('_', '-')} was {before!r}, now {value!r}" for name, before, value in changes)
        restore = " ".join(_flag(name, before) for name, before, _ in changes)
        raise RunFolderError(f"--resume: {folder} was started with other options ({listed}): add {restore} to resume "
                             f"it as it started (its command: {saved.get('command', 'see config.json')}), or pass "
                             "--overwrite to start a new run")


# Config parts whose options are flat on the command line (`gaitspan grow --robot`, not --env.robot).
FLAT_PARTS = ("env.", "rewards.", "actor.")


def _flag(name: str, value: object) -> str:
    """The command-line words that set option ``name`` (a dotted config path) to ``value``."""
    for part in FLAT_PARTS:
        name = name.removeprefix(part)
    flag = "--" + name.replace("_", "-")
    if isinstance(value, bool):
        head, _, last = flag.rpartition(".")
        return flag if value else (f"{head}.no-{last}" if head else "--no-" + flag[2:])
    if isinstance(value, (list, tuple)):
        return " ".join([flag, *map(str, value)])
    return f"{flag} {value}"
