"""Object position and PCA-aligned 3D size from its point cloud.

Definitions (n points p_i):
  mean      mu = (1/n) sum p_i
  cov       C = (1/n) sum (p_i - mu)(p_i - mu)^T
  axes      e_0, e_1, e_2 = eigenvectors of C by decreasing eigenvalue; each signed so that
            its largest-magnitude component is positive
  extents   s_ik = (p_i - mu) . e_k;  lo_k, hi_k = percentiles lo_pct, hi_pct of s_.k
            (linear interpolation between order statistics, numpy's default method)
  size      size_k = hi_k - lo_k  (metres, in axis order: largest spread first)
  position  mu + sum_k e_k (lo_k + hi_k) / 2   (centre of the robust oriented box)

The cloud is what the camera sees (front surfaces), so the extent along the viewing
direction is that of the visible surface, not the full object depth.
"""

from __future__ import annotations

import numpy as np

from rt.jit import helper, kernel


@helper
def _jacobi_eig3(a: np.ndarray, v: np.ndarray) -> None:
    """Eigen-decompose the symmetric 3x3 ``a`` in place (cyclic Jacobi): on return the
    eigenvalues are on a's diagonal and the eigenvectors are v's columns."""
    for i in range(3):
        for j in range(3):
            v[i, j] = 1.0 if i == j else 0.0
    scale = abs(a[0, 0]) + abs(a[1, 1]) + abs(a[2, 2]) + 1e-300
    for _ in range(50):
        off = abs(a[0, 1]) + abs(a[0, 2]) + abs(a[1, 2])
        if off <= 1e-15 * scale:
            return
        for pq in range(3):
            if pq == 0:
                p, q = 0, 1
            elif pq == 1:
                p, q = 0, 2
            else:
                p, q = 1, 2
            apq = a[p, q]
            if abs(apq) <= 1e-300:
                continue
            theta = (a[q, q] - a[p, p]) / (2.0 * apq)
            t = 1.0 / (abs(theta) + np.sqrt(theta * theta + 1.0))
            if theta < 0.0:
                t = -t
            c = 1.0 / np.sqrt(t * t + 1.0)
            s = t * c
            for k in range(3):
                akp = a[k, p]
                akq = a[k, q]
                a[k, p] = c * akp - s * akq
                a[k, q] = s * akp + c * akq
            for k in range(3):
                apk = a[p, k]
                aqk = a[q, k]
                a[p, k] = c * apk - s * aqk
                a[q, k] = s * apk + c * aqk
            for k in range(3):
                vkp = v[k, p]
                vkq = v[k, q]
                v[k, p] = c * vkp - s * vkq
                v[k, q] = s * vkp + c * vkq


@helper
def _select(a: np.ndarray, n: int, k: int) -> float:
    """k-th smallest of a[:n] (0-based), partially reordering a in place (quickselect)."""
    lo = 0
    hi = n - 1
    while hi > lo:
        mid = (lo + hi) // 2
        x = a[lo]
        y = a[mid]
        z = a[hi]
        if x > y:
            x, y = y, x
        if y > z:
            y = z
            if x > y:
                y = x
        pivot = y
        i = lo
        j = hi
        while i <= j:
            while a[i] < pivot:
                i += 1
            while a[j] > pivot:
                j -= 1
            if i <= j:
                t = a[i]
                a[i] = a[j]
                a[j] = t
                i += 1
                j -= 1
        if k <= j:
            hi = j
        elif k >= i:
            lo = i
        else:
            return a[k]
    return a[k]


@helper
def _percentile(a: np.ndarray, n: int, q: float) -> float:
    """Percentile q (0..100) of a[:n], linear interpolation; reorders a."""
    rank = q / 100.0 * (n - 1)
    i = int(np.floor(rank))
    if i >= n - 1:
        return _select(a, n, n - 1)
    frac = rank - i
    lo = _select(a, n, i)
    hi = a[i + 1]
    for j in range(i + 2, n):  # after select, a[i+1:] >= a[i]; its minimum is order stat i+1
        if a[j] < hi:
            hi = a[j]
    return lo + (hi - lo) * frac


@helper
def _covariance3(points: np.ndarray, n: int, nx: float, ny: float, nz: float, d: float, tol: float,
                 min_count: int, work: np.ndarray, mean: np.ndarray) -> int:
    """Mean (into ``mean[3]``) and covariance (into ``work[3, 3]``, divided by the count) of
    the points of ``points[:n]`` within ``tol`` of the plane n . p + d = 0, or of all of them
    when ``tol < 0``. Returns the count; below ``min_count`` nothing is written."""
    take_all = tol < 0.0
    c = 0
    m0 = 0.0
    m1 = 0.0
    m2 = 0.0
    for i in range(n):
        if take_all or abs(points[i, 0] * nx + points[i, 1] * ny + points[i, 2] * nz + d) <= tol:
            m0 += points[i, 0]
            m1 += points[i, 1]
            m2 += points[i, 2]
            c += 1
    if c < min_count:
        return c
    m0 /= c
    m1 /= c
    m2 /= c
    c00 = 0.0
    c01 = 0.0
    c02 = 0.0
    c11 = 0.0
    c12 = 0.0
    c22 = 0.0
    for i in range(n):
        if take_all or abs(points[i, 0] * nx + points[i, 1] * ny + points[i, 2] * nz + d) <= tol:
            d0 = points[i, 0] - m0
            d1 = points[i, 1] - m1
            d2 = points[i, 2] - m2
            c00 += d0 * d0
            c01 += d0 * d1
            c02 += d0 * d2
            c11 += d1 * d1
            c12 += d1 * d2
            c22 += d2 * d2
    work[0, 0] = c00 / c
    work[0, 1] = c01 / c
    work[0, 2] = c02 / c
    work[1, 0] = c01 / c
    work[1, 1] = c11 / c
    work[1, 2] = c12 / c
    work[2, 0] = c02 / c
    work[2, 1] = c12 / c
    work[2, 2] = c22 / c
    mean[0] = m0
    mean[1] = m1
    mean[2] = m2
    return c


@kernel
def object_shape(
    points: np.ndarray,
    n: int,
    lo_pct: float,
    hi_pct: float,
    scratch: np.ndarray,
    work: np.ndarray,
    position: np.ndarray,
    size: np.ndarray,
    axes: np.ndarray,
) -> int:
    """Position, PCA-aligned size and axes (rows) of ``points[:n]`` into the preallocated
    ``position[3]``, ``size[3]``, ``axes[3, 3]``. ``scratch``: float64 [>= n];
    ``work``: float64 [3, 3]. Returns n (0: nothing estimated, outputs zeroed)."""
    for j in range(3):
        position[j] = 0.0
        size[j] = 0.0
        for i in range(3):
            axes[j, i] = 0.0
    if n == 0:
        return 0
    _covariance3(points, n, 0.0, 0.0, 0.0, 0.0, -1.0, np.int64(1), work, position)  # all points; position = centroid
    m0 = position[0]
    m1 = position[1]
    m2 = position[2]
    _jacobi_eig3(work, axes)  # eigenvalues on work's diagonal, eigenvectors = axes' columns
    e0 = work[0, 0]
    e1 = work[1, 1]
    e2 = work[2, 2]
    # order (indices of the columns by decreasing eigenvalue)
    i0, i1, i2 = 0, 1, 2
    if e1 > e0:
        i0, i1 = i1, i0
        e0, e1 = e1, e0
    if e2 > e1:
        i1, i2 = i2, i1
        e1, e2 = e2, e1
    if e1 > e0:
        i0, i1 = i1, i0
    # rows of work <- sorted, sign-normalised eigenvectors; then copy to axes
    for r in range(3):
        col = i0 if r == 0 else (i1 if r == 1 else i2)
        big = 0
        for j in range(1, 3):
            if abs(axes[j, col]) > abs(axes[big, col]):
                big = j
        sgn = 1.0 if axes[big, col] >= 0.0 else -1.0
        for j in range(3):
            work[r, j] = sgn * axes[j, col]
    for r in range(3):
        for j in range(3):
            axes[r, j] = work[r, j]
    position[0] = m0
    position[1] = m1
    position[2] = m2
    for r in range(3):
        a0 = axes[r, 0]
        a1 = axes[r, 1]
        a2 = axes[r, 2]
        for i in range(n):
            scratch[i] = (points[i, 0] - m0) * a0 + (points[i, 1] - m1) * a1 + (points[i, 2] - m2) * a2
        lo = _percentile(scratch, n, lo_pct)
        hi = _percentile(scratch, n, hi_pct)
        size[r] = hi - lo
        mid = 0.5 * (lo + hi)
        position[0] += a0 * mid
        position[1] += a1 * mid
        position[2] += a2 * mid
    return n


def object_shape_np(
    points: np.ndarray, n: int, lo_pct: float, hi_pct: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Numpy reference of :func:`object_shape`: returns (position, size, axes)."""
    p = points[:n].astype(np.float64)
    if n == 0:
        return np.zeros(3), np.zeros(3), np.zeros((3, 3))
    mu = p.mean(axis=0)
    d = p - mu
    cov = d.T @ d / n
    w, v = np.linalg.eigh(cov)
    axes = v[:, np.argsort(-w, kind="stable")].T.copy()
    for r in range(3):
        big = int(np.argmax(np.abs(axes[r])))
        if axes[r, big] < 0:
            axes[r] = -axes[r]
    s = d @ axes.T
    lo = np.percentile(s, lo_pct, axis=0)
    hi = np.percentile(s, hi_pct, axis=0)
    position = mu + axes.T @ (0.5 * (lo + hi))
    return position, hi - lo, axes


@kernel
def complete_hidden_depth(position: np.ndarray, size: np.ndarray, axes: np.ndarray, min_ratio: float) -> float:
    """Convex-object completion of a visible-surface box (no support plane known).

    ``r = position / |position|`` is the viewing ray to the box centre; ``k`` the axis
    row most parallel to it (first on ties); ``w`` the smaller of the two other sizes.
    Assuming the object is as deep along the ray as it is wide across it (convex,
    roughly symmetric: bottle, cup, apple), the hidden depth is ``max(0, w - size_k)``;
    ``position`` moves away from the camera by half of it along axis k and
    ``size_k`` grows by it (the size order, largest first, is kept). A visible
    surface that is flat along the ray (``size_k < min_ratio * w``: a card, a box seen
    face-on) shows no convex body and is left as it is. Returns the hidden depth
    (metres)."""
    ln = np.sqrt(position[0] ** 2 + position[1] ** 2 + position[2] ** 2)
    if ln <= 0.0:
        return 0.0
    best = -1.0
    k = 0
    sgn = 1.0
    for r in range(3):
        c = (axes[r, 0] * position[0] + axes[r, 1] * position[1] + axes[r, 2] * position[2]) / ln
        if abs(c) > best:
            best = abs(c)
            k = r
            sgn = 1.0 if c >= 0.0 else -1.0
    w = np.inf
    for r in range(3):
        if r != k and size[r] < w:
            w = size[r]
    hidden = w - size[k]
    if hidden <= 0.0 or size[k] < min_ratio * w:
        return 0.0
    for j in range(3):
        position[j] += sgn * axes[k, j] * 0.5 * hidden
    size[k] += hidden
    return hidden


def complete_hidden_depth_np(
    position: np.ndarray, size: np.ndarray, axes: np.ndarray, min_ratio: float
) -> tuple[np.ndarray, np.ndarray, float]:
    """Numpy reference of :func:`complete_hidden_depth` (returns new arrays)."""
    position, size = np.array(position, np.float64), np.array(size, np.float64)
    ln = float(np.linalg.norm(position))
    if ln <= 0.0:
        return position, size, 0.0
    c = axes @ position / ln
    k = int(np.argmax(np.abs(c)))
    w = float(np.min(np.delete(size, k)))
    hidden = w - size[k]
    if hidden <= 0.0 or size[k] < min_ratio * w:
        return position, size, 0.0
    position += (1.0 if c[k] >= 0 else -1.0) * axes[k] * 0.5 * hidden
    size[k] += hidden
    return position, size, float(hidden)
