"""Whether a physics backend can run here, asked before any env is built: light (finds modules, imports none).

`gaitspan.commands.checks.check_options` asks it for every command with a ``--backend`` (grow, train-seed, compare,
eval), so ``--backend warp`` without MuJoCo Warp ends with one line instead of an ImportError deep in the env.
"""

from __future__ import annotations

import importlib.util

from gaitspan.errors import GaitSpanError

# The modules the warp backend imports (gaitspan.sim.warp), as the gpu extra installs them.
WARP_MODULES = {"mujoco_warp": "mujoco-warp", "warp": "warp-lang"}


class BackendUnavailableError(GaitSpanError, ValueError):
    """A physics backend whose packages are not installed."""


def require_backend(backend: str) -> None:
    """Raise BackendUnavailableError (one line) if ``backend`` cannot be imported here."""
    if backend != "warp":
        return
    missing = [package for module, package in WARP_MODULES.items() if importlib.util.find_spec(module) is None]
    if missing:
        raise BackendUnavailableError(
            f"--backend warp needs MuJoCo Warp, but {' and '.join(missing)} {'is' if len(missing) == 1 else 'are'} "
            "not installed: pip install -e '.[gpu]' (on a machine with a GPU), or pass --backend cpu")


def auto_backend() -> tuple[str, str | None]:
    """('warp', None) where MuJoCo Warp is installed and torch sees a CUDA GPU; else ('cpu', why not), e.g. for
    ``--preset paper``'s backend auto. torch is imported only when MuJoCo Warp is there."""
    missing = [package for module, package in WARP_MODULES.items() if importlib.util.find_spec(module) is None]
    if missing:
        return "cpu", f"MuJoCo Warp is not installed ({' and '.join(missing)}; pip install -e '.[gpu]')"
    import torch

    if not torch.cuda.is_available():
        return "cpu", "torch sees no CUDA GPU"
    return "warp", None
