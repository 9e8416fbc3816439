"""The plane-aligned box of an object on its support plane (``rt.geometry.support_plane``
fits the plane): ``object_shape_on_plane`` (position, size and axes of the points above
the plane, robust percentile extents) and ``run_filter`` (drops isolated depth runs), each
with its numpy reference (``*_np``) beside it.
"""

from __future__ import annotations

import numpy as np

from rt.geometry.object_shape import _percentile
from rt.jit import helper, kernel

TAIL = 64  # order statistics kept per tail by _extents (more: quickselect); tails buffer [2, TAIL]


@helper
def _extents(points: np.ndarray, n: int, step: int, ox: float, oy: float, oz: float, ax: float, ay: float, az: float,
             lo_pct: float, hi_pct: float, scratch: np.ndarray, tails: np.ndarray, out: np.ndarray) -> None:
    """out[0:2] = lo, hi percentiles (numpy's linear method) of (p - o) . a over every
    step-th point. Near-extreme percentiles come from the smallest and largest values
    kept sorted in ``tails[0]`` and ``tails[1]`` (one pass, nothing reordered); when
    a tail would need more than ``tails.shape[1]`` values, quickselect on ``scratch``."""
    m = (n + step - 1) // step
    rlo = lo_pct / 100.0 * (m - 1)
    rhi = hi_pct / 100.0 * (m - 1)
    ilo = int(np.floor(rlo))
    ihi = int(np.floor(rhi))
    klo = ilo + 2  # order statistics ilo, ilo + 1 from the bottom
    khi = m - ihi + 1  # order statistics ihi, ihi + 1 counted from the top
    cap = tails.shape[1]
    if m < 2 or klo > cap or khi > cap:
        c = 0
        for i in range(0, n, step):
            scratch[c] = (points[i, 0] - ox) * ax + (points[i, 1] - oy) * ay + (points[i, 2] - oz) * az
            c += 1
        out[0] = _percentile(scratch, m, lo_pct)
        out[1] = _percentile(scratch, m, hi_pct)
        return
    low = tails[0]
    high = tails[1]
    nl = 0
    nh = 0
    # visit the m points in the scrambled order (q * P) mod m, P prime and coprime to m:
    # row-major clouds are nearly sorted along most directions, which would make every
    # value an insertion into a tail
    prime = (7919 if m % 7919 != 0 else 7907) % m
    q = 0
    for _ in range(m):
        i = q * step
        q += prime
        if q >= m:
            q -= m
        x = (points[i, 0] - ox) * ax + (points[i, 1] - oy) * ay + (points[i, 2] - oz) * az
        if nl < klo or x < low[nl - 1]:
            j = nl if nl < klo else klo - 1
            while j > 0 and low[j - 1] > x:
                low[j] = low[j - 1]
                j -= 1
            low[j] = x
            if nl < klo:
                nl += 1
        if nh < khi or x > high[nh - 1]:
            j = nh if nh < khi else khi - 1
            while j > 0 and high[j - 1] < x:
                high[j] = high[j - 1]
                j -= 1
            high[j] = x
            if nh < khi:
                nh += 1
    a = low[ilo]
    b = low[ilo + 1] if ilo + 1 < m else a
    out[0] = a + (b - a) * (rlo - ilo)
    a = high[m - 1 - ihi]
    b = high[m - 2 - ihi] if ihi + 1 < m else a
    out[1] = a + (b - a) * (rhi - ihi)


@kernel
def object_shape_on_plane(
    points: np.ndarray,
    n: int,
    plane: np.ndarray,
    lo_pct: float,
    hi_pct: float,
    foot_lo_pct: float,
    foot_hi_pct: float,
    rest_gap_m: float,
    n_angles: int,
    refine_levels: int,
    search_points: int,
    complete: bool,
    scratch: np.ndarray,
    tails: np.ndarray,
    ext: np.ndarray,
    position: np.ndarray,
    size: np.ndarray,
    axes: np.ndarray,
) -> float:
    """Box of an object standing on ``plane`` (definitions in docs/perception.md).
    ``scratch``: float64 [>= n]; ``tails``: float64 [2, TAIL]; ``ext``: float64 [>= 2]. Returns the hidden depth
    added by the completion (metres; 0 when none), or -1 when n == 0 (outputs zeroed)."""
    for j in range(3):
        position[j] = 0.0
        size[j] = 0.0
        for i in range(3):
            axes[j, i] = 0.0
    if n == 0:
        return -1.0
    nx, ny, nz, d = plane[0], plane[1], plane[2], plane[3]
    for i in range(n):
        scratch[i] = points[i, 0] * nx + points[i, 1] * ny + points[i, 2] * nz + d
    top = _percentile(scratch, n, hi_pct)
    low = _percentile(scratch, n, lo_pct)
    bottom = 0.0 if low <= rest_gap_m else low
    ex, ey, ez = 1.0, 0.0, 0.0
    if abs(nx) > 0.9:
        ex, ey, ez = 0.0, 1.0, 0.0
    t1x = ey * nz - ez * ny
    t1y = ez * nx - ex * nz
    t1z = ex * ny - ey * nx
    ln = np.sqrt(t1x * t1x + t1y * t1y + t1z * t1z)
    t1x /= ln
    t1y /= ln
    t1z /= ln
    t2x = ny * t1z - nz * t1y
    t2y = nz * t1x - nx * t1z
    t2z = nx * t1y - ny * t1x
    m1 = 0.0
    m2 = 0.0
    for i in range(n):
        m1 += points[i, 0] * t1x + points[i, 1] * t1y + points[i, 2] * t1z
        m2 += points[i, 0] * t2x + points[i, 1] * t2y + points[i, 2] * t2z
    m1 /= n
    m2 /= n
    c11 = 0.0
    c12 = 0.0
    c22 = 0.0
    for i in range(n):
        a = points[i, 0] * t1x + points[i, 1] * t1y + points[i, 2] * t1z - m1
        b = points[i, 0] * t2x + points[i, 1] * t2y + points[i, 2] * t2z - m2
        c11 += a * a
        c12 += a * b
        c22 += b * b
    phi = 0.5 * np.arctan2(2.0 * c12 / n, (c11 - c22) / n)
    # the mean's projection onto the plane: origin of the footprint coordinates
    q0x = m1 * t1x + m2 * t2x - d * nx
    q0y = m1 * t1y + m2 * t2y - d * ny
    q0z = m1 * t1z + m2 * t2z - d * nz
    # minimum-area footprint rectangle over n_angles orientations phi + k (pi/2) / n_angles
    step = n // search_points
    if step < 1:
        step = 1
    best = np.inf
    theta = phi
    delta = (0.5 * np.pi) / n_angles
    for kk in range(n_angles + 2 * refine_levels):
        if kk < n_angles:
            th = phi + kk * delta
        else:  # coarse-to-fine: best -/+ delta / 2, / 4, ...
            lev = (kk - n_angles) // 2
            if (kk - n_angles) % 2 == 0:
                centre = theta
            th = centre + (delta / 2.0 ** (lev + 1)) * (-1.0 if (kk - n_angles) % 2 == 0 else 1.0)
        ca = np.cos(th)
        sa = np.sin(th)
        _extents(points, n, step, q0x, q0y, q0z, ca * t1x + sa * t2x, ca * t1y + sa * t2y, ca * t1z + sa * t2z,
                 foot_lo_pct, foot_hi_pct, scratch, tails, ext)
        ea = ext[1] - ext[0]
        _extents(points, n, step, q0x, q0y, q0z, -sa * t1x + ca * t2x, -sa * t1y + ca * t2y, -sa * t1z + ca * t2z,
                 foot_lo_pct, foot_hi_pct, scratch, tails, ext)
        area = ea * (ext[1] - ext[0])
        if area < best:
            best = area
            theta = th
    ca = np.cos(theta)
    sa = np.sin(theta)
    axes[0, 0] = ca * t1x + sa * t2x
    axes[0, 1] = ca * t1y + sa * t2y
    axes[0, 2] = ca * t1z + sa * t2z
    axes[1, 0] = -sa * t1x + ca * t2x
    axes[1, 1] = -sa * t1y + ca * t2y
    axes[1, 2] = -sa * t1z + ca * t2z
    axes[2, 0] = nx
    axes[2, 1] = ny
    axes[2, 2] = nz
    for r in range(2):
        big = 0
        for j in range(1, 3):
            if abs(axes[r, j]) > abs(axes[r, big]):
                big = j
        if axes[r, big] < 0.0:
            for j in range(3):
                axes[r, j] = -axes[r, j]
    position[0] = q0x
    position[1] = q0y
    position[2] = q0z
    one = np.int64(1)  # not the literal 1: one compiled signature of _extents
    for r in range(2):
        _extents(points, n, one, q0x, q0y, q0z, axes[r, 0], axes[r, 1], axes[r, 2], foot_lo_pct, foot_hi_pct, scratch, tails,
                 ext)
        size[r] = ext[1] - ext[0]
        mid = 0.5 * (ext[0] + ext[1])
        position[0] += axes[r, 0] * mid
        position[1] += axes[r, 1] * mid
        position[2] += axes[r, 2] * mid
    size[2] = top - bottom
    lift = 0.5 * (top + bottom)
    position[0] += nx * lift
    position[1] += ny * lift
    position[2] += nz * lift
    hidden = 0.0
    if complete:
        # viewing ray to the box centre, its component in the plane (g) and elevation
        lr = np.sqrt(position[0] ** 2 + position[1] ** 2 + position[2] ** 2)
        rx = position[0] / lr
        ry = position[1] / lr
        rz = position[2] / lr
        sin_el = abs(rx * nx + ry * ny + rz * nz)
        c0 = rx * axes[0, 0] + ry * axes[0, 1] + rz * axes[0, 2]
        c1 = rx * axes[1, 0] + ry * axes[1, 1] + rz * axes[1, 2]
        k = 0 if abs(c0) >= abs(c1) else 1
        ck = c0 if k == 0 else c1
        w = size[1 - k]
        hidden = w - size[k]
        cap = 0.5 * size[2] * (1.0 - sin_el)
        if hidden > cap:
            hidden = cap
        if hidden > 0.0:
            sg = 1.0 if ck >= 0.0 else -1.0
            size[k] += hidden
            for j in range(3):
                position[j] += sg * axes[k, j] * 0.5 * hidden
        else:
            hidden = 0.0
    for i in range(1, 3):
        j = i
        while j > 0 and size[j] > size[j - 1]:
            t = size[j]
            size[j] = size[j - 1]
            size[j - 1] = t
            for c in range(3):
                t = axes[j, c]
                axes[j, c] = axes[j - 1, c]
                axes[j - 1, c] = t
            j -= 1
    return hidden


def object_shape_on_plane_np(
    points: np.ndarray, n: int, plane: np.ndarray, lo_pct: float, hi_pct: float, foot_lo_pct: float,
    foot_hi_pct: float, rest_gap_m: float, n_angles: int, refine_levels: int, search_points: int, complete: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Numpy reference of :func:`object_shape_on_plane`: (position, size, axes, hidden)."""
    if n == 0:
        return np.zeros(3), np.zeros(3), np.zeros((3, 3)), -1.0
    p = np.asarray(points[:n], np.float64)
    nv = np.asarray(plane[:3], np.float64)
    d = float(plane[3])
    h = p[:, 0] * nv[0] + p[:, 1] * nv[1] + p[:, 2] * nv[2] + d
    top = float(np.percentile(h, hi_pct))
    low = float(np.percentile(h, lo_pct))
    bottom = 0.0 if low <= rest_gap_m else low
    e = np.array([0.0, 1.0, 0.0]) if abs(nv[0]) > 0.9 else np.array([1.0, 0.0, 0.0])
    t1 = np.cross(e, nv)
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(nv, t1)
    uv = np.stack([p @ t1, p @ t2], axis=1)
    m = uv.mean(axis=0)
    c = (uv - m).T @ (uv - m)
    phi = 0.5 * np.arctan2(2.0 * c[0, 1] / n, (c[0, 0] - c[1, 1]) / n)
    q0 = m[0] * t1 + m[1] * t2 - d * nv
    sub = p[:: max(1, n // search_points)] - q0
    best, theta = np.inf, phi
    delta = (0.5 * np.pi) / n_angles

    def area(th: float) -> float:
        a = np.cos(th) * t1 + np.sin(th) * t2
        b = -np.sin(th) * t1 + np.cos(th) * t2
        ea = np.subtract(*np.percentile(sub @ a, [foot_hi_pct, foot_lo_pct]))
        eb = np.subtract(*np.percentile(sub @ b, [foot_hi_pct, foot_lo_pct]))
        return float(ea * eb)

    for kk in range(n_angles):
        th = phi + kk * delta
        ar = area(th)
        if ar < best:
            best, theta = ar, th
    for lev in range(refine_levels):
        centre = theta
        for sign in (-1.0, 1.0):
            th = centre + sign * delta / 2.0 ** (lev + 1)
            ar = area(th)
            if ar < best:
                best, theta = ar, th
    axes = np.stack([np.cos(theta) * t1 + np.sin(theta) * t2, -np.sin(theta) * t1 + np.cos(theta) * t2, nv])
    for r in range(2):
        if axes[r, int(np.argmax(np.abs(axes[r])))] < 0:
            axes[r] = -axes[r]
    s = (p - q0) @ axes[:2].T
    lo = np.percentile(s, foot_lo_pct, axis=0)
    hi = np.percentile(s, foot_hi_pct, axis=0)
    size = np.array([hi[0] - lo[0], hi[1] - lo[1], top - bottom])
    position = q0 + axes[:2].T @ (0.5 * (lo + hi)) + nv * 0.5 * (top + bottom)
    hidden = 0.0
    if complete:
        r = position / np.linalg.norm(position)
        sin_el = abs(float(r @ nv))
        cc = axes[:2] @ r
        k = 0 if abs(cc[0]) >= abs(cc[1]) else 1
        hidden = min(size[1 - k] - size[k], 0.5 * size[2] * (1.0 - sin_el))
        if hidden > 0.0:
            size[k] += hidden
            position = position + (1.0 if cc[k] >= 0 else -1.0) * axes[k] * 0.5 * hidden
        else:
            hidden = 0.0
    order = np.argsort(-size, kind="stable")
    return position, size[order], axes[order], float(hidden)


# ------------------------------------------------------------ isolated-point filter


@kernel
def run_filter(points: np.ndarray, n: int, radius: float, min_run: int, out: np.ndarray) -> int:
    """Drop isolated points: ``points[:n]`` is in image row-major order (as
    ``deproject_box`` writes it), so neighbouring pixels are neighbours in the array.
    A run is a maximal chain of consecutive points each within ``radius`` (3-D) of the
    previous one; the points of runs shorter than ``min_run`` are dropped (depth noise
    left above the plane is scattered single pixels). Copies the kept points into
    ``out`` in order (``out`` may be ``points``); returns how many."""
    r2 = radius * radius
    m = 0
    start = 0
    while start < n:
        end = start + 1
        while end < n:
            a = points[end, 0] - points[end - 1, 0]
            b = points[end, 1] - points[end - 1, 1]
            c = points[end, 2] - points[end - 1, 2]
            if a * a + b * b + c * c > r2:
                break
            end += 1
        if end - start >= min_run:
            for i in range(start, end):
                out[m, 0] = points[i, 0]
                out[m, 1] = points[i, 1]
                out[m, 2] = points[i, 2]
                m += 1
        start = end
    return m


def run_filter_np(points: np.ndarray, n: int, radius: float, min_run: int) -> np.ndarray:
    """Numpy reference of :func:`run_filter`."""
    p = points[:n]
    if n == 0:
        return p.copy()
    dv = np.diff(p, axis=0)
    brk = (dv[:, 0] ** 2 + dv[:, 1] ** 2 + dv[:, 2] ** 2) > radius * radius
    run_id = np.concatenate([[0], np.cumsum(brk)])
    lengths = np.bincount(run_id)
    return p[lengths[run_id] >= min_run]
