"""MTR-GIE: motion-trajectory-regression grasping intent estimation (paper II.C, eq. 5-9).

The wrist track is fitted incrementally with two planes (eq. 5)::

    plane 1:  x = w1  y + w2  z + w0
    plane 2:  y = w1' x + w2' z + w0'

each the least-squares solution of its normal equations AᵀA w = Aᵀb (eq. 6-8). The
sums that make up AᵀA and Aᵀb (n, Σx, Σy, Σz, Σxx, Σxy, Σxz, Σyy, Σyz, Σzz) are
accumulated per sample, so an update is O(1) and allocates nothing. The system is
solved by eliminating w0 (w0 = mean_b - w·mean_regressors, the Schur complement of
the constant column), which is the same solution as eq. 8 but better conditioned;
sums are taken relative to the first sample for the same reason.

With ``forget_s > 0`` the sums decay by exp(-dt/forget_s) before each sample is added
(weighted least squares, weights exp(-(t_n - t_i)/forget_s)), so the line follows the
current heading of a curved reach; ``forget_s = 0`` is plain eq. 8 over all samples.

The predicted line is the planes' intersection: direction d = n1 × n2 with
n1 = (1, -w1, -w2), n2 = (-w1', 1, -w2'), oriented along the motion (d·(p_last -
p_first) > 0), through the centroid of the samples (both planes contain it).

The separation plane holds the line and the camera's y axis: normal
n_s = d × ŷ = (-d_z, 0, d_x) (so w_x = -d_z < 0 for a forward reach, as in the
paper) and w_s = [n_s, -n_s·P0]. An object p is on the user's side when
w_sᵀ[p, 1] > 0 (eq. 9) for a right hand, i.e. left of the travel direction seen
from above (-y); for a left hand the side is mirrored (< 0). Among the objects on
that side the one nearest the line (perpendicular 3D distance) is the target.

Commit rule (``rt.intent.commit.CommitRule``): the running estimate is committed at the
first frame where it has been the same object for ``commit_frames`` consecutive frames
and the wrist has travelled at least min(``min_travel_m``, ``min_travel_frac`` x the
distance from the first wrist sample to that object) from its first sample (the
fraction keeps short reaches decidable; ``min_travel_frac = 0`` uses ``min_travel_m``
alone). With exactly one object on the table there is nothing to tell apart: the travel
needed is then at most ``single_object_travel_m`` (the reach has started), so the grasping
stage spans most of the reach as in the paper's single-object experiment. The caller can
withhold that while the object set is not yet confirmed (``objects_confirmed = False``:
a detector that missed an object in its first result must not make a two-object table
look like a one-object table).

Degenerate cases (each gives ``running = None`` with a ``reason``, or a fallback):

* fewer than ``min_points`` samples (paper: n >= 3) -> ``too_few_points``;
* the wrist is not moving: RMS spread of the samples sqrt(tr Cov) < ``still_m``
  -> ``not_moving``;
* a singular AᵀA (the regressors of a plane span less than two dimensions, e.g.
  motion in a plane y = const for plane 1): the minimum-norm solution of the
  reduced system is used (the rank-deficient direction gets weight 0);
* a plane that cannot describe the track (motion along that plane's dependent
  axis, e.g. a purely sideways x motion for plane 1: residual > ``PLANE_FIT_TOL``
  of the spread) or two (nearly) parallel planes -> the line falls back to the
  principal axis of the samples (total least squares), ``line_method = "pca"``;
* a vertical line (motion along y: no left/right) -> ``vertical_line``;
* no object on the user's side -> ``no_object_on_side``; with exactly one (confirmed)
  object on the table that object is the estimate all the same: there is nothing to tell
  it apart from, and a reach that curves in from the side (the pre-grasp point is beside
  the object) would otherwise hold the decision back to the last part of the reach.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from rt.intent.base import (
    NO_OBJECT_ON_SIDE,
    NO_OBJECTS,
    NOT_MOVING,
    OK,
    TOO_FEW_POINTS,
    VERTICAL_LINE,
    IntentEstimate,
    SceneObject,
    objects_array,
)
from rt.intent.commit import CommitRule

RANK_TOL = 1e-9  # eigenvalue of a plane's regressor covariance below RANK_TOL * spread -> rank loss
PLANE_FIT_TOL = 0.25  # plane residual variance above this fraction of the spread -> plane unusable
PARALLEL_TOL = 1e-6  # |n1 x n2| below this * |n1||n2| -> planes parallel
VERTICAL_TOL = 1e-3  # horizontal part of d below this -> vertical line


def _solve_sym2(a: float, b: float, c: float, r1: float, r2: float, floor: float) -> tuple[float, float, int]:
    """Minimum-norm solution of [[a, b], [b, c]] w = [r1, r2]; eigenvalues <= floor count as 0.

    Returns (w1, w2, rank).
    """
    tr = a + c
    disc = math.sqrt(max(0.0, (a - c) * (a - c) * 0.25 + b * b))
    l1 = tr * 0.5 + disc  # larger eigenvalue
    l2 = tr * 0.5 - disc
    if l1 <= floor:
        return 0.0, 0.0, 0
    if l2 > floor:
        det = a * c - b * b
        return (c * r1 - b * r2) / det, (a * r2 - b * r1) / det, 2
    # rank 1: eigenvector of l1
    if b != 0.0:
        v1, v2 = l1 - c, b
    elif a >= c:
        v1, v2 = 1.0, 0.0
    else:
        v1, v2 = 0.0, 1.0
    nv = math.hypot(v1, v2)
    v1 /= nv
    v2 /= nv
    s = (v1 * r1 + v2 * r2) / l1
    return s * v1, s * v2, 1


class MtrGie:
    """Incremental MTR-GIE estimator with the commit rule (see the module docstring)."""

    name = "mtr-gie"

    def __init__(
        self,
        hand_side: str = "right",
        min_points: int = 3,
        still_m: float = 0.01,
        commit_frames: int = 8,
        min_travel_m: float = 0.2,
        forget_s: float = 0.2,
        min_travel_frac: float = 0.45,
        single_object_travel_m: float = 0.05,
    ) -> None:
        if hand_side not in ("right", "left"):
            raise ValueError(f"hand_side must be 'right' or 'left', got {hand_side!r}")
        if min_points < 3:
            raise ValueError(f"min_points must be >= 3 (a plane needs 3 points), got {min_points}")
        self.side_sign = 1.0 if hand_side == "right" else -1.0
        self.min_points = int(min_points)
        self.still_m = float(still_m)
        if forget_s < 0:
            raise ValueError(f"forget_s must be >= 0, got {forget_s}")
        self.forget_s = float(forget_s)
        self._t_last = 0.0
        self._count = 0
        self.commit = CommitRule(commit_frames, min_travel_m)
        if not 0.0 <= min_travel_frac <= 1.0:
            raise ValueError(f"min_travel_frac must be in [0, 1], got {min_travel_frac}")
        self.min_travel_frac = float(min_travel_frac)
        if single_object_travel_m < 0:
            raise ValueError(f"single_object_travel_m must be >= 0, got {single_object_travel_m}")
        self.single_object_travel_m = float(single_object_travel_m)
        self.objects_confirmed = True  # see the module docstring
        self._d0 = np.zeros(0)  # distance from the first wrist sample to each object
        self._best = -1
        self.estimate = IntentEstimate()
        self._ids: list[str] = []
        self._obj = np.zeros((0, 3))
        self._origin = np.zeros(3)
        self._s = np.zeros(10)  # n, Sx, Sy, Sz, Sxx, Sxy, Sxz, Syy, Syz, Szz (relative to origin)
        self.w = np.zeros(3)  # plane 1: w1, w2, w0 (absolute coordinates)
        self.w_prime = np.zeros(3)  # plane 2: w1', w2', w0'
        self.w_s = np.zeros(4)  # separation plane [w_x, w_y, w_z, w_d]
        self.plane_rank = [0, 0]
        self.reset([])

    @classmethod
    def from_config(cls, cfg_intent) -> MtrGie:  # noqa: ANN001 - a config Section
        return cls(
            hand_side=cfg_intent.hand_side,
            min_points=cfg_intent.min_points,
            still_m=cfg_intent.still_m,
            commit_frames=cfg_intent.commit_frames,
            min_travel_m=cfg_intent.min_travel_m,
            forget_s=cfg_intent.forget_s,
            min_travel_frac=cfg_intent.min_travel_frac,
            single_object_travel_m=cfg_intent.single_object_travel_m,
        )

    # ------------------------------------------------------------------ state
    def reset(self, objects: Sequence[SceneObject]) -> None:
        self._ids, self._obj = objects_array(objects)
        self._d0 = np.zeros(len(self._ids))
        self._best = -1
        self._s[:] = 0.0
        self._count = 0
        self.commit.reset()
        self.estimate.clear()
        self.w[:] = 0.0
        self.w_prime[:] = 0.0
        self.w_s[:] = 0.0
        self.plane_rank[0] = self.plane_rank[1] = 0

    def normal_equations(self, plane: int) -> tuple[np.ndarray, np.ndarray]:
        """AᵀA (3x3) and Aᵀb (3) of plane 1 or 2 in coordinates relative to the first sample.

        Columns of A: plane 1 [y, z, 1] with b = x; plane 2 [x, z, 1] with b = y.
        """
        n, sx, sy, sz, sxx, sxy, sxz, syy, syz, szz = self._s
        if plane == 1:
            ata = np.array([[syy, syz, sy], [syz, szz, sz], [sy, sz, n]])
            atb = np.array([sxy, sxz, sx])
        elif plane == 2:
            ata = np.array([[sxx, sxz, sx], [sxz, szz, sz], [sx, sz, n]])
            atb = np.array([sxy, syz, sy])
        else:
            raise ValueError(f"plane must be 1 or 2, got {plane}")
        return ata, atb

    # ----------------------------------------------------------------- update
    def update(self, t: float, wrist_xyz: Sequence[float] | np.ndarray) -> IntentEstimate:
        e = self.estimate
        x, y, z = float(wrist_xyz[0]), float(wrist_xyz[1]), float(wrist_xyz[2])
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            return e  # an invalid sample is skipped, the state is unchanged
        s = self._s
        if self._count == 0:
            self._origin[0], self._origin[1], self._origin[2] = x, y, z
            for i in range(self._obj.shape[0]):
                self._d0[i] = math.sqrt((self._obj[i, 0] - x) ** 2 + (self._obj[i, 1] - y) ** 2 + (self._obj[i, 2] - z) ** 2)
        elif self.forget_s > 0.0:
            s *= math.exp(-max(float(t) - self._t_last, 0.0) / self.forget_s)
        self._count += 1
        self._t_last = float(t)
        u = x - self._origin[0]
        v = y - self._origin[1]
        w = z - self._origin[2]
        s[0] += 1.0
        s[1] += u
        s[2] += v
        s[3] += w
        s[4] += u * u
        s[5] += u * v
        s[6] += u * w
        s[7] += v * v
        s[8] += v * w
        s[9] += w * w
        e.n_points = self._count
        e.travel_m = math.sqrt(u * u + v * v + w * w)

        running = self._estimate_running(u, v, w)
        e.running = running
        need = None
        if running is not None and self.min_travel_frac > 0.0:
            need = min(self.commit.min_travel_m, self.min_travel_frac * self._d0[self._best])
        if running is not None and self._obj.shape[0] == 1 and self.objects_confirmed:
            need = min(self.commit.min_travel_m if need is None else need, self.single_object_travel_m)
        if e.committed is None and self.commit.observe(running, e.travel_m, need):
            e.committed = running
            e.committed_t = float(t)
        return e

    def _estimate_running(self, u: float, v: float, w: float) -> str | None:
        e = self.estimate
        s = self._s
        n = s[0]
        e.valid_line = False
        e.line_method = ""
        if self._count < self.min_points:
            e.reason = TOO_FEW_POINTS
            return None
        mx, my, mz = s[1] / n, s[2] / n, s[3] / n
        cxx = max(s[4] / n - mx * mx, 0.0)
        cyy = max(s[7] / n - my * my, 0.0)
        czz = max(s[9] / n - mz * mz, 0.0)
        cxy = s[5] / n - mx * my
        cxz = s[6] / n - mx * mz
        cyz = s[8] / n - my * mz
        spread = cxx + cyy + czz
        if spread <= self.still_m * self.still_m or spread <= 0.0:
            e.reason = NOT_MOVING
            return None
        floor = max(RANK_TOL * spread, 1e-15)
        # plane 1: x = w1 y + w2 z + w0
        w1, w2, r1 = _solve_sym2(cyy, cyz, czz, cxy, cxz, floor)
        res1 = cxx - (w1 * cxy + w2 * cxz)
        # plane 2: y = w1' x + w2' z + w0'
        v1, v2, r2 = _solve_sym2(cxx, cxz, czz, cxy, cyz, floor)
        res2 = cyy - (v1 * cxy + v2 * cyz)
        self.plane_rank[0], self.plane_rank[1] = r1, r2
        ox, oy, oz = self._origin
        self.w[0], self.w[1] = w1, w2
        self.w[2] = (mx + ox) - w1 * (my + oy) - w2 * (mz + oz)
        self.w_prime[0], self.w_prime[1] = v1, v2
        self.w_prime[2] = (my + oy) - v1 * (mx + ox) - v2 * (mz + oz)
        # intersection direction d = n1 x n2, n1 = (1, -w1, -w2), n2 = (-v1, 1, -v2)
        dx = w1 * v2 + w2
        dy = w2 * v1 + v2
        dz = 1.0 - w1 * v1
        dn = math.sqrt(dx * dx + dy * dy + dz * dz)
        n1n = math.sqrt(1.0 + w1 * w1 + w2 * w2)
        n2n = math.sqrt(1.0 + v1 * v1 + v2 * v2)
        method = "two-plane"
        if (
            dn <= PARALLEL_TOL * n1n * n2n
            or res1 > PLANE_FIT_TOL * spread
            or res2 > PLANE_FIT_TOL * spread
        ):
            cov = np.array([[cxx, cxy, cxz], [cxy, cyy, cyz], [cxz, cyz, czz]])
            _, vecs = np.linalg.eigh(cov)  # fallback only: allocates
            dx, dy, dz = (float(c) for c in vecs[:, 2])
            dn = 1.0
            method = "pca"
        dx, dy, dz = dx / dn, dy / dn, dz / dn
        # orient along the motion: first sample (origin, 0) -> latest sample (u, v, w)
        along = dx * u + dy * v + dz * w
        if along < 0.0:
            dx, dy, dz = -dx, -dy, -dz
        px, py, pz = mx + ox, my + oy, mz + oz
        e.line_point[0], e.line_point[1], e.line_point[2] = px, py, pz
        e.line_dir[0], e.line_dir[1], e.line_dir[2] = dx, dy, dz
        e.valid_line = True
        e.line_method = method
        # separation plane: normal n_s = d x y_hat = (-dz, 0, dx)
        hn = math.hypot(dx, dz)
        if hn < VERTICAL_TOL:
            e.reason = VERTICAL_LINE
            return None
        nsx, nsz = -dz / hn, dx / hn
        self.w_s[0], self.w_s[1], self.w_s[2] = nsx, 0.0, nsz
        self.w_s[3] = -(nsx * px + nsz * pz)
        if not self._ids:
            e.reason = NO_OBJECTS
            return None
        best = -1
        best_d2 = math.inf
        obj = self._obj
        for i in range(obj.shape[0]):
            qx, qy, qz = obj[i, 0] - px, obj[i, 1] - py, obj[i, 2] - pz
            side = nsx * qx + nsz * qz  # = w_s^T [p, 1]
            if side * self.side_sign <= 0.0:
                continue
            a = qx * dx + qy * dy + qz * dz
            d2 = qx * qx + qy * qy + qz * qz - a * a
            if d2 < best_d2:
                best_d2 = d2
                best = i
        if best < 0:
            if obj.shape[0] == 1 and self.objects_confirmed:
                best = 0  # the only object on the table: the side cannot tell it from another
            else:
                e.reason = NO_OBJECT_ON_SIDE
                return None
        e.reason = OK
        self._best = best
        return self._ids[best]

    def line_distances(self) -> np.ndarray:
        """Perpendicular distance of each object to the current line (m); NaN without a line."""
        e = self.estimate
        if not e.valid_line:
            return np.full(len(self._ids), np.nan)
        q = self._obj - e.line_point
        a = q @ e.line_dir
        return np.sqrt(np.maximum((q * q).sum(axis=1) - a * a, 0.0))

    def sides(self) -> np.ndarray:
        """w_sᵀ[p, 1] per object (eq. 9): > 0 left of the line (the right hand's side)."""
        return self._obj @ self.w_s[:3] + self.w_s[3]
