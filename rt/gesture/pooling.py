"""Gesture entries pooled from several demonstrations (the default of ``library build``).

The paper fits F(D) to one demonstration (``rt.gesture.sggm``, ``--method paper``).
Repeated demonstrations ("takes") of the same object tell more: how the approach
phases line up, what the typical closure is, how far a new take strays from it, and
which take disagrees with the rest. Rules (documented in docs/gesture-library.md):

1. **Take curve.** Each take's grasping segment and Hampel masks come from
   ``rt.gesture.sggm`` (the same segment rule as the paper's fit). Each angle is
   fitted by least squares with a 4th-order polynomial of the take's *phase*
   coordinate: ``align="doc"`` (default) DoC_k = (D_start,k - D)/(D_start,k - D_end,k)
   (eq. 16 with the take's own smoothed start and hold distances), sampled on 41
   points 0..1; ``align="distance"`` the raw D (no alignment) on a 1 cm grid
   0..1.5 m. Outside its observed range a take's curve holds its end value (the hand
   is at rest before the reach and closed at the hold). A DOF with fewer than
   ``min_frames`` Hampel inliers uses the frames whose D is no outlier, then every
   segment frame: no take is lost to the outlier rules.
2. **Rejection of a take that disagrees.** With n >= 3 usable takes, take k's
   disagreement r_k is the RMS over the grid and the DOFs of its curve minus the
   mean of the other takes' curves; it is rejected when r_k > ``reject_factor`` x
   the median r of the other takes. At most floor((n - 1) / 2) takes (the worst)
   are rejected, so a majority always remains. Takes that cannot be segmented (no
   approach, too few frames, non-finite values) are rejected with their reason; the
   build fails only when no take is usable.
3. **Mean.** M = the mean of the kept curves (each take weighs the same, whatever
   its frame count).
4. **Prior (partial pooling, empirical Bayes).** When the build holds at least
   ``prior_min_groups`` other entries, M is shrunk toward their population curve P:
   M <- P + n / (n + k) (M - P) with k = rho x kappa pseudo-takes, kappa linear in DoC
   from ``prior_k_start`` (DoC 0) to ``prior_k_hold`` (DoC 1) and rho =
   ``Population.noise_ratio()`` = sigma^2 / tau^2, the other entries' between-take
   variance over their between-entry variance: takes that repeat each other closely
   (rho -> 0) are trusted, takes that scatter as much as objects differ are pooled.
   Without an estimate of rho (no other entry with two takes) there is no prior. P is a weighted mean of the other entries' mean curves
   M_g, weights exp(-r_g^2 / (2 h^2)) with r_g the RMS over grid and DOFs of M_g - M
   and h = ``prior_bandwidth_deg`` (the entries that close like this one count most;
   None: all equally). With few takes an object's mean is mostly noise of the takes;
   objects grasped alike are the better guess for the part the takes cannot pin
   down. k = 0 switches it off.
5. **F.** M is mapped back to D (doc: D = D_start - DoC (D_start - D_end), with the
   kept takes' mean D_start and D_end) and fitted by least squares with a 4th-order
   polynomial of D over [D_end, D_start] (distance: over the takes' D range): an
   ordinary ``GestureFunction``, so the runtime's evaluation is unchanged.
6. **Spread.** Per DOF and grid point the between-take variance s^2 of the kept
   curves (ddof 1), combined with the population's pooled between-take variance
   (``spread_prior_dof`` pseudo degrees of freedom) when there is a population (so a
   one-take entry gets the population's spread), plus the takes' mean residual
   variance around their own curves w^2: sd = sqrt(s^2 (1 + 1/n) + w^2), the
   expected RMS deviation of a *new* take from F. Stored at ``spread_points`` D
   values (``GestureSpread``); none when one take and no population.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from rt.errors import InputError
from rt.gesture.demo_io import Demonstration
from rt.gesture.sggm import (
    DEFAULT_RULES,
    DEGREE,
    N_DOF,
    GestureFunction,
    Segment,
    SggmRules,
    mirror_demonstration,
    segment_demonstration,
)
from rt.metrics import r2_score
from rt.metrics import rmse as rmse_fn

ALIGNS = ("doc", "distance")
MAX_NOISE_RATIO = 4.0


@dataclass(frozen=True)
class PoolRules:
    """Parameters of the pooled fit (module docstring). Defaults chosen by leave-objects-out CV
    on grab_dev (tools/bench_gesture.py --cv)."""

    align: str = "doc"
    reject_factor: float | None = 2.0
    prior_k_start: float = 2.0
    prior_k_hold: float = 1.0
    prior_bandwidth_deg: float | None = 10.0
    prior_min_groups: int = 3
    spread_prior_dof: float = 1.0
    doc_points: int = 41
    distance_step_m: float = 0.01
    distance_max_m: float = 1.5
    spread_points: int = 11

    def __post_init__(self) -> None:
        if self.align not in ALIGNS:
            raise ValueError(f"align must be one of {ALIGNS}, got {self.align!r}")
        if self.reject_factor is not None and self.reject_factor <= 1.0:
            raise ValueError(f"reject_factor must be > 1 (or None), got {self.reject_factor}")
        if self.prior_k_start < 0 or self.prior_k_hold < 0:
            raise ValueError("prior_k_start and prior_k_hold must be >= 0")
        if self.prior_bandwidth_deg is not None and not self.prior_bandwidth_deg > 0:
            raise ValueError(f"prior_bandwidth_deg must be > 0 (or None), got {self.prior_bandwidth_deg}")

    def grid(self) -> np.ndarray:
        """The alignment grid: DoC 0..1, or D (m) 0..distance_max_m."""
        if self.align == "doc":
            return np.linspace(0.0, 1.0, self.doc_points)
        n = int(round(self.distance_max_m / self.distance_step_m)) + 1
        return np.linspace(0.0, self.distance_max_m, n)


DEFAULT_POOL = PoolRules()


@dataclass
class Take:
    """One demonstration prepared for pooling (or the reason it cannot be used)."""

    demo: Demonstration  # mirrored to the target hand
    segment: Segment | None = None
    curve: np.ndarray | None = None  # [G, 6] rad on PoolRules.grid()
    resid_var: np.ndarray | None = None  # [6] rad^2, around the take's own curve
    inliers: np.ndarray | None = None  # [n, 6] frames used for each DOF's curve
    error: str | None = None

    @property
    def usable(self) -> bool:
        return self.curve is not None

    @property
    def name(self) -> str:
        return self.demo.source or "demonstration"


def _coordinate(seg: Segment, d: np.ndarray, align: str) -> np.ndarray:
    if align == "doc":
        return (seg.d_start - d) / (seg.d_start - seg.d_end)
    return d


def prepare_take(
    demo: Demonstration, rules: SggmRules = DEFAULT_RULES, pool: PoolRules = DEFAULT_POOL, target_hand: str = "right"
) -> Take:
    """Segment a demonstration and fit its phase curve; a failure is kept as ``Take.error``."""
    if demo.hand != target_hand:
        demo = mirror_demonstration(demo)
    try:
        seg = segment_demonstration(demo, rules)
    except InputError as exc:
        return Take(demo, error=str(exc))
    x = _coordinate(seg, seg.d, pool.align)
    if not np.ptp(x) > 0.0:
        return Take(demo, seg, error=f"{demo.source or 'demonstration'}: the distance D does not vary over the segment")
    grid = pool.grid()
    curve = np.empty((grid.size, N_DOF))
    resid = np.empty(N_DOF)
    used = np.empty(seg.keep_dof.shape, dtype=bool)
    for j in range(N_DOF):
        m = seg.keep_dof[:, j]
        if int(m.sum()) < rules.min_frames:
            m = seg.keep_frame if int(seg.keep_frame.sum()) >= rules.min_frames else np.ones_like(m)
        if not np.ptp(x[m]) > 0.0:
            m = np.ones_like(m)
        used[:, j] = m
        poly = np.polynomial.Polynomial.fit(x[m], seg.alpha[m, j], DEGREE)
        curve[:, j] = poly(np.clip(grid, x[m].min(), x[m].max()))
        resid[j] = float(np.mean((seg.alpha[m, j] - poly(x[m])) ** 2))
    return Take(demo, seg, curve, resid, used)


def prepare_takes(
    demos: Sequence[Demonstration], rules: SggmRules = DEFAULT_RULES, pool: PoolRules = DEFAULT_POOL,
    target_hand: str = "right",
) -> list[Take]:
    return [prepare_take(d, rules, pool, target_hand) for d in demos]


@dataclass
class Population:
    """The other entries of a build: their mean curves and pooled between-take variance."""

    group_means: np.ndarray  # [groups, G, 6] rad, each entry's mean take curve
    between_var: np.ndarray | None  # [G, 6] rad^2, pooled over groups with >= 2 takes
    between_dof: int
    names: list[str] = field(default_factory=list)  # class of each group
    sizes: list[int] = field(default_factory=list)  # usable takes of each group

    def noise_ratio(self) -> float | None:
        """sigma^2 / tau^2 (rule 4): the pooled between-take variance over the between-entry
        variance of the entries' true means (variance of the group means less sigma^2 x
        mean(1/n)), each averaged over grid and DOFs; clipped to [0, MAX_NOISE_RATIO].
        None when it cannot be estimated (no entry with 2 takes, or fewer than 2 entries)."""
        if self.between_var is None or self.groups < 2:
            return None
        sig2 = float(self.between_var.mean())
        inv_n = float(np.mean([1.0 / n for n in self.sizes])) if self.sizes else 1.0
        tau2 = float(self.group_means.var(axis=0, ddof=1).mean()) - sig2 * inv_n
        if tau2 <= 0.0:
            return MAX_NOISE_RATIO
        return min(sig2 / tau2, MAX_NOISE_RATIO)

    @property
    def groups(self) -> int:
        return int(self.group_means.shape[0])

    @property
    def mean(self) -> np.ndarray:
        """[G, 6] the plain mean over the groups."""
        return self.group_means.mean(axis=0)

    def weights(self, like: np.ndarray, bandwidth_deg: float | None) -> np.ndarray:
        """Weight of each group for an entry whose mean curve is ``like`` [G, 6] (rule 4), sum 1."""
        if bandwidth_deg is None:
            return np.full(self.groups, 1.0 / self.groups)
        r2 = np.mean((self.group_means - like[None]) ** 2, axis=(1, 2))
        w = np.exp(-(r2 - r2.min()) / (2.0 * np.radians(bandwidth_deg) ** 2))  # nearest weighs 1: no underflow
        return w / w.sum()


def population(groups: Sequence[Sequence[Take]]) -> Population | None:
    """Population of the usable takes of ``groups`` (None when no group has a usable take)."""
    means = []
    names = []
    sizes: list[int] = []
    ss = None
    dof = 0
    for g in groups:
        curves = [t.curve for t in g if t.curve is not None]
        if not curves:
            continue
        c = np.stack(curves)
        m = c.mean(axis=0)
        means.append(m)
        names.append(g[0].demo.class_name)
        sizes.append(len(curves))
        if len(curves) >= 2:
            s = np.sum((c - m) ** 2, axis=0)
            ss = s if ss is None else ss + s
            dof += len(curves) - 1
    if not means:
        return None
    return Population(np.stack(means), None if ss is None else ss / dof, dof, names, sizes)


@dataclass
class PooledFit:
    """Result of :func:`pool_takes`."""

    function: GestureFunction
    d_start: float
    d_end: float
    used: list[Take]
    rejected: list[tuple[Take, str]]
    spread_d_m: np.ndarray | None  # [S]
    spread_sd_rad: np.ndarray | None  # [S, 6]
    spread_source: str | None
    prior: dict[str, float] | None
    r2_per_dof: np.ndarray
    rmse_per_dof_rad: np.ndarray
    frames: int
    frames_rejected: int
    disagreement_rad: list[float] = field(default_factory=list)  # r_k of the usable takes (n >= 3)


def _reject(curves: np.ndarray, factor: float | None) -> tuple[np.ndarray, list[float]]:
    """Mask of the kept takes (rule 2) and each take's disagreement r_k (rad)."""
    n = curves.shape[0]
    keep = np.ones(n, dtype=bool)
    if n < 3:
        return keep, []
    total = curves.sum(axis=0)
    r = np.array([np.sqrt(np.mean((curves[k] - (total - curves[k]) / (n - 1)) ** 2)) for k in range(n)])
    if factor is None:
        return keep, [float(v) for v in r]
    ratio = np.array([r[k] / max(float(np.median(np.delete(r, k))), 1e-12) for k in range(n)])
    for k in np.argsort(-ratio)[: (n - 1) // 2]:
        if ratio[k] > factor:
            keep[k] = False
    return keep, [float(v) for v in r]


def pool_takes(takes: Sequence[Take], pool: PoolRules = DEFAULT_POOL, prior: Population | None = None) -> PooledFit:
    """One entry's F(D) and spread from the takes of one object (module docstring, rules 2-6)."""
    if not takes:
        raise InputError("pool_takes: no demonstrations given")
    usable = [t for t in takes if t.usable]
    rejected: list[tuple[Take, str]] = [(t, t.error or "unusable") for t in takes if not t.usable]
    if not usable:
        if len(takes) == 1:
            raise InputError(str(takes[0].error))
        reasons = "; ".join(str(t.error) for t in takes)
        raise InputError(f"none of the {len(takes)} demonstrations of this object is usable: {reasons}")
    curves = np.stack([t.curve for t in usable])  # type: ignore[misc]
    keep, disagreement = _reject(curves, pool.reject_factor)
    for t, k, r in zip(usable, keep, disagreement or [None] * len(usable), strict=True):
        if not k:
            rejected.append((t, f"disagrees with the other demonstrations (RMS {np.degrees(r):.1f} deg from their mean)"))
    used = [t for t, k in zip(usable, keep, strict=True) if k]
    c = curves[keep]
    n = c.shape[0]
    mean = c.mean(axis=0)
    grid = pool.grid()
    segs = [t.segment for t in used]
    d_start = float(np.mean([s.d_start for s in segs]))  # type: ignore[union-attr]
    d_end = float(np.mean([s.d_end for s in segs]))  # type: ignore[union-attr]
    if pool.align == "doc":
        doc_grid = grid
        lo, hi = d_end, d_start
    else:
        lo = float(min(s.d.min() for s in segs))  # type: ignore[union-attr]
        hi = float(max(s.d.max() for s in segs))  # type: ignore[union-attr]
        doc_grid = np.clip((d_start - grid) / (d_start - d_end), 0.0, 1.0)
    prior_info = None
    target = mean
    have_pop = prior is not None and prior.groups >= pool.prior_min_groups
    ratio = prior.noise_ratio() if have_pop and prior is not None else None
    use_prior = ratio is not None and (pool.prior_k_start > 0 or pool.prior_k_hold > 0)
    if use_prior:
        assert prior is not None and ratio is not None
        k = ratio * (pool.prior_k_start + (pool.prior_k_hold - pool.prior_k_start) * doc_grid)
        w = (n / (n + k))[:, None]
        gw = prior.weights(mean, pool.prior_bandwidth_deg)
        pm = np.tensordot(gw, prior.group_means, axes=1)
        target = pm + w * (mean - pm)
        top = np.argsort(-gw)[:3]
        prior_info = {"groups": prior.groups, "noise_ratio": round(ratio, 4),
                      "weight_start": round(float(n / (n + ratio * pool.prior_k_start)), 4),
                      "weight_hold": round(float(n / (n + ratio * pool.prior_k_hold)), 4),
                      "bandwidth_deg": pool.prior_bandwidth_deg,
                      "nearest": [[prior.names[i] if i < len(prior.names) else "", round(float(gw[i]), 4)] for i in top]}
    # rule 5: F as a polynomial of D
    if pool.align == "doc":
        d_fit = d_start - grid * (d_start - d_end)
        y_fit = target
    else:
        d_fit = np.linspace(lo, hi, pool.doc_points)
        y_fit = np.column_stack([np.interp(d_fit, grid, target[:, j]) for j in range(N_DOF)])
    coeffs = np.zeros((N_DOF, DEGREE + 1))
    for j in range(N_DOF):
        cj = np.polynomial.Polynomial.fit(d_fit, y_fit[:, j], DEGREE).convert().coef
        coeffs[j, : cj.size] = cj
    func = GestureFunction(coeffs, lo, hi)
    # rule 6: spread
    between = None
    source = None
    if n >= 2:
        between = np.sum((c - mean) ** 2, axis=0) / (n - 1)
        source = "takes"
    if have_pop and prior is not None and prior.between_var is not None and pool.spread_prior_dof > 0:
        dof = n - 1
        s = between if between is not None else 0.0
        between = (dof * s + pool.spread_prior_dof * prior.between_var) / (dof + pool.spread_prior_dof)
        source = "takes+population" if n >= 2 else "population"
    spread_d = spread_sd = None
    if between is not None:
        within = np.mean([t.resid_var for t in used], axis=0)
        sd = np.sqrt(between * (1.0 + 1.0 / n) + within[None, :])
        spread_d = np.linspace(lo, hi, pool.spread_points)
        x = (d_start - spread_d) / (d_start - d_end) if pool.align == "doc" else spread_d
        spread_sd = np.column_stack([np.interp(x, grid, sd[:, j]) for j in range(N_DOF)])
    # fit quality of F on the kept takes' frames
    d_all = np.concatenate([t.segment.d for t in used])  # type: ignore[union-attr]
    a_all = np.concatenate([t.segment.alpha for t in used])  # type: ignore[union-attr]
    m_all = np.concatenate([t.inliers for t in used])  # type: ignore[misc]
    pred = func.evaluate_many(d_all)
    r2 = np.array([r2_score(a_all[m_all[:, j], j], pred[m_all[:, j], j]) for j in range(N_DOF)])
    rm = np.array([rmse_fn(a_all[m_all[:, j], j], pred[m_all[:, j], j]) for j in range(N_DOF)])
    frames = int(m_all.any(axis=1).sum())
    return PooledFit(
        function=func, d_start=d_start, d_end=d_end, used=used, rejected=rejected,
        spread_d_m=spread_d, spread_sd_rad=spread_sd, spread_source=source, prior=prior_info,
        r2_per_dof=r2, rmse_per_dof_rad=rm, frames=frames, frames_rejected=int(d_all.size - frames),
        disagreement_rad=disagreement,
    )
