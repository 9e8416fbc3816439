"""The session's tracking frame (rt.perception.tracking_frame): positions in the gravity frame
with the IMU, else in the camera frame with the box tracker's predictions between detector
results; and both in a SIL session."""

from __future__ import annotations

import json
import math
import threading
from types import SimpleNamespace

import numpy as np
import pytest

from rt.cli import main
from rt.intent.base import SceneObject
from rt.perception.detector import Detection
from rt.perception.detector_path import DetectorPath, FoundObject
from rt.perception.head_motion import rotation_exp
from rt.perception.tracking_frame import SharedTracker, TrackingFrame


def _found(x: float, box=(100.0, 100.0, 140.0, 150.0)) -> FoundObject:
    return FoundObject("cup", np.array([x, 0.1, 0.6]), np.array([0.08, 0.1, 0.08]), box, 0.9)


def test_gravity_mode_rotates_objects_and_wrist_and_back():
    rot = rotation_exp(0.3, -0.2, 0.1)
    tf = TrackingFrame(compensate=True, imu_seen=lambda: True)
    res = SimpleNamespace(value=[_found(0.05)], rot=rot)
    out = tf.found(res)
    assert tf.mode == "gravity" and tf.gravity
    np.testing.assert_allclose(out[0].xyz, rot @ np.array([0.05, 0.1, 0.6]))
    tf.set_frame(rot, True)
    w = np.empty(3)
    assert tf.wrist(np.array([0.2, 0.0, 0.5]), w)
    np.testing.assert_allclose(w, rot @ np.array([0.2, 0.0, 0.5]))
    np.testing.assert_allclose(tf.to_camera(w), [0.2, 0.0, 0.5], atol=1e-12)
    tf.set_frame(rot, False)
    assert not tf.wrist(np.array([0.2, 0.0, 0.5]), w)  # a frame without orientation: no wrist sample
    assert tf.found(SimpleNamespace(value=[_found(0.0)], rot=None)) is None  # nor objects


def test_the_first_result_decides_the_mode():
    tf = TrackingFrame(compensate=True, imu_seen=lambda: True)
    assert tf.found(SimpleNamespace(value=[_found(0.0)], rot=None)) is None  # before the (re)anchor: wait
    assert not tf.decided
    assert tf.found(SimpleNamespace(value=[_found(0.0)], rot=np.eye(3))) is not None and tf.gravity
    no_imu = TrackingFrame(compensate=True, imu_seen=lambda: False)
    assert no_imu.found(SimpleNamespace(value=[_found(0.0)], rot=None))[0].xyz[0] == 0.0
    assert no_imu.mode == "camera"
    off = TrackingFrame(compensate=False, imu_seen=lambda: True)
    off.found(SimpleNamespace(value=[_found(0.0)], rot=np.eye(3)))
    assert off.mode == "camera"
    tf.new_scene()
    assert not tf.decided and tf.mode == "camera"


def test_camera_mode_follows_the_box_tracker_between_results():
    """Detections moving 1 cm and 10 px per 0.1 s (a steady head turn): between results the
    object's position is extrapolated to the loop's frame time."""
    shared = SharedTracker()
    x = {"v": 0.0}

    def detections(frame):
        return [Detection(41, "cup", 0.9, (100.0 + 100 * x["v"], 100.0, 140.0 + 100 * x["v"], 150.0))]

    class Est:
        def estimate(self, depth, intr, box):
            return SimpleNamespace(position=np.array([x["v"], 0.1, 0.6]), size=np.array([0.08, 0.1, 0.08]))

    path = DetectorPath(detections, Est(), tracker=shared)
    tf = TrackingFrame(compensate=False, tracker=shared)
    known: dict[str, SceneObject] = {}
    for k in range(3):
        x["v"] = 0.01 * k
        found = tf.found(SimpleNamespace(value=path(SimpleNamespace(timestamp_s=0.1 * k, depth=None, intrinsics=None)),
                                         rot=None))
        objs = [SceneObject("cup", f.class_name, tuple(f.xyz), tuple(f.size)) for f in found]
        known = {o.id: o for o in objs}
        tf.assigned(found, objs)
    assert shared.updates == 3
    assert tf.predict(0.25, known)  # 0.05 s after the last result
    assert known["cup"].xyz[0] == pytest.approx(0.025, abs=2e-3)
    assert tf.predicted_frames == 1
    assert not TrackingFrame(compensate=False).predict(0.3, known)  # no tracker: nothing predicted


def test_shared_tracker_serialises_update_and_predict():
    shared = SharedTracker()
    stop = threading.Event()
    errors: list[BaseException] = []

    def feed() -> None:
        t = 0.0
        try:
            while not stop.is_set():
                t += 0.01
                shared.update([Detection(1, "apple", 0.8, (10 + t, 10, 50 + t, 50))], t, np.array([[0.0, 0.0, 0.5]]))
        except BaseException as exc:  # noqa: BLE001
            errors.append(exc)

    th = threading.Thread(target=feed)
    th.start()
    try:
        for _ in range(2000):
            with shared.lock:
                n = shared.tracker.predict(1e6)
                assert n <= 1
    finally:
        stop.set()
        th.join()
    assert not errors


@pytest.mark.parametrize("compensate", [True, False])
def test_a_sil_session_keeps_its_tracking_frame(tmp_path, capsys, compensate):
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'[camera]\nhead_compensation = {str(compensate).lower()}\n[sim]\nhead_motion = "look_around"\n'
                   'detector_model = "geometric"\n')
    assert main(["run", "--sim", "--fast", "--trials", "1", "--seed", "3", "--config", str(cfg), "--json",
                 "--no-progress", "--no-plots"]) == 0
    rep = json.loads(_last_json(capsys))
    head = rep["head"]
    assert head["imu"] and head["imu_frames"] > 100
    assert 0 <= head["tracker_updates"] - rep["detector"]["runs"] <= 1  # every result (+ the warm-up run)
    if compensate:
        assert head["trials_gravity_frame"] == 1 and head["predicted_frames"] == 0
    else:
        assert head["trials_camera_frame"] == 1 and head["predicted_frames"] > 50
    assert math.isfinite(rep["summary"]["intent_accuracy"])


def _last_json(capsys) -> str:
    text = capsys.readouterr().out
    return text[text.index("{"):]
