"""White-marker wrist tracking on the prosthetic hand (paper, II-B: "white markers are
attached to" the wrist).

Per frame, inside a search ROI (around the last position, else the whole image):
  mask       pixel is marker when ``min(B, G, R) >= v_min`` (bright) and
             ``max(B, G, R) - min(B, G, R) <= sat_max`` (low saturation: white/grey)
  blobs      8-connected components of the mask (two-pass union-find)
  marker     the largest component with ``min_area <= area <= max_area`` (the first in
             raster order on ties); its pixel centroid (u, v) = mean column, mean row
  3D         ``robust_depth`` around (u, v), then eq. 1 (``deproject_pixel``)
If nothing is found inside a partial ROI, the whole image is searched in the same frame.
"""

from __future__ import annotations

import numpy as np

from rt.camera.base import Frame, Intrinsics
from rt.errors import InputError
from rt.geometry.deproject import deproject_pixel, robust_depth
from rt.jit import helper, kernel

# ------------------------------------------------------------------------ kernels


@kernel
def marker_mask(
    bgr: np.ndarray, x0: int, y0: int, x1: int, y1: int, v_min: int, sat_max: int, mask: np.ndarray
) -> int:
    """Write the marker mask (1/0) of the ROI [x0, x1) x [y0, y1) into ``mask`` (uint8,
    image size; pixels outside the ROI untouched); returns the number of marker pixels."""
    count = 0
    for r in range(y0, y1):
        for c in range(x0, x1):
            b = bgr[r, c, 0]
            g = bgr[r, c, 1]
            rr = bgr[r, c, 2]
            lo = min(b, min(g, rr))
            hi = max(b, max(g, rr))
            if lo >= v_min and hi - lo <= sat_max:
                mask[r, c] = 1
                count += 1
            else:
                mask[r, c] = 0
    return count


def marker_mask_np(bgr: np.ndarray, x0: int, y0: int, x1: int, y1: int, v_min: int, sat_max: int) -> np.ndarray:
    """Numpy reference of :func:`marker_mask`: the ROI's mask (uint8, ROI shape)."""
    roi = bgr[y0:y1, x0:x1].astype(np.int32)
    lo = roi.min(axis=2)
    hi = roi.max(axis=2)
    return ((lo >= v_min) & (hi - lo <= sat_max)).astype(np.uint8)


@helper
def _find(parent: np.ndarray, x: int) -> int:
    while parent[x] != x:
        parent[x] = parent[parent[x]]
        x = parent[x]
    return x


@helper
def _union(parent: np.ndarray, a: int, b: int) -> int:
    ra = _find(parent, np.int64(a))  # int64 arguments: one compiled signature of _find
    rb = _find(parent, np.int64(b))
    if ra < rb:
        parent[rb] = ra
        return ra
    if rb < ra:
        parent[ra] = rb
    return rb


@kernel
def largest_blob(
    mask: np.ndarray,
    x0: int,
    y0: int,
    x1: int,
    y1: int,
    min_area: int,
    max_area: int,
    labels: np.ndarray,
    parent: np.ndarray,
    stats: np.ndarray,
    out: np.ndarray,
) -> int:
    """Largest 8-connected blob of ``mask`` inside the ROI with min_area <= area <=
    max_area: writes its centroid (u, v) to ``out[0:2]`` and returns its area (0: none).
    Work buffers: ``labels`` int32 image-sized, ``parent`` int32 and ``stats`` float64
    [L, 3] with L >= (roi_w // 2 + 1) * (roi_h // 2 + 1) + 1."""
    nl = 0
    cap = parent.shape[0] - 1
    for r in range(y0, y1):
        for c in range(x0, x1):
            if mask[r, c] == 0:
                labels[r, c] = 0
                continue
            lab = 0
            if c > x0 and labels[r, c - 1] > 0:
                lab = labels[r, c - 1]
            if r > y0:
                for dc in range(-1, 2):
                    cc = c + dc
                    if x0 <= cc < x1:
                        other = labels[r - 1, cc]
                        if other > 0:
                            if lab == 0:
                                lab = other
                            elif other != lab:
                                lab = _union(parent, lab, other)
            if lab == 0:
                if nl >= cap:  # cannot happen with the documented buffer size
                    return 0
                nl += 1
                parent[nl] = nl
                lab = nl
            labels[r, c] = lab
    for i in range(1, nl + 1):
        stats[i, 0] = 0.0
        stats[i, 1] = 0.0
        stats[i, 2] = 0.0
    for r in range(y0, y1):
        for c in range(x0, x1):
            lab = labels[r, c]
            if lab > 0:
                root = _find(parent, np.int64(lab))
                stats[root, 0] += 1.0
                stats[root, 1] += c
                stats[root, 2] += r
    best = 0
    best_area = 0.0
    for i in range(1, nl + 1):
        if parent[i] == i:
            a = stats[i, 0]
            if a >= min_area and a <= max_area and a > best_area:
                best_area = a
                best = i
    if best == 0:
        return 0
    out[0] = stats[best, 1] / best_area
    out[1] = stats[best, 2] / best_area
    return int(best_area)


def largest_blob_np(
    mask_roi: np.ndarray, x0: int, y0: int, min_area: int, max_area: int
) -> tuple[int, float, float]:
    """Reference of :func:`largest_blob` on a ROI mask (scipy.ndimage.label, 8-connected):
    returns (area, u, v), area 0 when none."""
    from scipy import ndimage

    lab, n = ndimage.label(mask_roi, structure=np.ones((3, 3), dtype=int))
    if n == 0:
        return 0, 0.0, 0.0
    areas = np.bincount(lab.ravel(), minlength=n + 1)[1:]
    ok = (areas >= min_area) & (areas <= max_area)
    if not ok.any():
        return 0, 0.0, 0.0
    best = int(np.argmax(np.where(ok, areas, -1))) + 1
    rows, cols = np.nonzero(lab == best)
    return int(areas[best - 1]), float(cols.mean() + x0), float(rows.mean() + y0)


# ------------------------------------------------------------------------ tracker


class MarkerTracker:
    """Tracks the white wrist marker; ``update(frame)`` -> wrist xyz (metres) or None.

    The returned array is a view of a preallocated buffer overwritten by the next update:
    copy it to keep it. After an update, ``pixel`` (u, v) and ``area`` describe the blob
    found (``area == 0``: none) and ``depth_m`` its depth (NaN: no valid depth).
    """

    def __init__(
        self,
        width: int,
        height: int,
        *,
        v_min: int = 200,
        sat_max: int = 40,
        min_area_px: int = 12,
        max_area_px: int = 6000,
        search_radius_px: int = 60,
        depth_radius_px: int = 3,
        min_depth_m: float = 0.1,
        max_depth_m: float = 4.0,
        outlier_m: float = 0.03,
    ) -> None:
        self.width = int(width)
        self.height = int(height)
        self.v_min = int(v_min)
        self.sat_max = int(sat_max)
        self.min_area_px = int(min_area_px)
        self.max_area_px = int(max_area_px)
        self.search_radius_px = int(search_radius_px)
        self.depth_radius_px = int(depth_radius_px)
        self.min_depth_m = float(min_depth_m)
        self.max_depth_m = float(max_depth_m)
        self.outlier_m = float(outlier_m)
        self._mask = np.zeros((self.height, self.width), np.uint8)
        self._labels = np.zeros((self.height, self.width), np.int32)
        n_labels = (self.width // 2 + 1) * (self.height // 2 + 1) + 1
        self._parent = np.zeros(n_labels, np.int32)
        self._stats = np.zeros((n_labels, 3), np.float64)
        self._uv = np.zeros(2, np.float64)
        self._xyz = np.zeros(3, np.float64)
        self._scratch = np.zeros((2 * self.depth_radius_px + 1) ** 2, np.float64)
        self._k = np.zeros(4, np.float64)
        self._k_of: Intrinsics | None = None
        self.pixel: tuple[float, float] | None = None
        self.area = 0
        self.depth_m = float("nan")

    def reset(self) -> None:
        """Forget the last position (the next update searches the whole image)."""
        self.pixel = None
        self.area = 0

    def _search(self, color: np.ndarray, x0: int, y0: int, x1: int, y1: int) -> int:
        marker_mask(color, x0, y0, x1, y1, self.v_min, self.sat_max, self._mask)
        return largest_blob(
            self._mask, x0, y0, x1, y1, self.min_area_px, self.max_area_px,
            self._labels, self._parent, self._stats, self._uv,
        )

    def update(self, frame: Frame) -> np.ndarray | None:
        color = frame.color
        h, w = color.shape[0], color.shape[1]
        if h != self.height or w != self.width:
            raise InputError(
                f"MarkerTracker: frame is {w}x{h}, tracker was built for {self.width}x{self.height}"
            )
        intr = frame.intrinsics
        if intr is not self._k_of:
            self._k[0], self._k[1], self._k[2], self._k[3] = intr.fx, intr.fy, intr.ppx, intr.ppy
            self._k_of = intr
        area = 0
        if self.pixel is not None:
            rad = self.search_radius_px
            u, v = self.pixel
            x0 = max(0, int(u) - rad)
            y0 = max(0, int(v) - rad)
            x1 = min(w, int(u) + rad + 1)
            y1 = min(h, int(v) + rad + 1)
            area = self._search(color, x0, y0, x1, y1)
        if area == 0:
            area = self._search(color, 0, 0, w, h)
        self.area = area
        if area == 0:
            self.pixel = None
            self.depth_m = float("nan")
            return None
        u = float(self._uv[0])
        v = float(self._uv[1])
        self.pixel = (u, v)
        z = robust_depth(
            frame.depth, intr.depth_scale, u, v, self.depth_radius_px, 1,
            self.min_depth_m, self.max_depth_m, self.outlier_m, 3, self._scratch,
        )
        self.depth_m = z
        if not z == z:  # NaN
            return None
        deproject_pixel(u, v, z, self._k, self._xyz)
        return self._xyz
