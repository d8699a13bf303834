"""Sim-to-sim: other builds of the same robot (official model, 1 ms, other solvers) run the released seed."""

from __future__ import annotations

import json
import math

import mujoco
import pytest
import torch

from gaitspan.cli import main
from gaitspan.eval.sim2sim import (
    SimVariant,
    UnknownSimVariantError,
    format_side_by_side,
    get_variant,
    substeps_for,
    variant_model,
)
from gaitspan.eval.sweep import SweepConfig, sweep_env


def test_released_g1_seed_walks_on_the_official_model_at_1ms(tmp_path, g1_seed_path):
    torch.set_num_threads(1)
    seed = g1_seed_path
    out = tmp_path / "eval"
    code = main(["eval", "--robot", "g1_29dof", "--policy", str(seed), "--speeds", "0.5", "--envs", "1",
                 "--seconds", "6", "--warmup", "2", "--threads", "1", "--no-randomization",
                 "--sim2sim", "rl-ready", "official", "--out", str(out)])
    assert code == 0
    tables = json.loads((out / "extras.json").read_text())["policies"][seed.stem]["sim2sim"]
    assert set(tables) == {"rl-ready", "official"}
    # the RL-ready column is the plain sweep itself, not a second rollout
    flat = json.loads((out / "metrics.json").read_text())["policies"][seed.stem]["0.5"]
    assert tables["rl-ready"]["0.5"] == flat
    official = tables["official"]["0.5"]
    for key in ("tracking_error", "mean_forward_velocity", "mean_power", "duty_factor"):
        assert math.isfinite(official[key]), (key, official)
    assert official["fall_rate"] == 0.0
    assert official["mean_forward_velocity"] > 0.2  # it walks forward, it does not just stand


def test_official_variant_runs_20_physics_steps_per_control_step():
    variant = get_variant("official")
    assert substeps_for(variant) == 20
    cfg = SweepConfig(speeds=(0.5,), envs_per_speed=1, seconds=1.0, randomization=False, nthread=1,
                      extra_env={"substeps": 20})
    env = sweep_env(cfg, model=variant_model("g1_29dof", variant))
    data = env.sim.get_data(0)[1]
    t0 = data.time
    env.step(torch.zeros(1, env.num_actions))
    assert env.sim.get_data(0)[1].time - t0 == pytest.approx(0.02)
    assert env.model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST


def test_solver_options_reach_the_model():
    variant = SimVariant(solver="cg", cone="elliptic", impratio=10.0, noslip_iterations=3)
    opt = variant_model("g1_29dof", variant).opt
    assert opt.solver == mujoco.mjtSolver.mjSOL_CG
    assert opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert opt.impratio == 10.0 and opt.noslip_iterations == 3
    default = variant_model("g1_29dof", SimVariant()).opt
    assert default.solver == mujoco.mjtSolver.mjSOL_NEWTON and default.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL


def test_timestep_must_divide_the_control_period():
    with pytest.raises(ValueError, match="control period"):
        substeps_for(SimVariant(timestep=0.003))
    model = variant_model("g1_29dof", get_variant("official"))  # 1 ms, but the env is left at 4 substeps
    with pytest.raises(ValueError, match="substeps"):
        sweep_env(SweepConfig(speeds=(0.5,), envs_per_speed=1, nthread=1), model=model)


def test_unknown_variant_is_one_line(capsys, g1_seed_path):
    with pytest.raises(UnknownSimVariantError):
        get_variant("bullet")
    seed = g1_seed_path
    assert main(["report", "--policy", str(seed), "--sim2sim", "bullet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bullet" in err[0] and "official" in err[0]


def test_side_by_side_table_has_a_block_per_variant():
    def m(v):
        return {"mean_forward_velocity": v, "tracking_error": 0.5 - v, "fall_rate": 0.0, "mean_power": 50.0}

    text = format_side_by_side({"rl-ready": {0.5: m(0.4), 1.0: m(0.7)}, "official": {0.5: m(0.42)}})
    lines = text.splitlines()
    assert "rl-ready" in lines[0] and "official" in lines[0]
    assert lines[3].split()[:5] == ["0.50", "0.400", "0.100", "0.000", "50.000"]
    assert lines[4].split()[-4:] == ["-", "-", "-", "-"]  # official has no 1.0 m/s row
