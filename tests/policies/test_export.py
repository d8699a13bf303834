"""`gaitspan export`: every policy kind round-trips through ONNX (onnxruntime matches the torch policy)."""

from __future__ import annotations

import json

import numpy as np
import onnx
import onnxruntime as ort
import torch

from gaitspan.cli import main
from gaitspan.envs.locomotion import EnvConfig, LocomotionEnv
from gaitspan.policies.gaitspan_actor import (
    GaitSpanActor,
    GaitSpanActorConfig,
    gaitspan_payload,
)
from gaitspan.policies.loading import load_policy
from gaitspan.policies.seed import MLPSpec, SeedPolicy, save_seed_checkpoint


def _observations(env: LocomotionEnv, steps: int = 20) -> torch.Tensor:
    obs, _ = env.reset()
    out = []
    g = torch.Generator().manual_seed(0)
    for _ in range(steps):
        obs, *_ = env.step(0.3 * torch.randn(env.num_envs, env.num_actions, generator=g))
        out.append(obs)
    return torch.cat(out)


def _roundtrip(tmp_path, policy_path, robot, wave_scales=()):
    out = tmp_path / "exported.onnx"
    assert main(["export", "--policy", str(policy_path), "--robot", robot, "--out", str(out)]) == 0
    env = LocomotionEnv(EnvConfig(robot=robot, num_envs=2, nthread=1, wave_scales=tuple(wave_scales)))
    policy = load_policy(policy_path, env)
    obs = _observations(env)
    with torch.no_grad():
        expected = policy(obs).numpy()
    session = ort.InferenceSession(str(out))
    got = session.run(None, {session.get_inputs()[0].name: obs.numpy()})[0]
    np.testing.assert_allclose(got, expected, atol=1e-4, rtol=1e-4)
    meta = {p.key: p.value for p in onnx.load(str(out)).metadata_props}
    assert json.loads(meta["dof_names"]) == list(env.spec.joint_names)
    assert json.loads(meta["phase_scales"]) == list(wave_scales)
    for key in ("kp", "kd", "default_pose", "action_scale", "obs_layout", "command_ranges"):
        assert key in meta, key
    return meta


def test_export_released_seed(tmp_path, g1_seed_path):
    _roundtrip(tmp_path, g1_seed_path, "g1_29dof")


def test_export_project_seed(tmp_path):
    env = LocomotionEnv(EnvConfig(robot="g1_23dof", num_envs=1, nthread=1))
    spec = MLPSpec(obs_dim=env.num_obs, action_dim=env.num_actions, hidden_dims=(32, 16), normalize_obs=True,
                   output_affine=True)
    torch.manual_seed(0)
    dims = [env.num_obs, 32, 16, env.num_actions]
    state = {}
    for i in range(3):
        state[f"layers.{i}.weight"] = 0.3 * torch.randn(dims[i + 1], dims[i])
        state[f"layers.{i}.bias"] = 0.1 * torch.randn(dims[i + 1])
    for i in range(2):
        state[f"norms.{i}.weight"], state[f"norms.{i}.bias"] = torch.ones(dims[i + 1]), torch.zeros(dims[i + 1])
    state.update(obs_mean=torch.zeros(env.num_obs), obs_std=torch.ones(env.num_obs),
                 action_scale=torch.full((env.num_actions,), 2.0), action_bias=torch.zeros(env.num_actions))
    s = env.spec
    meta = {"dof_names": list(s.joint_names), "kp": list(s.kp), "kd": list(s.kd),
            "command_ranges": {"lin_vel_x": [-1, 1], "lin_vel_y": [-1, 1], "ang_vel_yaw": [-1, 1]}}
    path = save_seed_checkpoint(tmp_path / "seed.pt", spec, state, meta, env.layout)
    _roundtrip(tmp_path, path, "g1_23dof")


TRAINED_BOX = {"lin_vel_x": [0.0, 2.2], "lin_vel_y": [-0.3, 0.3], "ang_vel_yaw": [-0.5, 0.5]}


def test_export_grown_policy_one_graph(tmp_path, capsys, g1_seed_path):
    cfg = GaitSpanActorConfig(residual_hidden_dims=(32, 16), residual_range=1.0)
    env = LocomotionEnv(EnvConfig(robot="g1_29dof", num_envs=1, nthread=1, wave_scales=cfg.wave_scales))
    seed = SeedPolicy.from_onnx(g1_seed_path, layout=env.layout)
    actor = GaitSpanActor(seed, env.layout, env.num_obs, env.num_actions, cfg)
    with torch.no_grad():  # a residual and memory that are not at their initial values
        for p in actor.parameters():
            p.add_(0.05 * torch.randn_like(p))
    low, high = env.action_bounds
    payload = gaitspan_payload(actor, None, (low, high), seed_file=g1_seed_path, command_ranges=TRAINED_BOX,
                               robot="g1_29dof")
    payload["env"] = {"wave_scales": list(cfg.wave_scales)}
    path = tmp_path / "grown.pt"
    torch.save(payload, path)
    meta = _roundtrip(tmp_path, path, "g1_29dof", cfg.wave_scales)
    assert "wave_phase" in meta["obs_layout"]
    assert json.loads(meta["command_ranges"]) == TRAINED_BOX  # the box it was trained on, not the seed's
    assert json.loads(meta["seed_command_ranges"])["lin_vel_x"] == [-1.0, 1.0]
    assert [e["source"] for e in json.loads(meta["lineage"])] == ["fastsac_g1_29dof.onnx"]

    # A grown policy that does not record its box is refused, naming the probe that records it.
    del payload["command_ranges"]
    torch.save(payload, path)
    assert main(["export", "--policy", str(path), "--robot", "g1_29dof", "--out", str(tmp_path / "x.onnx")]) == 2
    assert "record_trained_command_ranges.py" in capsys.readouterr().err
    payload["env"]["commands"] = {**TRAINED_BOX, "resample_s": 10.0}  # older files: the env's commands
    torch.save(payload, path)
    assert main(["export", "--policy", str(path), "--robot", "g1_29dof", "--out", str(tmp_path / "x.onnx")]) == 0


def test_export_rejects_another_robots_policy(tmp_path, capsys, g1_seed_path):
    assert main(["export", "--policy", str(g1_seed_path), "--robot", "t1_29dof", "--out", str(tmp_path / "x.onnx")]) == 2
    assert "t1_29dof" in capsys.readouterr().err


def test_export_of_a_policy_grown_from_a_grown_seed(tmp_path, g1_seed_path):
    """Stage 2 (grown from a grown policy.pt) goes through the same export and onnxruntime parity as stage 1."""
    from gaitspan.policies.loading import load_grown_seed

    torch.manual_seed(0)
    cfg = GaitSpanActorConfig(residual_hidden_dims=(32, 16), residual_range=1.0)
    env = LocomotionEnv(EnvConfig(robot="g1_29dof", num_envs=1, nthread=1, wave_scales=cfg.wave_scales))
    stage1 = GaitSpanActor(SeedPolicy.from_onnx(g1_seed_path, layout=env.layout), env.layout, env.num_obs,
                           env.num_actions, cfg)
    with torch.no_grad():
        for p in stage1.parameters():
            p.add_(0.05 * torch.randn_like(p))
    bounds = env.action_bounds
    torch.save(gaitspan_payload(stage1, None, bounds, seed_file=g1_seed_path, command_ranges=TRAINED_BOX,
                                robot="g1_29dof"), tmp_path / "stage1.pt")
    grown = load_grown_seed(tmp_path / "stage1.pt")
    scales = cfg.observed_wave_scales(grown.wave_scales)
    stage2 = GaitSpanActor(grown, env.layout, env.layout.dim + 4 * len(scales), env.num_actions, cfg)
    with torch.no_grad():
        for p in stage2.parameters():
            p.add_(0.05 * torch.randn_like(p))
    box = {**TRAINED_BOX, "lin_vel_x": [0.0, 3.0]}
    torch.save(gaitspan_payload(stage2, None, bounds, command_ranges=box, robot="g1_29dof"), tmp_path / "stage2.pt")
    meta = _roundtrip(tmp_path, tmp_path / "stage2.pt", "g1_29dof", scales)
    assert json.loads(meta["obs_dim"]) == 100 + 4 * 16
    assert json.loads(meta["command_ranges"]) == box and json.loads(meta["seed_command_ranges"]) == TRAINED_BOX
    assert [e["source"] for e in json.loads(meta["lineage"])] == ["fastsac_g1_29dof.onnx", "stage1.pt"]
    assert json.loads(meta["seed_wave_scales"]) == list(cfg.scales) == json.loads(meta["query_scales"])
