"""Rigid point-cloud registration: sample-consensus coarse alignment + point-to-point ICP.

Used by the gesture library to decide which stored object an observed cloud is
(paper: RANSAC coarse + ICP fine). Feature-free, deterministic (seeded):

1. Both clouds are randomly subsampled to at most ``max_points`` (seeded).
2. Coarse: rotation hypotheses about the centroids -- the 24 proper signed
   permutations between the two clouds' PCA frames (robust to swapped or flipped
   principal axes, e.g. of a partial view) plus ``random_hypotheses`` seeded
   uniform random rotations -- each scored by consensus, the fraction of a source
   subsample within ``inlier_dist_m`` of the target after the transform.
3. Fine: the best ``refine_top`` hypotheses are refined by point-to-point ICP
   (nearest neighbours from scipy's cKDTree, correspondences beyond
   ``3 x inlier_dist_m`` rejected, Kabsch/SVD update) and the best result is kept.

``fitness`` is the fraction of (subsampled) source points within ``inlier_dist_m``
of the target after alignment (1.0 = every observed point lies on the stored
surface); ``coverage`` the fraction of target points within ``inlier_dist_m`` of the
aligned source; ``symmetric_fitness`` their mean (what the library's lookup uses: a
small object that merely fits onto part of a big one scores low);
``inlier_rmse_m`` is the RMS distance of the source inliers.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # scipy.spatial costs ~0.5 s to import: only when registering (library build/lookup)
    from scipy.spatial import cKDTree


@dataclass(frozen=True)
class RegistrationResult:
    transform: np.ndarray  # 4x4, maps source points onto the target: p' = R p + t
    fitness: float  # fraction of source points within inlier_dist_m after alignment
    inlier_rmse_m: float
    inlier_dist_m: float
    coverage: float = 0.0  # fraction of target points within inlier_dist_m of the aligned source

    @property
    def symmetric_fitness(self) -> float:
        """(fitness + coverage) / 2: low when a small object merely fits onto a big one."""
        return 0.5 * (self.fitness + self.coverage)


def _subsample(p: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    if p.shape[0] <= n:
        return p
    return p[np.sort(rng.choice(p.shape[0], size=n, replace=False))]


def _pca_frame(p: np.ndarray) -> np.ndarray:
    """Columns = principal axes (largest variance first), right-handed."""
    cov = np.cov((p - p.mean(axis=0)).T)
    _, vecs = np.linalg.eigh(cov)
    frame = vecs[:, ::-1].copy()
    if np.linalg.det(frame) < 0:
        frame[:, 2] *= -1.0
    return frame


def _proper_signed_permutations() -> list[np.ndarray]:
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            m = np.zeros((3, 3))
            for row, col in enumerate(perm):
                m[row, col] = signs[row]
            if np.linalg.det(m) > 0:
                out.append(m)
    return out


_OCTAHEDRAL = _proper_signed_permutations()


def kabsch(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rotation R and translation t with dst ~ R src + t."""
    cs, cd = src.mean(axis=0), dst.mean(axis=0)
    h = (src - cs).T @ (dst - cd)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    r = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return r, cd - r @ cs


def _consensus(tree: cKDTree, src: np.ndarray, r: np.ndarray, t: np.ndarray, dist: float) -> float:
    dd, _ = tree.query(src @ r.T + t, k=1)
    return float(np.mean(dd <= dist))


def icp(
    src: np.ndarray,
    tree: cKDTree,
    target: np.ndarray,
    r: np.ndarray,
    t: np.ndarray,
    max_corr_m: float,
    iterations: int = 40,
    tol_m: float = 1e-6,
) -> tuple[np.ndarray, np.ndarray]:
    """Point-to-point ICP from (r, t); returns the refined (r, t)."""
    prev = np.inf
    for _ in range(iterations):
        moved = src @ r.T + t
        dd, idx = tree.query(moved, k=1)
        m = dd <= max_corr_m
        if int(m.sum()) < 3:
            break
        r, t = kabsch(src[m], target[idx[m]])
        err = float(np.mean(dd[m]))
        if abs(prev - err) < tol_m:
            break
        prev = err
    return r, t


def register(
    source: np.ndarray,
    target: np.ndarray,
    *,
    inlier_dist_m: float | None = None,
    max_points: int = 400,
    random_hypotheses: int = 32,
    refine_top: int = 3,
    icp_iterations: int = 40,
    seed: int = 0,
) -> RegistrationResult:
    """Align ``source`` [N, 3] onto ``target`` [M, 3] (metres); deterministic for a seed.

    ``inlier_dist_m`` defaults to max(5 mm, 2.5 % of the target's bounding-box diagonal,
    1.5 x the target's median nearest-neighbour spacing) -- a sparse stored cloud
    must not make a perfect match look poor.
    """
    src_all = np.asarray(source, dtype=np.float64)
    tgt_all = np.asarray(target, dtype=np.float64)
    for name, p in (("source", src_all), ("target", tgt_all)):
        if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 4 or not np.all(np.isfinite(p)):
            raise ValueError(f"register: {name} must be a finite [N>=4, 3] array, got shape {p.shape}")
    from scipy.spatial import cKDTree  # noqa: PLC0415 - see the import note at the top
    from scipy.spatial.transform import Rotation  # noqa: PLC0415

    rng = np.random.default_rng(seed)
    src = _subsample(src_all, max_points, rng)
    tgt = _subsample(tgt_all, max_points, rng)
    tree = cKDTree(tgt)
    if inlier_dist_m is None:
        diag = float(np.linalg.norm(tgt.max(axis=0) - tgt.min(axis=0)))
        spacing = float(np.median(tree.query(tgt, k=2)[0][:, 1]))
        inlier_dist_m = max(0.005, 0.025 * diag, 1.5 * spacing)
    cs, ct = src.mean(axis=0), tgt.mean(axis=0)
    fs, ft = _pca_frame(src), _pca_frame(tgt)
    rotations = [ft @ g @ fs.T for g in _OCTAHEDRAL]
    rotations += list(Rotation.random(random_hypotheses, random_state=seed).as_matrix())
    probe = _subsample(src, 100, rng)
    scored = []
    for r in rotations:
        t = ct - r @ cs
        scored.append((_consensus(tree, probe, r, t, 2.0 * inlier_dist_m), r, t))
    order = sorted(range(len(scored)), key=lambda i: -scored[i][0])
    best: tuple[float, float, np.ndarray, np.ndarray] | None = None
    for i in order[: max(1, refine_top)]:
        _, r0, t0 = scored[i]
        r, t = icp(src, tree, tgt, r0, t0, 3.0 * inlier_dist_m, icp_iterations)
        dd, _ = tree.query(src @ r.T + t, k=1)
        inl = dd <= inlier_dist_m
        fit = float(np.mean(inl))
        rms = float(np.sqrt(np.mean(dd[inl] ** 2))) if inl.any() else float("inf")
        if best is None or (fit, -rms) > (best[0], -best[1]):
            best = (fit, rms, r, t)
    assert best is not None
    fit, rms, r, t = best
    transform = np.eye(4)
    transform[:3, :3] = r
    transform[:3, 3] = t
    back, _ = cKDTree(src @ r.T + t).query(tgt, k=1)
    coverage = float(np.mean(back <= inlier_dist_m))
    return RegistrationResult(transform, fit, rms, float(inlier_dist_m), coverage)
