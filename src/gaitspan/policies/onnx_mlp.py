"""Read an ONNX MLP actor as `MLPSpec` fields plus weights; write a torch actor to ONNX like the released seeds.

The released seeds and the project's own exports are plain MLPs:
    [Sub mean -> Div std] -> (Gemm [-> LayerNorm] -> activation) per hidden layer -> Gemm [-> Tanh] [-> Mul] [-> Add]
Exporters write LayerNorm as one LayerNormalization node or decomposed (ReduceMean, Sub, Pow, ReduceMean, Add eps,
Sqrt, Div [, Mul, Add]), SiLU as x * Sigmoid(x), and a Linear as Gemm or MatMul + Add. `read_onnx_mlp` follows that
chain from the input and lifts the weights, so a seed runs as a `FrozenMLP` on any batch size (the released graphs
fix the batch to 1). Any other graph fails with one `OnnxPolicyError` naming what it cannot read.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import onnx
import torch
from onnx import numpy_helper
from torch import nn

from gaitspan.errors import GaitSpanError, input_file_problem, unreadable_reason

SUPPORTED_OPS = (
    "Add", "Concat", "Constant", "Div", "Elu", "Gemm", "Identity", "LayerNormalization", "MatMul", "Mul", "Pow",
    "ReduceMean", "Relu", "Sigmoid", "Slice", "Sqrt", "Sub", "Tanh",
)


class OnnxPolicyError(GaitSpanError, ValueError):
    """An ONNX file GaitSpan cannot load as a policy (unreadable, external data, not an MLP actor)."""


class UnsupportedOnnxOpError(OnnxPolicyError):
    """The graph uses an op outside `SUPPORTED_OPS`."""


class GrownOnnxPolicyError(OnnxPolicyError):
    """An exported grown GaitSpan policy: a deployment graph (seed, waves, memory, residual), not an MLP to lift."""


@dataclass
class OnnxMLP:
    """An MLP lifted out of an ONNX graph: `MLPSpec` arguments, the `FrozenMLP` state dict and the file's metadata."""
    spec: dict[str, Any]  # MLPSpec keyword arguments
    state_dict: dict[str, torch.Tensor]  # FrozenMLP state dict
    metadata: dict[str, Any]  # metadata props, JSON-decoded


def load_onnx_model(path: str | Path) -> onnx.ModelProto:
    """The model at `path`, checked: readable, self-contained (no external data), only `SUPPORTED_OPS`."""
    problem = input_file_problem(path)
    if problem is not None:
        raise OnnxPolicyError(f"ONNX model {problem}")
    try:
        model = onnx.load(str(path), load_external_data=False)  # never open files the model names
    except Exception:  # a text or truncated file: protobuf's DecodeError, worded from the file's bytes instead
        raise OnnxPolicyError(f"cannot read ONNX model {path}: {unreadable_reason(path, 'onnx')}") from None
    if not model.graph.node or not model.graph.output:
        why = "the file is empty (0 bytes)" if Path(path).stat().st_size == 0 else "an ONNX model without a graph"
        raise OnnxPolicyError(f"cannot read ONNX model {path}: {why}")
    source = Path(path).name
    tensors = [*model.graph.initializer, *(a.t for n in model.graph.node for a in n.attribute if a.HasField("t"))]
    if any(t.data_location == onnx.TensorProto.EXTERNAL for t in tensors):
        raise OnnxPolicyError(f"{source}: tensors in external data files are not supported (save it as one file)")
    props = {p.key: p.value for p in model.metadata_props}
    if "gaitspan_actor_config" in props:  # written by GaitSpanPolicy.export_onnx
        exported_from = props.get("source", "policy.pt")
        raise GrownOnnxPolicyError(
            f"{source} is a grown GaitSpan policy exported for deployment; GaitSpan reads back only MLP graphs, so "
            f"pass the .pt it was exported from (its metadata names {exported_from})"
        )
    for node in model.graph.node:
        if node.domain not in ("", "ai.onnx") or node.op_type not in SUPPORTED_OPS:
            op = node.op_type if node.domain in ("", "ai.onnx") else f"{node.domain}::{node.op_type}"
            raise UnsupportedOnnxOpError(
                f"{source}: ONNX op '{op}' (node '{node.name}') is not supported; GaitSpan loads MLP actors "
                f"made of {', '.join(SUPPORTED_OPS)}"
            )
    return model


def read_onnx_mlp(path: str | Path) -> OnnxMLP:
    """The MLP actor of the ONNX file at ``path`` (`load_onnx_model`'s checks first); OnnxPolicyError if the graph is
    none."""
    model = load_onnx_model(path)
    graph = _Graph(model, Path(path).name)
    spec, state = _assemble(graph.walk(), graph.obs_dim, graph.fail)
    metadata = parse_metadata({p.key: p.value for p in model.metadata_props})
    return OnnxMLP(spec, state, metadata)


# ------------------------------------------------------------------------------------------ graph -> tokens
class _Graph:
    """Follows the single chain of nodes from the graph input to its output, one token per layer part."""

    def __init__(self, model: onnx.ModelProto, source: str) -> None:
        self.source = source
        g = model.graph
        self.consts = {t.name: numpy_helper.to_array(t) for t in g.initializer}
        for node in g.node:
            if node.op_type == "Constant":
                if [a.name for a in node.attribute] != ["value"]:
                    raise self.fail(f"Constant node '{node.name}' must hold one tensor ('value')")
                self.consts[node.output[0]] = numpy_helper.to_array(node.attribute[0].t)
        self.nodes = [n for n in g.node if n.op_type != "Constant"]
        inputs = [i for i in g.input if i.name not in self.consts]  # old exports list initializers as inputs
        if len(inputs) != 1 or len(g.output) != 1:
            raise self.fail(f"expected one input and one output, found {[i.name for i in inputs]} -> "
                            f"{[o.name for o in g.output]}")
        dims = inputs[0].type.tensor_type.shape.dim
        if len(dims) != 2 or dims[1].dim_value <= 0:
            shape = [d.dim_value or d.dim_param or "?" for d in dims]
            raise OnnxPolicyError(f"{source}: input '{inputs[0].name}' must be [batch, obs_dim], got {shape}")
        self.input, self.output, self.obs_dim = inputs[0].name, g.output[0].name, dims[1].dim_value
        self.readers: dict[str, list[onnx.NodeProto]] = {}
        for node in self.nodes:
            for name in node.input:
                if name and name not in self.consts:
                    self.readers.setdefault(name, []).append(node)
        self.taken: set[str] = set()  # output names of the nodes already on the chain

    def fail(self, why: str) -> OnnxPolicyError:
        return OnnxPolicyError(f"{self.source}: not an MLP actor GaitSpan can load: {why}")

    def const(self, node: onnx.NodeProto, i: int) -> np.ndarray | None:
        if i >= len(node.input) or not node.input[i]:
            return None
        if node.input[i] not in self.consts:
            raise self.fail(f"input {i} of {node.op_type} node '{node.name}' must be a constant")
        return self.consts[node.input[i]]

    def other_const(self, node: onnx.NodeProto, x: str) -> np.ndarray:
        """The constant operand of a binary op whose other operand is the chain's tensor `x`."""
        return self.const(node, 1 if node.input[0] == x else 0)

    def next(self, x: str, op: str) -> onnx.NodeProto:
        found = self.readers.get(x, [])
        if len(found) != 1 or found[0].op_type != op:
            raise self.fail(f"expected '{x}' to feed one {op} node, found {[n.op_type for n in found]}")
        return self.take(found[0])

    def take(self, node: onnx.NodeProto) -> onnx.NodeProto:
        if node.output[0] in self.taken:
            raise self.fail(f"node '{node.name}' is reached twice")
        self.taken.add(node.output[0])
        return node

    def walk(self) -> list[tuple]:
        x, width, tokens = self.input, self.obs_dim, []
        while x != self.output:
            found = self.readers.get(x, [])
            ops = sorted(n.op_type for n in found)
            if ops == ["Mul", "Sigmoid"]:  # SiLU: x * sigmoid(x)
                sigmoid = self.take(next(n for n in found if n.op_type == "Sigmoid"))
                mul = self.take(next(n for n in found if n.op_type == "Mul"))
                if sorted(mul.input) != sorted([x, sigmoid.output[0]]):
                    raise self.fail(f"Mul node '{mul.name}' is not x * Sigmoid(x)")
                tokens.append(("act", "silu"))
                x = mul.output[0]
                continue
            if ops == ["ReduceMean", "Sub"]:  # decomposed LayerNorm
                x, eps = self._decomposed_layer_norm(x, found)
                tokens.append(("norm", None, None, eps))
                continue
            if len(found) != 1:
                raise self.fail(f"'{x}' feeds {ops or 'nothing'}; expected one chain of layers")
            node = self.take(found[0])
            attrs = {a.name: onnx.helper.get_attribute_value(a) for a in node.attribute}
            if node.op_type in ("Sub", "Div", "Mul", "Add"):
                if node.op_type in ("Sub", "Div") and node.input[0] != x:
                    raise self.fail(f"{node.op_type} node '{node.name}' must take the chain's tensor first")
                tokens.append((node.op_type.lower(), self.other_const(node, x)))
            elif node.op_type == "Gemm":
                if attrs.get("transA", 0) or attrs.get("alpha", 1.0) != 1.0 or attrs.get("beta", 1.0) != 1.0:
                    raise self.fail(f"Gemm node '{node.name}' has transA, alpha or beta")
                weight = self.const(node, 1)
                tokens.append(("linear", weight if attrs.get("transB", 0) else weight.T, self.const(node, 2)))
            elif node.op_type == "MatMul":
                tokens.append(("linear", self.const(node, 1).T, None))  # its bias is the next Add
            elif node.op_type == "LayerNormalization":
                if attrs.get("axis", -1) not in (-1, 1):
                    raise self.fail(f"LayerNormalization node '{node.name}' does not normalise the last axis")
                tokens.append(("norm", self.const(node, 1), self.const(node, 2), float(attrs.get("epsilon", 1e-5))))
            elif node.op_type in ("Tanh", "Relu") or (node.op_type == "Elu" and attrs.get("alpha", 1.0) == 1.0):
                tokens.append(("act", node.op_type.lower()))
            elif node.op_type == "Slice" and self._keeps_all(node, width):
                pass  # the seeds slice their whole observation (one term group): nothing to do
            elif node.op_type == "Identity" or (node.op_type == "Concat" and len(node.input) == 1):
                pass
            else:
                raise self.fail(f"{node.op_type} node '{node.name}' where an MLP layer part was expected")
            if node.op_type in ("Gemm", "MatMul"):
                width = tokens[-1][1].shape[0]
            x = node.output[0]
        stray = [f"{n.op_type} '{n.name}'" for n in self.nodes if n.output[0] not in self.taken]
        if stray:
            raise self.fail(f"nodes off the input-to-output chain: {', '.join(stray)}")
        return tokens

    def _decomposed_layer_norm(self, x: str, found: list[onnx.NodeProto]) -> tuple[str, float]:
        """(x - mean(x)) / sqrt(mean((x - mean(x))^2) + eps): returns the Div output and eps."""
        mean = self.take(next(n for n in found if n.op_type == "ReduceMean"))
        centred = self.take(next(n for n in found if n.op_type == "Sub"))
        if list(centred.input) != [x, mean.output[0]] or not self._mean_last_axis(mean):
            raise self.fail(f"Sub node '{centred.name}' is not x - mean(x) over the last axis")
        d = centred.output[0]
        readers = {n.op_type: n for n in self.readers.get(d, [])}
        if sorted(readers) != ["Div", "Pow"]:
            raise self.fail(f"'{d}' feeds {sorted(readers)}; expected the Pow and Div of a LayerNorm")
        square, div = self.take(readers["Pow"]), self.take(readers["Div"])
        variance = self.next(square.output[0], "ReduceMean")
        add_eps = self.next(variance.output[0], "Add")
        sqrt = self.next(add_eps.output[0], "Sqrt")
        eps = self.other_const(add_eps, variance.output[0])
        exponent = self.const(square, 1)
        if (square.input[0] != d or exponent is None or exponent.size != 1 or float(exponent) != 2.0
                or not self._mean_last_axis(variance) or eps.size != 1 or list(div.input) != [d, sqrt.output[0]]):
            raise self.fail(f"nodes after '{d}' are not a LayerNorm")
        return div.output[0], float(eps)

    def _mean_last_axis(self, node: onnx.NodeProto) -> bool:
        attrs = {a.name: onnx.helper.get_attribute_value(a) for a in node.attribute}
        axes = attrs.get("axes")  # an attribute before opset 18, an input from 18
        if axes is None and len(node.input) > 1:
            axes = self.const(node, 1).tolist()
        return list(axes or []) in ([-1], [1]) and attrs.get("keepdims", 1) == 1

    def _keeps_all(self, node: onnx.NodeProto, width: int) -> bool:
        starts, ends, axes, steps = (self.const(node, i) for i in range(1, 5))
        if starts is None or ends is None:
            return False
        axes = [-1] if axes is None else axes.tolist()
        steps = [1] if steps is None else steps.tolist()
        ends = ends.reshape(-1).tolist()
        return starts.reshape(-1).tolist() == [0] and axes in ([-1], [1]) and steps == [1] and ends[:1] >= [width]


# ------------------------------------------------------------------------------------------ tokens -> MLPSpec
def _assemble(tokens: list[tuple], obs_dim: int, fail) -> tuple[dict[str, Any], dict[str, torch.Tensor]]:
    """Parse [sub div] (linear [add] [norm [mul add]] [act])+ [mul] [add] into MLPSpec fields and a state dict."""
    pos = 0

    def take(kind: str) -> tuple | None:
        nonlocal pos
        if pos < len(tokens) and tokens[pos][0] == kind:
            pos += 1
            return tokens[pos - 1]
        return None

    def vector(value: np.ndarray | None, size: int, fill: float, what: str) -> torch.Tensor:
        if value is None:
            return torch.full((size,), fill)
        value = np.asarray(value, dtype=np.float32).reshape(-1)
        if value.size not in (1, size):
            raise fail(f"{what} has {value.size} values, expected {size}")
        return torch.from_numpy(np.broadcast_to(value, (size,)).copy())

    state: dict[str, torch.Tensor] = {}
    mean, std = take("sub"), take("div")
    if (mean is None) != (std is None):
        raise fail("an observation normaliser must be Sub(mean) then Div(std)")
    if mean is not None:
        state["obs_mean"], state["obs_std"] = vector(mean[1], obs_dim, 0.0, "mean"), vector(std[1], obs_dim, 1.0, "std")
    dims, norms, acts = [obs_dim], [], []
    while (linear := take("linear")) is not None:
        i, weight = len(dims) - 1, np.asarray(linear[1], dtype=np.float32)
        if weight.ndim != 2 or weight.shape[1] != dims[-1]:
            raise fail(f"layer {i} weight has shape {list(weight.shape)}, expected [*, {dims[-1]}]")
        dims.append(weight.shape[0])
        bias = linear[2] if linear[2] is not None else (take("add") or (None, None))[1]
        state[f"layers.{i}.weight"] = torch.from_numpy(weight.copy())
        state[f"layers.{i}.bias"] = vector(bias, dims[-1], 0.0, f"layer {i} bias")
        norm = take("norm")
        if norm is not None:
            scale, shift = norm[1:3]
            if scale is None:  # decomposed: the affine part follows as Mul, Add
                scale, shift = (take("mul") or (None, None))[1], (take("add") or (None, None))[1]
            state[f"norms.{i}.weight"] = vector(scale, dims[-1], 1.0, f"norm {i} weight")
            state[f"norms.{i}.bias"] = vector(shift, dims[-1], 0.0, f"norm {i} bias")
        norms.append(None if norm is None else norm[3])
        acts.append((take("act") or (None, None))[1])
    scale, shift = take("mul"), take("add")
    if pos != len(tokens):
        raise fail(f"unexpected {tokens[pos][0]} after layer {len(dims) - 2}")
    if len(dims) < 2:
        raise fail("no Gemm or MatMul layer")
    hidden_acts, hidden_norms = acts[:-1], norms[:-1]
    if norms[-1] is not None or acts[-1] not in (None, "tanh"):
        raise fail("the output layer may end only in Tanh (no LayerNorm, no other activation)")
    if None in hidden_acts or len(set(hidden_acts)) > 1:
        raise fail(f"hidden layers must share one activation, found {hidden_acts}")
    if len(set(hidden_norms)) > 1:
        raise fail("hidden layers must all have a LayerNorm with one epsilon, or none")
    action_dim = dims[-1]
    if scale is not None or shift is not None:
        state["action_scale"] = vector(None if scale is None else scale[1], action_dim, 1.0, "action scale")
        state["action_bias"] = vector(None if shift is None else shift[1], action_dim, 0.0, "action bias")
    spec = {
        "obs_dim": obs_dim, "action_dim": action_dim, "hidden_dims": tuple(dims[1:-1]),
        "activation": hidden_acts[0] if hidden_acts else "silu",
        "layer_norm": bool(hidden_norms) and hidden_norms[0] is not None,
        "layer_norm_eps": hidden_norms[0] if hidden_norms and hidden_norms[0] is not None else 1e-5,
        "tanh_output": acts[-1] == "tanh", "normalize_obs": mean is not None,
        "output_affine": "action_scale" in state,
    }
    return spec, state


# ------------------------------------------------------------------------------------------ metadata and export
def parse_metadata(raw: Mapping[str, str]) -> dict[str, Any]:
    """Decode metadata props written as JSON; props that are not JSON stay strings."""
    parsed: dict[str, Any] = {}
    for key, value in raw.items():
        try:
            parsed[key] = json.loads(value)
        except (json.JSONDecodeError, TypeError):
            parsed[key] = value
    return parsed


def _metadata_string(value: Any) -> str:
    if isinstance(value, str):
        return value
    if isinstance(value, torch.Tensor | np.ndarray):
        value = value.tolist()
    return json.dumps(value)


def export_onnx(
    module: nn.Module,
    path: str | Path,
    obs_dim: int,
    metadata: Mapping[str, Any],
    *,
    dynamic_batch: bool = False,
    opset: int = 17,
    input_name: str = "actor_obs",
    output_name: str = "action",
) -> Path:
    """Export `module` (obs [N, obs_dim] -> action [N, A]) like the released seeds.

    Input `actor_obs` [1, obs_dim] (batch axis symbolic when `dynamic_batch`), output `action`. Every metadata
    value is stored as a string prop: strings as they are, anything else as JSON (dof_names, kp, kd,
    command_ranges, and whatever extra keys the caller adds).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    was_training = module.training
    module.eval()
    dynamic_axes = {input_name: {0: "batch"}, output_name: {0: "batch"}} if dynamic_batch else None
    try:
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the TorchScript exporter is deprecated but needs no onnxscript
            torch.onnx.export(
                module,
                (torch.zeros(1, obs_dim),),
                str(path),
                dynamo=False,
                input_names=[input_name],
                output_names=[output_name],
                opset_version=opset,
                dynamic_axes=dynamic_axes,
            )
    finally:
        module.train(was_training)
    model = onnx.load(str(path))
    del model.metadata_props[:]
    for key, value in metadata.items():
        prop = model.metadata_props.add()
        prop.key, prop.value = str(key), _metadata_string(value)
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path
