"""The frame a session keeps the wrist and the objects in, and the box tracker between
detector results.

Two modes, chosen per trial at its first detector result (``begin``):

- **gravity** (``[camera] head_compensation``, the frames carry a valid IMU orientation):
  every position goes into the tracking frame T of ``rt.perception.head_motion`` (gravity
  down, the yaw of the trial's start): an object detected in frame k is ``R_k p``, the wrist
  seen in frame j is ``R_j w``. Objects are static in T however the head turns between
  detections, and the wrist path the intent estimator fits is the arm's alone.
- **camera** (no IMU, or compensation off): positions stay in the camera frame of the frame
  they were measured in, as before; between detector results the box tracker
  (``rt.perception.box_tracker``, fed by the detector path) extrapolates each object's
  camera-frame position to the loop's frame (``predict``), which follows a steady head turn.

``SharedTracker`` serialises the detector thread's ``update`` (inside ``DetectorPath``) and
the loop's ``predict`` with one lock (``BoxTracker`` is not thread-safe between them).
"""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from rt.perception.box_tracker import BoxTracker
from rt.perception.detection_agreement import box_iou

MATCH_IOU = 0.5  # a found object takes the track whose box (at this result) overlaps it this much


class SharedTracker:
    """A ``BoxTracker`` whose ``update`` takes ``lock`` (what ``DetectorPath`` calls)."""

    def __init__(self, tracker: BoxTracker | None = None, lock: threading.Lock | None = None) -> None:
        self.tracker = tracker if tracker is not None else BoxTracker()
        self.lock = lock if lock is not None else threading.Lock()
        self.max_tracks = self.tracker.max_tracks
        self.updates = 0

    def update(self, detections: Sequence[Any], t: float, positions: np.ndarray | None = None) -> int:
        with self.lock:
            self.updates += 1
            return self.tracker.update(detections, t, positions)

    def clear(self) -> None:
        with self.lock:
            self.tracker.clear()


class TrackingFrame:
    """See the module docstring. ``compensate``: use the IMU orientation when the frames have
    one; ``tracker``: the detector path's ``SharedTracker`` (None: no predictions)."""

    def __init__(self, compensate: bool = True, tracker: SharedTracker | None = None,
                 imu_seen: Callable[[], bool] | None = None) -> None:
        self.compensate = bool(compensate)
        self.imu_seen = imu_seen  # whether the source has delivered IMU samples (None: assume so)
        self.tracker = tracker
        self.mode = "camera"  # of the current trial: "camera" | "gravity"
        self.decided = False
        self.rot = np.eye(3)  # the loop's current frame: camera -> tracking frame
        self.rot_ok = False
        self._tracks: dict[str, int] = {}  # object id -> track id (camera mode)
        self._cam_xyz: dict[str, np.ndarray] = {}  # object id -> camera position at its result
        self.predicted_frames = 0  # frames whose object positions came from the tracker
        self.trials_gravity = 0
        self.trials_camera = 0

    @property
    def gravity(self) -> bool:
        return self.mode == "gravity"

    def new_scene(self) -> None:
        """A new trial: the mode is decided again at its first detector result."""
        self.mode = "camera"
        self.decided = False
        self._tracks.clear()
        self._cam_xyz.clear()
        if self.tracker is not None:
            self.tracker.clear()

    # ---------------------------------------------------------------- per frame
    def set_frame(self, rot: np.ndarray, ok: bool) -> None:
        """The loop's newest frame's orientation (acquire stage)."""
        self.rot[:] = rot
        self.rot_ok = bool(ok)

    def wrist(self, w_cam: np.ndarray, out: np.ndarray) -> bool:
        """The wrist (camera frame of the current frame) into ``out`` in the tracking frame;
        False when it cannot be placed there (gravity mode, frame without orientation)."""
        if self.mode == "gravity":
            if not self.rot_ok:
                return False
            np.dot(self.rot, w_cam, out=out)
            return True
        out[:] = w_cam
        return True

    def to_camera(self, xyz: Sequence[float]) -> np.ndarray:
        """A tracking-frame position in the current frame's camera frame."""
        p = np.asarray(xyz, dtype=float)
        return self.rot.T @ p if self.mode == "gravity" else p

    # ---------------------------------------------------------------- detector results
    def found(self, result: Any) -> list[Any] | None:
        """A detector result's objects (``FoundObject``s, camera frame of its frame) in the
        tracking frame; None: the result cannot be used (gravity mode, its frame had no
        orientation). The first result of a trial decides the mode."""
        rot = getattr(result, "rot", None)
        if not self.decided:
            has_imu = rot is not None or (self.imu_seen is not None and self.imu_seen())
            if self.compensate and has_imu and rot is None:
                return None  # a frame read before the orientation was (re)anchored: wait for the next result
            self.decided = True
            self.mode = "gravity" if self.compensate and has_imu else "camera"
            if self.mode == "gravity":
                self.trials_gravity += 1
            else:
                self.trials_camera += 1
        if self.mode == "camera":
            return list(result.value)
        if rot is None:
            return None
        return [f._replace(xyz=rot @ np.asarray(f.xyz, dtype=float)) for f in result.value]

    def assigned(self, found: Sequence[Any], objects: Sequence[Any]) -> None:
        """``objects`` (``SceneObject``s, in the order of ``found``) took ids: remember which
        track each one is (camera mode) by box overlap with the tracks of the latest update."""
        tr = self.tracker
        if self.mode != "camera" or tr is None:
            return
        with tr.lock:
            bt = tr.tracker
            n = bt.n
            if n == 0:
                return
            t_ref = float(np.max(bt.t_last[:n]))
            for f, o in zip(found, objects, strict=False):
                best, best_iou = -1, MATCH_IOU
                for i in range(n):
                    if abs(bt.t_last[i] - t_ref) > 1e-9:
                        continue
                    iou = box_iou(f.box, bt.boxes[i])
                    if iou >= best_iou:
                        best, best_iou = i, iou
                if best >= 0:
                    self._tracks[o.id] = int(bt.ids[best])
                    self._cam_xyz[o.id] = np.asarray(f.xyz, dtype=float).copy()

    def predict(self, t_s: float, known: dict[str, Any]) -> bool:
        """Camera mode, between detector results: each tracked object's position extrapolated
        to ``t_s`` (the loop frame's timestamp) into ``known`` (id -> SceneObject, replaced
        in place); True when a position changed."""
        tr = self.tracker
        if self.mode != "camera" or tr is None or not self._tracks:
            return False
        changed = False
        with tr.lock:
            bt = tr.tracker
            n = bt.predict(t_s)
            for oid, tid in self._tracks.items():
                obj = known.get(oid)
                if obj is None:
                    continue
                for i in range(n):
                    if bt.ids[i] == tid:
                        p = bt.pred_positions[i]
                        if bt.valid[i] and p[2] == p[2]:
                            known[oid] = dataclasses.replace(obj, xyz=(float(p[0]), float(p[1]), float(p[2])))
                            changed = True
                        break
        if changed:
            self.predicted_frames += 1
        return changed

    def describe(self) -> dict[str, Any]:
        return {"head_compensation": self.compensate, "trials_gravity_frame": self.trials_gravity,
                "trials_camera_frame": self.trials_camera, "tracker": self.tracker is not None,
                "tracker_updates": self.tracker.updates if self.tracker is not None else 0,
                "predicted_frames": self.predicted_frames}
