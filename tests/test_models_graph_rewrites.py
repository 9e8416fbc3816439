"""tools/export/_graph_rewrites.py: the exact PRelu rewrite and canonical initializer names."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import pytest
from onnx import TensorProto, helper, numpy_helper

from tests.conftest import load_module

ROOT = Path(__file__).resolve().parents[1]


def _passes():
    return load_module(ROOT / "tools" / "export" / "_graph_rewrites.py", "graph_rewrites")


def _block(slope_shape: tuple[int, ...], c: int = 8) -> onnx.ModelProto:
    """conv -> add residual -> PRelu -> conv, the shape of a BlazeBlock; slopes of both signs."""
    rng = np.random.default_rng(1)
    w1 = rng.normal(0, 0.5, (c, c, 3, 3)).astype(np.float32)
    w2 = rng.normal(0, 0.5, (c, c, 1, 1)).astype(np.float32)
    slopes = np.linspace(-2.0, 3.0, int(np.prod(slope_shape)), dtype=np.float32).reshape(slope_shape)
    inits = [numpy_helper.from_array(w1, "tf_const_9"), numpy_helper.from_array(w2, "tf_const_2"),
             numpy_helper.from_array(slopes, "slope"), numpy_helper.from_array(np.ones(1, np.float32), "unused")]
    nodes = [
        helper.make_node("Conv", ["x", "tf_const_9"], ["h"], pads=[1, 1, 1, 1]),
        helper.make_node("Add", ["x", "h"], ["y"]),
        helper.make_node("PRelu", ["y", "slope"], ["z"]),
        helper.make_node("Conv", ["z", "tf_const_2"], ["out"]),
    ]
    graph = helper.make_graph(nodes, "block", [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, c, 12, 12])],
                              [helper.make_tensor_value_info("out", TensorProto.FLOAT, [1, c, 12, 12])], inits)
    return helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])


def _run(model: onnx.ModelProto, x: np.ndarray) -> np.ndarray:
    sess = ort.InferenceSession(model.SerializeToString(), providers=["CPUExecutionProvider"])
    return sess.run(None, {"x": x})[0]


@pytest.mark.parametrize("slope_shape", [(8, 1, 1), (1, 8, 1, 1)])
def test_prelu_rewrite_is_exact_and_removes_prelu(slope_shape: tuple[int, ...]) -> None:
    passes = _passes()
    model = _block(slope_shape)
    x = np.random.default_rng(2).normal(0, 1, (1, 8, 12, 12)).astype(np.float32)
    before = _run(model, x)
    assert passes.rewrite_prelu(model) == 1
    onnx.checker.check_model(model)
    ops = [n.op_type for n in model.graph.node]
    assert "PRelu" not in ops and ops.count("Conv") == 4 and "Relu" in ops
    assert "slope" not in {i.name for i in model.graph.initializer}  # replaced slope is dropped
    after = _run(model, x)
    assert np.abs(after - before).max() <= 1e-5 * np.abs(before).max()
    # the rewrite must differ from a plain Relu: negative inputs matter
    relu_only = _block(slope_shape)
    relu_only.graph.node[2].op_type = "Relu"
    del relu_only.graph.node[2].input[1]
    assert np.abs(_run(relu_only, x) - before).max() > 0.1


@pytest.mark.parametrize("slope_shape", [(1,), (12,), (1, 1, 1, 1)])
def test_prelu_that_is_not_per_channel_is_left_alone(slope_shape: tuple[int, ...]) -> None:
    model = _block(slope_shape)  # a 1-D slope broadcasts over the width axis, a scalar over all
    assert _passes().rewrite_prelu(model) == 0
    assert [n.op_type for n in model.graph.node].count("PRelu") == 1


def test_canonical_names_are_independent_of_converter_names_and_keep_the_result() -> None:
    passes = _passes()
    model = _block((8, 1, 1))
    x = np.random.default_rng(3).normal(0, 1, (1, 8, 12, 12)).astype(np.float32)
    before = _run(model, x)
    passes.canonical_names(model.graph, keep={"x", "out"})
    assert [t.name for t in model.graph.input] == ["x"] and model.graph.node[-1].output[0] == "out"
    assert all(i.name.startswith("t") for i in model.graph.initializer)
    np.testing.assert_array_equal(_run(model, x), before)
    # the same graph with other constant and tensor names serialises to the same bytes
    other = _block((8, 1, 1))
    rename = {"tf_const_9": "c1", "tf_const_2": "c0", "slope": "s", "unused": "u", "h": "hh", "y": "yy", "z": "zz"}
    for init in other.graph.initializer:
        init.name = rename[init.name]
    for node in other.graph.node:
        node.input[:] = [rename.get(i, i) for i in node.input]
        node.output[:] = [rename.get(o, o) for o in node.output]
    passes.canonical_names(other.graph, keep={"x", "out"})
    assert other.SerializeToString() == model.SerializeToString()


def test_shipped_palm_detector_carries_the_rewrite() -> None:
    model = onnx.load(str(ROOT / "models_onnx" / "palm_detection.onnx"))
    ops = [n.op_type for n in model.graph.node]
    assert "PRelu" not in ops, "palm_detection.onnx has PRelu: re-export with tools/export_models.py"
    assert ops.count("Relu") == 31
