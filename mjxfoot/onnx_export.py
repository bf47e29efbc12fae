"""The policy export as an ONNX graph (`onnx`'s own graph builder), for runtimes outside Python.

The graph is the NumPy forward pass of `mjxfoot.policy.NumpyPolicy`, op for op: normalize and
clip the observation, the swish MLP, the output head (tanh of the mean half for SAC), and the
DynSyn map (group actions copied to their muscles, scaled by 1 + A tanh(weights), clipped).
Input `obs` [batch, n_obs] float32, output `action` [batch, n_muscles] in [-1, 1].
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from mjxfoot.policy import NORM_CLIP, NORM_EPS, NumpyPolicy

OPSET = 17


class _Graph:
    """Nodes and constants with generated names."""

    def __init__(self):
        from onnx import helper, numpy_helper

        self.helper, self.numpy_helper = helper, numpy_helper  # imported once onnx is known
        self.nodes, self.inits, self._n = [], [], 0

    def const(self, value, dtype=np.float32) -> str:
        name = f"c{len(self.inits)}"
        self.inits.append(self.numpy_helper.from_array(np.asarray(value, dtype), name))
        return name

    def op(self, kind: str, *inputs: str, **attrs) -> str:
        self._n += 1
        out = f"t{self._n}"
        self.nodes.append(self.helper.make_node(kind, list(inputs), [out], **attrs))
        return out


def _forward(g: _Graph, policy: NumpyPolicy, x: str) -> str:
    scale = 1.0 / np.sqrt(policy.var.astype(np.float64) + NORM_EPS)
    x = g.op("Mul", g.op("Sub", x, g.const(policy.mean)), g.const(scale))
    x = g.op("Clip", x, g.const(-NORM_CLIP), g.const(NORM_CLIP))
    for kernel, bias in policy.layers[:-1]:
        x = g.op("Add", g.op("MatMul", x, g.const(kernel)), g.const(bias))
        x = g.op("Mul", x, g.op("Sigmoid", x))  # swish
    kernel, bias = policy.layers[-1]
    out = g.op("Add", g.op("MatMul", x, g.const(kernel)), g.const(bias))
    if policy.kind == "squashed":
        half = kernel.shape[1] // 2
        out = g.op("Tanh", _columns(g, out, 0, half))
    return out


def _columns(g: _Graph, x: str, start: int, stop: int) -> str:
    return g.op("Slice", x, g.const([start], np.int64), g.const([stop], np.int64),
                g.const([1], np.int64))


def _action_map(g: _Graph, policy: NumpyPolicy, latent: str) -> str:
    one = g.const(1.0)
    if policy.group_of is None:
        return g.op("Clip", latent, g.const(-1.0), one)
    n = policy.groups + len(policy.group_of)
    group = g.op("Clip", _columns(g, latent, 0, policy.groups), g.const(-1.0), one)
    weights = g.op("Add", one, g.op("Mul", g.const(policy.amplitude),
                                    g.op("Tanh", _columns(g, latent, policy.groups, n))))
    per_muscle = g.op("Gather", group, g.const(policy.group_of, np.int64), axis=1)
    u = g.op("Mul", g.op("Mul", g.const(0.5), g.op("Add", per_muscle, one)), weights)
    u = g.op("Clip", u, g.const(0.0), one)
    return g.op("Sub", g.op("Mul", g.const(2.0), u), one)


def to_onnx(policy: NumpyPolicy, path: str | os.PathLike) -> Path:
    """Write the policy as ONNX to `path` (atomically); checked with onnx.checker."""
    try:
        import onnx
        from onnx import TensorProto, helper
    except ImportError:
        raise ImportError("the ONNX export needs the onnx package: pip install 'mjxfoot[onnx]'"
                          ) from None

    g = _Graph()
    action = _action_map(g, policy, _forward(g, policy, "obs"))
    g.nodes.append(helper.make_node("Identity", [action], ["action"]))
    nu = len(policy.group_of) if policy.group_of is not None else policy.layers[-1][0].shape[1]
    if policy.group_of is None and policy.kind == "squashed":
        nu //= 2  # mean and log-std halves; the action is the first
    graph = helper.make_graph(
        g.nodes, "mjxfoot_policy",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", policy.obs_size])],
        [helper.make_tensor_value_info("action", TensorProto.FLOAT, ["batch", nu])], g.inits)
    model = helper.make_model(graph, producer_name="mjxfoot",
                              opset_imports=[helper.make_opsetid("", OPSET)])
    helper.set_model_props(model, {"mjxfoot_meta": json.dumps(policy.meta, default=str)})
    onnx.checker.check_model(model)
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    onnx.save(model, tmp)
    os.replace(tmp, path)
    return path
