"""k-means with k = 2 separating the object's points from the background (paper, II-A).

Deterministic: centroid 0 starts at the reference point ``ref`` (the object's 3D centre
from the box centre), centroid 1 at the point farthest from ``ref`` (first one on ties).
Lloyd iterations (squared Euclidean distance, a point goes to cluster 1 only when strictly
nearer to it), at most ``iters`` of them, stopping early once no label changes (a fixed
point, so the result equals running all ``iters``). An empty cluster keeps its centroid.
The object is the cluster whose final centroid is nearer to ``ref`` (cluster 0 on ties).
"""

from __future__ import annotations

import numpy as np

from rt.jit import kernel


@kernel
def kmeans2(
    points: np.ndarray,
    n: int,
    ref: np.ndarray,
    iters: int,
    labels: np.ndarray,
    centroids: np.ndarray,
    counts: np.ndarray,
) -> int:
    """Cluster ``points[:n]`` into 2; writes ``labels[:n]`` (0/1), ``centroids[2, 3]``,
    ``counts[2]``; returns the object's label (or -1 when n == 0)."""
    if n == 0:
        counts[0] = 0
        counts[1] = 0
        return -1
    far = 0
    best = -1.0
    for i in range(n):
        dx = points[i, 0] - ref[0]
        dy = points[i, 1] - ref[1]
        dz = points[i, 2] - ref[2]
        d = dx * dx + dy * dy + dz * dz
        if d > best:
            best = d
            far = i
    for j in range(3):
        centroids[0, j] = ref[j]
        centroids[1, j] = points[far, j]
    for i in range(n):
        labels[i] = -1
    for _ in range(iters):
        changed = False
        for i in range(n):
            d0 = 0.0
            d1 = 0.0
            for j in range(3):
                a = points[i, j] - centroids[0, j]
                b = points[i, j] - centroids[1, j]
                d0 += a * a
                d1 += b * b
            lab = 1 if d1 < d0 else 0
            if lab != labels[i]:
                labels[i] = lab
                changed = True
        if not changed:
            break
        s00 = 0.0
        s01 = 0.0
        s02 = 0.0
        s10 = 0.0
        s11 = 0.0
        s12 = 0.0
        c0 = 0
        c1 = 0
        for i in range(n):
            if labels[i] == 0:
                s00 += points[i, 0]
                s01 += points[i, 1]
                s02 += points[i, 2]
                c0 += 1
            else:
                s10 += points[i, 0]
                s11 += points[i, 1]
                s12 += points[i, 2]
                c1 += 1
        if c0 > 0:
            centroids[0, 0] = s00 / c0
            centroids[0, 1] = s01 / c0
            centroids[0, 2] = s02 / c0
        if c1 > 0:
            centroids[1, 0] = s10 / c1
            centroids[1, 1] = s11 / c1
            centroids[1, 2] = s12 / c1
    c0 = 0
    for i in range(n):
        if labels[i] == 0:
            c0 += 1
    counts[0] = c0
    counts[1] = n - c0
    d0 = 0.0
    d1 = 0.0
    for j in range(3):
        a = centroids[0, j] - ref[j]
        b = centroids[1, j] - ref[j]
        d0 += a * a
        d1 += b * b
    return 1 if d1 < d0 else 0


def kmeans2_np(points: np.ndarray, n: int, ref: np.ndarray, iters: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Numpy reference of :func:`kmeans2`: returns (labels, centroids, object_label)."""
    p = points[:n]
    if n == 0:
        return np.zeros(0, np.int64), np.zeros((2, 3)), -1
    far = int(np.argmax(((p - ref) ** 2).sum(axis=1)))
    c = np.stack([np.asarray(ref, np.float64), p[far]]).astype(np.float64)
    labels = np.full(n, -1, np.int64)
    for _ in range(iters):
        d = ((p[:, None, :] - c[None, :, :]) ** 2).sum(axis=2)
        new = (d[:, 1] < d[:, 0]).astype(np.int64)
        if np.array_equal(new, labels):
            break
        labels = new
        for j in range(2):
            if np.any(labels == j):
                c[j] = p[labels == j].mean(axis=0)
    dref = ((c - ref) ** 2).sum(axis=1)
    return labels, c, int(dref[1] < dref[0])


@kernel
def select_label(points: np.ndarray, n: int, labels: np.ndarray, label: int, out: np.ndarray) -> int:
    """Copy the points of ``points[:n]`` whose label is ``label`` into ``out``; returns how
    many (``out`` may be ``points`` itself)."""
    m = 0
    for i in range(n):
        if labels[i] == label:
            out[m, 0] = points[i, 0]
            out[m, 1] = points[i, 1]
            out[m, 2] = points[i, 2]
            m += 1
    return m
