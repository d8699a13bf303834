"""Policy and checkpoint files are data, never code: every ``.pt`` the project reads is loaded with
``torch.load(..., weights_only=True)``, which rebuilds tensors, numbers, strings, bytes, lists, tuples and
dicts only and refuses any other pickled object (so a shared file cannot run a command when it is loaded).

Why ``weights_only=True`` and not safetensors: it needs no extra dependency, and the payloads already are
plain tensors + nested dicts of configs, with ``bytes`` for an embedded ONNX seed, which safetensors (a flat
name -> tensor map) could only hold by encoding them into side strings. Files from before this rule may hold
pickled objects (numpy RNG states, paths); ``gaitspan convert OLD.pt NEW.pt`` rewrites them, reading them with
only those data types allowed besides plain data (`convert_file`): a malicious file fails there too.
"""

from __future__ import annotations

import dataclasses
import enum
import os
import re
import sys
import warnings
from collections import OrderedDict
from collections.abc import Mapping
from pathlib import Path, PurePath
from typing import Any

import numpy as np
import torch

from gaitspan.errors import GaitSpanError, input_file_problem, unreadable_reason

PLAIN_LEAVES = (torch.Tensor, str, bytes, int, float, bool, type(None))


class UnreadableFileError(GaitSpanError, ValueError):
    """A file that cannot be read back at all (missing, truncated, not a torch file)."""


class OldFormatError(GaitSpanError, ValueError):
    """A file that holds pickled objects: not loaded (it could run code); `gaitspan convert` rewrites it."""


class PolicyLoadError(GaitSpanError, ValueError):
    """A policy file that cannot be read or is not a policy."""


def load_plain(path: str | os.PathLike, map_location: torch.device | str = "cpu", what: str = "file") -> Any:
    """``torch.load(path, weights_only=True)`` with one-line errors: OldFormatError for a file that holds
    pickled objects (how to convert it), UnreadableFileError for anything else that is not a torch file, worded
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
                f"{what} {path} holds pickled objects{obj} and is not loaded, since loading them can run code; "
                f"convert it once (data only, nothing runs): gaitspan convert {path} NEW.pt (NEW may be the same path)"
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


# ------------------------------------------------------------------------------------------ conversion
def to_plain(obj: Any, where: str = "state") -> Any:
    """Old pickled values as plain data: numpy arrays -> tensors, numpy scalars -> numbers, the numpy RNG
    state tuple -> the dict `gaitspan.train.checkpoint.rng_state` writes, paths -> str, enums -> their value,
    dataclasses -> dicts. Anything else raises TypeError (it is never kept as a pickled object)."""
    if isinstance(obj, PLAIN_LEAVES):
        return obj
    if isinstance(obj, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(obj))
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, PurePath):
        return str(obj)
    if isinstance(obj, enum.Enum):
        return to_plain(obj.value, where)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return to_plain(dataclasses.asdict(obj), where)
    if isinstance(obj, tuple) and len(obj) == 5 and obj[0] == "MT19937" and isinstance(obj[1], np.ndarray):
        from gaitspan.train.checkpoint import numpy_rng_to_plain

        return numpy_rng_to_plain(obj)
    if isinstance(obj, Mapping):
        out = {k if isinstance(k, (str, int)) else to_plain(k, where): to_plain(v, f"{where}.{k}")
               for k, v in obj.items()}
        return OrderedDict(out) if isinstance(obj, OrderedDict) else out  # module state dicts stay ordered
    if isinstance(obj, (list, tuple)):
        items = [to_plain(v, f"{where}[{i}]") for i, v in enumerate(obj)]
        return tuple(items) if isinstance(obj, tuple) else items
    raise TypeError(f"{where}: cannot convert {type(obj).__module__}.{type(obj).__qualname__} to plain data")


def _old_format_globals() -> list:
    """What the first sessions' files pickled besides plain data: numpy arrays (the numpy RNG state) and paths.
    Allowlisted for `convert_file` only; each rebuilds data, none runs code."""
    import pathlib

    import numpy as np

    try:
        from numpy._core.multiarray import _reconstruct, scalar
    except ImportError:  # numpy < 2
        from numpy.core.multiarray import _reconstruct, scalar
    dtypes = {type(np.dtype(t)) for t in (np.bool_, np.uint8, np.int32, np.int64, np.uint32, np.float32, np.float64)}
    return [_reconstruct, scalar, np.ndarray, np.dtype, *dtypes, pathlib.PosixPath, pathlib.WindowsPath, pathlib.PurePosixPath,
            pathlib.PureWindowsPath]


def _load_old_format(path: Path) -> Any:
    """An old-format file under weights_only=True with `_old_format_globals` allowed: no file is ever unpickled
    with arbitrary globals, so converting a malicious file fails instead of running it."""
    with torch.serialization.safe_globals(_old_format_globals()):
        return torch.load(path, map_location="cpu", weights_only=True)


def convert_file(old: str | os.PathLike, new: str | os.PathLike) -> Path:
    """Rewrite a policy/checkpoint file as plain data (atomic; ``new`` may be ``old``). An old-format file is read
    with only numpy arrays and paths allowed besides plain data (`_old_format_globals`): never arbitrary code."""
    from gaitspan.train.checkpoint import save_checkpoint

    old, new = Path(old), Path(new)
    try:
        state = load_plain(old)
        print(f"{old} already holds plain data only: rewriting it unchanged", file=sys.stderr)
    except OldFormatError:
        try:
            state = _load_old_format(old)
        except Exception as err:
            found = re.search(r"GLOBAL ([\w.]+)", str(err))
            what = f"it pickles {found.group(1)}, which is not data convert knows how to rebuild" if found else (
                unreadable_reason(old))
            raise UnreadableFileError(f"cannot convert {old} ({what})") from None
    try:
        plain = to_plain(state, old.name)
    except TypeError as err:
        raise PolicyLoadError(f"cannot convert {old}: {err}") from None
    save_checkpoint(new, plain)
    load_plain(new)  # proves the result reads back under weights_only=True
    return new

