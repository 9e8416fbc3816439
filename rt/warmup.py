"""Parallel JIT warm-up for cold starts (empty numba cache).

Compiling every numba kernel the session needs takes ~10 s of CPU on a small 2-core machine
when the cache is empty (first start after install, or after an update). The kernels of the
object-estimation path (support plane, k-means, PCA shape, box deprojection; ~6.5 s) are
compiled by two child processes *while* the session compiles the loop's own kernels
(renderer, marker tracker, intent, control; ~3.7 s):

- ``python -m rt.warmup estimator`` runs ``ObjectEstimator.estimate`` once on a synthetic
  depth frame (every kernel of the path, in pipeline order);
- ``python -m rt.warmup shape`` compiles the largest kernel, ``object_shape_on_plane``
  (~2.4 s), directly with the estimator's own buffers, so it is in the cache by the time
  the first child reaches it (if it is not, that child compiles it itself: slower, never
  wrong).

Their results land in the shared numba cache, from which the session then loads them. With a
warm cache (the usual case) no child is started.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np


def _detector_path_dispatchers() -> list:
    from rt.geometry import deproject, kmeans, object_shape, support_plane

    names = [
        (support_plane, "object_shape_on_plane"), (support_plane, "fit_support_plane"),
        (kmeans, "kmeans2"), (object_shape, "object_shape"), (deproject, "deproject_box"),
    ]
    return [getattr(m, n) for m, n in names if hasattr(m, n)]


def cache_is_cold() -> bool:
    """True when a detector-path kernel has no numba cache index yet (numba internals,
    guarded: any surprise counts as warm, i.e. no child)."""
    try:
        for d in _detector_path_dispatchers():
            index = d._cache._cache_file._index_path
            if not os.path.exists(index):
                return True
    except (AttributeError, ImportError):
        return False
    return False


def warm_object_estimator(width: int = 640, height: int = 480) -> None:
    """Run ``ObjectEstimator.estimate`` once with the session's argument types."""
    from rt.camera.base import Intrinsics
    from rt.perception.objects import ObjectEstimator

    intr = Intrinsics(width, height, 385.0, 385.0, width / 2, height / 2)
    depth = np.full((height, width), 1200, dtype=np.uint16)
    yy, xx = np.mgrid[0:height, 0:width]
    depth[(xx - 320) ** 2 + (yy - 240) ** 2 < 40**2] = 1000  # an object on a farther plane
    est = ObjectEstimator()
    est.estimate(depth, intr, (280.5, 200.5, 360.5, 280.5))


def warm_shape_kernel() -> None:
    """Compile ``object_shape_on_plane`` with exactly the argument types ``estimate`` passes
    (the estimator's own buffers and settings; a horizontal plane under a small box)."""
    from rt.geometry.support_plane import object_shape_on_plane
    from rt.perception.objects import ObjectEstimator

    est = ObjectEstimator()
    rng = np.random.default_rng(0)
    n = min(400, est._obj.shape[0])
    est._obj[:n] = rng.uniform((-0.03, -0.05, 0.6), (0.03, 0.05, 0.66), (n, 3))
    est._plane[:] = (0.0, -1.0, 0.0, 0.05)
    object_shape_on_plane(
        est._obj, n, est._plane, est.lo_pct, est.hi_pct, est.footprint_lo_pct, est.footprint_hi_pct,
        est.rest_gap_m, est.footprint_angles, est.footprint_refine,
        est.footprint_search_points, est.complete_depth, est._scratch, est._tails, est._ext,
        est._position, est._size, est._axes,
    )


JOBS = {"estimator": warm_object_estimator, "shape": warm_shape_kernel}


def start_background_warmup() -> list[subprocess.Popen]:
    """Start the children that compile the detector-path kernels, if the cache is cold
    (none when it is warm)."""
    if not cache_is_cold():
        return []
    root = str(Path(__file__).resolve().parents[1])
    return [
        subprocess.Popen([sys.executable, "-m", "rt.warmup", job], cwd=root,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        for job in JOBS
    ]


def wait_for(children: list[subprocess.Popen], timeout_s: float = 120.0) -> None:
    """Wait for the warm-up children; one that is still running after ``timeout_s`` is
    killed (the session then compiles what is missing itself)."""
    for child in children:
        try:
            child.wait(timeout_s)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()


if __name__ == "__main__":  # pragma: no cover - the children
    JOBS[sys.argv[1] if len(sys.argv) > 1 else "estimator"]()
