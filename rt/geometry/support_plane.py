"""Support plane (the table) under an object: deterministic RANSAC + least squares, the
points above it, and the k-means split-gap test (the plane-aligned object box is in
``rt.geometry.plane_box``).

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

from rt.geometry.object_shape import _covariance3, _jacobi_eig3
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
