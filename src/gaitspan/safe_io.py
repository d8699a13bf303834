"""Policy and checkpoint files are data, never code: every ``.pt`` the project reads is loaded with
``torch.load(..., weights_only=True)``, which rebuilds tensors, numbers, strings, bytes, lists, tuples and
dicts only and refuses any other pickled object (so a shared file cannot run a command when it is loaded).

Why ``weights_only=True`` and not safetensors: it needs no extra dependency, and the payloads already are
plain tensors + nested dicts of configs, with ``bytes`` for an embedded ONNX seed, which safetensors (a flat
name -> tensor map) could only hold by encoding them into side strings. A file that holds pickled objects is
refused with one line (`OldFormatError`), never unpickled. `save_plain` is the one writer: checked plain first,
then written atomically.
"""

from __future__ import annotations

import os
import re
import tempfile
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from gaitspan.errors import GaitSpanError, input_file_problem, unreadable_reason

PLAIN_LEAVES = (torch.Tensor, str, bytes, int, float, bool, type(None))


class UnreadableFileError(GaitSpanError, ValueError):
    """A file that cannot be read back at all (missing, truncated, not a torch file)."""


class OldFormatError(GaitSpanError, ValueError):
    """A file that holds pickled objects (an older GaitSpan format, or a foreign file): not loaded, since
    unpickling it could run code."""


class PolicyLoadError(GaitSpanError, ValueError):
    """A policy file that cannot be read or is not a policy."""


def load_plain(path: str | os.PathLike, map_location: torch.device | str = "cpu", what: str = "file") -> Any:
    """``torch.load(path, weights_only=True)`` with one-line errors: OldFormatError for a file that holds
    pickled objects, UnreadableFileError for anything else that is not a torch file, worded
    from the file itself (`gaitspan.errors.unreadable_reason`: a folder, empty, truncated, corrupt, another
    format), never torch's own message."""
    path = Path(path)
    problem = input_file_problem(path)
    if problem is not None:
        raise UnreadableFileError(f"{what} {problem}")
    try:
        with warnings.catch_warnings():  # torch warns of pickle protocols before failing on a plain pickle
            warnings.filterwarnings("ignore", message="Detected pickle protocol")
            return torch.load(path, map_location=map_location, weights_only=True)
    except Exception as err:
        message = str(err)
        # torch words every weights_only failure "Weights only load failed"; a pickled object names its GLOBAL,
        # a corrupt or truncated file does not.
        found = re.search(r"GLOBAL ([\w.]+)", message)
        if "Unsupported global" in message or found:
            obj = f" ({found.group(1)})" if found else ""
            raise OldFormatError(
                f"{what} {path} holds pickled objects{obj} and is not loaded, since loading them can run code "
                "(GaitSpan reads plain-data files only)"
            ) from None
        raise UnreadableFileError(f"cannot read {what} {path}: {unreadable_reason(path)}") from None


def check_plain(obj: Any, where: str = "state") -> None:
    """Raise TypeError naming the first value `load_plain` could not read back (checked before writing,
    so a non-plain value fails at save time, not at the resume hours later)."""
    if isinstance(obj, PLAIN_LEAVES):
        return
    if isinstance(obj, Mapping):
        for key, value in obj.items():
            if not isinstance(key, (str, int)):
                raise TypeError(f"{where}: key {key!r} of type {type(key).__name__} is not plain data")
            check_plain(value, f"{where}.{key}")
        return
    if isinstance(obj, (list, tuple)):
        for i, value in enumerate(obj):
            check_plain(value, f"{where}[{i}]")
        return
    raise TypeError(f"{where}: {type(obj).__module__}.{type(obj).__qualname__} is not plain data")


def save_plain(path: str | os.PathLike, state: dict) -> Path:
    """Write ``state`` with torch.save to a temporary file in the same folder, then os.replace it onto ``path``;
    returns ``path``.

    A crash or an exception mid-write leaves any previous file at ``path`` untouched and no partial file behind
    (the temporary file is removed). ``state`` must be plain data (checked first, TypeError), so `load_plain`
    reads it back.
    """
    check_plain(state, Path(path).name)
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
