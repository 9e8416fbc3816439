"""Carry detections forward between detector runs: a constant-velocity box tracker.

The detector runs at 15-30 Hz, the loop at 90 Hz. ``BoxTracker.update(detections, t)``
takes each detector result (at the capture time ``t`` of the frame it ran on);
``BoxTracker.predict(t)`` gives the loop every track extrapolated to its own frame time.

Per track: the box ``x1, y1, x2, y2`` (px) and, when the caller gives one, the object's
camera-frame position (m), each with a velocity, filtered by an alpha-beta filter
(``r = measured - predicted``; ``value = predicted + alpha r``; ``velocity += beta r / dt``;
the defaults alpha 0.85, beta 1.0 were chosen by 2-fold cross-validation over the COCO
images of ``tools/bench_tracker.py``: beta 1 is the velocity of the last two detections).
Association, best-scoring detection first: a detection takes the free track of its class
whose predicted box overlaps it most, with IoU >= ``iou_min`` and, when both have a
position, a depth (z) difference <= ``depth_gate_m``. A detection with no track starts one
(velocity 0); a track unmatched for longer than ``max_age_s`` is dropped. Extrapolation is
capped at ``max_extrapolate_s`` past a track's last detection (a lost object does not fly
off) and speeds at ``max_speed_px_s``.

Everything lives in arrays preallocated for ``max_tracks``; ``predict`` and ``update``
allocate no arrays (tracemalloc-checked in ``tests/test_box_tracker.py``). Live tracks
occupy rows ``0 .. n-1`` (rows keep their track between updates; ``ids`` say which).

    tracker = BoxTracker()
    tracker.update(detector.detect(frame.color), t_capture)          # detector thread
    n = tracker.predict(t_frame)                                      # loop
    tracker.pred_boxes[:n], tracker.class_ids[:n], tracker.valid[:n]

``update`` and ``predict`` are not thread-safe against each other: the caller serialises
them (the detector worker publishes under its lock, or hands the loop a copy).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Protocol

import numpy as np


class _Det(Protocol):
    class_id: int
    score: float
    box: tuple[float, float, float, float]


class BoxTracker:
    def __init__(
        self,
        max_tracks: int = 32,
        iou_min: float = 0.3,
        depth_gate_m: float = 0.15,
        max_age_s: float = 0.5,
        alpha: float = 0.85,
        beta: float = 1.0,
        max_extrapolate_s: float = 0.2,
        max_speed_px_s: float = 3000.0,
    ) -> None:
        if max_tracks < 1:
            raise ValueError(f"max_tracks must be >= 1, got {max_tracks}")
        if not 0.0 < alpha <= 1.0 or not 0.0 <= beta <= 2.0:
            raise ValueError(f"alpha must be in (0, 1] and beta in [0, 2], got {alpha}, {beta}")
        if not 0.0 <= iou_min <= 1.0:
            raise ValueError(f"iou_min must be in 0..1, got {iou_min}")
        if max_age_s <= 0 or max_extrapolate_s < 0 or depth_gate_m <= 0 or max_speed_px_s <= 0:
            raise ValueError("max_age_s, depth_gate_m and max_speed_px_s must be > 0, max_extrapolate_s >= 0")
        self.max_tracks = int(max_tracks)
        self.iou_min = float(iou_min)
        self.depth_gate_m = float(depth_gate_m)
        self.max_age_s = float(max_age_s)
        self.alpha = float(alpha)
        self.beta = float(beta)
        self.max_extrapolate_s = float(max_extrapolate_s)
        self.max_speed_px_s = float(max_speed_px_s)
        m = self.max_tracks
        # filtered state at each track's last update
        self.boxes = np.zeros((m, 4))
        self.box_vel = np.zeros((m, 4))
        self.positions = np.full((m, 3), np.nan)
        self.pos_vel = np.zeros((m, 3))
        self.t_last = np.zeros(m)
        self.class_ids = np.zeros(m, dtype=np.int64)
        self.scores = np.zeros(m)
        self.ids = np.zeros(m, dtype=np.int64)
        self.hits = np.zeros(m, dtype=np.int64)
        # predict() outputs
        self.pred_boxes = np.zeros((m, 4))
        self.pred_positions = np.full((m, 3), np.nan)
        self.age_s = np.zeros(m)
        self.valid = np.zeros(m, dtype=bool)
        # scratch
        self._dt = np.zeros(m)
        self._dtc = np.zeros(m)
        self._matched = np.zeros(m, dtype=bool)
        self._tmp4 = np.zeros((m, 4))
        self._tmp3 = np.zeros((m, 3))
        self._keep = np.zeros(m, dtype=bool)
        self.n = 0
        self._next_id = 1

    # ------------------------------------------------------------ loop side
    def predict(self, t: float) -> int:
        """Extrapolate every track to time ``t`` (s, the clock of ``update``) into
        ``pred_boxes``, ``pred_positions`` (NaN where unknown), ``age_s`` (since its last
        detection) and ``valid`` (age <= max_age_s); returns the number of tracks n."""
        n = self.n
        if n == 0:
            return 0
        dt, dtc = self._dt[:n], self._dtc[:n]
        np.subtract(t, self.t_last[:n], out=dt)
        np.copyto(self.age_s[:n], dt)
        np.clip(dt, 0.0, self.max_extrapolate_s, out=dtc)
        np.multiply(self.box_vel[:n], dtc[:, None], out=self._tmp4[:n])
        np.add(self.boxes[:n], self._tmp4[:n], out=self.pred_boxes[:n])
        np.multiply(self.pos_vel[:n], dtc[:, None], out=self._tmp3[:n])
        np.add(self.positions[:n], self._tmp3[:n], out=self.pred_positions[:n])
        np.less_equal(dt, self.max_age_s, out=self.valid[:n])
        return n

    # ------------------------------------------------------------ detector side
    def update(self, detections: Sequence[_Det], t: float, positions: np.ndarray | None = None) -> int:
        """Take one detector result (``Detection``-like objects, best score first, as
        ``Detector.detect`` returns them) of the frame captured at ``t``; ``positions``
        [len(detections), 3] camera-frame metres (NaN rows = unknown) enables the depth
        gate and the position filter. Returns the number of tracks."""
        self.predict(t)
        self._matched[:] = False
        for k, det in enumerate(detections):
            x1, y1, x2, y2 = det.box
            pos = positions[k] if positions is not None else None
            self._take(int(det.class_id), float(det.score), x1, y1, x2, y2, pos, t)
        return self._finish(t)

    def update_arrays(
        self, boxes: np.ndarray, class_ids: np.ndarray, scores: np.ndarray, n: int, t: float,
        positions: np.ndarray | None = None,
    ) -> int:
        """``update`` from arrays (rows ``0 .. n-1``, best score first)."""
        self.predict(t)
        self._matched[:] = False
        for k in range(int(n)):
            b = boxes[k]
            pos = positions[k] if positions is not None else None
            self._take(int(class_ids[k]), float(scores[k]), b[0], b[1], b[2], b[3], pos, t)
        return self._finish(t)

    def clear(self) -> None:
        self.n = 0

    # ------------------------------------------------------------ internals
    def _take(self, cls: int, score: float, x1: float, y1: float, x2: float, y2: float,
              pos: np.ndarray | None, t: float) -> None:
        z = float(pos[2]) if pos is not None else math.nan
        best, best_iou = -1, self.iou_min
        area = max(0.0, x2 - x1) * max(0.0, y2 - y1)
        pb = self.pred_boxes
        for i in range(self.n):
            if self._matched[i] or self.class_ids[i] != cls:
                continue
            zi = self.pred_positions[i, 2]
            if z == z and zi == zi and abs(z - zi) > self.depth_gate_m:  # both known (not NaN)
                continue
            iw = min(x2, pb[i, 2]) - max(x1, pb[i, 0])
            ih = min(y2, pb[i, 3]) - max(y1, pb[i, 1])
            if iw <= 0.0 or ih <= 0.0:
                continue
            inter = iw * ih
            union = area + (pb[i, 2] - pb[i, 0]) * (pb[i, 3] - pb[i, 1]) - inter
            iou = inter / union if union > 0.0 else 0.0
            if iou >= best_iou:
                best, best_iou = i, iou
        if best >= 0:
            self._correct(best, x1, y1, x2, y2, pos, t)
            self.scores[best] = score
            return
        i = self.n
        if i >= self.max_tracks:
            return  # full: the detection is not tracked (best-scoring ones came first)
        self.n += 1
        self.boxes[i, 0], self.boxes[i, 1], self.boxes[i, 2], self.boxes[i, 3] = x1, y1, x2, y2
        self.pred_boxes[i] = self.boxes[i]
        self.box_vel[i] = 0.0
        if pos is not None:
            self.positions[i] = pos
        else:
            self.positions[i] = math.nan
        self.pred_positions[i] = self.positions[i]
        self.pos_vel[i] = 0.0
        self.t_last[i] = t
        self.class_ids[i] = cls
        self.scores[i] = score
        self.ids[i] = self._next_id
        self._next_id += 1
        self.hits[i] = 1
        self._matched[i] = True

    def _correct(self, i: int, x1: float, y1: float, x2: float, y2: float, pos: np.ndarray | None,
                 t: float) -> None:
        dt = t - self.t_last[i]
        a, b = self.alpha, self.beta
        g = b / dt if dt > 1e-6 else 0.0
        vmax = self.max_speed_px_s
        for j, meas in enumerate((x1, y1, x2, y2)):
            pred = self.pred_boxes[i, j]
            r = meas - pred
            self.boxes[i, j] = pred + a * r
            v = self.box_vel[i, j] + g * r
            self.box_vel[i, j] = vmax if v > vmax else (-vmax if v < -vmax else v)
        if pos is not None and pos[2] == pos[2]:
            if self.positions[i, 2] == self.positions[i, 2]:
                for j in range(3):
                    pred = self.pred_positions[i, j]
                    r = float(pos[j]) - pred
                    self.positions[i, j] = pred + a * r
                    self.pos_vel[i, j] += g * r
            else:
                self.positions[i] = pos
                self.pos_vel[i] = 0.0
        else:  # no measurement: carry the prediction
            self.positions[i] = self.pred_positions[i]
        self.t_last[i] = t
        self.hits[i] += 1
        self._matched[i] = True

    def _finish(self, t: float) -> int:
        """Drop tracks unmatched for longer than max_age_s; keep rows 0 .. n-1 packed."""
        n = self.n
        w = 0
        for i in range(n):
            if t - self.t_last[i] > self.max_age_s:
                continue
            if w != i:
                for arr in (self.boxes, self.box_vel, self.positions, self.pos_vel, self.t_last, self.class_ids,
                            self.scores, self.ids, self.hits, self.pred_boxes, self.pred_positions):
                    arr[w] = arr[i]
            w += 1
        self.n = w
        return w
