"""Object proposals from depth alone: what stands on the table that the detector missed.

The RGB detector misses some objects for whole trials (a small or unusual object, a
class it scores low), and an object it never reports can never be the intended one.
The D455's depth sees every object on the table whatever it looks like. Each proposer
run reads a coarse grid of the aligned depth (every ``step``-th pixel, ~80 x 60 at
640 x 480) and:

  1. deprojects the grid's valid pixels (eq. 1) into camera-frame points;
  2. finds the support plane: deterministic RANSAC (``hypotheses`` draws of three
     points from a fixed seed), a hypothesis counted only when its normal is within
     ``max_tilt_deg`` of the camera's up direction (-y: a wall or the table's front
     cannot win), inliers within ``plane_tol_m`` + the D455's depth noise; then a least
     squares refit on the inliers;
  3. keeps the cells between ``min_height_m`` and ``max_height_m`` above the plane, on
     the camera's side;
  4. joins them into connected components (8-neighbours on the grid whose depths differ
     by less than ``jump_m`` + 5 % of the depth: an arm above an object is not joined
     to it);
  5. drops a component that has fewer than ``min_cells`` cells, touches the grid's
     border (cut by the image), spans more than ``max_footprint_m`` across the plane
     (the arm, a wall), has a point within ``hand_clear_m`` of the wrist (the hand and
     the forearm behind it), or overlaps a box the detector reported in the same run
     (that object is known already);
  6. returns each remaining component as a pixel box (its cells grown by half a cell).

The caller (``rt.perception.detector_path``) runs the object estimator on each box,
exactly as on a detection box, and reports the object under the class ``"object"``
with a low score: the gesture library maps it by size (``[library] unknown_class``),
and a later detection of the same object names it (``rt.session.trial.ObjectIds``).
The paper has no such step (``[models] depth_proposals = false`` is the paper's).
Costs p50 3.7 ms, p99 5.8 ms a run in numpy on this 2-core VM (``tools/bench_proposals.py``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from rt.camera.base import Intrinsics
from rt.errors import InputError

PROPOSAL_CLASS = "object"  # the class a depth proposal is reported under

_FORWARD = ((0, 1), (1, -1), (1, 0), (1, 1))  # each 8-neighbour pair once: (row, col) steps


@dataclass(frozen=True)
class Proposal:
    """One proposed object: its pixel box (full-resolution image), grid cells, the
    largest height above the plane (m) and its footprint across the plane (m)."""

    box: tuple[float, float, float, float]
    cells: int
    height_m: float
    footprint_m: float


class DepthProposer:
    """See the module docstring. Every setting is in SI units (m, degrees for the tilt)."""

    def __init__(self, step: int = 8, min_height_m: float = 0.02, max_height_m: float = 0.35,
                 max_footprint_m: float = 0.25, min_cells: int = 3, plane_tol_m: float = 0.01,
                 max_tilt_deg: float = 70.0, jump_m: float = 0.03, hand_clear_m: float = 0.10,
                 hypotheses: int = 48, depth_noise_k: float = 0.01, score_points: int = 1200,
                 seed: int = 4550) -> None:
        if int(step) < 1:
            raise InputError(f"DepthProposer: step must be >= 1, got {step!r}")
        if not 0.0 <= min_height_m < max_height_m:
            raise InputError(f"DepthProposer: need 0 <= min_height_m < max_height_m, got {min_height_m!r}, "
                             f"{max_height_m!r}")
        self.step = int(step)
        self.min_height_m = float(min_height_m)
        self.max_height_m = float(max_height_m)
        self.max_footprint_m = float(max_footprint_m)
        self.min_cells = int(min_cells)
        self.plane_tol_m = float(plane_tol_m)
        self.min_up = math.cos(math.radians(float(max_tilt_deg)))
        self.jump_m = float(jump_m)
        self.hand_clear_m = float(hand_clear_m)
        self.hypotheses = int(hypotheses)
        self.score_points = max(3, int(score_points))
        self.depth_noise_k = float(depth_noise_k)
        self.seed = int(seed)
        self.last_plane: np.ndarray | None = None  # [4] n, d (n . p + d = height above the plane, camera side > 0)
        self.runs = 0
        self.dropped: dict[str, int] = {"small": 0, "border": 0, "footprint": 0, "hand": 0, "detected": 0}

    @classmethod
    def from_config(cls, models_cfg: Any) -> DepthProposer | None:
        """From ``[models]`` (``depth_proposals`` and the ``proposal_*`` keys); None when off."""
        if not bool(models_cfg.depth_proposals):
            return None
        return cls(step=int(models_cfg.proposal_step), min_height_m=float(models_cfg.proposal_min_height_m),
                   max_height_m=float(models_cfg.proposal_max_height_m),
                   max_footprint_m=float(models_cfg.proposal_max_footprint_m),
                   hand_clear_m=float(models_cfg.proposal_hand_clear_m))

    # ------------------------------------------------------------------ steps
    def points(self, grid: np.ndarray, intr: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
        """(xyz [gh, gw, 3] camera frame, valid [gh, gw]) of a depth grid (uint16, the
        image's every ``step``-th pixel from (0, 0))."""
        gh, gw = grid.shape
        s = self.step
        z = grid.astype(np.float64) * float(intr.depth_scale)
        u = np.arange(gw, dtype=np.float64) * s
        v = np.arange(gh, dtype=np.float64) * s
        xyz = np.empty((gh, gw, 3))
        xyz[..., 2] = z
        xyz[..., 0] = (u[None, :] - intr.ppx) / intr.fx * z
        xyz[..., 1] = (v[:, None] - intr.ppy) / intr.fy * z
        return xyz, z > 0

    def plane(self, pts: np.ndarray) -> np.ndarray | None:
        """The support plane [n, d] of points [N, 3] (RANSAC, then least squares), with
        n . p + d > 0 on the camera's side; None when no plane faces up."""
        n_pts = len(pts)
        if n_pts < 3:
            return None
        rng = np.random.default_rng(self.seed)
        tol = self.plane_tol_m + self.depth_noise_k * pts[:, 2] ** 2
        tri = pts[rng.integers(0, n_pts, size=(self.hypotheses, 3))]  # [H, 3, 3]
        nv = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        norm = np.linalg.norm(nv, axis=1)
        ok = norm > 1e-9
        nv[ok] /= norm[ok, None]
        d = -np.einsum("ij,ij->i", nv, tri[:, 0])
        flip = d < 0.0  # the camera (the origin) on the positive side
        nv[flip], d[flip] = -nv[flip], -d[flip]
        ok &= -nv[:, 1] >= self.min_up  # camera y points down: the table's normal is -y-ish
        if not np.any(ok):
            return None
        nv, d = nv[ok], d[ok]
        k = max(1, n_pts // self.score_points)  # hypotheses are scored on a subsample
        counts = np.count_nonzero(np.abs(np.einsum("ij,kj->ik", pts[::k], nv) + d) < tol[::k, None], axis=0)
        k = int(np.argmax(counts))
        nv, d = nv[k], float(d[k])
        inl = pts[np.abs(np.einsum("ij,j->i", pts, nv) + d) < tol]
        if len(inl) >= 3:
            c = inl.mean(axis=0)
            n2 = _axes(inl - c)[:, 0]  # the least-spread direction
            n2 = n2 if float(np.dot(n2, nv)) >= 0 else -n2
            nv, d = n2, -float(np.dot(n2, c))
        return np.array([nv[0], nv[1], nv[2], d])

    def components(self, mask: np.ndarray, z: np.ndarray) -> list[np.ndarray]:
        """Connected components of ``mask`` [gh, gw] (8-neighbours whose depths ``z``
        differ by less than ``jump_m`` + 5 %): each an int array [k, 2] of (row, col)."""
        gh, gw = mask.shape
        idx = np.arange(gh * gw).reshape(gh, gw)
        a_list, b_list = [], []
        for dr, dc in _FORWARD:
            r0, r1 = 0, gh - dr
            c0, c1 = max(0, -dc), gw - max(0, dc)
            ma, mb = mask[r0:r1, c0:c1], mask[r0 + dr:r1 + dr, c0 + dc:c1 + dc]
            za, zb = z[r0:r1, c0:c1], z[r0 + dr:r1 + dr, c0 + dc:c1 + dc]
            e = ma & mb & (np.abs(za - zb) < self.jump_m + 0.05 * za)
            a_list.append(idx[r0:r1, c0:c1][e])
            b_list.append(idx[r0 + dr:r1 + dr, c0 + dc:c1 + dc][e])
        a, b = np.concatenate(a_list), np.concatenate(b_list)
        graph = coo_matrix((np.ones(len(a), np.int8), (a, b)), shape=(gh * gw, gh * gw))
        _, labels = connected_components(graph, directed=False)
        cells = np.flatnonzero(mask.ravel())
        if len(cells) == 0:
            return []
        lab = labels[cells]
        order = np.argsort(lab, kind="stable")
        cells, lab = cells[order], lab[order]
        cuts = np.flatnonzero(np.diff(lab)) + 1
        return [np.stack([g // gw, g % gw], axis=1) for g in np.split(cells, cuts)]

    # ------------------------------------------------------------------ the run
    def propose(self, grid: np.ndarray, intr: Intrinsics, boxes: Sequence[Sequence[float]] = (),
                wrist: np.ndarray | None = None) -> list[Proposal]:
        """Proposals on one depth grid (``points``); ``boxes``: the detector's boxes of
        the same frame (px); ``wrist``: the wrist now (camera frame, m) or None."""
        self.runs += 1
        g = np.asarray(grid)
        if g.ndim != 2:
            raise InputError(f"DepthProposer.propose: depth grid must be 2-D, got shape {g.shape}")
        xyz, valid = self.points(g, intr)
        plane = self.plane(xyz[valid])
        self.last_plane = plane
        if plane is None:
            return []
        nv, d = plane[:3], float(plane[3])
        h = np.einsum("...j,j->...", xyz, nv) + d
        mask = valid & (h > self.min_height_m) & (h < self.max_height_m)
        gh, gw = g.shape
        s = self.step
        w_img, h_img = float(intr.width), float(intr.height)
        wr = None if wrist is None or not np.all(np.isfinite(wrist)) else np.asarray(wrist, dtype=float)
        out: list[Proposal] = []
        for cells in self.components(mask, xyz[..., 2]):
            if len(cells) < self.min_cells:
                self.dropped["small"] += 1
                continue
            r0, c0 = cells.min(axis=0)
            r1, c1 = cells.max(axis=0)
            if r0 == 0 or c0 == 0 or r1 == gh - 1 or c1 == gw - 1:
                self.dropped["border"] += 1
                continue
            p = xyz[cells[:, 0], cells[:, 1]]
            flat = p - np.outer(np.einsum("ij,j->i", p, nv) + d, nv)  # onto the plane
            span = _span(flat)
            if span > self.max_footprint_m:
                self.dropped["footprint"] += 1
                continue
            if wr is not None and float(np.min(np.linalg.norm(p - wr, axis=1))) < self.hand_clear_m:
                self.dropped["hand"] += 1
                continue
            box = (max(0.0, (c0 - 0.5) * s), max(0.0, (r0 - 0.5) * s),
                   min(w_img, (c1 + 0.5) * s + 1), min(h_img, (r1 + 0.5) * s + 1))
            u, v = cells[:, 1] * s, cells[:, 0] * s
            if any(np.count_nonzero((u >= b[0]) & (u < b[2]) & (v >= b[1]) & (v < b[3])) * 3 >= len(cells)
                   for b in boxes):
                self.dropped["detected"] += 1  # a third of it or more in a detection box
                continue
            out.append(Proposal(box, len(cells), float(np.max(h[cells[:, 0], cells[:, 1]])), span))
        return out


def _span(flat: np.ndarray) -> float:
    """The extent of points [N, 3] along their principal axis (m; 0 for one point)."""
    if len(flat) < 2:
        return 0.0
    c = flat - flat.mean(axis=0)
    a = np.einsum("ij,j->i", c, _axes(c)[:, 2])  # along the most-spread direction
    return float(a.max() - a.min())


def _axes(c: np.ndarray) -> np.ndarray:
    """Principal axes (columns, least spread first) of centred points [N, 3]. The products
    are einsum, not BLAS: numpy's BLAS pool would spin threads on the loop's cores."""
    return np.linalg.eigh(np.einsum("ij,ik->jk", c, c))[1]
