"""The detector's decision function as an ONNX model (``model.onnx`` of a bundle, SPEC §4).

The graph takes preprocessed windows — input ``windows``, float32 ``[batch, window,
channels]``: window = npre+1+npost samples of the detector's channels in
``Detector.channels`` order, after the offset removal and prescaling of
:class:`~core.preprocessing.Preprocessing` — and returns ``scores``, float32 ``[batch]``,
the decision values of :func:`core.scoring.decision_scores` (> the manifest's
``decision_threshold`` means "transient"). Internally it flattens the windows channel by
channel, as the numpy runtime lays them out (SPEC §3).

Parameters are float32 initializers. Sums that float32 would round too coarsely run in
float64 (Cast): the AdaBoost vote sum, the whole Gaussian kernel (its ‖x−z‖² expansion
cancels) and the Elman RNN, unrolled over the window (the recurrence amplifies rounding;
onnxruntime's ``RNN`` operator is float32 only). The linear models run in float32; with
offset removal ``window`` their weights lose each channel's mean (the windows' channel
means are 0, so the scores are the same).

The bytes are deterministic: fixed producer, opset and IR version, no timestamps, nodes
and initializers named in build order.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from .runtime import Detector

FILE_NAME = "model.onnx"
INPUT, OUTPUT = "windows", "scores"
OPSET = 17
IR_VERSION = 8  # the IR of opset 17; onnxruntime ≥ 1.12 loads it
PRODUCER, PRODUCER_VERSION = "transient", "1"
LAYOUT = (
    "[batch, window, channels], float32, preprocessed as the manifest's preprocessing describes"
)
_F32, _F64 = TensorProto.FLOAT, TensorProto.DOUBLE


class _Graph:
    """Nodes and initializers in build order, with generated tensor names."""

    def __init__(self) -> None:
        self.nodes: list[onnx.NodeProto] = []
        self.initializers: list[onnx.TensorProto] = []

    def _name(self, prefix: str) -> str:
        return f"{prefix}{len(self.nodes) + len(self.initializers)}"

    def const(self, value, dtype=np.float32) -> str:
        name = self._name("c")
        array = np.array(value, dtype=dtype, order="C")  # 0-d stays 0-d
        self.initializers.append(numpy_helper.from_array(array, name))
        return name

    def op(self, op_type: str, *inputs: str, **attrs) -> str:
        """One node with one output, whose name is returned."""
        out = self._name(op_type.lower())
        self.nodes.append(helper.make_node(op_type, list(inputs), [out], name=out, **attrs))
        return out

    def f64(self, tensor: str) -> str:
        return self.op("Cast", tensor, to=_F64)


def _flat(g: _Graph, windows: str, n_features: int) -> str:
    """[batch, L, C] → [batch, C·L], channel by channel (SPEC §3)."""
    by_channel = g.op("Transpose", windows, perm=[0, 2, 1])
    return g.op("Reshape", by_channel, g.const([0, n_features], np.int64))


def _linear(g: _Graph, p: Mapping[str, np.ndarray], windows: str, dims: tuple[int, int]) -> str:
    """wᵀx + b (LS and primal SVM)."""
    flat = _flat(g, windows, dims[0] * dims[1])
    return g.op("Add", g.op("MatMul", flat, g.const(p["coef"])), g.const(p["intercept"]))


def _without_channel_means(params: Mapping[str, np.ndarray], dims: tuple[int, int]) -> dict:
    """Linear weights minus each channel's mean weight: the same scores on windows whose
    channel means are 0 (offset removal ``window``), but no huge component along a constant
    channel, which float32 rounding of the window would turn into large errors."""
    coef = np.asarray(params["coef"], dtype=np.float64).reshape(dims[1], dims[0])
    return {**params, "coef": (coef - coef.mean(axis=1, keepdims=True)).reshape(-1)}


def _stumps(g: _Graph, p: Mapping[str, np.ndarray], windows: str, dims: tuple[int, int]) -> str:
    """Σ α_m (s_m if x[f_m] > θ_m else −s_m); the comparisons in float32, the sum in float64."""
    flat = _flat(g, windows, dims[0] * dims[1])
    picked = g.op("Gather", flat, g.const(p["feature"], np.int64), axis=1)
    above = g.op("Greater", picked, g.const(p["threshold"]))
    polarity = np.asarray(p["polarity"], dtype=np.float64)
    votes = g.op("Where", above, g.const(polarity), g.const(-polarity))
    total = g.op("MatMul", g.f64(votes), g.f64(g.const(p["alpha"])))
    return g.op("Cast", total, to=_F32)


def _kernel(g: _Graph, p: Mapping[str, np.ndarray], windows: str, dims: tuple[int, int]) -> str:
    """Σ_i a_i exp(−‖x − z_i‖² / l) + b, all in float64 as :func:`core.scoring.gaussian_kernel`."""
    x = g.f64(_flat(g, windows, dims[0] * dims[1]))
    z = g.f64(g.const(p["support_vectors"]))
    x2 = g.op("ReduceSumSquare", x, axes=[1], keepdims=1)
    z2 = g.op("ReduceSumSquare", z, axes=[1], keepdims=0)
    xz = g.op("MatMul", x, g.op("Transpose", z, perm=[1, 0]))
    sq = g.op("Sub", g.op("Add", x2, z2), g.op("Mul", xz, g.const(2.0, np.float64)))
    sq = g.op("Max", sq, g.const(0.0, np.float64))
    k = g.op("Exp", g.op("Div", g.op("Neg", sq), g.f64(g.const(p["length_scale"]))))
    score = g.op("Add", g.op("MatMul", k, g.f64(g.const(p["dual_coef"]))),
                 g.f64(g.const(p["intercept"])))
    return g.op("Cast", score, to=_F32)


def _elman(g: _Graph, p: Mapping[str, np.ndarray], windows: str, dims: tuple[int, int]) -> str:
    """o1 − o2 of the Elman RNN, unrolled over the window in float64 (K eqs. 1–3):
    h(1) = tanh(U x(1) + b), h(t) = tanh(U x(t) + b + W h(t−1)), o = V h(L) + c."""
    U = np.asarray(p["U"], dtype=np.float64)
    if U.shape[1] != dims[1]:
        raise ValueError(f"the RNN takes {U.shape[1]} channels, the detector has {dims[1]}")
    x = g.f64(windows)  # [batch, L, C]: already time-major within a window
    inputs = g.op("Add", g.op("MatMul", x, g.f64(g.const(U.T))), g.f64(g.const(p["b"])))
    recurrent = g.f64(g.const(np.asarray(p["W"], dtype=np.float64).T))
    h = None
    for t in range(dims[0]):
        step = g.op("Gather", inputs, g.const(t, np.int64), axis=1)  # [batch, H]
        h = g.op("Tanh", step if h is None else g.op("Add", step, g.op("MatMul", h, recurrent)))
    V, c = np.asarray(p["V"], dtype=np.float64), np.asarray(p["c"], dtype=np.float64)
    score = g.op("Add", g.op("MatMul", h, g.f64(g.const(V[0] - V[1]))), g.f64(g.const(c[0] - c[1])))
    return g.op("Cast", score, to=_F32)


_BUILDERS: dict[str, Callable[[_Graph, Mapping[str, np.ndarray], str, tuple[int, int]], str]] = {
    "ls": _linear,
    "primal_svm": _linear,
    "boost": _stumps,
    "dual_svm": _kernel,
    "rnn": _elman,
}

_PRECISION = {
    "ls": "float32",
    "primal_svm": "float32",
    "boost": "float32 comparisons, float64 vote sum",
    "dual_svm": "float64 kernel and sum (Cast inside the graph)",
    "rnn": "float64 recurrence unrolled over the window (Cast inside the graph)",
}


def detector_to_onnx(detector: Detector) -> bytes:
    """The serialized ONNX model of ``detector``'s decision function (deterministic bytes)."""
    try:
        build = _BUILDERS[detector.kind]
    except KeyError:
        raise ValueError(f"no ONNX export for classifier kind {detector.kind!r}") from None
    dims = (detector.window_length, len(detector.channels))
    params = detector.params
    if build is _linear and detector.preprocessing.offset == "window":
        params = _without_channel_means(params, dims)
    g = _Graph()
    g.nodes.append(helper.make_node("Identity", [build(g, params, INPUT, dims)],
                                    [OUTPUT], name="scores"))
    graph = helper.make_graph(
        g.nodes,
        f"transient_{detector.kind}",
        [helper.make_tensor_value_info(INPUT, _F32, ["batch", *dims])],
        [helper.make_tensor_value_info(OUTPUT, _F32, ["batch"])],
        initializer=g.initializers,
        doc_string=f"Decision values of a {detector.kind} detector; input {LAYOUT}.",
    )
    model = helper.make_model(
        graph,
        producer_name=PRODUCER,
        producer_version=PRODUCER_VERSION,
        opset_imports=[helper.make_opsetid("", OPSET)],
        ir_version=IR_VERSION,
    )
    helper.set_model_props(model, {
        "kind": detector.kind,
        "channels": ",".join(detector.channels),
        "npre": str(detector.npre),
        "npost": str(detector.npost),
        "decision_threshold": repr(detector.threshold),
    })
    onnx.checker.check_model(model)
    return model.SerializeToString()


def onnx_manifest_entry(detector: Detector) -> dict:
    """The manifest's ``onnx`` entry: how to feed ``model.onnx`` and what it returns."""
    return {
        "file": FILE_NAME,
        "opset": OPSET,
        "ir_version": IR_VERSION,
        "input": {
            "name": INPUT,
            "dtype": "float32",
            "shape": ["batch", detector.window_length, len(detector.channels)],
            "channels": list(detector.channels),
            "layout": LAYOUT,
        },
        "output": {
            "name": OUTPUT,
            "dtype": "float32",
            "shape": ["batch"],
            "meaning": "decision value of each window, as Detector.score_windows; "
            "> decision_threshold means transient",
        },
        "precision": _PRECISION[detector.kind],
    }


__all__ = ["FILE_NAME", "INPUT", "OPSET", "OUTPUT", "detector_to_onnx", "onnx_manifest_entry"]
