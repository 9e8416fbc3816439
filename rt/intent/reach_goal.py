"""Reach-goal inference: which object's pre-grasp point is the wrist path heading to?

The product's default intent estimator (``intent.method = "reach-goal"``); MTR-GIE
(``rt.intent.mtr_gie``) stays the paper's method. See ``docs/intent.md`` for the
figures on real reaches (GRAB, leave-objects-out folds) and on synthetic ones.

Why not a line through the objects: people do not move the wrist *to* the object,
they stop at a pre-grasp point beside it (a right hand to the object's right and short
of it) and their path bows and swings in from the side. So every object ``k`` gets a
goal point ``g_k`` and the path is scored by how well it is explained as a reach that
will stop there.

All geometry is in the plane perpendicular to the camera's y axis (the paper's
convention: the separation plane of eq. 9 contains y), coordinates (x, z).

Goal points. At the first wrist sample ``p0`` each object ``o_k`` gets its approach
direction ``a_k`` = unit(o_k - p0) and the hand-side direction ``r_k`` (right of
``a_k`` for a right hand, left for a left hand); the goal is::

    g_k = o_k + goal_lateral_m * r_k - goal_short_m * a_k

Heading and curvature (distance windows, so the noise of a tracked wrist does not grow
as the hand slows down). The heading ``theta1`` is the direction of the displacement
from the newest sample at least ``goal_step_m`` away from the current one; the
previous heading ``theta0`` the same one step further back. Curvature
``kappa = wrap(theta1 - theta0) / mean segment length`` (rad/m).

Evidence per object, each frame with a heading (at most ``goal_step_m / goal_min_speed_m_s``
old): the path is extrapolated as an arc of that curvature, and the direction from the
wrist ``p`` toward ``g_k`` (distance ``d_k``) is compared with the arc's chord toward that
distance, ``theta1 + goal_curvature_gain * clip(kappa * d_k / 2, +-60 deg)``. With
``delta_k`` that angle difference, the miss ``m_k = d_k sin(delta_k)`` (``d_k`` when the
goal is behind), and a tolerance that is angular far away and metric close by::

    e_k = -m_k^2 / (2 (goal_sigma_m^2 + (sigma * d_k)^2))

How far the heading is trusted follows the speed profile. Early in a reach from rest the
heading says little (kinesis: 45-70 deg rms error in the first third of the way, ~17 deg
by half of it): ``sigma`` narrows linearly from ``goal_sigma_early_deg`` at the first
sample to ``goal_sigma_deg`` once the wrist has covered ``goal_settle_frac`` of the mean
first-sample-to-goal distance, or at once when it is past its peak speed (speed below
``goal_peak_ratio`` x the peak so far for ``goal_peak_frames`` frames in a row, so that
tracking noise on an accelerating hand does not fake the peak; one frame for a path
picked up mid-reach, i.e. whose first heading formed within ``goal_step_m`` / 0.5 m/s of
the first sample). Either condition makes the heading ``settled``.

Stop cue (where the path will STOP, ``goal_stop_tau_s > 0``, past the peak only): a hand
that decelerates will not go much farther than ``v * goal_stop_tau_s``; a goal whose
distance along the heading ``d_k cos(delta_k)`` lies beyond that by ``x`` adds
``-x^2 / (2 goal_stop_sigma_m^2)``. Other side (``goal_other_side_p > 0``): each object's
likelihood is a mixture with its mirrored pre-grasp point (a hand that comes round the
other side). The paper's planes (``goal_plane_weight > 0``): an internal MTR-GIE (the
[intent] MTR-GIE keys) runs on the same samples; its running estimate gets
``+goal_plane_weight``. (The leave-objects-out search on real reaches turned all three
off; they stay selectable.)

The log-likelihoods ``L_k`` are the evidence averaged over the last ~``goal_memory_m``
of path (``L += (1 - exp(-ds / goal_memory_m)) (e - L)``, ``ds`` the horizontal path since
the previous evidence), not summed: neighbouring samples are not independent, and an
average keeps the posterior ``softmax(L)`` calibrated so that a threshold means something.

Commit (``PosteriorCommit``): the running estimate (argmax of ``L``) is committed at the
first frame where the heading has settled, its posterior is at least
``goal_commit_posterior`` over ``goal_commit_frames`` consecutive frames and the wrist
has travelled ``goal_min_travel_m`` from its first sample; at the latest once the wrist
has covered ``goal_fallback_frac`` of the way from its first sample to the running goal
(a reach that never gets confident still gets a decision). With exactly one confirmed
object on the table (``objects_confirmed``, as MTR-GIE) there is nothing to tell apart:
commit once the wrist has travelled ``single_object_travel_m``.

Head turns (``update_objects``): fed each new detector result, the estimator fits the
camera's rotation since ``reset`` to the re-detected object centres and rotates later
wrist samples back into the reset-time frame (see the method).

Degenerate cases: a non-finite sample is skipped (state unchanged); no running estimate
before the first heading (``too_few_points``, or ``not_moving`` once the wrist has been
slower than ``goal_min_speed_m_s`` for ``goal_step_m / goal_min_speed_m_s``); no objects ->
``no_objects``. ``update`` allocates nothing and costs O(number of objects) plus a
bounded search back in a ring of ``CAPACITY`` samples.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from rt.intent.base import (
    NO_OBJECTS,
    NOT_MOVING,
    OK,
    TOO_FEW_POINTS,
    IntentEstimate,
    SceneObject,
    objects_array,
)
from rt.intent.mtr_gie import MtrGie

TWO_PI = 2.0 * math.pi
MAX_TURN_RAD = math.radians(60.0)
MID_REACH_SPEED_M_S = 0.5  # first heading within goal_step_m / this of the first sample: picked up mid-reach
MAX_OBJECT_RESIDUAL_M = 0.03  # update_objects: objects that moved more than this (rms) are not a head turn


def _wrap(a: float) -> float:
    return (a + math.pi) % TWO_PI - math.pi


class ReachGoal:
    """Goal inference over the objects' pre-grasp points (see the module docstring)."""

    name = "reach-goal"
    CAPACITY = 256  # wrist samples kept for the heading windows

    def __init__(
        self,
        hand_side: str = "right",
        goal_lateral_m: float = 0.05,
        goal_short_m: float = 0.06,
        goal_step_m: float = 0.04,
        goal_sigma_deg: float = 10.0,
        goal_sigma_m: float = 0.02,
        goal_sigma_early_deg: float = 45.0,
        goal_peak_ratio: float = 0.9,
        goal_peak_frames: int = 2,
        goal_settle_frac: float = 0.5,
        goal_curvature_gain: float = 1.0,
        goal_memory_m: float = 0.04,
        goal_stop_tau_s: float = 0.0,
        goal_stop_sigma_m: float = 0.05,
        goal_plane_weight: float = 0.0,
        goal_other_side_p: float = 0.0,
        goal_min_speed_m_s: float = 0.05,
        goal_commit_posterior: float = 0.85,
        goal_commit_frames: int = 3,
        goal_min_travel_m: float = 0.05,
        goal_fallback_frac: float = 0.8,
        single_object_travel_m: float = 0.05,
        plane: MtrGie | None = None,
    ) -> None:
        if hand_side not in ("right", "left"):
            raise ValueError(f"hand_side must be 'right' or 'left', got {hand_side!r}")
        checks = (
            ("goal_step_m", goal_step_m, 1e-4, 1.0), ("goal_sigma_deg", goal_sigma_deg, 0.1, 90.0),
            ("goal_sigma_m", goal_sigma_m, 1e-4, 1.0), ("goal_sigma_early_deg", goal_sigma_early_deg, 0.1, 180.0),
            ("goal_peak_ratio", goal_peak_ratio, 0.0, 1.0), ("goal_settle_frac", goal_settle_frac, 0.0, 1.0), ("goal_curvature_gain", goal_curvature_gain, 0.0, 2.0),
            ("goal_memory_m", goal_memory_m, 0.0, 10.0), ("goal_stop_tau_s", goal_stop_tau_s, 0.0, 10.0),
            ("goal_stop_sigma_m", goal_stop_sigma_m, 1e-3, 10.0), ("goal_plane_weight", goal_plane_weight, 0.0, 100.0),
            ("goal_other_side_p", goal_other_side_p, 0.0, 0.5),
            ("goal_min_speed_m_s", goal_min_speed_m_s, 0.001, 10.0),
            ("goal_commit_posterior", goal_commit_posterior, 0.0, 1.0), ("goal_min_travel_m", goal_min_travel_m, 0.0, 2.0),
            ("goal_fallback_frac", goal_fallback_frac, 0.0, 1.0), ("single_object_travel_m", single_object_travel_m, 0.0, 2.0),
            ("goal_lateral_m", goal_lateral_m, -1.0, 1.0), ("goal_short_m", goal_short_m, -1.0, 1.0),
        )
        for key, v, lo, hi in checks:
            if not (lo <= float(v) <= hi):
                raise ValueError(f"{key} must be in [{lo}, {hi}], got {v}")
        if goal_peak_frames < 1:
            raise ValueError(f"goal_peak_frames must be >= 1, got {goal_peak_frames}")
        if goal_commit_frames < 1:
            raise ValueError(f"goal_commit_frames must be >= 1, got {goal_commit_frames}")
        self.side_sign = 1.0 if hand_side == "right" else -1.0
        self.lateral = float(goal_lateral_m)
        self.short = float(goal_short_m)
        self.step = float(goal_step_m)
        self.sigma_ang = math.radians(goal_sigma_deg)
        self.sigma_m = float(goal_sigma_m)
        self.sigma_early = math.radians(goal_sigma_early_deg)
        self.peak_ratio = float(goal_peak_ratio)
        self.peak_frames = int(goal_peak_frames)
        self.settle = float(goal_settle_frac)
        self.curv_gain = float(goal_curvature_gain)
        self.memory = float(goal_memory_m)
        self.stop_tau = float(goal_stop_tau_s)
        self.stop_sigma = float(goal_stop_sigma_m)
        self.plane_weight = float(goal_plane_weight)
        self.other_p = float(goal_other_side_p)
        self.min_speed = float(goal_min_speed_m_s)
        self.max_age = self.step / self.min_speed if self.min_speed > 0.0 else math.inf
        self.commit = PosteriorCommit(goal_commit_posterior, goal_commit_frames, goal_min_travel_m, goal_fallback_frac)
        self.best_posterior = 0.0  # posterior of the running object after the latest update
        self.covered_frac = 0.0  # fraction of the way from the first sample to the running goal covered
        self.settled = False  # past the peak speed or goal_settle_frac of the way: a confidence commit may happen
        self.single_travel = float(single_object_travel_m)
        self.plane = plane if plane is not None else (MtrGie(hand_side) if goal_plane_weight > 0 else None)
        self.objects_confirmed = True  # as MtrGie: the session withholds the lone-object rule until confirmed
        self.estimate = IntentEstimate()
        self._t = np.zeros(self.CAPACITY)
        self._x = np.zeros(self.CAPACITY)
        self._z = np.zeros(self.CAPACITY)
        self._ids: list[str] = []
        self._obj = np.zeros((0, 3))
        self._goal = np.zeros((0, 2))
        self._goal2 = np.zeros((0, 2))  # the other side's pre-grasp point (goal_other_side_p)
        self._d0 = np.zeros(0)  # horizontal distance first sample -> goal
        self._d0_mean = 0.0
        self._ev = np.zeros(0)
        self._rot = np.eye(3)  # camera rotation since reset (current = rot @ reset frame), update_objects
        self._rotated = False
        self.max_object_residual_m = MAX_OBJECT_RESIDUAL_M
        self._loglik = np.zeros(0)
        self._post = np.zeros(0)
        self.reset([])

    @classmethod
    def from_config(cls, cfg_intent) -> ReachGoal:  # noqa: ANN001 - a config Section
        plane = MtrGie.from_config(cfg_intent) if cfg_intent.goal_plane_weight > 0 else None
        return cls(
            hand_side=cfg_intent.hand_side,
            goal_lateral_m=cfg_intent.goal_lateral_m,
            goal_short_m=cfg_intent.goal_short_m,
            goal_step_m=cfg_intent.goal_step_m,
            goal_sigma_deg=cfg_intent.goal_sigma_deg,
            goal_sigma_m=cfg_intent.goal_sigma_m,
            goal_sigma_early_deg=cfg_intent.goal_sigma_early_deg,
            goal_peak_ratio=cfg_intent.goal_peak_ratio,
            goal_peak_frames=cfg_intent.goal_peak_frames,
            goal_settle_frac=cfg_intent.goal_settle_frac,
            goal_curvature_gain=cfg_intent.goal_curvature_gain,
            goal_memory_m=cfg_intent.goal_memory_m,
            goal_stop_tau_s=cfg_intent.goal_stop_tau_s,
            goal_stop_sigma_m=cfg_intent.goal_stop_sigma_m,
            goal_plane_weight=cfg_intent.goal_plane_weight,
            goal_other_side_p=cfg_intent.goal_other_side_p,
            goal_min_speed_m_s=cfg_intent.goal_min_speed_m_s,
            goal_commit_posterior=cfg_intent.goal_commit_posterior,
            goal_commit_frames=cfg_intent.goal_commit_frames,
            goal_min_travel_m=cfg_intent.goal_min_travel_m,
            goal_fallback_frac=cfg_intent.goal_fallback_frac,
            single_object_travel_m=cfg_intent.single_object_travel_m,
            plane=plane,
        )

    # ------------------------------------------------------------------ state
    def reset(self, objects: Sequence[SceneObject]) -> None:
        self._ids, self._obj = objects_array(objects)
        m = len(self._ids)
        if self._goal.shape[0] != m:
            self._goal = np.zeros((m, 2))
            self._goal2 = np.zeros((m, 2))
            self._d0 = np.zeros(m)
            self._ev = np.zeros(m)
            self._loglik = np.zeros(m)
            self._post = np.zeros(m)
        self._loglik[:] = 0.0
        self._post[:] = 0.0
        self._rot[:] = np.eye(3)
        self._rotated = False
        self._have = False
        self._count = 0
        self._head = 0
        self._n_ring = 0
        self._x0 = self._y0 = self._z0 = 0.0
        self._x_ev = self._z_ev = 0.0
        self._t_first = 0.0
        self._run_id = -1
        self._run = 0
        self._peak_speed = 0.0
        self._headed = False
        self._mid_reach = False
        self._below_peak = 0
        self._past_peak = False
        self.best_posterior = 0.0
        self.covered_frac = 0.0
        self.settled = False
        self.estimate.clear()
        if self.plane is not None:
            self.plane.reset(objects)

    def update_objects(self, objects: Sequence[SceneObject]) -> bool:
        """The table seen again (a new detector result): estimate the camera's rotation since
        ``reset`` from the centres of the objects known at reset (matched by id; rotation about
        the camera centre, least squares / Kabsch; at least 2 objects), so later wrist samples are
        rotated back into the reset-time frame and a head turn does not move the path against
        the goals. Returns whether a rotation was taken; objects not known at reset are ignored
        (a new table is a ``reset``), and a fit with more than ``max_object_residual_m`` rms
        residual (objects moved, a wrong match) leaves the previous rotation."""
        idx = {i: k for k, i in enumerate(self._ids)}
        pairs = [(self._obj[idx[o.id]], np.asarray(o.xyz, dtype=float)) for o in objects if o.id in idx]
        if len(pairs) < 2:
            return False
        old = np.array([p for p, _ in pairs])
        new = np.array([q for _, q in pairs])
        u, _, vt = np.linalg.svd(new.T @ old)
        d = np.sign(np.linalg.det(u @ vt))
        rot = u @ np.diag([1.0, 1.0, d]) @ vt  # new ~ rot @ old
        if float(np.sqrt(np.mean(np.sum((old @ rot.T - new) ** 2, axis=1)))) > self.max_object_residual_m:
            return False
        self._rot[:] = rot
        self._rotated = not np.allclose(rot, np.eye(3), atol=1e-12)
        return True

    def goal_points(self) -> np.ndarray:
        """(m, 2) goal points g_k as (x, z) (m), set at the first wrist sample after ``reset``."""
        return self._goal.copy()

    def posterior(self) -> np.ndarray:
        """Posterior over the objects (reset order) after the latest update; zeros before any evidence."""
        return self._post.copy()

    # ----------------------------------------------------------------- update
    def update(self, t: float, wrist_xyz: Sequence[float] | np.ndarray) -> IntentEstimate:
        e = self.estimate
        x, y, z = float(wrist_xyz[0]), float(wrist_xyz[1]), float(wrist_xyz[2])
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            return e
        if self._rotated:  # into the reset-time camera frame: rot^T @ p
            r = self._rot
            x, y, z = (r[0, 0] * x + r[1, 0] * y + r[2, 0] * z, r[0, 1] * x + r[1, 1] * y + r[2, 1] * z,
                       r[0, 2] * x + r[1, 2] * y + r[2, 2] * z)
        t = float(t)
        m = self._obj.shape[0]
        if self._count == 0:
            self._x0, self._y0, self._z0 = x, y, z
            self._t_first = t
            self._init_goals(x, z)
        self._count += 1
        e.n_points = self._count
        dx0, dy0, dz0 = x - self._x0, y - self._y0, z - self._z0
        e.travel_m = math.sqrt(dx0 * dx0 + dy0 * dy0 + dz0 * dz0)
        # ring of samples (horizontal)
        h = self._head
        self._t[h], self._x[h], self._z[h] = t, x, z
        self._head = (h + 1) % self.CAPACITY
        self._n_ring = min(self._n_ring + 1, self.CAPACITY)
        plane_best = -1
        if self.plane is not None:
            pe = self.plane.update(t, (x, y, z))
            if pe.running is not None:
                plane_best = self._ids.index(pe.running)
        if m == 0:
            e.running, e.reason = None, NO_OBJECTS
            return e
        j = self._lag(x, z, t, 1)
        if j >= 0:
            ux, uz = x - self._x[j], z - self._z[j]
            l1 = math.hypot(ux, uz)
            dt = t - self._t[j]
            speed = l1 / dt if dt > 0.0 else 0.0
            if not self._headed:  # the first heading: was the wrist already moving fast when first seen?
                self._headed = True
                self._mid_reach = t - self._t_first <= self.step / MID_REACH_SPEED_M_S
            if speed > self._peak_speed:
                self._peak_speed = speed
            if speed < self.peak_ratio * self._peak_speed and speed >= self.min_speed:
                self._below_peak += 1
                # hysteresis: the noisy speed of a hand accelerating from rest dips below its running
                # peak by chance; a path picked up mid-reach (already fast, decelerating) needs one frame
                if self._below_peak >= (1 if self._mid_reach else self.peak_frames):
                    self._past_peak = True
            else:
                self._below_peak = 0
            if speed >= self.min_speed:
                th1 = math.atan2(ux, uz)
                kappa = 0.0
                i2 = self._lag(self._x[j], self._z[j], self._t[j], self._age(j) + 1)
                if i2 >= 0:
                    vx, vz = self._x[j] - self._x[i2], self._z[j] - self._z[i2]
                    l0 = math.hypot(vx, vz)
                    kappa = _wrap(th1 - math.atan2(vx, vz)) / (0.5 * (l0 + l1))
                self._evidence(x, z, th1, kappa, speed, plane_best)
                if not self._have:
                    self._loglik[:] = self._ev
                    self._have = True
                else:  # average over the path since the previous evidence, not per frame
                    ds = math.hypot(x - self._x_ev, z - self._z_ev)
                    a = 1.0 - math.exp(-ds / self.memory) if self.memory > 0.0 else 1.0
                    for k in range(m):
                        self._loglik[k] += a * (self._ev[k] - self._loglik[k])
                self._x_ev, self._z_ev = x, z
        if not self._have:
            e.running = None
            e.reason = NOT_MOVING if t - self._t_first >= self.max_age else TOO_FEW_POINTS
            self._run_id, self._run = -1, 0
            return e
        best = self._softmax()
        e.running, e.reason = self._ids[best], OK
        e.line_point[0], e.line_point[1], e.line_point[2] = x, y, z
        if j >= 0:
            ln = math.hypot(x - self._x[j], z - self._z[j])
            if ln > 0.0:
                e.line_dir[0], e.line_dir[1], e.line_dir[2] = (x - self._x[j]) / ln, 0.0, (z - self._z[j]) / ln
                e.valid_line = True
        e.line_method = "heading"
        if best == self._run_id:
            self._run += 1
        else:
            self._run_id, self._run = best, 1
        self.settled = self._past_peak or (self.settle > 0.0 and self._progress(x, z) >= self.settle)
        d0 = self._d0[best]
        self.covered_frac = (d0 - math.hypot(self._goal[best, 0] - x, self._goal[best, 1] - z)) / d0 if d0 > 0.0 else 1.0
        self.best_posterior = float(self._post[best])
        e.confidence = self.best_posterior  # the controller pre-shapes on them (rt.control.anticipation)
        e.scores = self._post
        e.score_ids = self._ids
        if e.committed is None and self._commits(e.travel_m):
            e.committed = e.running
            e.committed_t = t
        return e

    # ---------------------------------------------------------------- helpers
    def _init_goals(self, x: float, z: float) -> None:
        obj = self._obj
        for k in range(obj.shape[0]):
            ax, az = obj[k, 0] - x, obj[k, 2] - z
            n = math.hypot(ax, az)
            if n < 1e-9:
                ax, az, n = 0.0, 1.0, 1.0
            ax, az = ax / n, az / n
            rx, rz = az * self.side_sign, -ax * self.side_sign  # right of the approach (right hand)
            gx = obj[k, 0] + self.lateral * rx - self.short * ax
            gz = obj[k, 2] + self.lateral * rz - self.short * az
            self._goal[k, 0], self._goal[k, 1] = gx, gz
            self._goal2[k, 0] = obj[k, 0] - self.lateral * rx - self.short * ax
            self._goal2[k, 1] = obj[k, 2] - self.lateral * rz - self.short * az
            self._d0[k] = math.hypot(gx - x, gz - z)
        self._d0_mean = float(np.mean(self._d0)) if obj.shape[0] else 0.0

    def _age(self, idx: int) -> int:
        """How many samples back from the newest ``idx`` is."""
        return (self._head - 1 - idx) % self.CAPACITY

    def _lag(self, x: float, z: float, t: float, back: int) -> int:
        """Newest ring index at least ``back`` samples old whose sample is >= goal_step_m from (x, z)
        and at most goal_step_m / goal_min_speed_m_s older than ``t`` (slower motion has no heading); -1 if none."""
        step2 = self.step * self.step
        oldest = t - self.max_age
        for b in range(back, self._n_ring):
            i = (self._head - 1 - b) % self.CAPACITY
            if self._t[i] < oldest:
                return -1
            dx, dz = x - self._x[i], z - self._z[i]
            if dx * dx + dz * dz >= step2:
                return i
        return -1

    def _evidence(self, x: float, z: float, th1: float, kappa: float, speed: float, plane_best: int) -> None:
        ev = self._ev
        sa = self._tolerance(x, z)
        for k in range(ev.shape[0]):
            val = self._goal_loglik(self._goal[k, 0], self._goal[k, 1], x, z, th1, kappa, speed, sa)
            if self.other_p > 0.0:
                v2 = self._goal_loglik(self._goal2[k, 0], self._goal2[k, 1], x, z, th1, kappa, speed, sa)
                a1, a2 = val + math.log1p(-self.other_p), v2 + math.log(self.other_p)
                hi = a1 if a1 > a2 else a2
                val = hi + math.log(math.exp(a1 - hi) + math.exp(a2 - hi))
            if k == plane_best:
                val += self.plane_weight
            ev[k] = val

    def _progress(self, x: float, z: float) -> float:
        """Horizontal travel from the first sample over the mean first-sample-to-goal distance."""
        return math.hypot(x - self._x0, z - self._z0) / self._d0_mean if self._d0_mean > 0.0 else 1.0

    def _tolerance(self, x: float, z: float) -> float:
        """Angular tolerance: sigma_early at the start, narrowing linearly to sigma_ang once the wrist has
        covered goal_settle_frac of the (mean) way to the goals, or at once when it is past its peak speed."""
        if self._past_peak:
            return self.sigma_ang
        if self.settle <= 0.0:
            return self.sigma_early
        f = self._progress(x, z)
        if f >= self.settle:
            return self.sigma_ang
        return self.sigma_ang + (self.sigma_early - self.sigma_ang) * (1.0 - f / self.settle)

    def _goal_loglik(self, gx: float, gz: float, x: float, z: float, th1: float, kappa: float, speed: float,
                     sa: float) -> float:
        qx, qz = gx - x, gz - z
        d = math.hypot(qx, qz)
        turn = kappa * d * 0.5  # the chord of an arc of curvature kappa over d turns by kappa d / 2
        turn = MAX_TURN_RAD if turn > MAX_TURN_RAD else (-MAX_TURN_RAD if turn < -MAX_TURN_RAD else turn)
        delta = _wrap(math.atan2(qx, qz) - (th1 + self.curv_gain * turn))
        miss = d * math.sin(delta) if abs(delta) < 0.5 * math.pi else d
        val = -0.5 * miss * miss / (self.sigma_m * self.sigma_m + sa * sa * d * d)
        if self.stop_tau > 0.0 and self._past_peak:
            beyond = d * math.cos(delta) - speed * self.stop_tau
            if beyond > 0.0:
                val -= 0.5 * beyond * beyond / (self.stop_sigma * self.stop_sigma)
        return val

    def _softmax(self) -> int:
        ll = self._loglik
        best = 0
        for k in range(1, ll.shape[0]):
            if ll[k] > ll[best]:
                best = k
        s = 0.0
        for k in range(ll.shape[0]):
            self._post[k] = math.exp(ll[k] - ll[best])
            s += self._post[k]
        for k in range(ll.shape[0]):
            self._post[k] /= s
        return best

    def _commits(self, travel: float) -> bool:
        if self._obj.shape[0] == 1 and self.objects_confirmed:
            return travel >= self.single_travel
        return self.commit.observe(self.best_posterior, self._run, travel, self.covered_frac, self.settled)


class PosteriorCommit:
    """The reach-goal commit rule on one frame's numbers (also replayed by ``tools/tune_intent.py``).

    Commit when the heading has settled (``settled``: past the peak speed or ``goal_settle_frac``
    of the way), ``posterior >= commit_posterior`` for ``commit_frames`` frames in a row of the
    same running object (``run``) and ``travel >= min_travel_m``; at the latest when the wrist
    has covered ``fallback_frac`` of the way to the running goal (``covered_frac``).
    """

    def __init__(self, commit_posterior: float, commit_frames: int, min_travel_m: float, fallback_frac: float) -> None:
        self.commit_posterior = float(commit_posterior)
        self.commit_frames = int(commit_frames)
        self.min_travel_m = float(min_travel_m)
        self.fallback_frac = float(fallback_frac)

    def observe(self, posterior: float, run: int, travel: float, covered_frac: float, settled: bool = True) -> bool:
        if travel < self.min_travel_m:
            return False
        if settled and posterior >= self.commit_posterior and run >= self.commit_frames:
            return True
        return covered_frac >= self.fallback_frac
