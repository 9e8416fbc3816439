"""Deprojection (paper eq. 1), robust depth sample, box region -> point cloud.

Intrinsics go into the kernels as ``k = [fx, fy, ppx, ppy]`` (float64, see
``Intrinsics.as_array``). Depth is either raw device units (uint16, ``depth_scale``
metres per unit) or metres (float32/float64 with ``depth_scale = 1.0``); a depth of 0
means "no measurement". Pixel (u, v) = (column, row) with integer pixel centres.

Eq. 1:  x = (u - ppx) / fx * z,  y = (v - ppy) / fy * z,  z = depth * depth_scale.
Lens distortion is ignored (as in the paper; the D455 colour stream the depth is
aligned to reports near-zero coefficients).
"""

from __future__ import annotations

import numpy as np

from rt.jit import helper, kernel

# ---------------------------------------------------------------------------- eq. 1


@kernel
def deproject_pixel(u: float, v: float, z: float, k: np.ndarray, out: np.ndarray) -> None:
    """Eq. 1 for one pixel: writes (x, y, z) into ``out[0:3]``."""
    out[0] = (u - k[2]) / k[0] * z
    out[1] = (v - k[3]) / k[1] * z
    out[2] = z


def deproject_pixel_np(u: float, v: float, z: float, k: np.ndarray) -> np.ndarray:
    """Numpy reference of :func:`deproject_pixel`."""
    return np.array([(u - k[2]) / k[0] * z, (v - k[3]) / k[1] * z, z], dtype=np.float64)


# ------------------------------------------------------------- robust depth sample


@helper
def _insertion_sort(a: np.ndarray, n: int) -> None:
    for i in range(1, n):
        x = a[i]
        j = i - 1
        while j >= 0 and a[j] > x:
            a[j + 1] = a[j]
            j -= 1
        a[j + 1] = x


@helper
def _median_sorted(a: np.ndarray, lo: int, hi: int) -> float:
    """Median of the sorted slice a[lo:hi] (hi > lo), as np.median defines it."""
    n = hi - lo
    mid = lo + n // 2
    if n % 2 == 1:
        return a[mid]
    return 0.5 * (a[mid - 1] + a[mid])


@kernel
def robust_depth(
    depth: np.ndarray,
    depth_scale: float,
    u: float,
    v: float,
    radius: int,
    step: int,
    min_m: float,
    max_m: float,
    outlier_m: float,
    min_valid: int,
    scratch: np.ndarray,
) -> float:
    """Robust depth (metres) around pixel (u, v); NaN when too few valid samples.

    Samples: rows/columns ``round(v) - radius .. round(v) + radius`` in steps of ``step``,
    clipped to the image. Valid: ``min_m <= depth * depth_scale <= max_m`` (zeros are
    invalid). ``m0`` = median of the valid samples; the result is the median of the valid
    samples with ``|z - m0| <= outlier_m``. ``scratch``: float64 buffer holding at least
    ``(2 * radius // step + 1) ** 2`` values.
    """
    h = depth.shape[0]
    w = depth.shape[1]
    uc = int(np.floor(u + 0.5))
    vc = int(np.floor(v + 0.5))
    if step < 1:
        step = 1
    cap = scratch.shape[0]
    n = 0
    r = vc - radius
    while r <= vc + radius:
        if 0 <= r < h:
            c = uc - radius
            while c <= uc + radius:
                if 0 <= c < w and n < cap:
                    z = depth[r, c] * depth_scale
                    if z > 0.0 and z >= min_m and z <= max_m:
                        scratch[n] = z
                        n += 1
                c += step
        r += step
    if n < min_valid or n == 0:
        return np.nan
    _insertion_sort(scratch, n)
    lo = np.int64(0)  # not the literal 0: one compiled signature of _median_sorted
    m0 = _median_sorted(scratch, lo, n)
    while m0 - scratch[lo] > outlier_m:  # same test as |z - m0| <= outlier_m
        lo += 1
    hi = n
    while scratch[hi - 1] - m0 > outlier_m:
        hi -= 1
    if hi - lo < min_valid:
        return np.nan
    return _median_sorted(scratch, lo, hi)


def robust_depth_np(
    depth: np.ndarray,
    depth_scale: float,
    u: float,
    v: float,
    radius: int,
    step: int,
    min_m: float,
    max_m: float,
    outlier_m: float,
    min_valid: int,
) -> float:
    """Numpy reference of :func:`robust_depth`."""
    h, w = depth.shape
    uc = int(np.floor(u + 0.5))
    vc = int(np.floor(v + 0.5))
    step = max(1, step)
    rows = np.arange(vc - radius, vc + radius + 1, step)
    cols = np.arange(uc - radius, uc + radius + 1, step)
    rows = rows[(rows >= 0) & (rows < h)]
    cols = cols[(cols >= 0) & (cols < w)]
    z = depth[np.ix_(rows, cols)].astype(np.float64).ravel() * depth_scale
    z = z[(z > 0) & (z >= min_m) & (z <= max_m)]
    if z.size < min_valid or z.size == 0:
        return float("nan")
    m0 = np.median(z)
    kept = z[np.abs(z - m0) <= outlier_m]
    if kept.size < min_valid or kept.size == 0:
        return float("nan")
    return float(np.median(kept))


# ------------------------------------------------------- box region -> point cloud


@kernel
def deproject_box(
    depth: np.ndarray,
    depth_scale: float,
    k: np.ndarray,
    x0: int,
    y0: int,
    x1: int,
    y1: int,
    stride: int,
    min_m: float,
    max_m: float,
    out: np.ndarray,
) -> int:
    """Deproject the pixels of the box [x0, x1) x [y0, y1) (clipped to the image) into
    ``out[:n, 0:3]``; returns n. Every ``stride``-th row and column from (x0, y0); pixels
    with depth outside [min_m, max_m] (or 0) are skipped; stops when ``out`` is full."""
    h = depth.shape[0]
    w = depth.shape[1]
    if x0 < 0:
        x0 = 0
    if y0 < 0:
        y0 = 0
    if x1 > w:
        x1 = w
    if y1 > h:
        y1 = h
    if stride < 1:
        stride = 1
    fx = k[0]
    fy = k[1]
    ppx = k[2]
    ppy = k[3]
    cap = out.shape[0]
    n = 0
    for r in range(y0, y1, stride):
        for c in range(x0, x1, stride):
            z = depth[r, c] * depth_scale
            if z > 0.0 and z >= min_m and z <= max_m:
                if n >= cap:
                    return n
                out[n, 0] = (c - ppx) / fx * z
                out[n, 1] = (r - ppy) / fy * z
                out[n, 2] = z
                n += 1
    return n


def deproject_box_np(
    depth: np.ndarray,
    depth_scale: float,
    k: np.ndarray,
    x0: int,
    y0: int,
    x1: int,
    y1: int,
    stride: int,
    min_m: float,
    max_m: float,
    max_points: int,
) -> np.ndarray:
    """Numpy reference of :func:`deproject_box`: returns the [n, 3] points."""
    h, w = depth.shape
    x0, y0, x1, y1 = max(0, x0), max(0, y0), min(w, x1), min(h, y1)
    stride = max(1, stride)
    rows = np.arange(y0, y1, stride)
    cols = np.arange(x0, x1, stride)
    if rows.size == 0 or cols.size == 0:
        return np.zeros((0, 3))
    rr, cc = np.meshgrid(rows, cols, indexing="ij")
    z = depth[rr, cc].astype(np.float64) * depth_scale
    ok = (z > 0) & (z >= min_m) & (z <= max_m)
    z, rr, cc = z[ok], rr[ok], cc[ok]
    pts = np.stack([(cc - k[2]) / k[0] * z, (rr - k[3]) / k[1] * z, z], axis=1)
    return pts[:max_points]


# ------------------------------------------------- pixel + depth image -> 3D point


class PixelDeprojector:
    """3D point of an image pixel from the aligned depth image: ``robust_depth`` around
    (u, v), then eq. 1. Used for the wrist keypoint of the hand pipeline (paper: P_h^3D
    from P_h^2D) and the wrist marker. ``point`` returns a view of a preallocated [3]
    buffer (copy it to keep it) or None when there is no valid depth near the pixel."""

    def __init__(
        self,
        *,
        radius_px: int = 3,
        step: int = 1,
        min_depth_m: float = 0.1,
        max_depth_m: float = 4.0,
        outlier_m: float = 0.03,
        min_valid: int = 3,
    ) -> None:
        self.radius_px = int(radius_px)
        self.step = max(1, int(step))
        self.min_depth_m = float(min_depth_m)
        self.max_depth_m = float(max_depth_m)
        self.outlier_m = float(outlier_m)
        self.min_valid = int(min_valid)
        side = (2 * self.radius_px) // self.step + 1
        self._scratch = np.zeros(side * side, np.float64)
        self._k = np.zeros(4, np.float64)
        self._xyz = np.zeros(3, np.float64)
        self.depth_m = float("nan")

    def point(self, depth: np.ndarray, intrinsics, u: float, v: float) -> np.ndarray | None:
        """``depth``: uint16 device units (``intrinsics.depth_scale``) or float metres."""
        scale = float(intrinsics.depth_scale) if depth.dtype == np.uint16 else 1.0
        z = robust_depth(
            depth, scale, float(u), float(v), self.radius_px, self.step, self.min_depth_m,
            self.max_depth_m, self.outlier_m, self.min_valid, self._scratch,
        )
        self.depth_m = z
        if z != z:
            return None
        k = self._k
        k[0], k[1], k[2], k[3] = intrinsics.fx, intrinsics.fy, intrinsics.ppx, intrinsics.ppy
        deproject_pixel(float(u), float(v), z, k, self._xyz)
        return self._xyz
