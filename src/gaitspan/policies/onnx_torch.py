"""Compile a small ONNX graph into a batched torch module, and export a torch actor to ONNX.

The released seeds are MLP exports with the batch dimension fixed to 1; onnxruntime would need one call per
env. `OnnxModule` re-runs the same graph in torch for any batch size: constants are folded at load time,
initializers become float32 buffers (never requiring grad), and the remaining nodes form a precomputed plan
of (torch function, input slots, output slot) steps executed in order. Only the ops small policy graphs use
are supported; anything else fails at load time naming the op.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import onnx
import torch
import torch.nn.functional as F
from onnx import numpy_helper
from torch import nn


class UnsupportedOnnxOpError(NotImplementedError):
    """The graph uses an op (or an op variant) this compiler does not implement."""


@dataclass
class _Node:
    """What an op builder sees of one ONNX node: attributes and the load-time values of constant inputs."""

    op_type: str
    name: str
    inputs: list[str]
    attrs: dict[str, Any]
    consts: Mapping[str, torch.Tensor]

    def has_input(self, i: int) -> bool:
        return i < len(self.inputs) and self.inputs[i] != ""

    def const(self, i: int) -> torch.Tensor | None:
        """Load-time value of input i (None if the optional input is absent); it must be a constant."""
        if not self.has_input(i):
            return None
        if self.inputs[i] not in self.consts:
            raise UnsupportedOnnxOpError(f"{self.op_type} node '{self.name}': input {i} must be a constant")
        return self.consts[self.inputs[i]]

    def ints(self, i: int, attr: str | None = None) -> list[int] | None:
        """Integer list from input i, or (older opsets) from attribute `attr`."""
        if attr is not None and attr in self.attrs:
            return [int(v) for v in self.attrs[attr]]
        value = self.const(i)
        return None if value is None else [int(v) for v in value.reshape(-1).tolist()]

    def unsupported(self, why: str) -> UnsupportedOnnxOpError:
        return UnsupportedOnnxOpError(f"{self.op_type} node '{self.name}': {why}")


# A builder turns a node into (function of the tensor inputs, indices of the node inputs passed to it).
_Builder = Callable[[_Node], tuple[Callable[..., torch.Tensor], list[int]]]


def _unary(fn: Callable[[torch.Tensor], torch.Tensor]) -> _Builder:
    return lambda node: (fn, [0])


def _binary(fn: Callable[[torch.Tensor, torch.Tensor], torch.Tensor]) -> _Builder:
    return lambda node: (fn, [0, 1])


def _div(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    if a.is_floating_point() or b.is_floating_point():
        return a / b
    return torch.div(a, b, rounding_mode="trunc")  # ONNX integer Div truncates


def _pow(node: _Node):
    exponent = node.const(1) if node.inputs[1] in node.consts else None
    if exponent is not None and exponent.numel() == 1 and float(exponent) == 2.0:
        return (lambda x: x * x), [0]  # the LayerNorm variance in exported graphs
    return torch.pow, [0, 1]


def _gemm(node: _Node):
    alpha, beta = float(node.attrs.get("alpha", 1.0)), float(node.attrs.get("beta", 1.0))
    trans_a, trans_b = int(node.attrs.get("transA", 0)), int(node.attrs.get("transB", 0))
    has_c = node.has_input(2)

    def gemm(a: torch.Tensor, b: torch.Tensor, c: torch.Tensor | None = None) -> torch.Tensor:
        a = a.t() if trans_a else a
        weight = b if trans_b else b.t()  # F.linear wants [out, in]
        if alpha == 1.0 and beta == 1.0:
            return F.linear(a, weight, c)
        y = alpha * F.linear(a, weight)
        return y if c is None else y + beta * c

    return gemm, ([0, 1, 2] if has_c else [0, 1])


def _concat(node: _Node):
    axis = int(node.attrs["axis"])
    if len(node.inputs) == 1:  # the seeds concatenate one term group: skip the copy
        return (lambda x: x), [0]
    return (lambda *xs: torch.cat(xs, dim=axis)), list(range(len(node.inputs)))


def _reduce_mean(node: _Node):
    axes = node.ints(1, attr="axes")  # attribute before opset 18, input from 18
    keepdim = bool(node.attrs.get("keepdims", 1))
    if axes is None:
        if node.attrs.get("noop_with_empty_axes", 0):
            return (lambda x: x), [0]
        return (lambda x: x.mean(dim=tuple(range(x.dim())), keepdim=keepdim)), [0]
    dims = tuple(axes)
    return (lambda x: x.mean(dim=dims, keepdim=keepdim)), [0]


def _slice(node: _Node):
    starts, ends = node.ints(1, attr="starts"), node.ints(2, attr="ends")
    axes = node.ints(3, attr="axes") or list(range(len(starts)))
    steps = node.ints(4) or [1] * len(starts)
    if any(s <= 0 for s in steps):
        raise node.unsupported("only positive steps")
    bound = 2**31 - 1  # ONNX writes "to the end" as INT64_MAX, which torch would warn about

    def sliced(x: torch.Tensor) -> torch.Tensor:
        index = [slice(None)] * x.dim()
        for start, end, axis, step in zip(starts, ends, axes, steps):
            index[axis % x.dim()] = slice(max(-bound, min(start, bound)), max(-bound, min(end, bound)), step)
        return x[tuple(index)]

    return sliced, [0]


def _reshape(node: _Node):
    shape = node.ints(1)
    allow_zero = bool(node.attrs.get("allowzero", 0))

    def reshape(x: torch.Tensor) -> torch.Tensor:
        target = [x.shape[i] if (s == 0 and not allow_zero) else s for i, s in enumerate(shape)]
        # Released graphs fix the batch to 1: a literal leading 1 stands for "the batch".
        if target and target[0] == 1 and x.dim() > 0 and x.shape[0] != 1:
            target[0] = x.shape[0]
        return x.reshape(target)

    return reshape, [0]


def _unsqueeze(node: _Node):
    axes = node.ints(1, attr="axes")

    def unsqueeze(x: torch.Tensor) -> torch.Tensor:
        rank = x.dim() + len(axes)
        for axis in sorted(a % rank for a in axes):
            x = x.unsqueeze(axis)
        return x

    return unsqueeze, [0]


def _squeeze(node: _Node):
    axes = node.ints(1, attr="axes")
    if axes is None:
        return (lambda x: x.squeeze()), [0]
    dims = tuple(axes)
    return (lambda x: x.squeeze(dims)), [0]


def _clip(node: _Node):
    if "min" in node.attrs or "max" in node.attrs:  # opset < 11
        lo, hi = node.attrs.get("min"), node.attrs.get("max")
        return (lambda x: torch.clamp(x, lo, hi)), [0]
    lo, hi = node.const(1), node.const(2)
    lo_f = None if lo is None else float(lo)
    hi_f = None if hi is None else float(hi)
    return (lambda x: torch.clamp(x, lo_f, hi_f)), [0]


def _flatten(node: _Node):
    axis = int(node.attrs.get("axis", 1))
    return (lambda x: x.reshape(int(np.prod(x.shape[:axis], dtype=np.int64)), -1)), [0]


def _layer_norm(node: _Node):
    axis, eps = int(node.attrs.get("axis", -1)), float(node.attrs.get("epsilon", 1e-5))
    indices = [i for i in range(3) if node.has_input(i)]

    scale = node.consts.get(node.inputs[1])
    static = scale is not None and scale.dim() == 1 and axis == -1
    shape = tuple(scale.shape) if static else None  # see _fused_layer_norm

    def layer_norm(x: torch.Tensor, weight: torch.Tensor | None = None, bias: torch.Tensor | None = None):
        return F.layer_norm(x, shape or x.shape[axis % x.dim() :], weight, bias, eps)

    return layer_norm, indices


OP_BUILDERS: dict[str, _Builder] = {
    "Add": _binary(torch.add),
    "Sub": _binary(torch.sub),
    "Mul": _binary(torch.mul),
    "Div": _binary(_div),
    "Pow": _pow,
    "Sqrt": _unary(torch.sqrt),
    "Exp": _unary(torch.exp),
    "Neg": _unary(torch.neg),
    "Tanh": _unary(torch.tanh),
    "Sigmoid": _unary(torch.sigmoid),
    "Relu": _unary(torch.relu),
    "Softplus": _unary(F.softplus),
    "Elu": lambda node: ((lambda x, a=float(node.attrs.get("alpha", 1.0)): F.elu(x, a)), [0]),
    "Identity": _unary(lambda x: x),
    "Gemm": _gemm,
    "MatMul": _binary(torch.matmul),
    "Concat": _concat,
    "ReduceMean": _reduce_mean,
    "Slice": _slice,
    "Reshape": _reshape,
    "Unsqueeze": _unsqueeze,
    "Squeeze": _squeeze,
    "Clip": _clip,
    "Flatten": _flatten,
    "LayerNormalization": _layer_norm,
}


# ---- fusion: exporters decompose LayerNorm and SiLU into ~10 elementwise nodes; one torch call each is faster
_FUSED_DOMAIN = "gaitspan.fused"


def _fuse(
    nodes: list[onnx.NodeProto], consts: Mapping[str, torch.Tensor], graph_outputs: list[str]
) -> list[onnx.NodeProto]:
    """Replace decomposed LayerNorm over the last axis, and x * sigmoid(x), by single fused nodes.

    A chain is fused only when its intermediates have no reader outside it, so the graph's meaning is kept.
    """
    producer = {o: n for n in nodes for o in n.output}
    readers: dict[str, list[onnx.NodeProto | None]] = {name: [None] for name in graph_outputs}  # None: the caller
    for n in nodes:
        for i in n.input:
            readers.setdefault(i, []).append(n)

    def made_by(name: str, op: str, uses: int = 1) -> onnx.NodeProto | None:
        node = producer.get(name)
        ok = node is not None and node.op_type == op and len(readers.get(name, [])) == uses
        return node if ok else None

    def sole_reader(name: str, op: str) -> onnx.NodeProto | None:
        found = readers.get(name, [])
        return found[0] if len(found) == 1 and found[0] is not None and found[0].op_type == op else None

    def scalar(name: str) -> float | None:
        value = consts.get(name)
        return float(value) if value is not None and value.numel() == 1 else None

    def mean_of(node: onnx.NodeProto | None, source: str) -> bool:  # ReduceMean(source, axes=[-1], keepdims=1)
        if node is None or node.input[0] != source:
            return False
        attrs = {a.name: onnx.helper.get_attribute_value(a) for a in node.attribute}
        axes = attrs.get("axes")
        if axes is None and len(node.input) > 1 and node.input[1] in consts:
            axes = consts[node.input[1]].tolist()
        return list(axes or []) == [-1] and attrs.get("keepdims", 1) == 1

    replaced: dict[int, onnx.NodeProto] = {}  # id(last node of a chain) -> fused node
    dropped: set[int] = set()
    for div in (n for n in nodes if n.op_type == "Div"):
        # LayerNorm: d = x - mean(x); d / sqrt(mean(d * d) + eps) [* w + b]
        centred, sqrt = made_by(div.input[0], "Sub", uses=2), made_by(div.input[1], "Sqrt")
        add_eps = made_by(sqrt.input[0], "Add") if sqrt else None
        if centred is None or add_eps is None:
            continue
        var_name, eps_name = add_eps.input if scalar(add_eps.input[1]) is not None else add_eps.input[::-1]
        var, eps = made_by(var_name, "ReduceMean"), scalar(eps_name)
        square = made_by(var.input[0], "Pow") if var else None
        mean = made_by(centred.input[1], "ReduceMean")
        x_name = centred.input[0]
        if eps is None or square is None or square.input[0] != centred.output[0] or scalar(square.input[1]) != 2.0:
            continue
        if not (mean_of(var, square.output[0]) and mean_of(mean, x_name)):
            continue
        chain, weight, bias, last = [mean, centred, square, var, add_eps, sqrt, div], "", "", div
        mul = sole_reader(div.output[0], "Mul")
        add = sole_reader(mul.output[0], "Add") if mul else None
        if mul is not None and add is not None:
            w = [i for i in mul.input if i != div.output[0]]
            b = [i for i in add.input if i != mul.output[0]]
            if len(w) == 1 and len(b) == 1 and all(n in consts and consts[n].dim() == 1 for n in (w[0], b[0])):
                chain, weight, bias, last = chain + [mul, add], w[0], b[0], add
        replaced[id(last)] = onnx.helper.make_node(
            "LayerNorm", [x_name, weight, bias], [last.output[0]], name=div.name, domain=_FUSED_DOMAIN, eps=eps
        )
        dropped.update(id(n) for n in chain if n is not last)
    for mul in (n for n in nodes if n.op_type == "Mul" and id(n) not in dropped and id(n) not in replaced):
        for x_name, sig_name in (mul.input, mul.input[::-1]):
            sig = made_by(sig_name, "Sigmoid")
            if sig is not None and sig.input[0] == x_name and id(sig) not in dropped:
                replaced[id(mul)] = onnx.helper.make_node(
                    "SiLU", [x_name], [mul.output[0]], name=mul.name, domain=_FUSED_DOMAIN
                )
                dropped.add(id(sig))
                break
    return [replaced.get(id(n), n) for n in nodes if id(n) not in dropped]


def _fused_layer_norm(node: _Node):
    eps = float(node.attrs["eps"])
    indices = [i for i in range(3) if node.has_input(i)]
    # A static normalised shape (from the weight) keeps the module exportable with a dynamic batch axis.
    shape = tuple(node.const(1).shape) if node.has_input(1) else None
    return (lambda x, w=None, b=None: F.layer_norm(x, shape or x.shape[-1:], w, b, eps)), indices


_FUSED_BUILDERS: dict[str, _Builder] = {"LayerNorm": _fused_layer_norm, "SiLU": _unary(F.silu)}


def _constant_value(node: onnx.NodeProto) -> torch.Tensor:
    (attr,) = node.attribute
    if attr.name == "value":
        return _to_torch(numpy_helper.to_array(attr.t))
    if attr.name in ("value_float", "value_floats", "value_int", "value_ints"):
        return _to_torch(np.asarray(onnx.helper.get_attribute_value(attr)))
    raise UnsupportedOnnxOpError(f"Constant node '{node.name}': attribute {attr.name}")


def _to_torch(array: np.ndarray) -> torch.Tensor:
    tensor = torch.from_numpy(np.array(array, copy=True))
    return tensor.float() if tensor.is_floating_point() else tensor


def _shape(value_info: onnx.ValueInfoProto) -> list[int | str | None]:
    dims = value_info.type.tensor_type.shape.dim
    return [d.dim_value if d.HasField("dim_value") else (d.dim_param or None) for d in dims]


class OnnxModule(nn.Module):
    """An ONNX graph with one input, run in torch on any batch size. Holds no parameters, only buffers."""

    def __init__(self, model: onnx.ModelProto, source: str = "<onnx>", fuse: bool = True) -> None:
        super().__init__()
        graph = model.graph
        self.source = source
        consts: dict[str, torch.Tensor] = {t.name: _to_torch(numpy_helper.to_array(t)) for t in graph.initializer}
        runtime_inputs = [i for i in graph.input if i.name not in consts]
        if len(runtime_inputs) != 1:
            raise ValueError(f"{source}: expected one graph input, found {[i.name for i in runtime_inputs]}")
        self.input_name = runtime_inputs[0].name
        self.input_shape = _shape(runtime_inputs[0])
        self.output_names = [o.name for o in graph.output]
        self.output_shapes = [_shape(o) for o in graph.output]

        nodes = list(graph.node)
        for proto in nodes:  # Constant nodes have no inputs: collect them first so fusion can read them
            if proto.op_type == "Constant" and proto.domain in ("", "ai.onnx"):
                consts[proto.output[0]] = _constant_value(proto)
        if fuse:
            nodes = _fuse(nodes, consts, self.output_names)
        steps: list[tuple[Callable[..., torch.Tensor], list[str], str]] = []
        for proto in nodes:
            if proto.domain == _FUSED_DOMAIN:
                builder = _FUSED_BUILDERS[proto.op_type]
            elif proto.domain not in ("", "ai.onnx"):
                raise UnsupportedOnnxOpError(f"{source}: op {proto.domain}::{proto.op_type} is not supported")
            elif proto.op_type == "Constant":
                continue
            else:
                builder = OP_BUILDERS.get(proto.op_type)
            if builder is None:
                raise UnsupportedOnnxOpError(
                    f"{source}: ONNX op '{proto.op_type}' (node '{proto.name}') is not supported by "
                    f"gaitspan.policies.onnx_torch; supported: {', '.join(sorted(OP_BUILDERS))}"
                )
            if any(proto.output[1:]):
                raise UnsupportedOnnxOpError(f"{source}: {proto.op_type} node '{proto.name}' has several outputs")
            attrs = {a.name: onnx.helper.get_attribute_value(a) for a in proto.attribute}
            node = _Node(proto.op_type, proto.name, list(proto.input), attrs, consts)
            fn, indices = builder(node)
            names = [node.inputs[i] for i in indices]
            if all(n in consts for n in names):  # fold at load time
                consts[proto.output[0]] = fn(*[consts[n] for n in names])
            else:
                steps.append((fn, names, proto.output[0]))
        self._compile(steps, consts)

    def _compile(self, steps, consts: dict[str, torch.Tensor]) -> None:
        """Assign value slots, register the constants the plan reads as buffers, and plan slot releases."""
        slot: dict[str, int] = {self.input_name: 0}
        self._buffer_slots: list[tuple[str, int]] = []
        for _, names, _ in steps:
            for name in names:
                if name in consts and name not in slot:
                    slot[name] = len(slot)
                    buffer_name = f"const_{len(self._buffer_slots)}"
                    self.register_buffer(buffer_name, consts[name].clone())
                    self._buffer_slots.append((buffer_name, slot[name]))
        for _, _, out in steps:
            slot.setdefault(out, len(slot))
        missing = [o for o in self.output_names if o not in slot and o not in consts]
        if missing:
            raise ValueError(f"{self.source}: graph outputs {missing} are never computed")
        for name in self.output_names:  # an output that folded to a constant
            if name not in slot:
                slot[name] = len(slot)
                buffer_name = f"const_{len(self._buffer_slots)}"
                self.register_buffer(buffer_name, consts[name].clone())
                self._buffer_slots.append((buffer_name, slot[name]))
        # Free each intermediate after its last reader, so a large batch does not keep ~50 activations alive.
        last_use = {slot[n]: k for k, (_, names, _) in enumerate(steps) for n in names}
        keep = {slot[o] for o in self.output_names} | {s for _, s in self._buffer_slots}
        self._plan = []
        for k, (fn, names, out) in enumerate(steps):
            ins = [slot[n] for n in names]
            release = sorted({s for s in ins if last_use.get(s) == k and s not in keep})
            self._plan.append((fn, ins, slot[out], release))
        self._num_slots = len(slot)
        self._output_slots = [slot[o] for o in self.output_names]

    @property
    def num_steps(self) -> int:
        return len(self._plan)

    def forward(self, x: torch.Tensor) -> torch.Tensor | tuple[torch.Tensor, ...]:
        values: list[torch.Tensor | None] = [None] * self._num_slots
        values[0] = x
        buffers = self._buffers
        for name, s in self._buffer_slots:
            values[s] = buffers[name]
        for fn, ins, out, release in self._plan:
            values[out] = fn(*[values[i] for i in ins])
            for s in release:
                values[s] = None
        outputs = tuple(values[s] for s in self._output_slots)
        return outputs[0] if len(outputs) == 1 else outputs


def load_onnx_module(path: str | Path) -> tuple[OnnxModule, dict[str, str]]:
    """Compile the ONNX file at `path`; also return its raw metadata props (key -> string)."""
    model = onnx.load(str(path))
    module = OnnxModule(model, source=Path(path).name)
    return module, {p.key: p.value for p in model.metadata_props}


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


def parse_metadata(raw: Mapping[str, str]) -> dict[str, Any]:
    """Decode metadata props written as JSON; props that are not JSON stay strings."""
    parsed: dict[str, Any] = {}
    for key, value in raw.items():
        try:
            parsed[key] = json.loads(value)
        except (json.JSONDecodeError, TypeError):
            parsed[key] = value
    return parsed
