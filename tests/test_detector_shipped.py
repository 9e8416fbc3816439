"""The shipped COCO detector (manifest entry 'detector') and the ``prosthand detect`` command."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import pytest

from rt.cli import main
from rt.config import load_config
from rt.errors import ModelError
from rt.perception.detector import Detector
from rt.perception.models import model_entry, model_path
from tests.conftest import shared_path

# COCO val2017 images of the shared data and an object of the paper's set each contains
EXPECTED = {
    "000000001503": {"mouse"},
    "000000002149": {"apple"},
    "000000002592": {"cup"},
    "000000005600": {"bowl"},
    "000000007574": {"bottle"},
    "000000003845": {"cup", "carrot"},
}


@pytest.fixture(scope="module")
def shipped() -> Detector:
    return Detector.from_config(load_config().models)


def test_manifest_entry_and_hash() -> None:
    entry = model_entry("detector")
    assert entry["head"] == "nanodet" and entry["source"]["registry"] == "npm"
    assert model_path("detector").stat().st_size < 20 * 1024 * 1024


def test_from_config_uses_manifest(shipped: Detector) -> None:
    assert shipped.head_format == "nanodet"
    assert len(shipped.class_names) == 80 and shipped.class_names[41] == "cup"
    # defaults: [models] detector = detector_int8, detector_threads = 1, detector_input_hw = []
    # -> the manifest's input_hw
    assert shipped.session.threads == 1 and shipped.input_hw == tuple(model_entry("detector_int8")["input_hw"]) == (320, 416)
    assert shipped.path.name == "nanodet_g_int8.onnx"


@pytest.mark.parametrize("image", sorted(EXPECTED))
def test_shipped_detector_finds_expected_classes(shipped: Detector, image: str) -> None:
    bgr = cv2.imread(str(shared_path("coco", f"{image}.jpg")))
    dets = shipped.detect(bgr)
    found = {d.class_name for d in dets}
    assert EXPECTED[image] <= found, f"{image}: found {sorted(found)}"
    h, w = bgr.shape[:2]
    for d in dets:
        x1, y1, x2, y2 = d.box
        assert 0 <= x1 < x2 <= w and 0 <= y1 < y2 <= h
        assert d.score >= 0.3
    assert [d.score for d in dets] == sorted((d.score for d in dets), reverse=True)


def test_shipped_cup_box_where_the_cup_is(shipped: Detector) -> None:
    # the cup of 000000002592 fills roughly x 212..432, y 33..246 (YOLOX-nano agrees)
    dets = [d for d in shipped.detect(cv2.imread(str(shared_path("coco", "000000002592.jpg")))) if d.class_name == "cup"]
    x1, y1, x2, y2 = dets[0].box
    assert abs(x1 - 212) < 25 and abs(y1 - 33) < 25 and abs(x2 - 432) < 25 and abs(y2 - 246) < 25


def test_cli_detect_json(capsys: pytest.CaptureFixture[str]) -> None:
    a = str(shared_path("coco", "000000002592.jpg"))
    b = str(shared_path("coco", "000000007574.jpg"))
    assert main(["detect", "--json", "--score-threshold", "0.4", a, b]) == 0
    out = json.loads(capsys.readouterr().out)
    assert list(out) == [a, b]
    assert "cup" in {d["class"] for d in out[a]} and "bottle" in {d["class"] for d in out[b]}
    for det in out[a] + out[b]:
        assert set(det) == {"class", "score", "box"} and len(det["box"]) == 4 and det["score"] >= 0.4


def test_cli_detect_other_model_format_and_classes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    model = str(shared_path("models", "yolox_nano.onnx"))
    classes = str(shared_path("models", "coco_classes.txt"))
    img = str(shared_path("coco", "000000002592.jpg"))
    assert main(["detect", "--model", model, "--format", "yolox", "--classes", classes, "--json", img]) == 0
    assert "cup" in {d["class"] for d in json.loads(capsys.readouterr().out)[img]}


def test_cli_detect_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["detect", "--json", str(tmp_path / "missing.jpg")]) == 1
    assert "image not found" in capsys.readouterr().err
    junk = tmp_path / "junk.jpg"
    junk.write_bytes(b"not an image")
    assert main(["detect", "--json", str(junk)]) == 1
    assert "cannot read image" in capsys.readouterr().err
    img = tmp_path / "ok.png"
    cv2.imwrite(str(img), (255 * cv2.getGaussianKernel(64, 10) @ cv2.getGaussianKernel(64, 10).T).astype("uint8"))
    assert main(["detect", "--json", "--model", str(tmp_path / "none.onnx"), str(img)]) == 1
    assert "none.onnx" in capsys.readouterr().err
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"garbage")
    assert main(["detect", "--json", "--model", str(bad), "--format", "yolox", str(img)]) == 1
    assert "bad.onnx" in capsys.readouterr().err


def test_plain_onnx_needs_format() -> None:
    with pytest.raises(ModelError, match="no head format"):
        Detector(shared_path("models", "yolox_nano.onnx"))


def test_class_count_mismatch_refused() -> None:
    with pytest.raises(ModelError, match="80 classes but 2"):
        Detector(shared_path("models", "yolox_nano.onnx"), "yolox", ["a", "b"])
