"""OnnxSession: fixed shapes, IO-bound preallocated buffers reused across runs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper

from rt.errors import ModelError
from rt.perception.onnx_session import OnnxSession
from tests.conftest import shared_path


def _two_input_model(path: Path, batch: int | str = 1) -> Path:
    """y = a * 2 + b ; z = reduce_sum(a) (keepdims) — two inputs, two outputs."""
    a = helper.make_tensor_value_info("a", TensorProto.FLOAT, [batch, 3, 4])
    b = helper.make_tensor_value_info("b", TensorProto.FLOAT, [batch, 3, 4])
    y = helper.make_tensor_value_info("y", TensorProto.FLOAT, [batch, 3, 4])
    z = helper.make_tensor_value_info("z", TensorProto.FLOAT, None)
    two = helper.make_tensor("two", TensorProto.FLOAT, [], [2.0])
    nodes = [
        helper.make_node("Mul", ["a", "two"], ["a2"]),
        helper.make_node("Add", ["a2", "b"], ["y"]),
        helper.make_node("ReduceSum", ["a"], ["z"], keepdims=1),
    ]
    graph = helper.make_graph(nodes, "g", [a, b], [y, z], initializer=[two])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    onnx.save(model, path)
    return path


def test_two_inputs_outputs_in_place(tmp_path: Path) -> None:
    s = OnnxSession(_two_input_model(tmp_path / "m.onnx"), threads=1)
    assert s.input_names == ["a", "b"] and s.input is s.inputs["a"]
    assert s.input_shape == (1, 3, 4)
    rng = np.random.default_rng(0)
    y_id, z_id = id(s.outputs["y"]), id(s.outputs["z"])
    y_ptr = s.outputs["y"].ctypes.data
    for _ in range(3):
        a = rng.normal(size=(1, 3, 4)).astype(np.float32)
        b = rng.normal(size=(1, 3, 4)).astype(np.float32)
        s.inputs["a"][...] = a
        s.inputs["b"][...] = b
        out = s.run()
        assert out is s.outputs
        assert id(out["y"]) == y_id and id(out["z"]) == z_id
        assert out["y"].ctypes.data == y_ptr
        np.testing.assert_allclose(out["y"], a * 2 + b, rtol=1e-6)
        np.testing.assert_allclose(out["z"].ravel(), [a.sum()], rtol=1e-5)


def test_symbolic_batch_fixed_to_one(tmp_path: Path) -> None:
    s = OnnxSession(_two_input_model(tmp_path / "m.onnx", batch="N"), threads=1, warmup=0)
    assert s.inputs["a"].shape == (1, 3, 4)
    assert s.outputs["y"].shape == (1, 3, 4)


def test_missing_and_bad_model(tmp_path: Path) -> None:
    with pytest.raises(ModelError, match="not found"):
        OnnxSession(tmp_path / "nope.onnx")
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not a model")
    with pytest.raises(ModelError, match="bad.onnx"):
        OnnxSession(bad)


def test_input_shapes_checked(tmp_path: Path) -> None:
    path = _two_input_model(tmp_path / "m.onnx")
    with pytest.raises(ModelError, match="does not fit"):
        OnnxSession(path, input_shapes={"a": [1, 3, 5]})
    with pytest.raises(ModelError, match="unknown inputs"):
        OnnxSession(path, input_shapes={"q": [1, 3, 4]})


def test_yolox_buffers_reused_and_match_plain_run() -> None:
    model = shared_path("models", "yolox_nano.onnx")
    s = OnnxSession(model, threads=2)
    assert s.input.shape == (1, 3, 416, 416)
    out_ids = {k: id(v) for k, v in s.outputs.items()}
    in_id = id(s.input)
    rng = np.random.default_rng(1)
    for _ in range(2):
        s.input[...] = rng.uniform(0, 255, s.input.shape).astype(np.float32)
        out = s.run()
        assert {k: id(v) for k, v in out.items()} == out_ids and id(s.input) == in_id
        ref = s.session.run(None, {s.input_names[0]: s.input.copy()})[0]
        np.testing.assert_array_equal(out[s.output_names[0]], ref)


def _big_model(path: Path) -> Path:
    """y = x * 2 over a 1 MiB float32 tensor: a run is fast, its output large."""
    x = helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 256, 1024])
    y = helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 256, 1024])
    two = helper.make_tensor("two", TensorProto.FLOAT, [], [2.0])
    graph = helper.make_graph([helper.make_node("Mul", ["x", "two"], ["y"])], "g", [x], [y], initializer=[two])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    onnx.save(model, path)
    return path


def _rss_kb() -> int:
    for line in open("/proc/self/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError("no VmRSS in /proc/self/status")


def test_run_writes_into_the_same_buffers_and_keeps_no_memory(tmp_path: Path) -> None:
    """What can be seen of "allocates nothing" from Python, each part named:

    - the outputs are written in place: same array objects and data pointers on every run,
      and they hold the result for the *current* input (a rebinding to memory that
      onnxruntime allocates would leave these buffers stale);
    - no Python-level allocation is kept per run (tracemalloc; it does not see
      onnxruntime's native allocations);
    - resident memory does not grow over 300 runs with a 1 MiB output (a leak of 1 KiB a
      run or more would show). Native allocations that onnxruntime makes and frees inside
      a run are not visible from here and are not claimed either way."""
    import tracemalloc

    s = OnnxSession(_big_model(tmp_path / "big.onnx"), threads=1)
    y = s.outputs["y"]
    y_id, y_ptr, in_ptr = id(y), y.ctypes.data, s.input.ctypes.data
    rng = np.random.default_rng(3)
    for _ in range(3):
        x = rng.normal(size=s.input.shape).astype(np.float32)
        s.input[...] = x
        out = s.run()
        assert id(out["y"]) == y_id and out["y"].ctypes.data == y_ptr and s.input.ctypes.data == in_ptr
        np.testing.assert_array_equal(out["y"], x * 2)
    for _ in range(100):  # settle: lazily touched pages, allocator pools
        s.run()
    before = _rss_kb()
    for i in range(300):
        s.input[0, 0, 0] = i
        s.run()
    grown = _rss_kb() - before
    assert grown < 300, f"resident memory grew {grown} KiB over 300 runs"
    tracemalloc.start()
    try:
        for _ in range(20):
            s.run()
        before, _ = tracemalloc.get_traced_memory()
        for i in range(200):
            s.input[0, 0, 0] = i
            s.run()
        after, _ = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert after - before < 1024, f"{after - before} bytes of Python objects kept after 200 runs"
