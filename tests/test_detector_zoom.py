"""Foveated detection (rt.perception.detector_zoom): the schedule of zoomed windows, the
cut-box rule, the real ONNX detector on a window, the SIL stage's window model, and the
detector path that ties them together."""

from __future__ import annotations

from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from rt.config import load_config
from rt.perception.detector import Detection, Detector
from rt.perception.detector_path import DetectorPath
from rt.perception.detector_zoom import ZoomSchedule, inside_window
from rt.sim import SimWorld
from rt.sim.detector import SimDetector
from tests.conftest import shared_path
from tests.test_sim_detector import _table

HW = (480, 640)


def _det(box: tuple[float, float, float, float], name: str = "apple", score: float = 0.5) -> Detection:
    return Detection(47, name, score, box)


def test_every_other_run_is_a_window_centred_where_nothing_is_known_yet() -> None:
    z = ZoomSchedule(zoom=2.0, every=2)
    assert z.window(0.0, HW) is None  # run 1: the whole frame
    w = z.window(0.1, HW)  # run 2: nothing seen yet -> the centre
    assert w == (160, 120, 480, 360)
    assert z.window(0.2, HW) is None and z.zoomed_runs == 1
    z3 = ZoomSchedule(zoom=3.0, every=3)
    assert [z3.window(0.0, HW) is None for _ in range(6)] == [True, True, False, True, True, False]


def test_the_window_covers_the_boxes_seen_and_tiles_a_wide_table() -> None:
    z = ZoomSchedule(zoom=2.0, every=2, margin=0.5)
    z.seen(0.0, [_det((300.0, 150.0, 330.0, 190.0))])
    z.window(0.0, HW)
    x1, y1, x2, y2 = z.window(0.05, HW)
    assert (x2 - x1, y2 - y1) == (320, 240)
    assert x1 <= 300 and 330 <= x2 and y1 <= 150 and 190 <= y2  # the object is inside
    # objects spread over 500 px: two windows, in turn, together covering the union
    z = ZoomSchedule(zoom=2.0, every=2, margin=0.0)
    z.seen(0.0, [_det((40.0, 150.0, 80.0, 190.0)), _det((500.0, 150.0, 540.0, 190.0), "cup")])
    wins = []
    for k in range(8):
        w = z.window(0.1 * k, HW)
        if w is not None:
            wins.append(w)
    assert len(set(wins)) == 2
    assert min(w[0] for w in wins) <= 40 and max(w[2] for w in wins) >= 540
    for w in wins:
        assert 0 <= w[0] and w[2] <= 640 and 0 <= w[1] and w[3] <= 480


def test_boxes_are_forgotten_after_memory_s_and_at_a_new_scene() -> None:
    z = ZoomSchedule(zoom=2.0, every=2, memory_s=1.0)
    z.seen(0.0, [_det((0.0, 0.0, 30.0, 30.0))])
    z.window(0.0, HW)
    assert z.window(0.5, HW)[0] == 0  # the corner object pulls the window to the corner
    z.window(2.0, HW)
    assert z.window(2.1, HW) == (160, 120, 480, 360)  # forgotten: the centre again
    z.seen(2.2, [_det((0.0, 0.0, 30.0, 30.0))])
    z.new_scene()
    z.window(2.3, HW)
    assert z.window(2.4, HW) == (160, 120, 480, 360)


def test_zoom_one_is_off_and_bad_values_are_refused() -> None:
    z = ZoomSchedule(zoom=1.0)
    assert not z.enabled and all(z.window(0.0, HW) is None for _ in range(4))
    for kw in ({"zoom": 0.5}, {"zoom": 9.0}, {"every": 1}, {"margin": -1.0}, {"memory_s": 0.0}):
        with pytest.raises(ValueError):
            ZoomSchedule(**kw)


def test_a_box_cut_by_an_inner_window_edge_is_dropped() -> None:
    win = (160, 120, 480, 360)
    whole = _det((200.0, 150.0, 260.0, 200.0))
    cut_left = _det((160.0, 150.0, 200.0, 200.0))
    cut_bottom = _det((200.0, 300.0, 260.0, 359.0))
    assert inside_window([whole, cut_left, cut_bottom], win, HW) == [whole]
    # a window edge on the frame edge cuts nothing
    corner = _det((0.0, 0.0, 40.0, 40.0))
    assert inside_window([corner], (0, 0, 320, 240), HW) == [corner]
    assert inside_window([cut_left], None, HW) == [cut_left]


@pytest.fixture(scope="module")
def shipped() -> Detector:
    return Detector.from_config(load_config().models)


def test_the_real_detector_on_a_window_reports_image_pixels(shipped: Detector) -> None:
    """The shipped ONNX detector on a window around a found object finds it again at the
    same place in image pixels (the crop's offset and scale are undone)."""
    bgr = cv2.imread(str(shared_path("coco", "000000001503.jpg")))
    h, w = bgr.shape[:2]
    full = [d for d in shipped.detect(bgr) if d.class_name == "mouse"]
    assert full
    m = full[0]
    cx, cy = (m.box[0] + m.box[2]) / 2, (m.box[1] + m.box[3]) / 2
    ww, wh = w // 2, h // 2
    x1 = int(min(max(cx - ww / 2, 0), w - ww))
    y1 = int(min(max(cy - wh / 2, 0), h - wh))
    win = (x1, y1, x1 + ww, y1 + wh)
    zoomed = [d for d in shipped.detect(bgr, win) if d.class_name == "mouse"]
    assert zoomed, "the mouse is not found in a window around it"
    best = max(zoomed, key=lambda d: _iou(d.box, m.box))
    assert _iou(best.box, m.box) > 0.7
    for d in zoomed:
        assert x1 <= d.box[0] < d.box[2] <= x1 + ww and y1 <= d.box[1] < d.box[3] <= y1 + wh
    with pytest.raises(ValueError, match="not inside"):
        shipped.detect(bgr, (0, 0, w + 10, h))
    assert [d.box for d in shipped.detect(bgr)] == [d.box for d in shipped.detect(bgr)]  # layouts alternate cleanly


def _iou(a, b) -> float:  # noqa: ANN001
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    return inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter)


def test_the_sil_stage_sees_objects_larger_in_a_window() -> None:
    """The same object in a 2x window: twice its network size, so the calibrated table's
    score at the same draw is at least as high, and over many tables more objects pass the
    threshold; boxes stay inside the window, an object outside it is not reported."""
    found_full = found_win = 0
    for seed in range(12):
        w = SimWorld(seed=seed, layout="multi")
        w.new_trial(0)
        w.render(0.0, 0)
        det = SimDetector(w, miss_p=0.0)
        full = det.detect_at(0.0, 0)
        objs = det.visible_objects(0.0, 0)
        x1 = min(o["box"][0] for o in objs)
        x2 = max(o["box"][2] for o in objs)
        y1 = min(o["box"][1] for o in objs)
        y2 = max(o["box"][3] for o in objs)
        cx, cy = (x1 + x2) / 2, (y1 + y2) / 2
        wx = int(min(max(cx - 160, 0), 320))
        wy = int(min(max(cy - 120, 0), 240))
        win = (wx, wy, wx + 320, wy + 240)
        zoomed = det.detect_at(0.0, 0, win)
        for d in zoomed:
            assert wx <= d.box[0] < d.box[2] <= wx + 320 and wy <= d.box[1] < d.box[3] <= wy + 240
        inside = [o for o in objs if o["box"][0] >= wx and o["box"][2] < wx + 320]
        found_full += sum(1 for o in inside if any(d.class_name == o["class"] for d in full))
        found_win += sum(1 for o in inside if any(d.class_name == o["class"] for d in zoomed))
    assert found_win > found_full
    # an object entirely outside the window is not reported
    w = SimWorld(seed=1, layout="single")
    w.new_trial(0)
    w.render(0.0, 0)
    det = SimDetector(w, miss_p=0.0, calibration=_table(0.9))
    box = det.visible_objects(0.0, 0)[0]["box"]
    far = (0, 0, 160, 120) if box[0] > 200 or box[1] > 150 else (480, 360, 640, 480)
    assert det.detect_at(0.0, 0) and det.detect_at(0.0, 0, far) == []


def test_the_detector_path_alternates_windows_and_drops_cut_boxes() -> None:
    calls: list = []
    whole = (300.0, 200.0, 330.0, 230.0)

    def fn(frame, window=None):  # noqa: ANN001, ANN202
        calls.append(window)
        if window is None:
            return [_det(whole)]
        cut = (float(window[0]), 200.0, window[0] + 30.0, 230.0)  # at the window's left edge
        return [_det(whole), _det(cut, "cup", 0.4)]

    class Est:
        plane_margin = 0.5

        def estimate(self, depth, intr, box):  # noqa: ANN001, ANN202
            return SimpleNamespace(position=np.array([0.0, 0.0, 0.8]), size=np.array([0.05, 0.05, 0.05]))

    path = DetectorPath(fn, Est(), zoom=ZoomSchedule(zoom=2.0, every=2, margin=0.0))
    frame = SimpleNamespace(color=np.zeros((480, 640, 3), np.uint8), depth=None, intrinsics=None, timestamp_s=0.0)
    out = [path(frame) for _ in range(4)]
    assert calls[0] is None and calls[2] is None and calls[1] is not None and calls[3] is not None
    assert [len(o) for o in out] == [1, 1, 1, 1] and path.cut_detections == 2
    # the window went to where the object was seen
    x1, y1, x2, y2 = calls[1]
    assert x1 <= 300 and 330 <= x2 and y1 <= 200 and 230 <= y2
    path.new_scene()  # the schedule starts again with the whole frame
    calls.clear()
    path(frame)
    assert calls == [None]
    off = DetectorPath(fn, Est(), zoom=ZoomSchedule(zoom=1.0))
    calls.clear()
    for _ in range(3):
        off(frame)
    assert calls == [None, None, None] and off.zoom is None
