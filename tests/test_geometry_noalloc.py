"""Steady-state frames allocate nothing: 100 synthetic 640x480 frames through every
geometry kernel, the ObjectEstimator, the MarkerTracker and the PixelDeprojector under
tracemalloc (which also sees numba's NRT allocations)."""

from __future__ import annotations

import gc
import tracemalloc

import numpy as np

from rt.camera.base import Frame
from rt.geometry.deproject import PixelDeprojector, deproject_box, deproject_pixel, robust_depth
from rt.geometry.depth_window import depth_window
from rt.geometry.kmeans import kmeans2, select_label
from rt.geometry.marker import MarkerTracker, largest_blob, marker_mask
from rt.geometry.object_shape import complete_hidden_depth, object_shape
from rt.geometry.plane_box import TAIL, object_shape_on_plane, run_filter
from rt.geometry.support_plane import above_plane, fit_support_plane, split_gap
from rt.geometry.synthetic_scene import Cuboid, render_scene
from rt.perception.objects import ObjectEstimator

OBJECTS = (
    Cuboid(0.0, 0.60, (0.07, 0.10, 0.07)),
    Cuboid(-0.2, 0.70, (0.12, 0.05, 0.12), (200, 60, 30)),
    Cuboid(0.2, 0.80, (0.03, 0.20, 0.03), (30, 200, 30)),
)


class _Kernels:
    """Every kernel once per frame on preallocated buffers."""

    def __init__(self, h: int, w: int) -> None:
        self.pts = np.zeros((4096, 3))
        self.win = np.zeros((4096, 3))
        self.obj = np.zeros((4096, 3))
        self.labels = np.zeros(4096, np.int64)
        self.cents = np.zeros((2, 3))
        self.counts = np.zeros(2, np.int64)
        self.scratch = np.zeros(4096)
        self.dscr = np.zeros(256)
        self.work = np.zeros((3, 3))
        self.pos = np.zeros(3)
        self.size = np.zeros(3)
        self.axes = np.zeros((3, 3))
        self.xyz = np.zeros(3)
        self.mask = np.zeros((h, w), np.uint8)
        self.lab = np.zeros((h, w), np.int32)
        nl = (w // 2 + 1) * (h // 2 + 1) + 1
        self.parent = np.zeros(nl, np.int32)
        self.stats = np.zeros((nl, 3))
        self.uv = np.zeros(2)
        self.plane = np.zeros(4)
        self.pstats = np.zeros(2, np.int64)
        self.vec = np.zeros((3, 3))
        self.pbox = np.zeros(5)
        self.above = np.zeros((4096, 3))
        self.tails = np.zeros((2, TAIL))
        self.ext = np.zeros(2)

    def run(self, frame: Frame, k: np.ndarray, box: tuple[int, int, int, int]) -> int:
        x0, y0, x1, y1 = box
        z = robust_depth(frame.depth, 0.001, (x0 + x1) / 2, (y0 + y1) / 2, 8, 1, 0.1, 4.0, 0.05, 3, self.dscr)
        deproject_pixel((x0 + x1) / 2, (y0 + y1) / 2, z, k, self.xyz)
        n = deproject_box(frame.depth, 0.001, k, x0, y0, x1, y1, 1, 0.1, 4.0, self.pts)
        m = depth_window(self.pts, n, z, 0.08, self.win)
        lab = kmeans2(self.win, m, self.xyz, 10, self.labels, self.cents, self.counts)
        c = select_label(self.win, m, self.labels, lab, self.obj)
        object_shape(self.obj, c, 2.0, 98.0, self.scratch, self.work, self.pos, self.size, self.axes)
        complete_hidden_depth(self.pos, self.size, self.axes, 0.25)
        self.pbox[:] = (x0, y0, x1, y1, 0.2)
        fit_support_plane(self.win, m, 0.004, 100, 0.05, 32, k, self.pbox, 256, 2.0, 2, 12345, self.plane,
                          self.pstats, self.work, self.vec)
        a = above_plane(self.win, m, self.plane, 0.004, self.above)
        a = run_filter(self.above, a, 0.012, 3, self.above)
        split_gap(self.win, m, self.labels, self.cents)
        object_shape_on_plane(self.above, a, self.plane, 2.0, 98.0, 0.5, 99.5, 0.02, 6, 3, 1024, True,
                              self.scratch, self.tails, self.ext, self.pos, self.size, self.axes)
        marker_mask(frame.color, 0, 0, frame.color.shape[1], frame.color.shape[0], 200, 40, self.mask)
        return largest_blob(self.mask, 0, 0, frame.color.shape[1], frame.color.shape[0], 12, 6000,
                            self.lab, self.parent, self.stats, self.uv)


def test_hot_path_allocates_nothing() -> None:
    frames = []
    for i in range(4):  # 4 distinct scenes (marker moving), cycled over 100 frames
        sc = render_scene(OBJECTS, marker_world=(0.15 - 0.02 * i, 0.38, 0.60), seed=i)
        frames.append((Frame(i, i / 30.0, sc.color, sc.depth, sc.intrinsics), sc.boxes))
    intr = frames[0][0].intrinsics
    k = intr.as_array()
    kernels = _Kernels(480, 640)
    est = ObjectEstimator()
    tracker = MarkerTracker(640, 480)
    wrist = PixelDeprojector()
    int_box = tuple(int(v) for v in frames[0][1][0])

    def one(j: int) -> None:
        frame, boxes = frames[j % 4]
        assert kernels.run(frame, k, int_box) > 0
        for box in boxes:
            assert est.estimate(frame.depth, intr, box) is not None
        assert tracker.update(frame) is not None
        assert wrist.point(frame.depth, intr, 330.5, 250.25) is not None

    for j in range(10):  # warm-up: compile, first-touch buffers
        one(j)
    gc.collect()
    tracemalloc.start()
    try:
        for j in range(10):
            one(j)
        gc.collect()
        base, _ = tracemalloc.get_traced_memory()
        tracemalloc.reset_peak()
        for j in range(100):
            one(j)
        gc.collect()
        now, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    # no growth over 100 frames, and no transient buffer either (a single 640x480 mask
    # or a 4096-point scratch array would show up in the peak)
    assert now - base < 4096, f"hot path grew by {now - base} bytes over 100 frames"
    assert peak - base < 16384, f"hot path peaked {peak - base} bytes above its baseline"
