"""The shipped detector at other input sizes, the [models] detector keys, and the
detection-agreement figures the benchmark reports."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper

from rt.config import load_config
from rt.errors import ConfigError, ModelError
from rt.perception.detection_agreement import Agreement, agreement, box_iou, expected_found, match
from rt.perception.detector import Detection, Detector
from rt.perception.models import model_entry
from tests.conftest import shared_path


@pytest.mark.parametrize("hw", [(256, 320), (224, 288), (320, 416)])
def test_shipped_model_runs_at_any_multiple_of_32(hw: tuple[int, int]) -> None:
    det = Detector("detector", input_hw=hw, threads=1)
    assert det.input_hw == hw and det.session.input.shape == (1, 3, *hw)
    n = sum((hw[0] // s) * (hw[1] // s) for s in (8, 16, 32))
    assert det.session.outputs["output"].shape == (1, n, 124)
    dets = det.detect(cv2.imread(str(shared_path("coco", "000000002592.jpg"))))
    assert "cup" in {d.class_name for d in dets}


def test_manifest_declares_free_size_and_default() -> None:
    entry = model_entry("detector")
    assert entry["inputs"][0]["shape"] == [1, 3, "height", "width"]
    assert entry["input_hw"] == [256, 320] and entry["file"] == "nanodet_g.onnx"


def test_exporter_graph_edit_is_what_ships() -> None:
    """The exporter's symbolic_io on the shipped graph changes nothing (the shipped file is
    its output) and check_sizes accepts it."""
    from tests.conftest import load_module

    root = Path(__file__).resolve().parents[1]
    nanodet = load_module(root / "tools" / "export" / "nanodet.py", "nanodet_export")
    from rt.perception.models import model_path

    model = onnx.load(str(model_path("detector")))
    before = model.SerializeToString()
    nanodet.symbolic_io(model)
    assert model.SerializeToString() == before
    nanodet.check_sizes(model_path("detector"), [nanodet.INPUT_HW, nanodet.CHECK_HW])
    assert list(nanodet.INPUT_HW) == model_entry("detector")["input_hw"]


def _fixed_model(path: Path, hw: tuple[int, int] = (64, 64), symbolic: bool = False) -> Path:
    dims: list[int | str] = [1, 3, "h", "w"] if symbolic else [1, 3, *hw]
    x = helper.make_tensor_value_info("images", TensorProto.FLOAT, dims)
    y = helper.make_tensor_value_info("output", TensorProto.FLOAT, None)
    nodes = [
        helper.make_node("ReduceMean", ["images"], ["m"], axes=[1, 2, 3], keepdims=0),
        helper.make_node("Reshape", ["m", "shape"], ["r"]),
        helper.make_node("Expand", ["r", "full"], ["output"]),
    ]
    inits = [
        helper.make_tensor("shape", TensorProto.INT64, [3], [1, 1, 1]),
        helper.make_tensor("full", TensorProto.INT64, [3], [1, 84, 85]),
    ]
    model = helper.make_model(helper.make_graph(nodes, "g", [x], [y], initializer=inits),
                              opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    onnx.save(model, path)
    return path


def test_fixed_model_refuses_another_size(tmp_path: Path) -> None:
    path = _fixed_model(tmp_path / "m.onnx")
    Detector(path, "yolox", input_hw=(64, 64))
    with pytest.raises(ModelError, match="fixed at 64x64.*input_hw \\[96, 64\\]"):
        Detector(path, "yolox", input_hw=(96, 64))
    with pytest.raises(ModelError, match="two positive integers"):
        Detector(path, "yolox", input_hw=(64, 0))


def test_plain_model_with_free_size_takes_input_hw(tmp_path: Path) -> None:
    path = _fixed_model(tmp_path / "m.onnx", symbolic=True)
    det = Detector(path, "yolox", input_hw=(64, 64))  # 84 anchors = 8x8 + 4x4 + 2x2 at 64x64
    assert det.input_hw == (64, 64) and det.session.dims == {"h": 64, "w": 64}


def test_config_keys_validated() -> None:
    cfg = load_config().models
    assert cfg.detector == "detector_int8"
    assert cfg.detector_threads == 1 and cfg.detector_input_hw == [] and cfg.detector_spinning is False
    assert cfg.detector_cpus == [] and cfg.detector_graph_cache == "auto"
    ok = load_config(overrides={"models": {"detector_input_hw": [224, 288], "detector_cpus": [1]}}).models
    assert ok.detector_input_hw == [224, 288]
    for key, value, message in (
        ("detector_input_hw", [250, 320], "multiples of 32"),
        ("detector_input_hw", [256], "two integers"),
        ("detector_input_hw", [256, True], "two integers"),
        ("detector_cpus", [-1], "CPU ids"),
        ("detector_threads", -1, ">= 0"),
    ):
        with pytest.raises(ConfigError, match=f"models.{key}.*{message}"):
            load_config(overrides={"models": {key: value}})


def test_from_config_applies_the_detector_keys(tmp_path: Path) -> None:
    cfg = load_config(overrides={"models": {"detector_input_hw": [224, 288], "detector_threads": 2,
                                            "detector_graph_cache": str(tmp_path / "c")}}).models
    det = Detector.from_config(cfg)
    assert det.input_hw == (224, 288) and det.session.threads == 2
    assert det.session.graph_source in ("saved", "cache") and any((tmp_path / "c").iterdir())
    off = Detector.from_config(load_config(overrides={"models": {"detector_graph_cache": ""}}).models)
    assert off.session.graph_source == "model"


def test_pin_calling_thread_without_cpus_changes_nothing() -> None:
    det = Detector("detector", threads=1)
    assert det.pin_calling_thread() is False


def test_pin_calling_thread_pins_only_the_calling_thread() -> None:
    import os
    import threading

    if not hasattr(os, "sched_setaffinity"):
        pytest.skip("no sched_setaffinity on this platform")
    from rt.perception.affinity import pin_current_thread

    before = os.sched_getaffinity(0)
    cpu = min(before)
    seen: dict[str, set[int]] = {}

    def body() -> None:
        assert pin_current_thread([cpu])
        seen["thread"] = os.sched_getaffinity(0)

    th = threading.Thread(target=body)
    th.start()
    th.join()
    assert seen["thread"] == {cpu} and os.sched_getaffinity(0) == before
    with pytest.raises(ValueError, match="do not exist"):
        pin_current_thread([10_000])


def _d(cls: str, score: float, box: tuple[float, float, float, float]) -> Detection:
    return Detection(0, cls, score, box)


def test_agreement_figures() -> None:
    assert box_iou((0, 0, 10, 10), (5, 0, 15, 10)) == pytest.approx(1 / 3)
    assert box_iou((0, 0, 10, 10), (20, 20, 30, 30)) == 0.0
    ref = [_d("cup", 0.9, (0, 0, 10, 10)), _d("cup", 0.4, (50, 50, 60, 60)), _d("bowl", 0.6, (0, 0, 10, 10))]
    test = [_d("cup", 0.8, (1, 0, 11, 10)), _d("bowl", 0.5, (30, 30, 40, 40)), _d("cup", 0.5, (0, 0, 10, 10))]
    pairs = match(ref, test)
    assert [(i, j) for i, j, _ in pairs] == [(0, 2)]  # the best-overlapping free cup; bowl too far; cup 2 elsewhere
    fig = agreement({"a": ref}, {"a": test})
    assert fig["recall"] == pytest.approx(1 / 3) and fig["recall_confident"] == pytest.approx(1 / 2)
    assert fig["precision"] == pytest.approx(1 / 3) and fig["mean_iou"] == pytest.approx(1.0)
    assert fig["mean_abs_score_diff"] == pytest.approx(0.4)
    assert np.isnan(Agreement().figures()["recall"])
    assert expected_found({"a": {"cup", "apple"}}, {"a": test}) == (1, 2)


def test_cli_detect_input_size(capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from rt.cli import main

    img = str(shared_path("coco", "000000002592.jpg"))
    assert main(["detect", "--json", "--input-size", "320x416", img]) == 0
    assert "cup" in {d["class"] for d in json.loads(capsys.readouterr().out)[img]}
    assert main(["detect", "--json", "--input-size", "250x320", img]) == 1
    assert "multiples of 32" in capsys.readouterr().err
    assert main(["detect", "--json", "--input-size", "big", img]) == 1
    assert "HEIGHTxWIDTH" in capsys.readouterr().err


README_PAIRS = {
    "000000001503": {"mouse"},
    "000000002149": {"apple"},
    "000000002592": {"cup"},
    "000000005600": {"bowl"},
    "000000007574": {"bottle"},
    "000000003845": {"cup", "carrot"},
}


def test_int8_detector_agrees_with_the_float_one_on_real_images() -> None:
    """detector_int8 (Conv int8, SIL-calibrated) at its default 320 x 416 against the float
    detector at the same size on the 20 shared COCO images: the README objects, and the float
    detector's confident detections found with the same class and IoU >= 0.5."""
    import glob

    f32 = Detector("detector", input_hw=(320, 416), threads=1)
    q = Detector("detector_int8", threads=1)
    assert q.input_hw == f32.input_hw == (320, 416) and q.head_format == "nanodet"
    images = {Path(p).stem: cv2.imread(p) for p in sorted(glob.glob(str(shared_path("coco") / "*.jpg")))}
    assert len(images) == 20
    ref = {k: f32.detect(v) for k, v in images.items()}
    test = {k: q.detect(v) for k, v in images.items()}
    assert expected_found(README_PAIRS, test) == (7, 7)
    fig = agreement(ref, test)
    assert fig["recall_confident"] >= 0.9 and fig["mean_iou"] >= 0.85 and fig["precision"] >= 0.8, fig


def test_int8_provenance_points_at_the_shipped_float_model() -> None:
    from rt.perception.models import model_path as mp
    from rt.perception.models import sha256_file

    entry = model_entry("detector_int8")
    assert entry["source"]["derived_from"] == "detector"
    assert entry["source"]["derived_from_sha256"] == model_entry("detector")["sha256"] == sha256_file(mp("detector"))
    assert entry["converter"]["op_types"] == ["Conv"] and mp("detector_int8").stat().st_size < 5 * 1024 * 1024
