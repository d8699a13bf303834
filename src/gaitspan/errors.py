"""User-facing errors: the CLI prints these as one line (no traceback).

Also the words for a file that cannot be used (`input_file_problem`, `unreadable_reason`): one plain clause saying
what is wrong with the file itself (missing, a folder, empty, cut off, not a torch or ONNX file), so no error line
quotes a library's internal message. Light: no torch, no onnx (the CLI checks input files before importing them).
"""

from __future__ import annotations

import os
import zipfile
from pathlib import Path


class GaitSpanError(Exception):
    """Bad input a user can fix: unknown robot, wrong observation size, missing asset, corrupt checkpoint."""


class ConfigError(GaitSpanError, ValueError):
    """A config no run can use, raised by its ``__post_init__``: one line, exit code 2 (tyro reports one met while
    parsing as a usage error, the same way)."""


class UsageError(GaitSpanError, ValueError):
    """An option value no run can use (`gaitspan.commands.checks`; an --out holding results, without --overwrite)."""


class ObservationSizeError(GaitSpanError, ValueError):
    """The observation width does not match what the policy was trained on."""


# Files a folder given in place of a file may hold, most likely first (a run folder, a seed folder, a zoo entry).
LIKELY_FILES = ("policy.pt", "seed.pt", "seed.onnx", "policy.onnx", "last.pt")
_ZIP = b"PK\x03\x04"  # torch.save's archive (a zip)
_LEGACY_TORCH = b"\x80\x02\x8a\x0al\xfc\x9cF\xf9 j\xa8P\x19"  # torch's pre-1.6 format: the pickled magic number


def input_file_problem(path: str | os.PathLike) -> str | None:
    """Why ``path`` cannot be read as an input file ("X not found", "X is a folder, not a file: pass X/policy.pt"),
    or None when it is a readable file."""
    path = Path(path)
    if path.is_dir():
        inside = [name for name in LIKELY_FILES if (path / name).is_file()]
        if not inside:
            inside = sorted(p.name for p in path.iterdir() if p.suffix in (".pt", ".onnx") and p.is_file())[:3]
        hint = f": pass {path / inside[0]}" if len(inside) == 1 else (
            f": pass one of the files in it ({', '.join(inside)})" if inside else " (and holds no .pt or .onnx file)")
        return f"{path} is a folder, not a file{hint}"
    if not path.exists():
        return f"{path} not found"
    if not path.is_file():
        return f"{path} is not a regular file"
    if not os.access(path, os.R_OK):
        return f"{path} cannot be read (permission denied)"
    return None


def _head(path: Path, n: int = 512) -> bytes:
    with path.open("rb") as f:
        return f.read(n)


def _is_text(head: bytes) -> bool:
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError:
        return False
    return all(c.isprintable() or c in "\n\r\t" for c in text)


def _looks_onnx(head: bytes) -> bool:
    return head[:1] == b"\x08" and any(word in head for word in (b"onnx", b"pytorch", b"ai.onnx"))


def unreadable_reason(path: str | os.PathLike, expect: str = "torch") -> str:
    """What is wrong with a file that failed to load as ``expect`` ("torch": a .pt torch.save wrote; "onnx"), told
    from its bytes alone: empty, truncated, corrupt, or another format."""
    path = Path(path)
    problem = input_file_problem(path)
    if problem is not None:
        return problem.removeprefix(f"{path} ")
    size = path.stat().st_size
    if size == 0:
        return "the file is empty (0 bytes)"
    head = _head(path)
    if head.startswith(_ZIP):
        if not zipfile.is_zipfile(path):
            return (f"truncated: a torch archive of {size:,} bytes without its end (cut off while it was written or "
                    "copied?)")
        try:
            with zipfile.ZipFile(path) as archive:
                torch_archive = any(name.endswith("data.pkl") for name in archive.namelist())
        except (zipfile.BadZipFile, OSError):
            torch_archive = True
        if expect == "onnx":
            return "a torch file, not an ONNX model (a .pt file?)" if torch_archive else "a zip archive, not an ONNX model"
        return "corrupt: a torch archive whose contents do not read back" if torch_archive else (
            "a zip archive, but not one torch.save wrote")
    if expect == "onnx":
        if _is_text(head):
            return "a text file, not an ONNX model"
        return "corrupt or truncated (its contents do not parse as an ONNX model)"
    if head.startswith(_LEGACY_TORCH):
        return "truncated or corrupt (a file in torch's old, pre-1.6 format)"
    if _looks_onnx(head):
        return "an ONNX model, not a torch file (name it .onnx)"
    if head[:1] == b"\x80":
        return "a plain Python pickle, not a file torch.save wrote"
    if _is_text(head):
        return "a text file, not a torch file"
    return "not a torch file (its first bytes match no torch format)"
