"""Object position P_obj^3D and 3D size S_obj^3D from a detection box and aligned depth
(paper, section II-A: 3D mapping, then background removal by ROI, depth window, k-means).

Steps of :meth:`ObjectEstimator.estimate` (exact definitions in docs/perception.md):
  1. box -> integer pixel bounds, clipped to the image; a stride s >= 1 is chosen so the
     subsampled box holds at most ``max_points`` pixels
  2. centre depth z_c: ``robust_depth`` on a patch around the box centre (half-size
     min(w, h) / 4, clamped to 2..40 px); if that has no valid depth, on the whole box
  3. centre P_c = eq. 1 at the box centre with z_c
  4. ROI point cloud: eq. 1 for every s-th pixel of the box with valid depth
  5. depth window: keep |z - z_c| <= window_factor * (side_px * z_c / fx) / 2, side_px =
     the box width (paper; ``window_side="width"``) or the larger box side (default)
  6. support plane (deviation from the paper, ``support_plane=True``): deterministic
     RANSAC + least squares on the box grown by ``plane_margin``; the object
     candidates are the window points above it (less isolated noise pixels)
  7. k-means (k = 2, reference P_c) on the candidates: the object is the cluster
     nearer to P_c; with a plane the split is kept only when an empty gap separates
     the clusters (one object is otherwise kept whole); without a plane as the paper
     (if the cluster has fewer than ``min_points`` points, all window points are kept)
  8. with a plane: plane-aligned box (height from the plane, minimum-area footprint,
     round-cross-section completion of the hidden back); without: PCA box of the
     visible surface, completed in depth for convex objects
Nothing is allocated per call except the small ``ObjectEstimate`` record, whose arrays
are views of the estimator's buffers (valid until the next call; ``.copy()`` to keep).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rt.camera.base import Intrinsics
from rt.errors import InputError
from rt.geometry.deproject import (
    deproject_box,
    deproject_box_np,
    deproject_pixel,
    deproject_pixel_np,
    robust_depth,
    robust_depth_np,
)
from rt.geometry.depth_window import depth_window, depth_window_np, window_half_depth
from rt.geometry.kmeans import kmeans2, kmeans2_np, select_label
from rt.geometry.object_shape import (
    complete_hidden_depth,
    complete_hidden_depth_np,
    object_shape,
    object_shape_np,
)
from rt.geometry.plane_box import (
    TAIL,
    object_shape_on_plane,
    object_shape_on_plane_np,
    run_filter,
    run_filter_np,
)
from rt.geometry.support_plane import (
    above_plane,
    above_plane_np,
    fit_support_plane,
    fit_support_plane_np,
    split_gap,
    split_gap_np,
)

_SCRATCH = 256  # robust-depth samples per call (at most 16 x 16)


@dataclass
class ObjectEstimate:
    """One object's estimate, camera frame, metres."""

    position: np.ndarray  # [3] centre of the object's box (plane-aligned, or completed PCA box)
    size: np.ndarray  # [3] extents along ``axes``, largest first
    points: np.ndarray  # [N, 3] the object's (segmented) point cloud
    axes: np.ndarray  # [3, 3] principal axes as rows
    center: np.ndarray  # [3] P_c: eq. 1 at the box centre with the robust centre depth
    center_depth_m: float
    n_box: int  # points deprojected from the box
    n_window: int  # after the depth window
    split: bool  # True when the k-means object cluster was used
    plane: np.ndarray | None = None  # [4] support plane (nx, ny, nz, d), None when none was found
    n_above: int = 0  # window points above the support plane (0 without one)

    @property
    def on_plane(self) -> bool:
        """True when the size and position come from the plane-aligned box."""
        return self.plane is not None

    def copy(self) -> ObjectEstimate:
        return ObjectEstimate(
            self.position.copy(), self.size.copy(), self.points.copy(), self.axes.copy(),
            self.center.copy(), self.center_depth_m, self.n_box, self.n_window, self.split,
            None if self.plane is None else self.plane.copy(), self.n_above,
        )


class ObjectEstimator:
    """Holds the preallocated buffers of the object estimation; reuse one per thread."""

    def __init__(
        self,
        *,
        max_points: int = 4096,
        window_factor: float = 2.0,
        kmeans_iters: int = 10,
        lo_pct: float = 2.0,
        hi_pct: float = 98.0,
        min_depth_m: float = 0.1,
        max_depth_m: float = 4.0,
        min_points: int = 30,
        center_outlier_m: float = 0.05,
        window_side: str = "max",
        support_plane: bool = True,
        plane_tol_m: float = 0.004,
        plane_tol_rel: float = 0.006,
        plane_hypotheses: int = 100,
        plane_sample_radius_m: float = 0.05,
        plane_max_tries: int = 32,
        plane_ring_frac: float = 0.2,
        plane_margin: float = 0.5,
        plane_points: int = 1024,
        plane_score_points: int = 256,
        plane_behind_weight: float = 2.0,
        plane_refine: int = 2,
        plane_min_frac: float = 0.03,
        plane_max_behind_frac: float = 0.2,
        plane_seed: int = 12345,
        split_gap_m: float = 0.015,
        split_gap_px: float = 3.0,
        rest_gap_m: float = 0.02,
        run_min: int = 3,
        run_radius_m: float = 0.012,
        run_radius_px: float = 4.0,
        footprint_lo_pct: float = 0.5,
        footprint_hi_pct: float = 99.5,
        footprint_angles: int = 6,
        footprint_refine: int = 3,
        footprint_search_points: int = 1024,
        complete_depth: bool = True,
        complete_min_ratio: float = 0.25,
    ) -> None:
        if max_points < 16:
            raise InputError(f"ObjectEstimator: max_points = {max_points}: must be >= 16")
        if not 0.0 <= lo_pct < hi_pct <= 100.0:
            raise InputError(f"ObjectEstimator: percentiles lo_pct = {lo_pct}, hi_pct = {hi_pct}: need 0 <= lo < hi <= 100")
        self.max_points = int(max_points)
        self.window_factor = float(window_factor)
        self.kmeans_iters = int(kmeans_iters)
        self.lo_pct = float(lo_pct)
        self.hi_pct = float(hi_pct)
        self.min_depth_m = float(min_depth_m)
        self.max_depth_m = float(max_depth_m)
        self.min_points = int(min_points)
        self.center_outlier_m = float(center_outlier_m)
        if window_side not in ("width", "max"):
            raise InputError(f"ObjectEstimator: window_side = {window_side!r}: must be 'width' (paper) or 'max'")
        self.window_side = window_side
        self.support_plane = bool(support_plane)
        self.plane_tol_m = float(plane_tol_m)
        self.plane_tol_rel = float(plane_tol_rel)
        self.plane_hypotheses = int(plane_hypotheses)
        self.plane_sample_radius_m = float(plane_sample_radius_m)
        self.plane_max_tries = max(1, int(plane_max_tries))
        self.plane_ring_frac = float(plane_ring_frac)
        self.plane_margin = max(0.0, float(plane_margin))
        self.plane_points = max(16, int(plane_points))
        self._ppts = np.zeros((self.plane_points, 3), np.float64)
        self._pbox = np.zeros(5, np.float64)
        self.plane_score_points = max(1, int(plane_score_points))
        self.plane_behind_weight = float(plane_behind_weight)
        self.plane_refine = int(plane_refine)
        self.plane_min_frac = float(plane_min_frac)
        self.plane_max_behind_frac = float(plane_max_behind_frac)
        self.plane_seed = int(plane_seed) & ((1 << 63) - 1)
        self.split_gap_m = float(split_gap_m)
        self.split_gap_px = float(split_gap_px)
        self.rest_gap_m = float(rest_gap_m)
        self.run_min = max(1, int(run_min))
        self.run_radius_m = float(run_radius_m)
        self.run_radius_px = float(run_radius_px)
        if not 0.0 <= footprint_lo_pct < footprint_hi_pct <= 100.0:
            raise InputError(f"ObjectEstimator: footprint percentiles {footprint_lo_pct}, {footprint_hi_pct}: need 0 <= lo < hi <= 100")
        self.footprint_lo_pct = float(footprint_lo_pct)
        self.footprint_hi_pct = float(footprint_hi_pct)
        self.footprint_angles = max(1, int(footprint_angles))
        self.footprint_refine = max(0, int(footprint_refine))
        self.footprint_search_points = max(1, int(footprint_search_points))
        self._ext = np.zeros(2, np.float64)
        self._tails = np.zeros((2, TAIL), np.float64)
        self.complete_depth = bool(complete_depth)
        self.complete_min_ratio = float(complete_min_ratio)
        m = self.max_points
        self._above = np.zeros((m, 3), np.float64)
        self._plane = np.zeros(4, np.float64)
        self._pstats = np.zeros(2, np.int64)
        self._vec = np.zeros((3, 3), np.float64)
        self._pts = np.zeros((m, 3), np.float64)
        self._obj = np.zeros((m, 3), np.float64)
        self._labels = np.zeros(m, np.int64)
        self._scratch = np.zeros(m, np.float64)
        self._dscratch = np.zeros(_SCRATCH, np.float64)
        self._centroids = np.zeros((2, 3), np.float64)
        self._counts = np.zeros(2, np.int64)
        self._work = np.zeros((3, 3), np.float64)
        self._position = np.zeros(3, np.float64)
        self._size = np.zeros(3, np.float64)
        self._axes = np.zeros((3, 3), np.float64)
        self._center = np.zeros(3, np.float64)
        self._k = np.zeros(4, np.float64)

    def _stride(self, bw: int, bh: int, cap: int = 0) -> int:
        cap = cap or self.max_points
        s = max(1, int(math.sqrt(bw * bh / cap)))
        while -(-bw // s) * -(-bh // s) > cap:
            s += 1
        return s

    def _plane_region(self, x0: int, y0: int, x1: int, y1: int, w: int, h: int) -> tuple[int, int, int, int, int]:
        """Pixel bounds and stride of the region the support plane is fitted in: the box
        grown by ``plane_margin`` of its size on every side, clipped to the image."""
        mx = int(math.ceil(self.plane_margin * (x1 - x0)))
        my = int(math.ceil(self.plane_margin * (y1 - y0)))
        px0, py0, px1, py1 = max(0, x0 - mx), max(0, y0 - my), min(w, x1 + mx), min(h, y1 + my)
        return px0, py0, px1, py1, self._stride(px1 - px0, py1 - py0, self.plane_points)

    def _center_depth(self, depth: np.ndarray, scale: float, uc: float, vc: float, radius: int) -> float:
        return robust_depth(
            depth, scale, uc, vc, radius, self._depth_step(radius), self.min_depth_m, self.max_depth_m,
            self.center_outlier_m, 3, self._dscratch,
        )

    def _prepare(
        self, depth: np.ndarray, intrinsics: Intrinsics, box: tuple[float, float, float, float] | np.ndarray
    ) -> tuple[float, int, int, int, int, float, float, float, float] | None:
        """Validate; returns (scale, x0, y0, x1, y1, bx1, by1, bx2, by2) or None (empty box)."""
        if depth.ndim != 2:
            raise InputError(f"estimate_object: depth must be 2-D (H, W), got shape {depth.shape}")
        if depth.dtype == np.uint16:
            scale = float(intrinsics.depth_scale)
        elif depth.dtype == np.float32 or depth.dtype == np.float64:
            scale = 1.0
        else:
            raise InputError(f"estimate_object: depth dtype {depth.dtype}: expected uint16 (device units) or float metres")
        h, w = depth.shape
        bx1, by1, bx2, by2 = float(box[0]), float(box[1]), float(box[2]), float(box[3])
        if not (bx2 > bx1 and by2 > by1):
            raise InputError(f"estimate_object: box {tuple(box)}: need x2 > x1 and y2 > y1")
        x0 = max(0, int(math.floor(bx1)))
        y0 = max(0, int(math.floor(by1)))
        x1 = min(w, int(math.floor(bx2)) + 1)
        y1 = min(h, int(math.floor(by2)) + 1)
        if x1 <= x0 or y1 <= y0:
            return None
        return scale, x0, y0, x1, y1, bx1, by1, bx2, by2

    def _window_px(self, bx1: float, by1: float, bx2: float, by2: float) -> float:
        return bx2 - bx1 if self.window_side == "width" else max(bx2 - bx1, by2 - by1)

    def _plane_tol(self, zc: float) -> float:
        return max(self.plane_tol_m, self.plane_tol_rel * zc)

    def _plane_ok(self, inliers: int, behind: int, n_win: int) -> bool:
        return (inliers >= self.min_points and inliers >= self.plane_min_frac * n_win
                and behind <= self.plane_max_behind_frac * inliers)

    def _run_radius(self, stride: int, zc: float, fx: float) -> float:
        return max(self.run_radius_m, self.run_radius_px * stride * zc / fx)

    def _gap_needed(self, stride: int, zc: float, fx: float) -> float:
        return max(self.split_gap_m, self.split_gap_px * stride * zc / fx)

    @staticmethod
    def _center_radius(bw: int, bh: int) -> int:
        return min(40, max(2, min(bw, bh) // 4))

    @staticmethod
    def _depth_step(radius: int) -> int:
        step = 1
        while ((2 * radius) // step + 1) ** 2 > _SCRATCH:
            step += 1
        return step

    def estimate(
        self, depth: np.ndarray, intrinsics: Intrinsics, box: tuple[float, float, float, float] | np.ndarray
    ) -> ObjectEstimate | None:
        """Estimate one object; ``depth`` uint16 device units (scaled by
        ``intrinsics.depth_scale``) or float metres. None when the box holds too few
        valid depth points."""
        prep = self._prepare(depth, intrinsics, box)
        if prep is None:
            return None
        scale, x0, y0, x1, y1, bx1, by1, bx2, by2 = prep
        bw = x1 - x0
        bh = y1 - y0
        k = self._k
        k[0], k[1], k[2], k[3] = intrinsics.fx, intrinsics.fy, intrinsics.ppx, intrinsics.ppy
        uc = 0.5 * (bx1 + bx2)
        vc = 0.5 * (by1 + by2)
        radius = self._center_radius(bw, bh)
        zc = self._center_depth(depth, scale, uc, vc, radius)
        if zc != zc:
            zc = self._center_depth(depth, scale, uc, vc, max(bw, bh) // 2 + 1)
        if zc != zc:
            return None
        deproject_pixel(uc, vc, zc, k, self._center)
        stride = self._stride(bw, bh)
        n_box = deproject_box(
            depth, scale, k, x0, y0, x1, y1, stride, self.min_depth_m, self.max_depth_m, self._pts
        )
        half = window_half_depth(self._window_px(bx1, by1, bx2, by2), zc, intrinsics.fx, self.window_factor)
        n_win = depth_window(self._pts, n_box, zc, half, self._pts)
        if n_win < self.min_points:
            return None
        plane = None
        cloud_in = self._pts
        n_in = n_win
        n_above = 0
        if self.support_plane:
            tol = self._plane_tol(zc)
            px0, py0, px1, py1, pstride = self._plane_region(x0, y0, x1, y1, depth.shape[1], depth.shape[0])
            n_p = deproject_box(
                depth, scale, k, px0, py0, px1, py1, pstride, self.min_depth_m, self.max_depth_m, self._ppts
            )
            n_p = depth_window(self._ppts, n_p, zc, 2.0 * half, self._ppts)
            pb = self._pbox
            pb[0], pb[1], pb[2], pb[3], pb[4] = px0, py0, px1, py1, self.plane_ring_frac
            inl = fit_support_plane(
                self._ppts, n_p, tol, self.plane_hypotheses, self.plane_sample_radius_m, self.plane_max_tries,
                k, pb, self.plane_score_points, self.plane_behind_weight,
                self.plane_refine, self.plane_seed, self._plane, self._pstats, self._work, self._vec,
            )
            if self._plane_ok(inl, int(self._pstats[1]), n_p):
                n_above = above_plane(self._pts, n_win, self._plane, tol, self._above)
                n_above = run_filter(
                    self._above, n_above, self._run_radius(stride, zc, intrinsics.fx), self.run_min, self._above
                )
                if n_above >= self.min_points:
                    plane = self._plane
                    cloud_in = self._above
                    n_in = n_above
        label = kmeans2(
            cloud_in, n_in, self._center, self.kmeans_iters, self._labels, self._centroids, self._counts
        )
        n_obj = select_label(cloud_in, n_in, self._labels, label, self._obj)
        split = n_obj >= self.min_points
        if split and plane is not None:
            gap = split_gap(cloud_in, n_in, self._labels, self._centroids)
            split = gap >= self._gap_needed(stride, zc, intrinsics.fx)
        if split:
            cloud = self._obj
        else:
            cloud = cloud_in
            n_obj = n_in
        if plane is not None:
            object_shape_on_plane(
                cloud, n_obj, plane, self.lo_pct, self.hi_pct, self.footprint_lo_pct, self.footprint_hi_pct,
                self.rest_gap_m, self.footprint_angles, self.footprint_refine,
                self.footprint_search_points, self.complete_depth, self._scratch, self._tails, self._ext,
                self._position, self._size, self._axes,
            )
        else:
            object_shape(
                cloud, n_obj, self.lo_pct, self.hi_pct, self._scratch, self._work,
                self._position, self._size, self._axes,
            )
            if self.complete_depth:
                complete_hidden_depth(self._position, self._size, self._axes, self.complete_min_ratio)
        return ObjectEstimate(
            self._position, self._size, cloud[:n_obj], self._axes, self._center, float(zc),
            int(n_box), int(n_win), bool(split), plane, int(n_above),
        )

    def estimate_reference(
        self, depth: np.ndarray, intrinsics: Intrinsics, box: tuple[float, float, float, float] | np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float] | None:
        """Plain numpy reference of :meth:`estimate` (same steps, the ``*_np`` kernels,
        allocating): (position, size, points, center_depth_m) or None."""
        prep = self._prepare(depth, intrinsics, box)
        if prep is None:
            return None
        scale, x0, y0, x1, y1, bx1, by1, bx2, by2 = prep
        bw, bh = x1 - x0, y1 - y0
        k = intrinsics.as_array()
        uc, vc = 0.5 * (bx1 + bx2), 0.5 * (by1 + by2)
        args = (self.min_depth_m, self.max_depth_m, self.center_outlier_m, 3)
        radius = self._center_radius(bw, bh)
        zc = robust_depth_np(depth, scale, uc, vc, radius, self._depth_step(radius), *args)
        if zc != zc:
            radius = max(bw, bh) // 2 + 1
            zc = robust_depth_np(depth, scale, uc, vc, radius, self._depth_step(radius), *args)
        if zc != zc:
            return None
        center = deproject_pixel_np(uc, vc, zc, k)
        pts = deproject_box_np(
            depth, scale, k, x0, y0, x1, y1, self._stride(bw, bh), self.min_depth_m, self.max_depth_m, self.max_points
        )
        half = window_half_depth(self._window_px(bx1, by1, bx2, by2), zc, intrinsics.fx, self.window_factor)
        win = depth_window_np(pts, len(pts), zc, half)
        if len(win) < self.min_points:
            return None
        plane = None
        cloud_in = win
        if self.support_plane:
            tol = self._plane_tol(zc)
            h_img, w_img = depth.shape
            px0, py0, px1, py1, pstride = self._plane_region(x0, y0, x1, y1, w_img, h_img)
            ppts = deproject_box_np(
                depth, scale, k, px0, py0, px1, py1, pstride, self.min_depth_m, self.max_depth_m, self.plane_points
            )
            ppts = depth_window_np(ppts, len(ppts), zc, 2.0 * half)
            pl, inl, beh = fit_support_plane_np(
                ppts, len(ppts), tol, self.plane_hypotheses, self.plane_sample_radius_m, self.plane_max_tries,
                k, np.array([px0, py0, px1, py1, self.plane_ring_frac], np.float64), self.plane_score_points, self.plane_behind_weight,
                self.plane_refine, self.plane_seed,
            )
            if self._plane_ok(inl, beh, len(ppts)):
                above = above_plane_np(win, len(win), pl, tol)
                above = run_filter_np(
                    above, len(above), self._run_radius(self._stride(bw, bh), zc, intrinsics.fx), self.run_min
                )
                if len(above) >= self.min_points:
                    plane, cloud_in = pl, above
        labels, cents, label = kmeans2_np(cloud_in, len(cloud_in), center, self.kmeans_iters)
        cloud = cloud_in[labels == label]
        split = len(cloud) >= self.min_points
        if split and plane is not None:
            gap = split_gap_np(cloud_in, len(cloud_in), labels, cents)
            split = gap >= self._gap_needed(self._stride(bw, bh), zc, intrinsics.fx)
        if not split:
            cloud = cloud_in
        if plane is not None:
            position, size, _, _ = object_shape_on_plane_np(
                cloud, len(cloud), plane, self.lo_pct, self.hi_pct, self.footprint_lo_pct, self.footprint_hi_pct,
                self.rest_gap_m, self.footprint_angles, self.footprint_refine,
                self.footprint_search_points, self.complete_depth,
            )
        else:
            position, size, axes = object_shape_np(cloud, len(cloud), self.lo_pct, self.hi_pct)
            if self.complete_depth:
                position, size, _ = complete_hidden_depth_np(position, size, axes, self.complete_min_ratio)
        return position, size, cloud, float(zc)


def estimate_object(
    depth: np.ndarray,
    intrinsics: Intrinsics,
    box: tuple[float, float, float, float] | np.ndarray,
    workspace: ObjectEstimator | None = None,
) -> ObjectEstimate | None:
    """Convenience form of :meth:`ObjectEstimator.estimate`. Without ``workspace`` a new
    estimator (buffers) is made per call and the result is a private copy; pass one for
    the real-time path."""
    if workspace is None:
        est = ObjectEstimator().estimate(depth, intrinsics, box)
        return None if est is None else est.copy()
    return workspace.estimate(depth, intrinsics, box)
