"""Test-wide settings and the fixtures several test folders share.

No test may touch the network, so assets are never fetched on first use. Helper modules (toy_envs) live in
tests/ and are imported by module name.
"""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from gaitspan.assets import MissingAssetError, assets_root, find_asset
from gaitspan.config.grow import Grow, replaced
from gaitspan.envs.locomotion import LocomotionEnv
from gaitspan.envs.observations import ObsLayout
from gaitspan.log import show_messages
from gaitspan.policies.gaitspan_actor import GaitSpanActor
from gaitspan.policies.seed import SeedPolicy
from gaitspan.train.grow import load_seed

os.environ.setdefault("GAITSPAN_AUTO_DOWNLOAD", "0")
sys.path.insert(0, str(Path(__file__).parent))  # tests import their helpers (toy_envs) by module name

G1_SEED = "seeds/holosoma/fastsac_g1_29dof.onnx"  # the released G1-29 seed, relative to the assets folder


# ------------------------------------------------------------------ tests that need the robot models and seeds
def _assets_missing() -> str | None:
    try:
        assets_root()
    except MissingAssetError as err:
        return str(err)
    return None


ASSETS_MISSING = _assets_missing()
SKIP_REASON = ("needs the robot models and released seeds (set GAITSPAN_ASSETS to a folder holding them, e.g. "
               "../shared, or run `gaitspan assets download`)")
ASSET_FIXTURES = {"assets", "g1_seed_path", "g1_seed", "make_grow_setup", "run_gaitspan"}  # subprocesses too


def pytest_collection_modifyitems(config, items):
    """Without assets, tests whose fixtures need them are skipped with one reason, not failed."""
    if ASSETS_MISSING is None:
        return
    skip = pytest.mark.skip(reason=SKIP_REASON)
    for item in items:
        if ASSET_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(skip)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_setup(item):
    try:
        return (yield)
    except MissingAssetError:  # a fixture built a robot model: no assets here
        pytest.skip(SKIP_REASON)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item):
    try:
        return (yield)
    except MissingAssetError:
        pytest.skip(SKIP_REASON)


@pytest.fixture(autouse=True, scope="session")
def library_messages_on_stdout():
    """The library's progress and diagnostic messages (logging) print on stdout, as the gaitspan command sets them
    up, so tests read them where a user sees them."""
    show_messages()


@pytest.fixture
def single_thread():
    """One intra-op thread for the test, restored after: tiny networks gain nothing from two, and the 2 cores
    are shared. Modules opt in with `pytestmark = pytest.mark.usefixtures("single_thread")`."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


@pytest.fixture(scope="session")
def assets() -> Path:
    """The assets folder (robot models, released seeds); tests that run `gaitspan.cli.main` on a robot ask for it,
    so they are skipped, not failed, where there is none."""
    return assets_root()


@pytest.fixture(scope="session")
def g1_seed_path() -> Path:
    """The released G1-29 seed (ONNX), found through gaitspan.assets (GAITSPAN_ASSETS)."""
    return find_asset(G1_SEED)


@pytest.fixture
def g1_seed(g1_seed_path):
    """A fresh SeedPolicy of the released G1-29 seed with the G1 observation layout (100 inputs)."""
    return SeedPolicy.from_onnx(g1_seed_path, layout=ObsLayout.for_seed(29, 0.25, 0.05))


@pytest.fixture(scope="session")
def make_grow_setup():
    """Builds what `gaitspan grow` trains, small: the G1 env (randomisation off), its seed and the composed
    actor. Call as make_grow_setup(envs, residual_hidden_dims) -> (env, seed, actor)."""

    def build(envs: int, residual_hidden_dims: tuple[int, ...]):
        torch.set_num_threads(1)
        cfg = replaced(Grow(), {"env": {"envs": envs, "threads": 1},
                                "actor": {"residual_hidden_dims": residual_hidden_dims}}).resolved()
        actor_cfg = cfg.actor_config()
        env_cfg = cfg.env_config(actor_cfg.wave_scales)
        env_cfg.randomization.enabled = False
        env = LocomotionEnv(env_cfg)
        seed = load_seed(None, env)
        return env, seed, GaitSpanActor(seed, env.layout, env.num_obs, env.num_actions, actor_cfg)

    return build


@pytest.fixture(scope="session")
def run_gaitspan():
    """Runs `python -m gaitspan ARGS` as a user does, in a new process (GAITSPAN_ASSETS defaulting to
    /work/shared, one OpenMP thread). Call as run_gaitspan(*args, cwd=folder) -> CompletedProcess."""

    def run(*args: str, cwd: Path) -> subprocess.CompletedProcess:
        env = {**os.environ, "GAITSPAN_ASSETS": os.environ.get("GAITSPAN_ASSETS", "/work/shared"),
               "OMP_NUM_THREADS": "1"}
        return subprocess.run([sys.executable, "-m", "gaitspan", *args], cwd=cwd, env=env, capture_output=True,
                              text=True, timeout=300)

    return run


@pytest.fixture(scope="session")
def help_entries():
    """Reads tyro's boxed --help: help_entries(help_text) -> {"--flag": its help text} (an entry starts where
    a line starts with --)."""

    def entries_of(help_text: str) -> dict[str, str]:
        entries: dict[str, list[str]] = {}
        current = None
        for raw in help_text.splitlines():
            line = raw.strip().strip("│").strip()
            if line.startswith("--"):
                flag, _, rest = line.partition(" ")
                current = flag.rstrip(",")
                entries[current] = [rest]
            elif current and line and not line.startswith(("╭", "╰", "─")):
                entries[current].append(line)
        # drop the metavar: the help text starts after a run of two spaces (or on the next line)
        return {flag: re.split(r"\s{2,}", " ".join(parts).strip(), maxsplit=1)[-1]
                for flag, parts in entries.items()}

    return entries_of
