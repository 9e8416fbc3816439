"""Latency of the geometry kernels on a realistic 640x480 RGB-D frame, numba vs numpy.

    .venv/bin/python tools/bench_kernels.py [--repeat 300] [--json OUT]

The frame is a ray-cast D455-like scene (rt.geometry.synthetic_scene): a table seen from
0.45 m above at 34 deg down, three objects (cup-, bowl-, bottle-sized boxes) with
detector-like boxes, a white wrist marker, 0.2 % depth noise and 2 % depth dropouts.
Each row times one call (after warm-up) ``--repeat`` times (numpy: a third of that)
and prints median and p99 in milliseconds and the numba speed-up (numpy median / numba
median). "frame total" = everything one control frame needs from the geometry: the
three objects' ObjectEstimator runs plus the MarkerTracker update (target <= 2 ms).
A second table gives the size and centre error on single ray-cast objects (the
paper's shapes, 0.8-22 cm) with the support plane and with the paper's chain alone.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Callable

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from rt.camera.base import Frame  # noqa: E402
from rt.geometry.deproject import (  # noqa: E402
    deproject_box,
    deproject_box_np,
    robust_depth,
    robust_depth_np,
)
from rt.geometry.depth_window import depth_window, depth_window_np  # noqa: E402
from rt.geometry.kmeans import kmeans2, kmeans2_np  # noqa: E402
from rt.geometry.marker import (  # noqa: E402
    MarkerTracker,
    largest_blob,
    largest_blob_np,
    marker_mask,
    marker_mask_np,
)
from rt.geometry.object_shape import object_shape, object_shape_np  # noqa: E402
from rt.geometry.plane_box import TAIL, object_shape_on_plane, object_shape_on_plane_np  # noqa: E402
from rt.geometry.support_plane import fit_support_plane, fit_support_plane_np  # noqa: E402
from rt.geometry.synthetic_scene import Cuboid, Cylinder, Sphere, render_scene  # noqa: E402
from rt.perception.objects import ObjectEstimator  # noqa: E402

OBJECTS = (
    Cuboid(0.0, 0.60, (0.07, 0.10, 0.07)),
    Cuboid(-0.2, 0.70, (0.12, 0.05, 0.12), (200, 60, 30)),
    Cuboid(0.2, 0.80, (0.03, 0.20, 0.03), (30, 200, 30)),
)


def _time(fn: Callable[[], object], repeat: int) -> tuple[float, float]:
    for _ in range(3):
        fn()
    t = np.empty(repeat)
    for i in range(repeat):
        t0 = time.perf_counter()
        fn()
        t[i] = time.perf_counter() - t0
    return float(np.median(t) * 1e3), float(np.percentile(t, 99) * 1e3)


def run(repeat: int) -> list[dict]:
    sc = render_scene(OBJECTS, seed=0)
    intr = sc.intrinsics
    k = intr.as_array()
    h, w = sc.depth.shape
    frame = Frame(0, 0.0, sc.color, sc.depth, intr)
    box = tuple(int(round(v)) for v in sc.boxes[0])
    x0, y0, x1, y1 = box[0], box[1], box[2] + 1, box[3] + 1
    uc, vc = (x0 + x1) / 2, (y0 + y1) / 2
    scale = intr.depth_scale

    pts = np.zeros((8192, 3))
    n = deproject_box(sc.depth, scale, k, x0, y0, x1, y1, 1, 0.1, 4.0, pts)
    z = robust_depth(sc.depth, scale, uc, vc, 8, 1, 0.1, 4.0, 0.05, 3, np.zeros(289))
    half = (x1 - x0) * z / intr.fx
    win = np.zeros_like(pts)
    m = depth_window(pts, n, z, half, win)
    ref = np.array([(uc - k[2]) / k[0] * z, (vc - k[3]) / k[1] * z, z])
    labels = np.zeros(8192, np.int64)
    cents = np.zeros((2, 3))
    counts = np.zeros(2, np.int64)
    lab = kmeans2(win, m, ref, 10, labels, cents, counts)
    obj = win[:m][labels[:m] == lab].copy()
    scratch = np.zeros(8192)
    work = np.zeros((3, 3))
    pos, size, axes = np.zeros(3), np.zeros(3), np.zeros((3, 3))
    mask = np.zeros((h, w), np.uint8)
    lbl = np.zeros((h, w), np.int32)
    nl = (w // 2 + 1) * (h // 2 + 1) + 1
    parent = np.zeros(nl, np.int32)
    stats = np.zeros((nl, 3))
    uv = np.zeros(2)
    marker_mask(sc.color, 0, 0, w, h, 200, 40, mask)
    mask_np = marker_mask_np(sc.color, 0, 0, w, h, 200, 40)
    mu, mv = (int(c) for c in sc.marker_px)
    rx0, ry0, rx1, ry1 = max(0, mu - 60), max(0, mv - 60), min(w, mu + 61), min(h, mv + 61)
    est = ObjectEstimator()
    tracker = MarkerTracker(w, h)
    tracker.update(frame)
    o = est.estimate(sc.depth, intr, sc.boxes[0])
    plane = o.plane.copy()
    above = o.points.copy()
    pargs = (0.004, 100, 0.05, 32, k, np.array([x0, y0, x1, y1, 0.2]), 256, 2.0, 2, 12345)
    pl_out, pstats, vec, tails, ext = np.zeros(4), np.zeros(2, np.int64), np.zeros((3, 3)), np.zeros((2, TAIL)), np.zeros(2)
    fargs = (2.0, 98.0, 0.5, 99.5, 0.02, 6, 3, 1024, True)

    def marker_np() -> None:
        mk = marker_mask_np(sc.color, rx0, ry0, rx1, ry1, 200, 40)
        _, u, v = largest_blob_np(mk, rx0, ry0, 12, 6000)
        robust_depth_np(sc.depth, scale, u, v, 3, 1, 0.1, 4.0, 0.03, 3)

    def frame_nb() -> None:
        for b in sc.boxes:
            est.estimate(sc.depth, intr, b)
        tracker.update(frame)

    def frame_np() -> None:
        for b in sc.boxes:
            est.estimate_reference(sc.depth, intr, b)
        marker_np()

    rows = [
        ("deproject_box (object box, stride 1)", f"{n} pts",
         lambda: deproject_box(sc.depth, scale, k, x0, y0, x1, y1, 1, 0.1, 4.0, pts),
         lambda: deproject_box_np(sc.depth, scale, k, x0, y0, x1, y1, 1, 0.1, 4.0, 8192)),
        ("robust_depth (17x17 window)", "",
         lambda: robust_depth(sc.depth, scale, uc, vc, 8, 1, 0.1, 4.0, 0.05, 3, scratch),
         lambda: robust_depth_np(sc.depth, scale, uc, vc, 8, 1, 0.1, 4.0, 0.05, 3)),
        ("depth_window", f"{n}->{m} pts",
         lambda: depth_window(pts, n, z, half, win),
         lambda: depth_window_np(pts, n, z, half)),
        ("kmeans2 (10 iterations max)", f"{m} pts",
         lambda: kmeans2(win, m, ref, 10, labels, cents, counts),
         lambda: kmeans2_np(win, m, ref, 10)),
        ("fit_support_plane (RANSAC 100 + LS)", f"{m} pts",
         lambda: fit_support_plane(win, m, *pargs, pl_out, pstats, work, vec),
         lambda: fit_support_plane_np(win, m, *pargs)),
        ("object_shape_on_plane", f"{len(above)} pts",
         lambda: object_shape_on_plane(above, len(above), plane, *fargs, scratch, tails, ext, pos, size, axes),
         lambda: object_shape_on_plane_np(above, len(above), plane, *fargs)),
        ("object_shape (PCA + 2/98 %)", f"{len(obj)} pts",
         lambda: object_shape(obj, len(obj), 2.0, 98.0, scratch, work, pos, size, axes),
         lambda: object_shape_np(obj, len(obj), 2.0, 98.0)),
        ("marker_mask (full frame)", "640x480",
         lambda: marker_mask(sc.color, 0, 0, w, h, 200, 40, mask),
         lambda: marker_mask_np(sc.color, 0, 0, w, h, 200, 40)),
        ("largest_blob (full frame)", "640x480",
         lambda: largest_blob(mask, 0, 0, w, h, 12, 6000, lbl, parent, stats, uv),
         lambda: largest_blob_np(mask_np, 0, 0, 12, 6000)),
        ("ObjectEstimator.estimate (1 object)", "",
         lambda: est.estimate(sc.depth, intr, sc.boxes[0]),
         lambda: est.estimate_reference(sc.depth, intr, sc.boxes[0])),
        ("MarkerTracker.update (121x121 ROI)", "",
         lambda: tracker.update(frame), marker_np),
        ("frame total: 3 objects + marker", "target <= 2 ms", frame_nb, frame_np),
    ]
    out = []
    for name, note, fn_nb, fn_np in rows:
        nb_med, nb_p99 = _time(fn_nb, repeat)
        np_med, np_p99 = _time(fn_np, max(10, repeat // 3))
        out.append({
            "kernel": name, "note": note, "numba_median_ms": nb_med, "numba_p99_ms": nb_p99,
            "numpy_median_ms": np_med, "numpy_p99_ms": np_p99, "speedup": np_med / nb_med,
        })
    return out


SHAPES = {  # the paper's objects as ray-cast primitives (true size: x width, y height, z depth)
    "apple 8 cm sphere": Sphere(-0.15, 0.62, 0.04),
    "bottle 7x22 cylinder": Cylinder(0.0, 0.65, 0.035, 0.22),
    "cup 8x9.5 cylinder": Cylinder(0.15, 0.62, 0.04, 0.095),
    "bowl 15x6 cylinder": Cylinder(-0.2, 0.75, 0.075, 0.06),
    "fork 18x0.8x2 box": Cuboid(0.05, 0.55, (0.18, 0.008, 0.02)),
    "mouse 6x4x11 box": Cuboid(0.2, 0.75, (0.06, 0.04, 0.11)),
    "pitcher 12x20 cylinder": Cylinder(0.0, 0.80, 0.06, 0.20),
    "box 7x10x7": Cuboid(0.0, 0.60, (0.07, 0.10, 0.07)),
    "box 3x20x3": Cuboid(0.2, 0.80, (0.03, 0.20, 0.03)),
}


def accuracy() -> list[dict]:
    """Sorted size and centre error per shape, alone on the table (seed 0), for the
    default estimator and the paper's chain alone (depth window on the box width,
    k-means, PCA box of the visible surface)."""
    rows = []
    for name, ob in SHAPES.items():
        sc = render_scene([ob], seed=0, marker_world=None)
        true = np.sort(ob.size)[::-1]
        row = {"object": name, "true_m": [round(float(v), 4) for v in true]}
        for key, est in (("plane", ObjectEstimator()),
                         ("paper", ObjectEstimator(support_plane=False, window_side="width", complete_depth=False))):
            e = est.estimate(sc.depth, sc.intrinsics, sc.boxes[0])
            got = np.sort(e.size)[::-1]
            row[f"{key}_size_m"] = [round(float(v), 4) for v in got]
            row[f"{key}_max_rel_err"] = float(np.max(np.abs(got - true) / true))
            row[f"{key}_centre_err_m"] = float(np.linalg.norm(e.position - sc.centers_cam[0]))
        rows.append(row)
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=300, help="timed calls per kernel (numba)")
    ap.add_argument("--json", help="also write the rows as JSON: {latency: [{kernel, note, numba_median_ms, "
                    "numba_p99_ms, numpy_median_ms, numpy_p99_ms, speedup}], accuracy: [{object, true_m, "
                    "plane_size_m, plane_max_rel_err, plane_centre_err_m, paper_size_m, ...}]}")
    args = ap.parse_args(argv)
    rows = run(args.repeat)
    print(f"{'kernel':40s} {'':16s} {'numba med':>9s} {'p99':>7s} {'numpy med':>9s} {'p99':>7s} {'speed-up':>8s}")
    for r in rows:
        print(f"{r['kernel']:40s} {r['note']:16s} {r['numba_median_ms']:9.3f} {r['numba_p99_ms']:7.3f} "
              f"{r['numpy_median_ms']:9.3f} {r['numpy_p99_ms']:7.3f} {r['speedup']:7.1f}x")
    total = rows[-1]
    verdict = "OK" if total["numba_median_ms"] <= 2.0 else "OVER"
    print(f"frame total median {total['numba_median_ms']:.3f} ms (target <= 2 ms: {verdict}); times in ms")
    acc = accuracy()
    print()
    print(f"{'object (alone on the table)':28s} {'size (cm), support plane':26s} {'max err':>7s} {'centre':>7s}   "
          f"{'size (cm), paper chain':24s} {'max err':>7s} {'centre':>7s}")
    for r in acc:
        def cm(v: list[float]) -> str:
            return " ".join(f"{100 * x:5.1f}" for x in v)
        print(f"{r['object']:28s} {cm(r['plane_size_m']):26s} {100 * r['plane_max_rel_err']:6.0f}% "
              f"{100 * r['plane_centre_err_m']:5.1f}cm   {cm(r['paper_size_m']):24s} {100 * r['paper_max_rel_err']:6.0f}% "
              f"{100 * r['paper_centre_err_m']:5.1f}cm")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"latency": rows, "accuracy": acc}, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
