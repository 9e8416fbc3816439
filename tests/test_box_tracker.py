"""BoxTracker: constant-velocity carry-forward of detections between detector runs."""

from __future__ import annotations

import tracemalloc
from dataclasses import dataclass

import numpy as np
import pytest

from rt.perception.box_tracker import BoxTracker


@dataclass(frozen=True)
class Det:
    class_id: int
    score: float
    box: tuple[float, float, float, float]


def _moving(t: float, x0: float = 100.0, vx: float = 300.0, vy: float = -60.0) -> Det:
    x, y = x0 + vx * t, 200.0 + vy * t
    return Det(41, 0.8, (x, y, x + 80.0, y + 60.0))


def test_constant_velocity_is_carried_between_detections() -> None:
    tr = BoxTracker()
    for k in range(8):  # 15 Hz detections of a box moving at (300, -60) px/s
        tr.update([_moving(k / 15)], k / 15)
    assert tr.n == 1 and tr.hits[0] == 8
    for j in range(1, 6):  # 90 Hz frames up to the next detection
        t = 7 / 15 + j / 90
        assert tr.predict(t) == 1 and tr.valid[0]
        np.testing.assert_allclose(tr.pred_boxes[0], _moving(t).box, atol=1.5)
    # holding the last detection instead would be off by vx * 5/90 = 17 px
    assert abs(tr.boxes[0, 0] - _moving(7 / 15 + 5 / 90).box[0]) > 15


def test_a_new_track_starts_still_and_ids_are_kept() -> None:
    tr = BoxTracker()
    tr.update([Det(1, 0.9, (0, 0, 10, 10)), Det(2, 0.8, (50, 50, 60, 60))], 0.0)
    assert tr.n == 2 and list(tr.ids[:2]) == [1, 2]
    tr.predict(0.1)
    np.testing.assert_array_equal(tr.pred_boxes[:2], [[0, 0, 10, 10], [50, 50, 60, 60]])
    tr.update([Det(2, 0.7, (51, 50, 61, 60))], 0.6)  # track 1 unmatched for 0.6 s > max_age_s: dropped
    assert tr.n == 1 and tr.ids[0] == 2 and tr.class_ids[0] == 2 and tr.scores[0] == pytest.approx(0.7)


def test_classes_never_mix() -> None:
    tr = BoxTracker()
    tr.update([Det(1, 0.9, (0, 0, 10, 10))], 0.0)
    tr.update([Det(2, 0.9, (0, 0, 10, 10))], 0.05)  # same place, other class: a second track
    assert tr.n == 2 and sorted(tr.class_ids[:2]) == [1, 2]


def test_depth_gate_separates_objects_behind_each_other() -> None:
    tr = BoxTracker(depth_gate_m=0.1)
    box = (100.0, 100.0, 150.0, 150.0)
    tr.update([Det(39, 0.9, box)], 0.0, positions=np.array([[0.0, 0.0, 0.5]]))
    tr.update([Det(39, 0.9, box)], 0.05, positions=np.array([[0.0, 0.0, 0.8]]))  # same box, 0.3 m deeper
    assert tr.n == 2
    tr.update([Det(39, 0.9, box)], 0.1, positions=np.array([[0.0, 0.0, 0.52]]))  # matches the near one
    assert tr.n == 2 and tr.hits[0] == 2 and tr.hits[1] == 1
    tr.predict(0.1)
    assert tr.pred_positions[0, 2] == pytest.approx(0.52, abs=0.02)


def test_unknown_depth_does_not_gate_and_position_starts_when_measured() -> None:
    tr = BoxTracker()
    box = (10.0, 10.0, 40.0, 40.0)
    tr.update([Det(5, 0.9, box)], 0.0)
    tr.predict(0.0)
    assert np.isnan(tr.pred_positions[0]).all()
    tr.update([Det(5, 0.9, box)], 0.05, positions=np.array([[0.1, 0.2, 0.6]]))
    assert tr.n == 1
    tr.predict(0.05)
    np.testing.assert_allclose(tr.pred_positions[0], [0.1, 0.2, 0.6])


def test_extrapolation_is_capped_and_old_tracks_are_flagged() -> None:
    tr = BoxTracker(max_extrapolate_s=0.1, max_age_s=0.5)
    for k in range(5):
        tr.update([_moving(k / 15)], k / 15)
    t_last = 4 / 15
    tr.predict(t_last + 0.1)
    capped = tr.pred_boxes[0].copy()
    tr.predict(t_last + 0.4)
    np.testing.assert_allclose(tr.pred_boxes[0], capped)
    assert tr.valid[0] and tr.age_s[0] == pytest.approx(0.4)
    tr.predict(t_last + 0.6)
    assert not tr.valid[0]


def test_full_tracker_keeps_the_best_detections() -> None:
    tr = BoxTracker(max_tracks=2)
    dets = [Det(i, 0.9 - 0.1 * i, (100.0 * i, 0, 100.0 * i + 50, 50)) for i in range(4)]
    assert tr.update(dets, 0.0) == 2
    assert list(tr.class_ids[:2]) == [0, 1]


def test_update_arrays_matches_update() -> None:
    a, b = BoxTracker(), BoxTracker()
    for k in range(6):
        dets = [_moving(k / 15), Det(3, 0.5, (400.0, 300.0 + 5 * k, 450.0, 340.0 + 5 * k))]
        a.update(dets, k / 15)
        boxes = np.array([d.box for d in dets])
        b.update_arrays(boxes, np.array([d.class_id for d in dets]), np.array([d.score for d in dets]), 2, k / 15)
    a.predict(0.4)
    b.predict(0.4)
    np.testing.assert_allclose(a.pred_boxes[: a.n], b.pred_boxes[: b.n])


def test_bad_settings_refused() -> None:
    with pytest.raises(ValueError, match="max_tracks"):
        BoxTracker(max_tracks=0)
    with pytest.raises(ValueError, match="alpha"):
        BoxTracker(alpha=0.0)
    with pytest.raises(ValueError, match="iou_min"):
        BoxTracker(iou_min=1.5)


def test_predict_and_update_allocate_nothing_in_steady_state() -> None:
    tr = BoxTracker()
    dets = [_moving(0.0), Det(3, 0.5, (400.0, 300.0, 450.0, 340.0)), Det(7, 0.4, (10.0, 10.0, 30.0, 30.0))]
    pos = np.array([[0.0, 0.0, 0.5], [0.1, 0.0, 0.7], [np.nan, np.nan, np.nan]])
    for k in range(30):
        tr.update(dets, k / 15, pos)
        tr.predict(k / 15 + 0.01)
    tracemalloc.start()
    try:
        before, _ = tracemalloc.get_traced_memory()
        for k in range(30, 330):
            tr.update(dets, k / 15, pos)
            for j in range(6):
                tr.predict(k / 15 + j / 90)
        after, _ = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert after - before < 1024, f"{after - before} bytes kept after 300 updates and 1800 predictions"
