"""OnnxSession options: free-dimension overrides, optimised-graph cache, thread settings."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper

from rt.errors import ModelError
from rt.perception import ort_graph_cache
from rt.perception.onnx_session import OnnxSession, affinity_string


def _conv_model(path: Path) -> Path:
    """y = conv3x3(x) + 1 on [1, 3, height, width] (symbolic spatial dims, a real conv so the
    layout optimisations of level 'all' apply)."""
    x = helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 3, "height", "width"])
    y = helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 8, "height", "width"])
    w = np.random.default_rng(0).normal(size=(8, 3, 3, 3)).astype(np.float32)
    nodes = [
        helper.make_node("Conv", ["x", "w"], ["c"], pads=[1, 1, 1, 1]),
        helper.make_node("Add", ["c", "one"], ["y"]),
    ]
    inits = [onnx.numpy_helper.from_array(w, "w"), helper.make_tensor("one", TensorProto.FLOAT, [], [1.0])]
    graph = helper.make_graph(nodes, "g", [x], [y], initializer=inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    onnx.save(model, path)
    return path


def _reference(x: np.ndarray, path: Path) -> np.ndarray:
    import onnxruntime as ort

    return ort.InferenceSession(str(path), providers=["CPUExecutionProvider"]).run(None, {"x": x})[0]


def test_free_dimensions_fix_buffers_and_match_plain_run(tmp_path: Path) -> None:
    path = _conv_model(tmp_path / "m.onnx")
    s = OnnxSession(path, threads=1, dims={"height": 32, "width": 48})
    assert s.input.shape == (1, 3, 32, 48) and s.outputs["y"].shape == (1, 8, 32, 48)
    s.input[...] = np.random.default_rng(1).uniform(0, 1, s.input.shape)
    np.testing.assert_allclose(s.run()["y"], _reference(s.input.copy(), path), rtol=1e-5, atol=1e-5)
    assert s.describe()["dims"] == {"height": 32, "width": 48}


def test_symbolic_dimension_without_override_is_named(tmp_path: Path) -> None:
    with pytest.raises(ModelError, match="symbolic dimension 'height'.*dims="):
        OnnxSession(_conv_model(tmp_path / "m.onnx"), threads=1)


def test_graph_cache_saves_then_loads_the_same_graph(tmp_path: Path) -> None:
    path = _conv_model(tmp_path / "m.onnx")
    cache = tmp_path / "cache"
    a = OnnxSession(path, threads=1, dims={"height": 16, "width": 16}, graph_cache=cache)
    assert a.graph_source == "saved" and a.cached_graph is not None and a.cached_graph.is_file()
    assert not list(cache.glob("*.tmp"))
    b = OnnxSession(path, threads=1, dims={"height": 16, "width": 16}, graph_cache=cache)
    assert b.graph_source == "cache" and b.cached_graph == a.cached_graph
    x = np.random.default_rng(2).uniform(0, 1, a.input.shape).astype(np.float32)
    a.input[...] = x
    b.input[...] = x
    np.testing.assert_array_equal(a.run()["y"], b.run()["y"])
    # another size is another graph
    c = OnnxSession(path, threads=1, dims={"height": 32, "width": 16}, graph_cache=cache)
    assert c.graph_source == "saved" and c.cached_graph != a.cached_graph
    assert len(list(cache.glob("*.onnx"))) == 2


def test_graph_cache_rebuilds_a_broken_file(tmp_path: Path) -> None:
    path = _conv_model(tmp_path / "m.onnx")
    cache = tmp_path / "cache"
    a = OnnxSession(path, threads=1, dims={"height": 16, "width": 16}, graph_cache=cache)
    assert a.cached_graph is not None
    a.cached_graph.write_bytes(b"garbage")
    b = OnnxSession(path, threads=1, dims={"height": 16, "width": 16}, graph_cache=cache)
    assert b.graph_source == "saved" and a.cached_graph.stat().st_size > 100


def test_graph_cache_key_follows_model_content_and_level(tmp_path: Path) -> None:
    path = _conv_model(tmp_path / "m.onnx")
    k1 = ort_graph_cache.cache_key(path, "all", {"height": 16})
    assert k1 == ort_graph_cache.cache_key(path, "all", {"height": 16})
    assert k1 != ort_graph_cache.cache_key(path, "extended", {"height": 16})
    assert k1 != ort_graph_cache.cache_key(path, "all", {"height": 32})
    other = tmp_path / "other.onnx"
    other.write_bytes(path.read_bytes() + b"\0")
    assert ort_graph_cache.cached_graph_path(tmp_path, other, "all").name.startswith("other-")
    assert ort_graph_cache.cache_key(other, "all", {"height": 16}) != k1


def test_resolve_dir(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert ort_graph_cache.resolve_dir("") is None and ort_graph_cache.resolve_dir(None) is None
    assert ort_graph_cache.resolve_dir("auto") == tmp_path / "prosthand" / "ort"
    assert ort_graph_cache.resolve_dir(tmp_path / "x") == tmp_path / "x"


def test_unwritable_cache_still_gives_a_session(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    s = OnnxSession(_conv_model(tmp_path / "m.onnx"), threads=1, dims={"height": 8, "width": 8},
                    graph_cache=blocker / "cache")
    assert s.graph_source == "model"


def test_affinity_string_is_one_based_for_the_pool_threads() -> None:
    assert affinity_string([1], 1) == ""
    assert affinity_string([], 4) == ""
    assert affinity_string([1], 2) == "2"
    assert affinity_string([0, 1], 3) == "1;2"
    assert affinity_string([1], 3) == "2;2"
    with pytest.raises(ModelError, match=">= 0"):
        affinity_string([-1], 2)


def test_thread_options_run_and_bad_values_are_refused(tmp_path: Path) -> None:
    path = _conv_model(tmp_path / "m.onnx")
    s = OnnxSession(path, threads=2, dims={"height": 8, "width": 8}, thread_affinity=[0],
                    execution_mode="parallel", inter_op_threads=2, optimization="extended", dynamic_block_base=4)
    s.run()
    for kwargs, message in (
        ({"optimization": "max"}, "optimization must be one of"),
        ({"execution_mode": "async"}, "execution_mode must be one of"),
        ({"inter_op_threads": 0}, "inter_op_threads"),
        ({"dims": {"height": 0, "width": 8}}, "must be >= 1"),
    ):
        with pytest.raises(ModelError, match=message):
            OnnxSession(path, threads=1, **{"dims": {"height": 8, "width": 8}, **kwargs})


def test_graph_cache_keeps_a_few_graphs_per_model(tmp_path: Path) -> None:
    import os

    path = _conv_model(tmp_path / "m.onnx")
    cache = tmp_path / "cache"
    made = []
    for i, h in enumerate((8, 16, 24, 32, 40, 48)):
        s = OnnxSession(path, threads=1, dims={"height": h, "width": 8}, graph_cache=cache)
        assert s.cached_graph is not None
        os.utime(s.cached_graph, (1000 + i, 1000 + i))  # distinct ages
        made.append(s.cached_graph)
    left = sorted(cache.glob("m-*.onnx"))
    assert len(left) == ort_graph_cache.KEEP_PER_MODEL and made[-1] in left and made[0] not in left
