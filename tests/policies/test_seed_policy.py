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
from gaitspan.cli import main
from gaitspan.policies.seed import (
    FrozenMLP,
    JointMismatchError,
    MLPSpec,
    ObservationSizeError,
    ObsLayout,
    OnnxPolicyError,
    SeedMetadata,
    SeedPolicy,
    UnsupportedOnnxOpError,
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


pytestmark = pytest.mark.usefixtures("single_thread")  # conftest: one torch thread per test


# ------------------------------------------------------------------------------------------- released seeds
@pytest.mark.parametrize("name", SEEDS)
def test_torch_matches_onnxruntime(name):
    path = seed_path(name)
    policy = SeedPolicy.from_onnx(path)
    obs = in_distribution_obs(path, 64)
    reference = onnxruntime_rows(path, obs)
    with torch.no_grad():
        ours = policy(torch.from_numpy(obs)).numpy()
    assert ours.shape == (64, 29)
    assert np.abs(ours - reference).max() < 1e-5
    # The decomposed LayerNorm/SiLU graph was read as Holosoma's actor: 3 hidden layers, normaliser, tanh, affine.
    assert isinstance(policy.actor, FrozenMLP)
    assert policy.actor.spec == MLPSpec(100, 29, (512, 256, 128), "silu", layer_norm=True,
                                        layer_norm_eps=float(np.float32(1e-5)), tanh_output=True,
                                        normalize_obs=True, output_affine=True)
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
    return torch.nn.Sequential(  # exported with one LayerNormalization node per norm (opset 17)
        torch.nn.Linear(19, 32), torch.nn.LayerNorm(32), torch.nn.SiLU(),
        torch.nn.Linear(32, 16), torch.nn.LayerNorm(16), torch.nn.SiLU(), torch.nn.Linear(16, 2), torch.nn.Tanh(),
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


# ------------------------------------------------------------------------------------------- other graphs
def save_graph(path: Path, nodes, inits, in_dim: int = 6, out_dim: int = 4) -> Path:
    """A hand-built graph with batch fixed to 1, like the released seeds."""
    graph = helper.make_graph(
        nodes, "g", [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, in_dim])],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, out_dim])],
        initializer=[numpy_helper.from_array(np.asarray(v, np.float32), k) for k, v in inits.items()],
    )
    opsets = [helper.make_opsetid("", 13), helper.make_opsetid("com.microsoft", 1)]  # the second: a custom-op case
    model = helper.make_model(graph, opset_imports=opsets)
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


def two_layer_inits(rng) -> dict:
    return {"w0": rng.standard_normal((6, 8)), "b0": rng.standard_normal(8), "w1": rng.standard_normal((4, 8)),
            "b1": rng.standard_normal(4), "scale": [0.5, 1.0, 2.0, 4.0]}


@pytest.mark.parametrize("act", ["Relu", "Elu", "Tanh"])
def test_matmul_add_mlp_matches_onnxruntime(tmp_path, act):
    """MatMul + Add, another activation, Gemm, and a scale without bias, read into a FrozenMLP."""
    rng = np.random.default_rng(5)
    path = save_graph(tmp_path / "mlp.onnx", [
        helper.make_node("MatMul", ["x", "w0"], ["h"]),
        helper.make_node("Add", ["h", "b0"], ["a"]),
        helper.make_node(act, ["a"], ["z"]),
        helper.make_node("Identity", ["z"], ["i"]),
        helper.make_node("Gemm", ["i", "w1", "b1"], ["o"], transB=1),
        helper.make_node("Mul", ["o", "scale"], ["y"]),
    ], two_layer_inits(rng))
    policy = SeedPolicy.from_onnx(path)
    spec = policy.actor.spec
    assert (spec.hidden_dims, spec.activation, spec.layer_norm, spec.tanh_output) == ((8,), act.lower(), False, False)
    assert torch.equal(policy.actor.tensor("action_bias"), torch.zeros(4))  # no Add after the scale: bias 0
    x = rng.standard_normal((10, 6)).astype(np.float32)
    with torch.no_grad():
        out = policy(torch.from_numpy(x)).numpy()
    assert out.shape == (10, 4)
    assert np.abs(out - onnxruntime_rows(path, x)).max() < 1e-5


def relu_chain(extra: list, mid: str = "z") -> list:
    return [helper.make_node("MatMul", ["x", "w0"], ["h"]), helper.make_node("Add", ["h", "b0"], ["a"]),
            helper.make_node("Relu", ["a"], ["z"]), *extra,
            helper.make_node("Gemm", [mid, "w1", "b1"], ["y"], transB=1)]


@pytest.mark.parametrize("nodes, error, message", [
    ([helper.make_node("Sin", ["x"], ["y"], name="wave")], UnsupportedOnnxOpError,
     r"ONNX op 'Sin' \(node 'wave'\) is not supported"),
    ([helper.make_node("Gelu", ["x"], ["y"], name="g", domain="com.microsoft")], UnsupportedOnnxOpError,
     r"ONNX op 'com\.microsoft::Gelu' \(node 'g'\) is not supported"),
    (relu_chain([helper.make_node("Elu", ["z"], ["e"])], mid="e"), OnnxPolicyError,  # two activations in a row
     r"not an MLP actor GaitSpan can load: unexpected act after layer 0"),
    (relu_chain([helper.make_node("Add", ["z", "a"], ["r"])], mid="r"), OnnxPolicyError,  # a skip connection
     r"not an MLP actor GaitSpan can load: 'a' feeds \['Add', 'Relu'\]"),
])
def test_graphs_that_are_not_mlp_actors_fail_clearly(tmp_path, nodes, error, message):
    path = save_graph(tmp_path / "odd.onnx", nodes, two_layer_inits(np.random.default_rng(0)),
                      out_dim=4 if len(nodes) > 2 else 6)
    with pytest.raises(error, match=message) as caught:
        SeedPolicy.from_onnx(path)
    assert isinstance(caught.value, GaitSpanError) and caught.value.args[0].startswith("odd.onnx: ")


def test_mixed_hidden_activations_are_refused(tmp_path):
    net = torch.nn.Sequential(torch.nn.Linear(5, 8), torch.nn.ReLU(), torch.nn.Linear(8, 8), torch.nn.ELU(),
                              torch.nn.Linear(8, 2))
    path = export_onnx(net, tmp_path / "mixed.onnx", obs_dim=5, metadata={})
    with pytest.raises(OnnxPolicyError, match=r"hidden layers must share one activation, found \['relu', 'elu'\]"):
        SeedPolicy.from_onnx(path)


def test_text_file_named_onnx_is_one_clear_error(assets, tmp_path, capsys):
    bad = tmp_path / "notes.onnx"
    bad.write_text("this is a text file, not a model\n")
    with pytest.raises(OnnxPolicyError, match=r"cannot read ONNX model .*notes\.onnx: a text file, not an ONNX model$"):
        SeedPolicy.from_onnx(bad)
    assert main(["eval", "--robot", "g1_29dof", "--policy", str(bad), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "cannot read ONNX model" in err[0]


def test_external_data_is_refused_before_any_file_is_opened(tmp_path):
    rng = np.random.default_rng(2)
    path = save_graph(tmp_path / "ext.onnx", relu_chain([]), two_layer_inits(rng))
    model = onnx.load(str(path))
    onnx.save_model(model, str(path), save_as_external_data=True, location="weights.bin", size_threshold=0)
    assert (tmp_path / "weights.bin").exists()
    with pytest.raises(OnnxPolicyError, match=r"ext\.onnx: tensors in external data files are not supported"):
        SeedPolicy.from_onnx(path)
    # A location outside the model's folder is refused the same way: the loader never follows it.
    model = onnx.load(str(path), load_external_data=False)
    for tensor in model.graph.initializer:
        for entry in tensor.external_data:
            if entry.key == "location":
                entry.value = "../../../etc/passwd"
    onnx.save_model(model, str(path))
    with pytest.raises(OnnxPolicyError, match="external data"):
        SeedPolicy.from_onnx(path)
