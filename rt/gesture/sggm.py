"""SG-GM: spatial-geometry-based gesture mapping (paper section II.A.3, eq. 2-3 and 16).

From one or more demonstrations of the same object: the hand-object distance
D = |P_wrist - P_obj| (eq. 2), the grasping segment (start of the approach motion to
the hold), outlier rejection, and a least-squares 4th-order polynomial F_j(D) per DOF
(eq. 3). The result is a :class:`GestureFunction` that maps a distance (m) to the six
angles alpha (rad), valid over the observed D range and clamped outside it.

Rules (documented in docs/gesture-library.md):

* Segment: D is smoothed (median over 5 frames, then a centred moving average of
  ``smooth_s``); the approach speed v = -dD/dt is a Savitzky-Golay derivative
  (quadratic, ``speed_window_s`` wide). The motion starts where v first exceeds
  ``v_on_m_s``; the segment start is the last frame before that where v was below
  ``v_off_m_s`` (hysteresis). The hold is the first frame after the peak speed
  where v < ``v_off_m_s``, the mean |v| over the next ``still_s`` stays below
  ``v_off_m_s`` and the smoothed D is within ``hold_tolerance`` x (D_start - D_min)
  of the closest approach; the segment ends there (or at the last frame if the
  hand never comes to rest).
* Outliers, inside the segment: a detrended Hampel filter (window
  +-``hampel_half_window`` frames, a local repeated-median line removed, threshold
  ``hampel_sigmas`` x 1.4826 x MAD of the residuals, at least ``hampel_floor_d_m``
  for D and ``hampel_floor_deg`` for angles) drops frames whose raw D is an outlier
  (for all DOFs) and, per DOF, frames whose angle is an outlier; then the per-DOF fit
  is repeated (at most ``refit_iterations`` times) dropping residuals beyond
  ``residual_sigmas`` x 1.4826 x MAD(residuals) (at least ``residual_floor_deg``).
  The rules never leave a DOF without data: if the Hampel masks keep fewer than
  ``min_frames`` frames of a DOF, the frames whose D is no outlier (then every
  segment frame) are used, and a refit that would keep fewer than ``min_frames``
  stops with the previous inlier set. (Pooled demonstrations that disagree used to
  fail here with "has only 0 inlier frames".)

This module is the paper's method (``library build --method paper``). Pooling
several demonstrations with alignment, a robust mean, rejection of a disagreeing
demonstration and a stored spread is ``rt.gesture.pooling`` (the default).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from rt.errors import InputError
from rt.gesture.demo_io import Demonstration
from rt.jit import kernel
from rt.metrics import r2_score
from rt.metrics import rmse as rmse_fn

# Same order as firmware_bridge.registers.DOF_NAMES (the Inspire RH56 register order).
DOF_NAMES = ("pinky", "ring", "middle", "index", "thumb_bend", "thumb_rotation")
N_DOF = 6
DEGREE = 4


# --------------------------------------------------------------------------- kernel


@kernel
def eval_poly6_into(coeffs: np.ndarray, d_min: float, d_max: float, d: float, out: np.ndarray) -> None:
    """out[j] = sum_k coeffs[j, k] * clamp(d)^k (Horner); allocates nothing."""
    x = d
    if x < d_min:
        x = d_min
    elif x > d_max:
        x = d_max
    for j in range(coeffs.shape[0]):
        acc = coeffs[j, coeffs.shape[1] - 1]
        for k in range(coeffs.shape[1] - 2, -1, -1):
            acc = acc * x + coeffs[j, k]
        out[j] = acc


def eval_poly6_reference(coeffs: np.ndarray, d_min: float, d_max: float, d: float) -> np.ndarray:
    """Plain numpy reference of :func:`eval_poly6_into`."""
    x = float(np.clip(d, d_min, d_max))
    return np.array([np.polynomial.polynomial.polyval(x, coeffs[j]) for j in range(coeffs.shape[0])])


# --------------------------------------------------------------------------- function


class GestureFunction:
    """F(D): six 4th-order polynomials of the distance D (m) giving alpha (rad).

    ``coeffs[j, k]`` is the coefficient of D**k for DOF j (ascending powers, D in
    metres, result in radians). Outside [d_min, d_max] D is clamped to the range.
    """

    def __init__(self, coeffs: np.ndarray | Sequence[Sequence[float]], d_min: float, d_max: float) -> None:
        c = np.ascontiguousarray(np.asarray(coeffs, dtype=np.float64))
        if c.shape != (N_DOF, DEGREE + 1):
            raise ValueError(f"coeffs must have shape (6, 5), got {c.shape}")
        if not np.all(np.isfinite(c)):
            raise ValueError("coeffs must be finite")
        if not (np.isfinite(d_min) and np.isfinite(d_max) and 0.0 <= d_min < d_max):
            raise ValueError(f"need 0 <= d_min < d_max, got d_min={d_min}, d_max={d_max}")
        self.coeffs = c
        self.d_min = float(d_min)
        self.d_max = float(d_max)

    def evaluate(self, d: float) -> np.ndarray:
        """alpha (rad) [6] at distance d (m), d clamped to [d_min, d_max]."""
        out = np.empty(N_DOF, dtype=np.float64)
        eval_poly6_into(self.coeffs, self.d_min, self.d_max, float(d), out)
        return out

    def evaluate_into(self, d: float, out: np.ndarray) -> np.ndarray:
        """Write alpha (rad) at distance d into ``out`` (float64 [6]); allocates nothing."""
        eval_poly6_into(self.coeffs, self.d_min, self.d_max, d, out)
        return out

    def evaluate_many(self, d: np.ndarray) -> np.ndarray:
        """alpha (rad) [N, 6] for distances d [N] (vectorised, clamped)."""
        x = np.clip(np.atleast_1d(np.asarray(d, dtype=np.float64)), self.d_min, self.d_max)
        return np.polynomial.polynomial.polyval(x, self.coeffs.T).T

    def doc(self, d: float | np.ndarray) -> float | np.ndarray:
        """Degree of completion (eq. 16, fraction) with D_start = d_max and D_end = d_min."""
        return degree_of_completion(d, self.d_max, self.d_min)

    def __repr__(self) -> str:
        return f"GestureFunction(d_min={self.d_min:.4f}, d_max={self.d_max:.4f})"


def degree_of_completion(d: float | np.ndarray, d_start: float, d_end: float) -> float | np.ndarray:
    """DoC = (D_start - D) / (D_start - D_end) (paper eq. 16) as a fraction (x100 = %)."""
    if d_start == d_end:
        raise ValueError("degree_of_completion: D_start equals D_end")
    if np.ndim(d):
        return (d_start - np.asarray(d, dtype=np.float64)) / (d_start - d_end)
    return (d_start - float(d)) / (d_start - d_end)


# --------------------------------------------------------------------------- demonstrations


def distance_series(wrist: np.ndarray, obj: np.ndarray) -> np.ndarray:
    """D_k = |P_wrist,k - P_obj,k| (paper eq. 2), metres."""
    return np.linalg.norm(np.asarray(wrist, dtype=np.float64) - np.asarray(obj, dtype=np.float64), axis=1)


def mirror_demonstration(demo: Demonstration) -> Demonstration:
    """Mirror a demonstration to the other hand (left-hand demo -> right-hand entry).

    Positions (wrist, object, reference cloud) are reflected through the camera's
    y-z plane (x -> -x), so the motion becomes the one the other hand would make; D
    is unchanged by a reflection. The angles alpha are anatomical (finger flexion
    against the own palm plane, thumb bend and rotation about the own thumb axis),
    so the mirrored hand makes the same alpha: alpha is copied unchanged. The
    object's size is unchanged.
    """
    flip = np.array([-1.0, 1.0, 1.0])
    return replace(
        demo,
        hand="left" if demo.hand == "right" else "right",
        wrist=demo.wrist * flip,
        obj=demo.obj * flip,
        cloud_m=None if demo.cloud_m is None else demo.cloud_m * flip,
        extra={**demo.extra, "mirrored_from": demo.hand},
    )


@dataclass(frozen=True)
class SggmRules:
    """Segment detection and outlier rejection parameters (see module docstring)."""

    smooth_s: float = 0.1
    speed_window_s: float = 0.25
    v_on_m_s: float = 0.08
    v_off_m_s: float = 0.02
    still_s: float = 0.15
    hold_tolerance: float = 0.15  # fraction of (D_start - D_min)
    hampel_half_window: int = 3
    hampel_sigmas: float = 3.0
    hampel_floor_d_m: float = 0.01
    hampel_floor_deg: float = 3.0
    residual_sigmas: float = 3.5
    residual_floor_deg: float = 1.0
    refit_iterations: int = 3
    min_frames: int = 10


DEFAULT_RULES = SggmRules()


@dataclass
class Segment:
    """The grasping segment of one demonstration and its outlier masks."""

    start: int  # first frame index (inclusive)
    end: int  # last frame index (inclusive)
    d_start: float  # smoothed D at the start (m)
    d_end: float  # smoothed D at the hold (m)
    d: np.ndarray  # raw D over the segment [n]
    alpha: np.ndarray  # raw alpha over the segment [n, 6] (rad)
    keep_frame: np.ndarray  # bool [n]: D not an outlier
    keep_dof: np.ndarray  # bool [n, 6]: frame kept for DOF j (includes keep_frame)

    @property
    def duration_frames(self) -> int:
        return self.end - self.start + 1


@dataclass
class SggmFit:
    """Result of fitting one or more demonstrations."""

    function: GestureFunction
    segments: list[Segment]
    d_start: float
    d_end: float
    inliers: list[np.ndarray] = field(default_factory=list)  # per demo, bool [n, 6] after refits
    r2_per_dof: np.ndarray | None = None  # fit quality on the inliers
    rmse_per_dof_rad: np.ndarray | None = None


def _smooth(x: np.ndarray, t: np.ndarray, smooth_s: float) -> np.ndarray:
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    win = max(1, int(round(smooth_s / dt)))
    from scipy.ndimage import median_filter, uniform_filter1d  # noqa: PLC0415 - only when fitting

    y = median_filter(x, size=min(5, x.size), mode="nearest")
    return uniform_filter1d(y, size=win, mode="nearest")


def _approach_speed(ds: np.ndarray, t: np.ndarray, window_s: float) -> np.ndarray:
    """-dD/dt by a Savitzky-Golay derivative (quadratic, ``window_s`` wide)."""
    dt = float(np.median(np.diff(t)))
    win = max(5, int(round(window_s / dt)) | 1)
    if win > ds.size:
        return -np.gradient(ds, t)
    from scipy.signal import savgol_filter  # scipy.signal costs ~1.5 s to import: only when fitting

    return -savgol_filter(ds, win, 2, deriv=1, delta=dt, mode="interp")


def find_segment(demo: Demonstration, rules: SggmRules = DEFAULT_RULES) -> tuple[int, int, np.ndarray]:
    """(start, end, smoothed D) of the grasping segment; InputError when there is no approach."""
    t = demo.t
    d = distance_series(demo.wrist, demo.obj)
    ds = _smooth(d, t, rules.smooth_s)
    v = _approach_speed(ds, t, rules.speed_window_s)
    moving = np.flatnonzero(v > rules.v_on_m_s)
    src = demo.source or "demonstration"
    if moving.size == 0:
        raise InputError(
            f"{src}: no approach motion found (hand-object distance never shrinks faster than "
            f"{rules.v_on_m_s} m/s; peak {max(float(v.max()), 0.0):.3f} m/s)"
        )
    i_on = int(moving[0])
    still_before = np.flatnonzero(v[: i_on + 1] < rules.v_off_m_s)
    start = int(still_before[-1]) if still_before.size else 0
    d_closest = float(ds[start:].min())
    tol = rules.hold_tolerance * max(float(ds[start]) - d_closest, 1e-9)
    end = len(t) - 1
    i_peak = i_on + int(np.argmax(v[i_on:]))
    for k in range(i_peak + 1, len(t)):
        if v[k] >= rules.v_off_m_s or ds[k] - d_closest > tol:
            continue
        window = (t >= t[k]) & (t <= t[k] + rules.still_s)
        if float(np.mean(np.abs(v[window]))) < rules.v_off_m_s:
            end = k
            break
    if end - start + 1 < rules.min_frames:
        raise InputError(f"{src}: grasping segment has only {end - start + 1} frames (need {rules.min_frames})")
    if ds[start] - ds[end] <= 0.0:
        raise InputError(f"{src}: the hand does not approach the object in the grasping segment")
    return start, end, ds


def hampel_mask(x: np.ndarray, half_window: int, n_sigmas: float, floor: float) -> np.ndarray:
    """True where x is NOT an outlier by a detrended Hampel rule.

    In each window of 2 x half_window + 1 samples a robust straight line (Siegel's
    repeated-median slope over the sample index) is removed first, so a fast but smooth change (a closing
    finger, an approaching wrist) is not mistaken for spread; a sample is an outlier
    when its residual exceeds max(n_sigmas x 1.4826 x MAD(window residuals), floor).
    """
    x = np.asarray(x, dtype=np.float64)
    k = int(half_window)
    if x.size < 2 * k + 1 or k < 1:
        return np.ones(x.shape, dtype=bool)
    win = sliding_window_view(x, 2 * k + 1)  # windows near the ends are shifted inwards
    n = x.size
    w_of = np.clip(np.arange(n) - k, 0, n - 2 * k - 1)
    pos = np.arange(n) - w_of
    u = np.arange(-k, k + 1, dtype=np.float64)
    du = u[None, :] - u[:, None]
    np.fill_diagonal(du, np.nan)
    pair = (win[:, None, :] - win[:, :, None]) / du  # [n, i, j] slope of the pair (i, j)
    slope = np.median(np.nanmedian(pair, axis=2), axis=1)  # Siegel's repeated median
    resid = win - slope[:, None] * u
    med = np.median(resid, axis=1)
    mad = np.median(np.abs(resid - med[:, None]), axis=1)
    thresh = np.maximum(n_sigmas * 1.4826 * mad, floor)
    return np.abs(resid[w_of, pos] - med[w_of]) <= thresh[w_of]


def check_finite(demo: Demonstration) -> None:
    """InputError naming the demonstration, frame and field of the first non-finite value."""
    for name, arr in (("t", demo.t[:, None]), ("wrist", demo.wrist), ("object", demo.obj), ("alpha", demo.alpha_rad)):
        bad = ~np.isfinite(arr)
        if bad.any():
            k, col = (int(v) for v in np.argwhere(bad)[0])
            what = f"alpha '{DOF_NAMES[col]}'" if name == "alpha" else f"'{name}'"
            raise InputError(f"{demo.source or 'demonstration'}: frame {k}: field {what} is not finite")


def segment_demonstration(demo: Demonstration, rules: SggmRules = DEFAULT_RULES) -> Segment:
    """Grasping segment + Hampel outlier masks of one demonstration."""
    check_finite(demo)
    start, end, ds = find_segment(demo, rules)
    sl = slice(start, end + 1)
    d = distance_series(demo.wrist[sl], demo.obj[sl])
    alpha = demo.alpha_rad[sl]
    keep_frame = hampel_mask(d, rules.hampel_half_window, rules.hampel_sigmas, rules.hampel_floor_d_m)
    keep_dof = np.empty(alpha.shape, dtype=bool)
    floor = np.radians(rules.hampel_floor_deg)
    for j in range(N_DOF):
        keep_dof[:, j] = keep_frame & hampel_mask(alpha[:, j], rules.hampel_half_window, rules.hampel_sigmas, floor)
    return Segment(start, end, float(ds[start]), float(ds[end]), d, alpha, keep_frame, keep_dof)


def _polyfit(d: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Least-squares 4th-order polynomial, ascending coefficients in raw D (metres)."""
    poly = np.polynomial.Polynomial.fit(d, y, DEGREE)
    c = poly.convert().coef
    out = np.zeros(DEGREE + 1)
    out[: c.size] = c
    return out


def fit_demonstrations(
    demos: Sequence[Demonstration], rules: SggmRules = DEFAULT_RULES, target_hand: str = "right"
) -> SggmFit:
    """Pool the grasping segments of ``demos`` (same object) and fit F(D) per DOF.

    Demonstrations of the other hand than ``target_hand`` are mirrored first.
    """
    if not demos:
        raise InputError("fit_demonstrations: no demonstrations given")
    demos = [d if d.hand == target_hand else mirror_demonstration(d) for d in demos]
    segments = [segment_demonstration(d, rules) for d in demos]
    d_all = np.concatenate([s.d for s in segments])
    a_all = np.concatenate([s.alpha for s in segments])
    keep = np.concatenate([s.keep_dof for s in segments])
    coeffs = np.zeros((N_DOF, DEGREE + 1))
    floor = np.radians(rules.residual_floor_deg)
    src = ", ".join(d.source or "demonstration" for d in demos)
    keep_frame = np.concatenate([s.keep_frame for s in segments])
    for j in range(N_DOF):
        mask = keep[:, j].copy()
        # never let the outlier rules leave a DOF without data: fall back to the frames
        # whose D is no outlier, then to every segment frame
        if int(mask.sum()) < rules.min_frames:
            mask = keep_frame.copy() if int(keep_frame.sum()) >= rules.min_frames else np.ones_like(mask)
        base = mask.copy()
        if np.ptp(d_all[mask]) <= 0.0:
            raise InputError(f"{src}: DOF '{DOF_NAMES[j]}': the distance D does not vary over the segment")
        for _ in range(rules.refit_iterations + 1):
            c = _polyfit(d_all[mask], a_all[mask, j])
            resid = a_all[:, j] - np.polynomial.polynomial.polyval(d_all, c)
            sigma = 1.4826 * float(np.median(np.abs(resid[mask] - np.median(resid[mask]))))
            new_mask = base & (np.abs(resid) <= max(rules.residual_sigmas * sigma, floor))
            if np.array_equal(new_mask, mask):
                break
            # a refit that would leave fewer than min_frames (demonstrations that disagree)
            # or a degenerate D range keeps the previous inlier set
            if int(new_mask.sum()) < rules.min_frames or np.ptp(d_all[new_mask]) <= 0.0:
                break
            mask = new_mask
        coeffs[j] = c
        keep[:, j] = mask
    used = keep.any(axis=1)
    d_min, d_max = float(d_all[used].min()), float(d_all[used].max())
    func = GestureFunction(coeffs, d_min, d_max)
    pred = func.evaluate_many(d_all)
    r2 = np.empty(N_DOF)
    rmse = np.empty(N_DOF)
    for j in range(N_DOF):
        m = keep[:, j]
        r2[j] = r2_score(a_all[m, j], pred[m, j])
        rmse[j] = rmse_fn(a_all[m, j], pred[m, j])
    inliers: list[np.ndarray] = []
    offset = 0
    for s in segments:
        n = s.d.size
        inliers.append(keep[offset : offset + n].copy())
        offset += n
    return SggmFit(
        function=func,
        segments=segments,
        d_start=float(np.mean([s.d_start for s in segments])),
        d_end=float(np.mean([s.d_end for s in segments])),
        inliers=inliers,
        r2_per_dof=r2,
        rmse_per_dof_rad=rmse,
    )


def fit_demonstration(demo: Demonstration, rules: SggmRules = DEFAULT_RULES, target_hand: str = "right") -> GestureFunction:
    """F(D) of one demonstration (see :func:`fit_demonstrations`)."""
    return fit_demonstrations([demo], rules, target_hand).function
