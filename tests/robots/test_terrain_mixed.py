"""Training's "mixed" ground: one height field of 2 m squares, alternately exactly flat and mildly uneven."""

import json

import mujoco
import numpy as np
import pytest
import torch

from gaitspan.config.grow import Grow, replaced
from gaitspan.robots import build_model, get_robot
from gaitspan.robots.model import FLOOR, mixed_heights
from gaitspan.train.grow import grow_command


@pytest.fixture(scope="module")
def mixed():
    return build_model(get_robot("g1_29dof"), terrain="mixed")


def floor_heights(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """(world z of the floor on its grid (row = y, column = x), grid coordinates) read back from the model."""
    geom = model.geom(FLOOR)
    assert geom.type[0] == mujoco.mjtGeom.mjGEOM_HFIELD
    h = model.hfield(FLOOR)
    half, top = h.size[0], h.size[2]
    assert h.size[1] == half and h.nrow[0] == h.ncol[0]
    n = int(h.nrow[0])
    z = model.hfield_data[h.adr[0] : h.adr[0] + n * n].reshape(n, n) * top + geom.pos[2]
    return z, np.linspace(-half, half, n)


def square(z: np.ndarray, grid: np.ndarray, cx: float, cy: float, half: float = 0.9) -> np.ndarray:
    """The floor samples within +-half m of (cx, cy)."""
    xs, ys = np.abs(grid - cx) <= half, np.abs(grid - cy) <= half
    return z[np.ix_(ys, xs)]


def test_floor_alternates_flat_and_uneven_squares(mixed):
    z, grid = floor_heights(mixed)
    assert grid[-1] >= 2.2 * 20.0 + 5.0  # a 20 s episode at the top speed stays on the field
    # checkerboard of 2 m squares, the spawn square (origin) flat: (i + j) even is flat, odd is uneven
    for i, j in [(0, 0), (1, 1), (-1, 1), (2, 0), (-3, -5), (20, 20)]:
        assert np.abs(square(z, grid, 2.0 * i, 2.0 * j, half=1.0)).max() < 1e-6, (i, j)
    for i, j in [(1, 0), (0, 1), (-1, 0), (0, -1), (3, 4), (-15, 10)]:
        patch = square(z, grid, 2.0 * i, 2.0 * j)
        assert 0.01 < np.ptp(patch) <= 0.025 + 1e-6, (i, j)  # mildly uneven: up to 2.5 cm peak-to-peak
        assert abs(patch.mean()) < 0.005  # bumps centred on the flat level
    # no steps where squares meet: the uneven squares fade to the flat level on their borders (x or y odd)
    on_border = np.isclose(np.abs(grid) % 2.0, 1.0)
    assert on_border.sum() == 50
    assert np.abs(z[:, on_border]).max() < 1e-6 and np.abs(z[on_border, :]).max() < 1e-6
    assert np.abs(z).max() > 0.01  # (and bumps elsewhere)


def test_heights_follow_the_seed():
    a, _ = mixed_heights(0, half_size=6.0)
    b, _ = mixed_heights(1, half_size=6.0)
    assert np.array_equal(a == 0, b == 0) and not np.allclose(a, b)  # same squares, other bumps


def test_robot_stands_on_both_kinds_of_square(mixed):
    spec = get_robot("g1_29dof")
    feet = [mixed.body(b).id for b in spec.foot_bodies]
    for x, y in [(0.0, 0.0), (2.0, 0.0), (0.0, -2.0)]:
        d = mujoco.MjData(mixed)
        mujoco.mj_resetDataKeyframe(mixed, d, mixed.key("home").id)
        d.qpos[:2] = x, y
        lowest = np.inf
        for _ in range(int(1.0 / mixed.opt.timestep)):  # 1 s holding the default pose
            mujoco.mj_step(mixed, d)
            lowest = min(lowest, d.xpos[feet, 2].min())
        assert d.qpos[2] > 0.3, (x, y)
        assert lowest > -0.02, (x, y)  # the feet stay on the ground (its bumps reach 1.25 cm down)


def test_no_ground_beyond_the_field(mixed):
    d = mujoco.MjData(mixed)
    mujoco.mj_resetDataKeyframe(mixed, d, mixed.key("home").id)
    d.qpos[0] = mixed.hfield(FLOOR).size[0] + 2.0
    for _ in range(int(0.5 / mixed.opt.timestep)):
        mujoco.mj_step(mixed, d)
    assert d.qpos[2] < get_robot("g1_29dof").spawn_height - 1.0  # free fall (the env's fall check ends it)


def test_grow_trains_on_mixed(tmp_path):
    torch.set_num_threads(1)
    run = replaced(Grow(), {"steps": 2, "seconds": None, "summary": False, "snapshot_minutes": 0, "out": tmp_path,
                            "env": {"terrain": "mixed", "envs": 2, "threads": 1},
                            "fastsac": {"actor_warmup_updates": 1}})
    assert grow_command(run) == 0
    assert json.loads((tmp_path / "config.json").read_text())["env"]["terrain"] == "mixed"  # the env got it
