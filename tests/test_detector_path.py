"""DetectorPath: detections -> 3D objects, numpy reference until numba is ready, tracker fed."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rt.camera.base import Intrinsics
from rt.perception.box_tracker import BoxTracker
from rt.perception.detector import Detection
from rt.perception.detector_path import DetectorPath


@dataclass
class _Frame:
    color: np.ndarray
    depth: np.ndarray
    intrinsics: Intrinsics
    timestamp_s: float


class _FixedDetector:
    """Stands in for the ONNX detector in this unit test only: one fixed box."""

    def __init__(self, box: tuple[float, float, float, float]) -> None:
        self.box = box

    def detect(self, bgr: np.ndarray) -> list[Detection]:
        return [Detection(41, "cup", 0.9, self.box)]


def _scene(t: float) -> _Frame:
    """A 0.08 m wide box-shaped object 0.6 m away on a table plane 0.8 m away."""
    w, h = 640, 480
    intr = Intrinsics(w, h, 385.0, 385.0, w / 2, h / 2)
    depth = np.full((h, w), 800, np.uint16)
    yy, xx = np.mgrid[0:h, 0:w]
    depth[(abs(xx - 320) < 26) & (abs(yy - 240) < 26)] = 600
    return _Frame(np.zeros((h, w, 3), np.uint8), depth, intr, t)


BOX = (290.0, 210.0, 350.0, 270.0)


def test_reference_until_jit_ready_then_compiled_and_same_result() -> None:
    ready = {"v": False}
    path = DetectorPath(_FixedDetector(BOX), jit_ready=lambda: ready["v"])
    (cls, pos_ref, size_ref, box, score), = path(_scene(0.0))
    assert cls == "cup" and path.reference_frames == 1 and not path.jit
    ready["v"] = True
    (_, pos_jit, size_jit, _, _), = path(_scene(0.1))
    assert path.jit and path.reference_frames == 1
    np.testing.assert_allclose(pos_jit, pos_ref, atol=2e-3)
    np.testing.assert_allclose(size_jit, size_ref, atol=5e-3)
    assert 0.55 < pos_jit[2] < 0.7
    ready["v"] = False  # once compiled, always compiled
    path(_scene(0.2))
    assert path.jit and path.reference_frames == 1


def test_results_are_private_copies_and_tracker_gets_positions() -> None:
    tracker = BoxTracker()
    path = DetectorPath(_FixedDetector(BOX), tracker=tracker)
    first = path(_scene(0.0))
    second = path(_scene(1 / 15))
    assert first[0][1] is not second[0][1]
    assert tracker.n == 1 and tracker.hits[0] == 2
    tracker.predict(0.1)
    np.testing.assert_allclose(tracker.pred_positions[0], second[0][1], atol=1e-3)
    np.testing.assert_allclose(tracker.pred_boxes[0], BOX, atol=1e-6)


def test_a_callable_of_the_frame_is_a_detector_too() -> None:
    seen = []

    def detections(frame: _Frame) -> list[Detection]:
        seen.append(frame.timestamp_s)
        return [Detection(41, "cup", 0.9, BOX)]

    path = DetectorPath(detections)
    assert [f.class_name for f in path(_scene(0.5))] == ["cup"] and seen == [0.5]
    import pytest

    with pytest.raises(TypeError, match="detect"):
        DetectorPath(42)  # type: ignore[arg-type]


def test_defer_jit_after_construction() -> None:
    path = DetectorPath(_FixedDetector(BOX))
    assert path.jit
    calls = []

    def ready() -> bool:
        calls.append(1)
        return len(calls) >= 2

    path.defer_jit(ready)
    path(_scene(0.0))
    assert path.reference_frames == 1 and not path.jit
    path(_scene(0.1))
    assert path.jit and path.reference_frames == 1
