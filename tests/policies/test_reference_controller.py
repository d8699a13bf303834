"""The deployment recipe in the ONNX metadata is complete: examples/run_onnx_mujoco.py (numpy, onnxruntime and
mujoco only, reading nothing but the exported file and the robot's MJCF) walks the grown zoo policy at the
speeds the project's own deterministic evaluation measures."""

from __future__ import annotations

import ast
from pathlib import Path

import onnx
import pytest
from scripts import load_script
import torch

from gaitspan.cli import main
from gaitspan.config.eval import SweepConfig
from gaitspan.eval.sweep import run_sweep, sweep_env
from gaitspan.policies.loading import load_policy
from gaitspan.policies.onnx_mlp import parse_metadata

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "examples" / "run_onnx_mujoco.py"
ZOO_POLICY = ROOT / "zoo" / "g1_29dof_gaitspan_cpu" / "policy.pt"
SPEEDS = (0.5, 2.0)
SECONDS, WARMUP_S = 10.0, 5.0


def _script():
    return load_script(SCRIPT, "run_onnx_mujoco")


def test_reference_controller_imports_only_numpy_onnxruntime_mujoco():
    imported = set()
    for node in ast.walk(ast.parse(SCRIPT.read_text())):
        if isinstance(node, ast.Import):
            imported |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module != "__future__":
            imported.add(node.module.split(".")[0])
    stdlib = {"argparse", "json", "math", "sys"}
    assert imported - stdlib == {"numpy", "onnxruntime", "mujoco"}, imported


@pytest.fixture(scope="module")
def exported(tmp_path_factory, assets) -> Path:
    if not ZOO_POLICY.is_file():
        pytest.skip(f"{ZOO_POLICY} is not in this checkout")
    out = tmp_path_factory.mktemp("export") / "grown.onnx"
    assert main(["export", "--policy", str(ZOO_POLICY), "--robot", "g1_29dof", "--out", str(out)]) == 0
    return out


def test_metadata_states_the_recipe(exported):
    meta = parse_metadata({p.key: p.value for p in onnx.load(str(exported)).metadata_props})
    assert meta["train_command_ranges"]["lin_vel_x"] == [0.0, 2.2]  # the grown policy's box, not the seed's
    assert meta["command_ranges"] == meta["train_command_ranges"]  # what the exported policy was trained on
    assert meta["seed_command_ranges"]["lin_vel_x"] == [-1.0, 1.0]  # its seed's box, kept beside it
    names = [t["name"] for t in meta["obs_terms"]]
    assert names[-1] == "wave_phase" and meta["obs_terms"][-1]["dim"] == 16
    assert sum(t["dim"] for t in meta["obs_terms"]) == meta["obs_dim"] == 116
    assert meta["wave_phase"]["scales"] == [1.0, 1.25, 1.5, 2.0]
    assert meta["wave_phase"]["order"] == ["sin_left", "sin_right", "cos_left", "cos_right"]
    assert meta["physics_dt_s"] * meta["substeps"] == pytest.approx(meta["control_dt_s"])
    assert len(meta["pd_control"]["torque_limit"]) == 29


def test_reference_controller_matches_gaitspan_eval(exported, assets):
    torch.set_num_threads(1)
    cfg = SweepConfig(robot="g1_29dof", speeds=SPEEDS, envs_per_speed=1, seconds=SECONDS, warmup_s=WARMUP_S,
                      randomization=False, nthread=1)
    env = sweep_env(cfg)
    ours = run_sweep(load_policy(ZOO_POLICY, env), cfg, env=env, progress=False)["metrics"]
    script = _script()
    meta = parse_metadata({p.key: p.value for p in onnx.load(str(exported)).metadata_props})
    model_xml = assets / meta["mujoco_scene"]["model_file"]  # robots/holosoma/g1/g1_29dof.xml
    for speed in SPEEDS:
        ref = script.run(str(exported), str(model_xml), speed, seconds=SECONDS, warmup_s=WARMUP_S)
        assert not ref["fell"], (speed, ref)
        assert ours[speed]["fall_rate"] == 0.0
        assert ref["mean_forward_velocity"] == pytest.approx(ours[speed]["mean_forward_velocity"], abs=0.05), speed
