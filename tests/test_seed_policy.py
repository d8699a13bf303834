"""The frozen seed: ONNX -> torch equivalence, batching, freezing, interface errors, layout, export round trip."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch
from onnx import TensorProto, helper, numpy_helper

from gaitspan.assets import MissingAssetError, find_asset
from gaitspan.errors import GaitSpanError
from gaitspan.policies.onnx_torch import OnnxModule, UnsupportedOnnxOpError
from gaitspan.policies.seed import (
    FrozenMLP,
    JointMismatchError,
    MLPSpec,
    ObservationSizeError,
    ObsLayout,
    SeedMetadata,
    SeedPolicy,
    export_onnx,
    save_seed_checkpoint,
)

SEEDS = ["fastsac_g1_29dof.onnx", "fastsac_t1_29dof.onnx"]


def seed_path(name: str) -> Path:
    try:
        return find_asset(f"seeds/holosoma/{name}")
    except MissingAssetError as err:
        pytest.skip(str(err))


def onnxruntime_rows(path: Path, obs: np.ndarray) -> np.ndarray:
    """The reference: onnxruntime, one row at a time (the released graphs fix the batch to 1)."""
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    name = session.get_inputs()[0].name
    return np.concatenate([session.run(None, {name: obs[i : i + 1]})[0] for i in range(len(obs))])


def in_distribution_obs(path: Path, n: int, seed: int = 0) -> np.ndarray:
    """Observations that are unit-normal after the seed's baked-in normaliser (Sub mean, Div std)."""
    inits = {t.name: numpy_helper.to_array(t) for t in onnx.load(str(path)).graph.initializer}
    mean = inits["obs_normalizer._mean"]
    std = next(v for k, v in inits.items() if k.startswith("onnx::Div"))
    return (mean + std * np.random.default_rng(seed).standard_normal((n, mean.shape[-1]))).astype(np.float32)


@pytest.fixture(autouse=True)
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


# ------------------------------------------------------------------------------------------- released seeds
@pytest.mark.parametrize("name", SEEDS)
def test_torch_matches_onnxruntime(name):
    path = seed_path(name)
    policy = SeedPolicy.from_onnx(path)
    obs = in_distribution_obs(path, 64)
    reference = onnxruntime_rows(path, obs)
    with torch.no_grad():
        ours = policy(torch.from_numpy(obs)).numpy()
        unfused = OnnxModule(onnx.load(str(path)), fuse=False)(torch.from_numpy(obs)).numpy()
    assert ours.shape == (64, 29)
    assert np.abs(ours - reference).max() < 1e-5
    assert np.abs(unfused - reference).max() < 1e-5  # the op-by-op path, without LayerNorm/SiLU fusion
    # Far outside the training distribution float32 rounding (x action_scale up to 14) dominates, but no more.
    wild = np.random.default_rng(1).standard_normal((16, 100)).astype(np.float32) * 3.0
    with torch.no_grad():
        assert np.abs(policy(torch.from_numpy(wild)).numpy() - onnxruntime_rows(path, wild)).max() < 5e-4


@pytest.mark.parametrize("name", SEEDS)
def test_batched_forward_and_metadata(name):
    path = seed_path(name)
    policy = SeedPolicy.from_onnx(path)
    obs = torch.from_numpy(in_distribution_obs(path, 300, seed=2))
    with torch.no_grad():
        batch = policy(obs)
        single = policy(obs[:1])
        stacked = policy(obs.reshape(3, 100, 100))  # leading dims, e.g. K phase scales x N envs
    assert batch.shape == (300, 29) and single.shape == (1, 29) and stacked.shape == (3, 100, 29)
    assert torch.allclose(single[0], batch[0], atol=1e-5)
    assert torch.allclose(stacked.reshape(300, 29), batch, atol=1e-5)
    meta = policy.metadata
    assert (meta.obs_dim, meta.action_dim) == (100, 29)
    assert len(meta.dof_names) == len(meta.kp) == len(meta.kd) == 29
    assert meta.command_ranges["lin_vel_x"] == (-1.0, 1.0)
    assert torch.equal(meta.command_bounds(), torch.tensor([[-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]]))


def test_seed_is_frozen():
    policy = SeedPolicy.from_onnx(seed_path(SEEDS[0]))
    container = torch.nn.ModuleDict({"seed": policy, "head": torch.nn.Linear(3, 3)})
    container.requires_grad_(True)
    container.train()
    assert list(policy.parameters()) == []  # nothing an optimiser over the composed actor could pick up
    assert len(list(policy.buffers())) > 0
    assert not any(b.requires_grad for b in policy.buffers())
    assert policy.training is False and all(not m.training for m in policy.modules())
    obs = torch.zeros(4, 100, requires_grad=True)
    policy(obs).sum().backward()  # gradients may flow to the input, never into the seed
    assert obs.grad is not None and not any(b.grad is not None for b in policy.buffers())
    # A torch actor handed in with parameters is frozen too.
    wrapped = SeedPolicy(torch.nn.Linear(100, 29), SeedMetadata(source="linear.pt", obs_dim=100, action_dim=29))
    assert list(wrapped.parameters()) == [] and not any(b.requires_grad for b in wrapped.buffers())


def test_wrong_observation_width():
    policy = SeedPolicy.from_onnx(seed_path(SEEDS[0]))
    message = r"^policy fastsac_g1_29dof\.onnx expects observations of size 100, got 97$"
    with pytest.raises(ObservationSizeError, match=message):
        policy(torch.zeros(8, 97))
    assert issubclass(ObservationSizeError, ValueError) and issubclass(ObservationSizeError, GaitSpanError)


def test_check_robot():
    policy = SeedPolicy.from_onnx(seed_path(SEEDS[0]))
    names = list(policy.metadata.dof_names)
    policy.check_robot(names, "g1_29dof")  # the same joints in the same order: fine
    too_few = r"policy fastsac_g1_29dof\.onnx expects 29 joints \(left_hip_pitch_joint, .*\) but robot g1_23dof has 23$"
    with pytest.raises(JointMismatchError, match=too_few):
        policy.check_robot(names[:23], "g1_23dof")
    swapped = names[:]
    swapped[3], swapped[4] = swapped[4], swapped[3]
    reordered = r"joint 3 is 'left_knee_joint' .* 'left_ankle_pitch_joint' \(same joints, different order\)"
    with pytest.raises(JointMismatchError, match=reordered):
        policy.check_robot(swapped, "g1_29dof")


# ------------------------------------------------------------------------------------------- observation layout
def test_g1_layout_slices():
    layout = ObsLayout.for_seed(29, ang_vel_scale=0.25, dof_vel_scale=0.05)
    assert layout.dim == 100
    expected = {
        "actions": (0, 29), "base_ang_vel": (29, 32), "command_ang_vel": (32, 33), "command_lin_vel": (33, 35),
        "cos_phase": (35, 37), "dof_pos": (37, 66), "dof_vel": (66, 95), "projected_gravity": (95, 98),
        "sin_phase": (98, 100),
    }
    assert [t.name for t in layout.terms] == list(expected)
    assert {k: (s.start, s.stop) for k, s in layout.slices.items()} == expected
    assert (layout.scale("base_ang_vel"), layout.scale("dof_vel"), layout.scale("dof_pos")) == (0.25, 0.05, 1.0)
    assert ObsLayout.from_dict(layout.to_dict()) == layout
    small = ObsLayout.for_seed(2, 1.0, 0.1)  # 3 * 2 + 13
    assert small.dim == 19 and small.slice("sin_phase") == slice(17, 19)


def test_build_puts_scaled_values_in_place():
    layout = ObsLayout.for_seed(2, ang_vel_scale=0.25, dof_vel_scale=0.05)
    obs = layout.build(
        actions=torch.tensor([[1.0, -2.0]]),
        base_ang_vel=torch.tensor([[4.0, 8.0, -12.0]]),
        command=torch.tensor([[0.7, -0.3, 0.5]]),  # vx, vy, yaw rate
        phase=torch.tensor([[0.0, math.pi / 2]]),
        dof_pos_rel=torch.tensor([[0.1, 0.2]]),
        dof_vel=torch.tensor([[20.0, -40.0]]),
        projected_gravity=torch.tensor([[0.0, 0.0, -1.0]]),
    )
    expected = torch.tensor([[
        1.0, -2.0,  # actions
        1.0, 2.0, -3.0,  # base_ang_vel * 0.25
        0.5,  # command_ang_vel (yaw)
        0.7, -0.3,  # command_lin_vel
        1.0, 0.0,  # cos_phase
        0.1, 0.2,  # dof_pos
        1.0, -2.0,  # dof_vel * 0.05
        0.0, 0.0, -1.0,  # projected_gravity
        0.0, 1.0,  # sin_phase
    ]])
    assert obs.shape == (1, 19)
    assert torch.allclose(obs, expected, atol=1e-6)


def test_with_phase_and_with_command():
    layout = ObsLayout.for_seed(29, 0.25, 0.05)
    obs = torch.randn(5, 100)
    phases = torch.tensor([0.0, 1.0, 2.0]).reshape(3, 1, 1).expand(3, 5, 2)  # K = 3 scales, broadcast over envs
    swapped = layout.with_phase(obs, phases)
    assert swapped.shape == (3, 5, 100)
    keep = torch.ones(100, dtype=torch.bool)
    keep[35:37] = keep[98:100] = False
    assert torch.equal(swapped[..., keep], obs[..., keep].expand(3, 5, -1))
    assert torch.allclose(swapped[2, :, 98:100], torch.full((5, 2), math.sin(2.0)))
    assert torch.allclose(swapped[2, :, 35:37], torch.full((5, 2), math.cos(2.0)))
    before = obs.clone()
    commanded = layout.with_command(obs, torch.tensor([1.0, -0.5, 0.25]).expand(5, 3))
    assert torch.equal(obs, before)  # the input is not modified
    assert torch.equal(commanded[:, 33:35], torch.tensor([1.0, -0.5]).expand(5, 2))
    assert torch.equal(commanded[:, 32], torch.full((5,), 0.25))
    keep[:] = True
    keep[32:35] = False
    assert torch.equal(commanded[:, keep], obs[:, keep])


# ------------------------------------------------------------------------------------------- export and checkpoints
def small_mlp() -> torch.nn.Module:
    torch.manual_seed(0)
    return torch.nn.Sequential(
        torch.nn.Linear(19, 32), torch.nn.LayerNorm(32), torch.nn.SiLU(),
        torch.nn.Linear(32, 16), torch.nn.ELU(), torch.nn.Linear(16, 2), torch.nn.Tanh(),
    )


@pytest.mark.parametrize("dynamic_batch", [False, True])
def test_export_onnx_round_trip(tmp_path, dynamic_batch):
    net = small_mlp()
    metadata = {"dof_names": ["a_joint", "b_joint"], "kp": [40.0, 20.0], "kd": [2.0, 1.0],
                "command_ranges": {"lin_vel_x": [-2.0, 2.0]}, "note": "grown", "gait_period": 0.8}
    path = export_onnx(net, tmp_path / "small.onnx", obs_dim=19, metadata=metadata, dynamic_batch=dynamic_batch)
    model = onnx.load(str(path))
    assert [i.name for i in model.graph.input] == ["actor_obs"] and [o.name for o in model.graph.output] == ["action"]
    props = {p.key: p.value for p in model.metadata_props}
    assert props["dof_names"] == '["a_joint", "b_joint"]' and props["note"] == "grown"
    policy = SeedPolicy.from_onnx(path)
    obs = torch.randn(50, 19)
    with torch.no_grad():
        assert (policy(obs) - net(obs)).abs().max() < 1e-5
    meta = policy.metadata
    assert meta.dof_names == ("a_joint", "b_joint") and meta.kp == (40.0, 20.0) and meta.kd == (2.0, 1.0)
    assert meta.command_ranges == {"lin_vel_x": (-2.0, 2.0)} and meta.extra == {"note": "grown", "gait_period": 0.8}
    assert policy.metadata.command_bounds()[1, 0] == 2.0 and math.isinf(policy.metadata.command_bounds()[1, 2])


def test_policy_export_keeps_layout_and_works_in_onnxruntime(tmp_path):
    layout = ObsLayout.for_seed(2, 0.25, 0.05)
    policy = SeedPolicy(small_mlp(), SeedMetadata(source="small.pt", obs_dim=19, action_dim=2), layout)
    path = policy.export_onnx(tmp_path / "p.onnx", extra_metadata={"stage": 1}, dynamic_batch=True)
    obs = np.random.default_rng(3).standard_normal((7, 19)).astype(np.float32)
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    with torch.no_grad():
        assert np.abs(session.run(None, {"actor_obs": obs})[0] - policy(torch.from_numpy(obs)).numpy()).max() < 1e-5
    reloaded = SeedPolicy.from_onnx(path)
    assert reloaded.layout == layout and reloaded.metadata.extra == {"stage": 1}


def test_released_seed_reexport_runs_batched_in_onnxruntime(tmp_path):
    path = seed_path(SEEDS[0])
    policy = SeedPolicy.from_onnx(path, layout=ObsLayout.for_seed(29, 0.25, 0.05))
    batched = policy.export_onnx(tmp_path / "g1_batched.onnx", dynamic_batch=True)
    obs = in_distribution_obs(path, 32, seed=6)
    session = ort.InferenceSession(str(batched), providers=["CPUExecutionProvider"])
    assert np.abs(session.run(None, {"actor_obs": obs})[0] - onnxruntime_rows(path, obs)).max() < 1e-5
    assert SeedPolicy.from_onnx(batched).metadata.dof_names == policy.metadata.dof_names


def test_missing_dof_names_falls_back_to_robot_order(tmp_path):
    path = export_onnx(small_mlp(), tmp_path / "bare.onnx", obs_dim=19, metadata={})
    policy = SeedPolicy.from_onnx(path)
    assert policy.metadata.dof_names is None and not policy.has_layout
    with pytest.raises(ValueError, match="no observation layout"):
        policy.layout
    with pytest.warns(UserWarning, match="no dof_names"):
        policy.check_robot(["x", "y"], "toy")
    assert policy.metadata.dof_names == ("x", "y")
    with pytest.raises(JointMismatchError, match=r"expects 2 joints \(x, y\) but robot other has 3"):
        policy.check_robot(["x", "y", "z"], "other")


def test_checkpoint_reproduces_released_seed(tmp_path):
    """The checkpoint MLP format can hold Holosoma's actor: rebuild it from the ONNX weights, compare."""
    path = seed_path(SEEDS[1])
    inits = {t.name: torch.from_numpy(numpy_helper.to_array(t).copy()) for t in onnx.load(str(path)).graph.initializer}
    state = {"obs_mean": inits["obs_normalizer._mean"][0], "obs_std": inits["onnx::Div_86"][0],
             "action_scale": inits["actor.action_scale"], "action_bias": inits["actor.action_bias"],
             "layers.3.weight": inits["actor.fc_mu.0.weight"], "layers.3.bias": inits["actor.fc_mu.0.bias"]}
    for i, (linear, norm) in enumerate([(0, 1), (3, 4), (6, 7)]):
        for part in ("weight", "bias"):
            state[f"layers.{i}.{part}"] = inits[f"actor.net.{linear}.{part}"]
            state[f"norms.{i}.{part}"] = inits[f"actor.net.{norm}.{part}"]
    spec = MLPSpec(100, 29, (512, 256, 128), "silu", layer_norm=True, tanh_output=True,
                   normalize_obs=True, output_affine=True)
    onnx_seed = SeedPolicy.from_onnx(path)
    layout = ObsLayout.for_seed(29, 1.0, 0.1)
    ckpt = save_seed_checkpoint(tmp_path / "seed.pt", spec, state, onnx_seed.metadata.to_dict(), layout)
    loaded = SeedPolicy.from_checkpoint(ckpt)
    assert isinstance(loaded.actor, FrozenMLP) and list(loaded.parameters()) == []
    assert loaded.layout == layout and loaded.metadata.dof_names == onnx_seed.metadata.dof_names
    obs = torch.from_numpy(in_distribution_obs(path, 64, seed=4))
    with torch.no_grad():
        assert (loaded(obs) - onnx_seed(obs)).abs().max() < 1e-5
    del state["norms.0.bias"]
    with pytest.raises(ValueError, match=r"missing \['norms.0.bias'\]"):
        FrozenMLP(spec, state)


# ------------------------------------------------------------------------------------------- other ops
def test_common_ops_match_onnxruntime(tmp_path):
    """A hand-built graph with the ops beyond the seeds' set, with batch fixed to 1, against onnxruntime."""
    rng = np.random.default_rng(5)
    w = numpy_helper.from_array(rng.standard_normal((6, 8)).astype(np.float32), "w")
    shape = numpy_helper.from_array(np.array([1, 2, 4], dtype=np.int64), "shape")
    axes = numpy_helper.from_array(np.array([1], dtype=np.int64), "axes")
    lo = numpy_helper.from_array(np.array(-0.5, np.float32), "lo")
    hi = numpy_helper.from_array(np.array(0.7, np.float32), "hi")
    nodes = [
        helper.make_node("MatMul", ["x", "w"], ["h"]),
        helper.make_node("Elu", ["h"], ["e"], alpha=0.5),
        helper.make_node("Relu", ["h"], ["r"]),
        helper.make_node("Softplus", ["h"], ["sp"]),
        helper.make_node("Neg", ["sp"], ["n"]),
        helper.make_node("Exp", ["n"], ["ex"]),
        helper.make_node("Clip", ["e", "lo", "hi"], ["c"]),
        helper.make_node("Identity", ["c"], ["i"]),
        helper.make_node("Reshape", ["i", "shape"], ["rs"]),
        helper.make_node("ReduceMean", ["rs"], ["m"], axes=[1], keepdims=0),  # opset 13: axes attribute
        helper.make_node("Unsqueeze", ["m", "axes"], ["u"]),
        helper.make_node("Squeeze", ["u", "axes"], ["sq"]),
        helper.make_node("Concat", ["sq", "r", "ex"], ["y"], axis=-1),
    ]
    graph = helper.make_graph(
        nodes, "ops", [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 6])],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 20])], initializer=[w, shape, axes, lo, hi],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    onnx.checker.check_model(model)
    onnx.save(model, str(tmp_path / "ops.onnx"))
    x = rng.standard_normal((10, 6)).astype(np.float32)
    out = SeedPolicy.from_onnx(tmp_path / "ops.onnx")(torch.from_numpy(x)).numpy()
    assert out.shape == (10, 20)
    assert np.abs(out - onnxruntime_rows(tmp_path / "ops.onnx", x)).max() < 1e-5


def test_unsupported_op_is_named():
    graph = helper.make_graph(
        [helper.make_node("Sin", ["x"], ["y"], name="wave")], "g",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 3])],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 3])],
    )
    with pytest.raises(UnsupportedOnnxOpError, match=r"ONNX op 'Sin' \(node 'wave'\) is not supported"):
        OnnxModule(helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)]))
