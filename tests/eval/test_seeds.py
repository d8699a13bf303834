"""The released seeds run here as they were trained, through `gaitspan eval`; bad input ends in one clear line."""

from __future__ import annotations

import json

from pathlib import Path

import pytest
import torch

from gaitspan.assets import find_asset
from gaitspan.cli import main
from gaitspan.policies.seed import export_onnx
from gaitspan.robots import get_robot

# shared/seeds/README.md: mean forward base velocity (root frame) after the first 5 s of 20 s
REFERENCE = {"g1_29dof": {0.5: 0.41, 1.0: 0.74}, "t1_29dof": {0.5: 0.41, 1.0: 0.77}}


@pytest.mark.parametrize("robot", ["g1_29dof", "t1_29dof"])
def test_released_seed_reproduces_reference(robot, tmp_path):
    seed = find_asset(f"seeds/holosoma/fastsac_{robot}.onnx")
    out = tmp_path / robot
    code = main(["eval", "--robot", robot, "--policy", str(seed), "--speeds", "0.5", "1.0", "--envs", "1",
                 "--seconds", "20", "--no-randomization", "--threads", "1", "--out", str(out)])
    assert code == 0
    metrics = json.loads((out / "metrics.json").read_text())["policies"][seed.stem]
    for speed, v_ref in REFERENCE[robot].items():
        m = metrics[f"{speed:g}"]
        assert m["mean_forward_velocity"] == pytest.approx(v_ref, abs=0.05), (speed, m)
        assert m["fall_rate"] == 0.0
    assert (out / "metrics.csv").exists()


def test_unknown_robot_is_one_line(capsys, g1_seed_path):
    assert main(["eval", "--robot", "g2_7dof", "--policy", str(g1_seed_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "g2_7dof" in err[0] and "g1_29dof" in err[0]


def test_onnx_with_wrong_input_size_is_one_line(assets, tmp_path, capsys):
    spec = get_robot("g1_29dof")
    actor = torch.nn.Linear(97, spec.num_dof)  # 97 inputs: not the 100 this robot's observation has
    path = tmp_path / "wrong.onnx"
    export_onnx(actor, path, 97, {"dof_names": list(spec.joint_names), "kp": list(spec.kp), "kd": list(spec.kd)})
    assert main(["eval", "--robot", "g1_29dof", "--policy", str(path), "--seconds", "1", "--warmup", "0", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "97" in err[0] and "100" in err[0]


def test_policy_for_another_robot_is_one_line(tmp_path, capsys):
    seed = find_asset("seeds/holosoma/fastsac_t1_29dof.onnx")
    assert main(["eval", "--robot", "g1_29dof", "--policy", str(seed), "--seconds", "1", "--warmup", "0", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "g1_29dof" in err[0]


def test_missing_asset_is_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("GAITSPAN_ASSETS", str(tmp_path / "empty"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    # A readable policy (policy files are read before the robot), so eval gets as far as the robot's model.
    policy = Path(__file__).resolve().parents[2] / "zoo" / "g1_23dof_seed_cpu" / "seed.onnx"
    assert main(["eval", "--robot", "k1_22dof", "--policy", str(policy), "--seconds", "1", "--warmup", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "GAITSPAN_ASSETS" in err[0] and "gaitspan assets download" in err[0]


def test_corrupt_checkpoint_is_one_line(assets, tmp_path, capsys):
    bad = tmp_path / "policy.pt"
    bad.write_bytes(b"\x80\x02 this is not a checkpoint")
    assert main(["eval", "--robot", "g1_29dof", "--policy", str(bad), "--seconds", "1", "--warmup", "0", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "policy.pt" in err[0]
    run = tmp_path / "run"
    run.mkdir()
    (run / "last.pt").write_bytes(b"garbage")
    assert main(["train-seed", "--robot", "g1_29dof", "--steps", "1", "--seconds", "None", "--envs", "2",
                 "--threads", "1", "--resume", "--out", str(run)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "last.pt" in err[0] and "--overwrite" in err[0]  # the fix that is not refused
