"""Support plane (the table) under an object: deterministic RANSAC + least squares, the
points above it, the plane-aligned object box, and the k-means split-gap test.

Plane: ``(n, d)`` with ``|n| = 1``, oriented so that the camera centre (the origin) is
on its positive side, ``d > 0``. Height of a point: ``h(p) = n . p + d`` (metres,
positive toward the camera, i.e. above the table).

``fit_support_plane`` (RANSAC):
  * hypotheses: ``n_hyp`` triples of point indices drawn with a 64-bit LCG
    (``s <- s * 6364136223846793005 + 1442695040888963407 mod 2^64``, index =
    ``(s >> 33) mod n``) from the fixed seed ``seed``: a first point i drawn until
    one projects into the border ring of the detection box (``box = [x0, y0, x1, y1,
    ring_frac]``, pixels, with ``k = [fx, fy, ppx, ppy]``; the table shows around the
    object, at most ``max_tries`` draws, the last one kept), then j and k
    each drawn until one lies within ``sample_radius`` of point i (at most
    ``max_tries`` draws each; the last draw is kept), so that the three usually lie
    on one surface; a triple whose cross product is shorter than 1e-12 is skipped
  * score on every ``step``-th point (``step = max(1, n // score_points)``):
    ``inliers - behind_weight * behind`` with inlier ``|h| <= tol`` and behind
    ``h < -tol`` (seen *through* the plane: a support plane hides nothing behind it,
    which is what tells the table from an object's own flat face); the first best
    hypothesis wins ties
  * refinement, at most ``refine`` times: least-squares plane through all inliers
    (centroid, smallest-eigenvalue eigenvector of their covariance), re-oriented; it
    stops (keeping the previous plane) when the full-set score would drop
  Returns the inlier count on all points; ``plane[0:4] = nx, ny, nz, d`` and
  ``stats[0:2] = inliers, behind`` (all points, final plane).
"""

from __future__ import annotations

import numpy as np

from rt.geometry.object_shape import _covariance3, _jacobi_eig3, _percentile
from rt.jit import helper, kernel

_LCG_A = 6364136223846793005
_LCG_C = 1442695040888963407
_MASK = (1 << 64) - 1


@helper
def _lcg(s: np.uint64) -> np.uint64:
    return s * np.uint64(_LCG_A) + np.uint64(_LCG_C)


@helper
def _d2(points: np.ndarray, i: int, j: int) -> float:
    a = points[j, 0] - points[i, 0]
    b = points[j, 1] - points[i, 1]
    c = points[j, 2] - points[i, 2]
    return a * a + b * b + c * c


@helper
def _refine(points: np.ndarray, n: int, tol: float, plane: np.ndarray, work: np.ndarray, vec: np.ndarray) -> int:
    """Least-squares plane through the inliers of ``plane``; returns their count (plane
    left unchanged when fewer than 3)."""
    c = _covariance3(points, n, plane[0], plane[1], plane[2], plane[3], tol, np.int64(3), work, vec[0])
    if c < 3:
        return c
    m0 = vec[0, 0]  # the inliers' centroid (vec's first row, before the eigenvectors overwrite it)
    m1 = vec[0, 1]
    m2 = vec[0, 2]
    _jacobi_eig3(work, vec)
    j = 0
    if work[1, 1] < work[j, j]:
        j = 1
    if work[2, 2] < work[j, j]:
        j = 2
    nx = vec[0, j]
    ny = vec[1, j]
    nz = vec[2, j]
    s = np.sqrt(nx * nx + ny * ny + nz * nz)
    nx /= s
    ny /= s
    nz /= s
    d = -(nx * m0 + ny * m1 + nz * m2)
    if d < 0.0:
        nx, ny, nz, d = -nx, -ny, -nz, -d
    plane[0] = nx
    plane[1] = ny
    plane[2] = nz
    plane[3] = d
    return c


@kernel
def fit_support_plane(
    points: np.ndarray,
    n: int,
    tol: float,
    n_hyp: int,
    sample_radius: float,
    max_tries: int,
    k: np.ndarray,
    box: np.ndarray,
    score_points: int,
    behind_weight: float,
    refine: int,
    seed: int,
    plane: np.ndarray,
    stats: np.ndarray,
    work: np.ndarray,
    vec: np.ndarray,
) -> int:
    """See the module docstring. ``work``, ``vec``: float64 [3, 3] scratch."""
    for j in range(4):
        plane[j] = 0.0
    stats[0] = 0
    stats[1] = 0
    if n < 3:
        return 0
    step = n // score_points
    if step < 1:
        step = 1
    s = np.uint64(seed)
    best = -1e300
    found = False
    un = np.uint64(n)
    sh = np.uint64(33)
    r2 = sample_radius * sample_radius
    for _ in range(n_hyp):
        i = np.int64(0)
        for _t in range(max_tries):
            s = _lcg(s)
            i = np.int64((s >> sh) % un)
            if _on_border(points, i, k, box):
                break
        j = i
        for _t in range(max_tries):
            s = _lcg(s)
            j = np.int64((s >> sh) % un)
            if _d2(points, i, j) <= r2:
                break
        kk = i
        for _t in range(max_tries):
            s = _lcg(s)
            kk = np.int64((s >> sh) % un)
            if _d2(points, i, kk) <= r2:
                break
        ax = points[j, 0] - points[i, 0]
        ay = points[j, 1] - points[i, 1]
        az = points[j, 2] - points[i, 2]
        bx = points[kk, 0] - points[i, 0]
        by = points[kk, 1] - points[i, 1]
        bz = points[kk, 2] - points[i, 2]
        nx = ay * bz - az * by
        ny = az * bx - ax * bz
        nz = ax * by - ay * bx
        ln = np.sqrt(nx * nx + ny * ny + nz * nz)
        if ln < 1e-12:
            continue
        nx /= ln
        ny /= ln
        nz /= ln
        d = -(nx * points[i, 0] + ny * points[i, 1] + nz * points[i, 2])
        if d < 0.0:
            nx, ny, nz, d = -nx, -ny, -nz, -d
        inl = 0
        beh = 0
        for q in range(0, n, step):
            h = points[q, 0] * nx + points[q, 1] * ny + points[q, 2] * nz + d
            if abs(h) <= tol:
                inl += 1
            elif h < -tol:
                beh += 1
        score = inl - behind_weight * beh
        if score > best:
            best = score
            found = True
            plane[0] = nx
            plane[1] = ny
            plane[2] = nz
            plane[3] = d
    if not found:
        return 0
    _count(points, n, tol, plane, stats)
    for _ in range(refine):
        b0, b1, b2, b3 = plane[0], plane[1], plane[2], plane[3]
        s0, s1 = stats[0], stats[1]
        if _refine(points, n, tol, plane, work, vec) < 3:
            break
        _count(points, n, tol, plane, stats)
        if stats[0] - behind_weight * stats[1] < s0 - behind_weight * s1:  # refinement made it worse
            plane[0], plane[1], plane[2], plane[3] = b0, b1, b2, b3
            stats[0], stats[1] = s0, s1
            break
    return int(stats[0])


@helper
def _count(points: np.ndarray, n: int, tol: float, plane: np.ndarray, stats: np.ndarray) -> None:
    inl = 0
    beh = 0
    for q in range(n):
        h = points[q, 0] * plane[0] + points[q, 1] * plane[1] + points[q, 2] * plane[2] + plane[3]
        if abs(h) <= tol:
            inl += 1
        elif h < -tol:
            beh += 1
    stats[0] = inl
    stats[1] = beh


@helper
def _on_border(points: np.ndarray, i: int, k: np.ndarray, box: np.ndarray) -> bool:
    """Whether point i projects into the border ring of the box: ``box = [x0, y0, x1, y1,
    ring_frac]``; the ring is ``ring_frac`` of the box's width (height) wide."""
    z = points[i, 2]
    if z <= 0.0:
        return False
    u = k[0] * points[i, 0] / z + k[2]
    v = k[1] * points[i, 1] / z + k[3]
    rw = box[4] * (box[2] - box[0])
    rh = box[4] * (box[3] - box[1])
    return u < box[0] + rw or u >= box[2] - rw or v < box[1] + rh or v >= box[3] - rh


def _lcg_py(s: int) -> int:
    return (s * _LCG_A + _LCG_C) & _MASK


def _orient(nv: np.ndarray, d: float) -> tuple[np.ndarray, float]:
    return (-nv, -d) if d < 0.0 else (nv, d)


def fit_support_plane_np(
    points: np.ndarray, n: int, tol: float, n_hyp: int, sample_radius: float, max_tries: int, k: np.ndarray,
    box: np.ndarray, score_points: int, behind_weight: float, refine: int, seed: int,
) -> tuple[np.ndarray, int, int]:
    """Numpy reference of :func:`fit_support_plane`: (plane[4], inliers, behind)."""
    p = np.asarray(points[:n], np.float64)
    if n < 3:
        return np.zeros(4), 0, 0
    step = max(1, n // score_points)
    sub = p[::step]
    s = seed & _MASK
    with np.errstate(divide="ignore", invalid="ignore"):
        u = k[0] * p[:, 0] / p[:, 2] + k[2]
        v = k[1] * p[:, 1] / p[:, 2] + k[3]
    rw, rh = box[4] * (box[2] - box[0]), box[4] * (box[3] - box[1])
    border = (p[:, 2] > 0) & ((u < box[0] + rw) | (u >= box[2] - rw) | (v < box[1] + rh) | (v >= box[3] - rh))
    best = -np.inf
    plane = None

    def height(q: np.ndarray, nv: np.ndarray, d: float) -> np.ndarray:
        return q[:, 0] * nv[0] + q[:, 1] * nv[1] + q[:, 2] * nv[2] + d

    for _ in range(n_hyp):
        i = np.int64(0)
        for _t in range(max_tries):
            s = _lcg_py(s)
            i = (s >> 33) % n
            if border[i]:
                break
        jk = []
        for _ in range(2):
            j = i
            for _t in range(max_tries):
                s = _lcg_py(s)
                j = (s >> 33) % n
                dv = p[j] - p[i]
                if dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2] <= sample_radius * sample_radius:
                    break
            jk.append(j)
        j, k = jk
        cr = np.cross(p[j] - p[i], p[k] - p[i])
        ln = float(np.sqrt((cr * cr).sum()))
        if ln < 1e-12:
            continue
        nv = cr / ln
        nv, d = _orient(nv, -float(nv @ p[i]))
        h = height(sub, nv, d)
        score = int((np.abs(h) <= tol).sum()) - behind_weight * int((h < -tol).sum())
        if score > best:
            best, plane = score, (nv, d)
    if plane is None:
        return np.zeros(4), 0, 0
    nv, d = plane

    def counts(nv: np.ndarray, d: float) -> tuple[int, int]:
        h = height(p, nv, d)
        return int((np.abs(h) <= tol).sum()), int((h < -tol).sum())

    inl_n, beh_n = counts(nv, d)
    for _ in range(refine):
        inl = p[np.abs(height(p, nv, d)) <= tol]
        if len(inl) < 3:
            break
        mu = inl.mean(axis=0)
        w, v = np.linalg.eigh((inl - mu).T @ (inl - mu) / len(inl))
        e = v[:, int(np.argmin(w))]
        e = e / np.linalg.norm(e)
        nv2, d2 = _orient(e, -float(e @ mu))
        i2, b2 = counts(nv2, d2)
        if i2 - behind_weight * b2 < inl_n - behind_weight * beh_n:
            break
        nv, d, inl_n, beh_n = nv2, d2, i2, b2
    return np.array([nv[0], nv[1], nv[2], d]), inl_n, beh_n


@kernel
def above_plane(points: np.ndarray, n: int, plane: np.ndarray, tol: float, out: np.ndarray) -> int:
    """Copy the points of ``points[:n]`` with ``h > tol`` into ``out`` (order kept; ``out``
    may be ``points``); returns how many."""
    m = 0
    for i in range(n):
        h = points[i, 0] * plane[0] + points[i, 1] * plane[1] + points[i, 2] * plane[2] + plane[3]
        if h > tol:
            out[m, 0] = points[i, 0]
            out[m, 1] = points[i, 1]
            out[m, 2] = points[i, 2]
            m += 1
    return m


def above_plane_np(points: np.ndarray, n: int, plane: np.ndarray, tol: float) -> np.ndarray:
    """Numpy reference of :func:`above_plane`."""
    p = points[:n]
    h = p[:, 0] * plane[0] + p[:, 1] * plane[1] + p[:, 2] * plane[2] + plane[3]
    return p[h > tol]


# -------------------------------------------------------------- k-means split gap


@kernel
def split_gap(points: np.ndarray, n: int, labels: np.ndarray, centroids: np.ndarray) -> float:
    """Width (metres) of the empty slab between the two k-means clusters, measured along
    the line through their centroids: ``min_{label 1} s - max_{label 0} s`` with
    ``s = p . u``, ``u = (c1 - c0) / |c1 - c0|``. Negative when they overlap along that
    line; -inf when a cluster is empty or the centroids coincide."""
    ux = centroids[1, 0] - centroids[0, 0]
    uy = centroids[1, 1] - centroids[0, 1]
    uz = centroids[1, 2] - centroids[0, 2]
    ln = np.sqrt(ux * ux + uy * uy + uz * uz)
    if ln <= 0.0:
        return -np.inf
    ux /= ln
    uy /= ln
    uz /= ln
    hi0 = -np.inf
    lo1 = np.inf
    for i in range(n):
        s = points[i, 0] * ux + points[i, 1] * uy + points[i, 2] * uz
        if labels[i] == 0:
            if s > hi0:
                hi0 = s
        elif s < lo1:
            lo1 = s
    if hi0 == -np.inf or lo1 == np.inf:
        return -np.inf
    return lo1 - hi0


def split_gap_np(points: np.ndarray, n: int, labels: np.ndarray, centroids: np.ndarray) -> float:
    """Numpy reference of :func:`split_gap`."""
    u = centroids[1] - centroids[0]
    ln = float(np.sqrt((u * u).sum()))
    if ln <= 0.0:
        return float("-inf")
    u = u / ln
    p = points[:n]
    s = p[:, 0] * u[0] + p[:, 1] * u[1] + p[:, 2] * u[2]
    lab = labels[:n]
    if not (lab == 0).any() or not (lab != 0).any():
        return float("-inf")
    return float(s[lab != 0].min() - s[lab == 0].max())


# ------------------------------------------------------ plane-aligned object box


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
