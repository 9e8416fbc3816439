"""Foveated detection: every other detector run looks at a zoomed window where the objects are.

A head camera sees table-top objects small: at the D455's 640x480 and the shipped detector's
320x416 input (letterbox scale 0.65), an apple at 0.7 m is ~25 network pixels, where the
detector finds it in a fraction of the views (docs/sim.md, "SIL detector stage": recall
0.15 at 20 px, 0.90 at 28 px, 1.00 at 40 px for apples). Cropping the frame to a window
1/``zoom`` of its size before the letterbox makes every object in it ``zoom`` times larger
at the same network input and cost.

``ZoomSchedule(zoom, every, margin, memory_s)``: of every ``every`` detector runs, the last
looks at a window (``every`` = 2: full frame, window, full frame, ...); the others at the
whole frame, so new objects and the rest of the table are still found. The window is
``W / zoom`` x ``H / zoom`` pixels (a fixed size: one letterbox layout, a constant cost) and
goes where the objects are: the union of the boxes seen in the last ``memory_s`` (either kind
of run), grown by ``margin`` of the window's size on each side (a missed neighbour of a found
object lies beside it on the table, a spacing away: 0.15-0.30 m, 70-150 px at 0.8 m). A union larger than one window is covered by several, one
per zoomed run, in turn. With no box seen yet, the window is centred on the frame: the user
looks at what they are about to grasp (the paper's subjects were told to turn their heads
toward the target objects).

A detection in a window whose box touches a window edge that is not a frame edge (within
``EDGE_PX``) is dropped: the object is cut there, and its box (and so its 3D estimate) would
be a part of it; a full-frame run sees it whole. ``zoom`` = 1 turns all of this off (every
run on the full frame: the paper's, and this project's behaviour before 2026-12-17).

Pure logic, no allocation to speak of (a handful of tuples per run, on the detector thread).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

EDGE_PX = 2.0  # a box this close to an inner window edge is cut by it

Window = tuple[int, int, int, int]  # x1, y1, x2, y2 (px, x2/y2 exclusive)


class ZoomSchedule:
    def __init__(self, zoom: float = 2.0, every: int = 2, margin: float = 0.5, memory_s: float = 2.0) -> None:
        if not 1.0 <= float(zoom) <= 8.0:
            raise ValueError(f"detector zoom must be in 1..8, got {zoom}")
        if int(every) < 2:
            raise ValueError(f"detector zoom 'every' must be >= 2 (one run in 'every' is zoomed), got {every}")
        if not 0.0 <= float(margin) <= 4.0 or float(memory_s) <= 0.0:
            raise ValueError(f"detector zoom margin must be in 0..4 and memory_s > 0, got {margin}, {memory_s}")
        self.zoom = float(zoom)
        self.every = int(every)
        self.margin = float(margin)
        self.memory_s = float(memory_s)
        self.enabled = self.zoom > 1.0
        self._runs = 0
        self._tile = 0
        self._seen: list[tuple[float, tuple[float, float, float, float]]] = []  # (time, box)
        self.zoomed_runs = 0
        self.last_window: Window | None = None

    @classmethod
    def from_config(cls, models_cfg: Any) -> ZoomSchedule:
        """From ``[models]``: ``detector_zoom``, ``detector_zoom_every``, ``detector_zoom_margin``."""
        return cls(zoom=float(models_cfg.detector_zoom), every=int(models_cfg.detector_zoom_every),
                   margin=float(models_cfg.detector_zoom_margin))

    def new_scene(self) -> None:
        """Forget the boxes of the last table; the next run looks at the whole frame."""
        self._runs = 0
        self._tile = 0
        self._seen = []
        self.last_window = None

    def window(self, t: float, hw: tuple[int, int]) -> Window | None:
        """The window the run on a frame captured at ``t`` (s) of size ``hw`` looks at, or None
        (the whole frame)."""
        self._runs += 1
        if not self.enabled or self._runs % self.every != 0:
            self.last_window = None
            return None
        h, w = int(hw[0]), int(hw[1])
        ww, wh = max(1, int(round(w / self.zoom))), max(1, int(round(h / self.zoom)))
        self._seen = [(ts, b) for ts, b in self._seen if t - ts <= self.memory_s]
        if self._seen:
            x1 = min(b[0] for _, b in self._seen)
            y1 = min(b[1] for _, b in self._seen)
            x2 = max(b[2] for _, b in self._seen)
            y2 = max(b[3] for _, b in self._seen)
            gx, gy = self.margin * ww, self.margin * wh
            x1, x2 = max(0.0, x1 - gx), min(float(w), x2 + gx)
            y1, y2 = max(0.0, y1 - gy), min(float(h), y2 + gy)
        else:
            cx, cy = w / 2.0, h / 2.0
            x1, x2, y1, y2 = cx - ww / 2.0, cx + ww / 2.0, cy - wh / 2.0, cy + wh / 2.0
        nx = max(1, math.ceil((x2 - x1) / ww - 1e-9))
        ny = max(1, math.ceil((y2 - y1) / wh - 1e-9))
        k = self._tile % (nx * ny)
        self._tile += 1
        ix, iy = k % nx, k // nx
        # tiles spread evenly over the region (they overlap when it is not a whole number of them)
        cx = x1 + ww / 2.0 + (ix * ((x2 - x1) - ww) / (nx - 1) if nx > 1 else ((x2 - x1) - ww) / 2.0)
        cy = y1 + wh / 2.0 + (iy * ((y2 - y1) - wh) / (ny - 1) if ny > 1 else ((y2 - y1) - wh) / 2.0)
        wx1 = int(round(min(max(cx - ww / 2.0, 0.0), w - ww)))
        wy1 = int(round(min(max(cy - wh / 2.0, 0.0), h - wh)))
        self.zoomed_runs += 1
        self.last_window = (wx1, wy1, wx1 + ww, wy1 + wh)
        return self.last_window

    def seen(self, t: float, dets: Sequence[Any]) -> None:
        """Remember the boxes of one run's detections (frame pixels) at capture time ``t``."""
        for d in dets:
            self._seen.append((float(t), tuple(float(v) for v in d.box)))
        if len(self._seen) > 256:
            self._seen = self._seen[-256:]


def inside_window(dets: Sequence[Any], window: Window | None, hw: tuple[int, int]) -> list[Any]:
    """``dets`` without those cut by an inner edge of ``window`` (see the module docstring)."""
    if window is None:
        return list(dets)
    x1, y1, x2, y2 = window
    h, w = hw
    out = []
    for d in dets:
        b = d.box
        if (x1 > 0 and b[0] <= x1 + EDGE_PX) or (y1 > 0 and b[1] <= y1 + EDGE_PX) or \
                (x2 < w and b[2] >= x2 - 1 - EDGE_PX) or (y2 < h and b[3] >= y2 - 1 - EDGE_PX):
            continue
        out.append(d)
    return out
