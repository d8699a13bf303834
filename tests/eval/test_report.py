"""Speed ramps, eval terrains and the self-contained HTML report."""

from __future__ import annotations

import base64
import json
import math
import re
import shutil
import subprocess

import mujoco
import numpy as np
import pytest
import torch

from gaitspan.cli import main
from gaitspan.eval.metrics import Rollout
from gaitspan.eval.ramp import (
    RampConfig,
    RampResult,
    RampSyntaxError,
    parse_ramp,
    ramp_band_metrics,
    ramp_env,
    run_ramp,
)
from gaitspan.eval.report import ReportConfig, write_report
from gaitspan.eval.sweep import SweepConfig
from gaitspan.eval.terrain import (
    Terrain,
    TerrainSyntaxError,
    parse_terrain,
    terrain_env,
    terrain_model,
    terrain_randomization,
)
from gaitspan.policies.loading import load_policy
from gaitspan.robots import get_robot


# ----------------------------------------------------------------------------- ramp


def test_parse_ramp():
    assert parse_ramp("0:2.5") == (0.0, 2.5)
    assert parse_ramp("1.2") == (1.2, 1.2)
    with pytest.raises(RampSyntaxError):
        parse_ramp("fast")


def test_ramp_command_rises_linearly_and_restarts_the_gait_clock():
    torch.set_num_threads(1)
    cfg = RampConfig(end_speed=1.0, seconds=1.0, nthread=1)
    env = ramp_env(cfg)
    seen = []
    result = run_ramp(lambda obs: (seen.append(obs[0].clone()), torch.zeros(1, env.num_actions))[1], cfg, env=env,
                      progress=False)
    steps = 50
    np.testing.assert_allclose(result.speed, np.arange(steps) / steps, atol=1e-6)
    np.testing.assert_allclose(result.rollout.cmd[:, 0, 0], result.speed, atol=1e-6)  # what each action saw
    assert result.rollout.foot_pos.shape == (steps, 1, 2, 3)
    # The policy observed the command that was recorded for its action.
    vx_obs = torch.stack(seen)[:, env.layout.slice("command_lin_vel")][:, 0] / env.layout.scale("command_lin_vel")
    np.testing.assert_allclose(vx_obs.numpy(), result.speed, atol=1e-5)
    # Standing at t = 0, restarted at (0, pi) on the first advance with a moving command, then one
    # dt/period per step: (steps - 1) steps of progress.
    assert float(env.gait.cycles[0]) == pytest.approx((steps - 1) * env.dt / float(env.gait.period[0]), rel=1e-5)
    assert not bool(env.gait.standing[0])


def _synthetic_ramp(vx_of_cmd) -> RampResult:
    T, dt = 100, 0.02
    speed = np.linspace(0.0, 1.0, T, endpoint=False)  # bands [0, 0.5) and [0.5, 1.0)
    cmd = np.zeros((T, 1, 3))
    cmd[:, 0, 0] = speed
    vel = np.zeros((T, 1, 3))
    vel[:, 0, 0] = vx_of_cmd(speed)
    contact = np.ones((T, 1, 2), dtype=bool)
    rollout = Rollout(cmd=cmd, base_lin_vel=vel, contact=contact, torque=np.zeros((T, 1, 3)),
                      dof_vel=np.zeros((T, 1, 3)), fallen=np.zeros((T, 1), dtype=bool), mass=np.ones(1), dt=dt)
    return RampResult(time=(np.arange(T) + 1) * dt, speed=speed, rollout=rollout)


def test_ramp_bands_split_the_command_range():
    perfect = ramp_band_metrics(_synthetic_ramp(lambda s: s))
    assert sorted(perfect) == [0.25, 0.75]
    assert all(m["tracking_error"] == pytest.approx(0.0, abs=1e-12) for m in perfect.values())
    standing = ramp_band_metrics(_synthetic_ramp(lambda s: 0 * s))
    # Error = |command| averaged over each band's samples: 0.00 .. 0.49 -> 0.245, 0.50 .. 0.99 -> 0.745.
    assert standing[0.25]["tracking_error"] == pytest.approx(0.245)
    assert standing[0.75]["tracking_error"] == pytest.approx(0.745)


# ----------------------------------------------------------------------------- terrains


def test_parse_terrain():
    assert parse_terrain("flat") == Terrain()
    assert parse_terrain("rough:0.04") == Terrain("rough", 0.04)
    assert parse_terrain("slope:10").label == "slope 10 deg uphill"
    for bad in ("lava", "rough", "slope:-5", "slope:60", "friction:x"):
        with pytest.raises(TerrainSyntaxError):
            parse_terrain(bad)


def _ground_height(model: mujoco.MjModel, x: float, y: float) -> float:
    """Height of the floor under (x, y), by a ray cast straight down onto the floor geom only."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    floor = model.geom("floor").id
    group = np.zeros(6, dtype=np.uint8)
    group[model.geom_group[floor]] = 1
    mask = np.array([g == floor for g in range(model.ngeom)])
    geomid = np.zeros(1, dtype=np.int32)
    start = np.array([x, y, 5.0])
    best = math.inf
    dist = mujoco.mj_ray(model, data, start, np.array([0.0, 0.0, -1.0]), group, 1, -1, geomid)
    while dist >= 0 and not mask[geomid[0]]:  # hit a robot geom first: cast again from just below it
        start = start - np.array([0, 0, dist + 1e-4])
        dist = mujoco.mj_ray(model, data, start, np.array([0.0, 0.0, -1.0]), group, 1, -1, geomid)
    if dist >= 0:
        best = start[2] - dist
    return best


def test_slope_rises_along_walking_direction():
    model = terrain_model(get_robot("g1_29dof"), Terrain("slope", 10.0))
    for x in (2.0, 5.0):
        assert _ground_height(model, x, 1.0) == pytest.approx(x * math.tan(math.radians(10.0)), abs=1e-6)
    assert _ground_height(model, -3.0, 1.0) == pytest.approx(-3.0 * math.tan(math.radians(10.0)), abs=1e-6)


def test_rough_amplitude_and_extent():
    amplitude = 0.06
    model = terrain_model(get_robot("g1_29dof"), Terrain("rough", amplitude), extent=25.0)
    rng = np.random.default_rng(0)
    heights = np.array([_ground_height(model, *xy) for xy in rng.uniform(-20.0, 20.0, size=(80, 2))])
    assert np.isfinite(heights).all()  # still ground 20 m out: the field reaches past the training 10 m
    assert heights.min() >= -amplitude / 2 - 1e-6 and heights.max() <= amplitude / 2 + 1e-6
    assert heights.max() - heights.min() > 0.5 * amplitude


def test_low_friction_and_pushes_hold_with_randomization_on_or_off():
    spec = get_robot("g1_29dof")
    model = terrain_model(spec, Terrain("friction", 0.3))
    assert np.all(model.geom_friction[:, 0] == 0.3)
    assert model.npair == 0 or np.all(model.pair_friction[:, :2] == 0.3)
    assert terrain_randomization(Terrain("friction", 0.3), True, 0.8).friction == (0.3, 0.3)
    push = terrain_randomization(Terrain("push", 0.6), False, 0.8)
    assert push.enabled and push.push_vel_xy_cap == 0.6  # the env only pushes with randomization enabled
    assert push.kp_kd_scale == (1.0, 1.0) and push.friction == (0.8, 0.8) and push.action_delay_steps == (0, 0)
    env, run_cfg = terrain_env(SweepConfig(speeds=(0.5,), envs_per_speed=2, randomization=False, nthread=1),
                               Terrain("push", 0.6))
    assert env.cfg.randomization.enabled and run_cfg.randomization
    assert float(env.rand.friction.min()) == float(env.rand.friction.max()) == pytest.approx(0.8)


# ----------------------------------------------------------------------------- report


class WithCoefficients(torch.nn.Module):
    """The released seed plus a GaitSpan-like coefficient field, to exercise the heatmap section."""

    coefficient_scales = (1.0, 1.25, 1.5, 2.0)  # heatmap labels only: its observation is the seed's

    def __init__(self, seed):
        super().__init__()
        self.seed = seed

    def forward(self, obs):
        return self.seed(obs)

    def coefficient_field(self, speeds):
        s = speeds[:, None]
        return torch.cat([1 - 0.2 * s, 0.1 * s, 0.05 * s, 0.02 * s], dim=1)


def test_report_is_one_offline_html_page(tmp_path, monkeypatch, g1_seed_path):
    torch.set_num_threads(1)
    import gaitspan.policies.loading as loading

    monkeypatch.setattr(loading, "load_policy", lambda path, env: WithCoefficients(load_policy(path, env)))
    sweep = SweepConfig(speeds=(0.5, 2.5), envs_per_speed=1, seconds=3.0, warmup_s=1.0, randomization=False, nthread=1)
    cfg = ReportConfig(sweep=sweep, ramp_seconds=3.0, contact_window_s=1.0, terrains=("flat", "slope:5"),
                       terrain_speeds=(0.5,))
    seed = g1_seed_path
    page = write_report([("seed", seed)], cfg, tmp_path, "gaitspan report --policy seed=...", progress=False)
    text = page.read_text()
    pngs = sorted((tmp_path / "figures").glob("*.png"))
    assert not list((tmp_path / "figures").glob("*.pdf"))
    assert len(re.findall(r"src='data:image/png;base64,", text)) == len(pngs) > 8
    assert not re.search(r"(src|href)=['\"]?(https?:|//|file:)", text)  # nothing to fetch: opens offline
    first = re.search(r"base64,([A-Za-z0-9+/=]+)'", text).group(1)
    assert base64.b64decode(first)[:8] == b"\x89PNG\r\n\x1a\n"
    assert "GaitWave coefficients" in text and (tmp_path / "figures" / "coefficients_0.png").exists()
    assert "OOD" in text and "slope:5" in text and "gaitspan report --policy seed=..." in text
    metrics = json.loads((tmp_path / "metrics.json").read_text())["policies"]["seed"]
    assert metrics["2.5"]["ood"] and not metrics["0.5"]["ood"]
    extra = json.loads((tmp_path / "report.json").read_text())["policies"]["seed"]
    assert set(extra["terrain"]) == {"flat", "slope:5"}
    assert extra["terrain"]["flat"]["0.5"] == metrics["0.5"]  # the flat row is the sweep itself
    _check_renders_in_chromium(page, tmp_path)


def _check_renders_in_chromium(page, tmp_path):
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        return  # the page itself was checked above; a browser is optional here
    shot = tmp_path / "shot.png"
    subprocess.run([chromium, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                    "--disable-component-update", "--disable-sync", "--no-first-run",
                    f"--user-data-dir={tmp_path / 'profile'}", f"--screenshot={shot}", "--window-size=1000,1400",
                    page.as_uri()], capture_output=True, timeout=60, check=False)
    from PIL import Image

    image = np.asarray(Image.open(shot).convert("L"), dtype=float)
    assert image.std() > 20  # text, tables and plots, not a blank page


def test_cli_defaults_match_the_library():
    from typing import get_args

    import gaitspan.config.eval as light
    from gaitspan.eval import sim2sim, terrain

    assert light.DEFAULT_TERRAINS == terrain.DEFAULT_TERRAINS
    assert light.DEFAULT_VARIANTS == sim2sim.DEFAULT_VARIANTS
    assert get_args(light.SimVariantName) == tuple(sim2sim.VARIANTS)


def test_report_cli_rejects_bad_terrain_in_one_line(capsys, g1_seed_path):
    assert main(["report", "--policy", str(g1_seed_path), "--terrains", "lava:3"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "lava" in err[0]
