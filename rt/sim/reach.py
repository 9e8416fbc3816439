"""Human reach models of the user's (prosthetic) arm: "human" (from real reaches, the
default), "human-kinesis" (the earlier default: the same with kinesis' bow) and "minjerk"
(the straight minimum-jerk line with a symmetric bump).

"minjerk" (``ReachParams``): the wrist moves on a minimum-jerk path (Flash & Hogan
1985) from its rest pose on the table to a pre-grasp point on the right of the
intended object (right hand), with a curvature bump, then stops and holds there:

    s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5,          tau = (t - onset) / duration
    x(t)   = S + (P - S) s(tau) + B * 4 s (1 - s)

The bump term (B: a lateral offset plus a lift above the table) has zero velocity and
acceleration at both ends too, so the whole path keeps the minimum-jerk boundary
conditions (x' = x'' = 0 at start and end) and reaches P exactly. Per trial (seeded):
duration U(2.2, 3.0) s, onset delay,
start variation, lateral curvature and lift. The duration is that of a prosthesis
wearer's reach, slower than a healthy hand's: the paper's Table 1 gives 1.35-1.69 s for the
human hand and 2.52-3.68 s for the whole prosthetic grasp (reach plus closing).

"human" (``HumanReachParams``): the statistics of real reaches (``rt.sim.reach_stats``,
derived by ``tools/reach_stats.py`` from kinesis and GRAB; docs/sim.md lists them):

    v(tau) ~ tau^a (1 - tau)^b            (kinesis: a = 2, b = 7, peak speed early, long deceleration)
    x(t)   = S + (P - S) s + L_h (w1 (27/4) s (1 - s)^2 + w2 (27/4) s^2 (1 - s)) r + L h 4 s (1 - s) u

``s(tau)`` the normalised integral of the profile (a polynomial for integer a, b); ``r``
the horizontal unit vector to the hand's side (right of the start-to-stop chord for a
right hand), ``L_h`` the chord's horizontal length; ``(w1, w2)`` the lateral profile's
weights on an early shape (largest a third of the way) and a late one (two thirds), drawn
from their mean and covariance over GRAB's table-top approaches (``lateral = "grab"``, the
default: nearly straight, bow 0.01 +- 0.05 of the chord) or, for "human-kinesis"
(``lateral = "kinesis"``), ``w1`` from kinesis' bow over the horizontal chord and ``w2 = 0``
(0.18 +- 0.09: a reach that rises to eye height, whose horizontal chord is short; the
earlier default); ``u`` up, ``L`` the chord length and ``h`` the arc above the chord drawn
from GRAB (the hand comes down onto the object). Duration: kinesis' healthy reach duration (normal, clipped to the observed
range) times ``slowdown`` (a prosthesis wearer is slower; default 1.5, so the mean is
2.6 s, the middle of the "minjerk" range). Start: the rest point with kinesis' start
scatter. Stop: the pre-grasp point the caller gives (beside the object) with
``end_sigma_m`` scatter. The shape terms vanish at both ends and ds/dtau, d2s/dtau2 vanish
there (a, b >= 2), so velocity and acceleration are zero at both ends.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rt.sim import reach_stats

REACH_MODELS = ("human", "human-kinesis", "minjerk")
LATERAL_MODELS = ("grab", "kinesis")


def min_jerk(tau: float) -> tuple[float, float, float]:
    """(s, ds/dtau, d2s/dtau2) of the minimum-jerk profile, tau clipped to [0, 1]."""
    t = min(max(tau, 0.0), 1.0)
    s = t * t * t * (10.0 + t * (-15.0 + 6.0 * t))
    ds = 30.0 * t * t * (1.0 - t) ** 2
    dds = 60.0 * t * (1.0 - t) * (1.0 - 2.0 * t)
    return s, ds, dds


@dataclass(frozen=True)
class ReachParams:
    duration_range_s: tuple[float, float] = (2.2, 3.0)
    onset_range_s: tuple[float, float] = (0.4, 0.8)
    start_sigma_m: float = 0.01  # horizontal start variation (1 sigma)
    lateral_range_m: tuple[float, float] = (-0.03, 0.03)  # curvature (via-point offset)
    lift_range_m: tuple[float, float] = (0.02, 0.06)  # arc above the straight line
    end_sigma_m: float = 0.003  # where the user stops around the pre-grasp point


@dataclass(frozen=True)
class ReachPlan:
    start: np.ndarray  # world (m)
    target: np.ndarray  # pre-grasp wrist point, world (m)
    onset_s: float  # trial time the wrist starts to move
    duration_s: float
    bump: np.ndarray  # curvature vector B (m)

    @property
    def end_s(self) -> float:
        return self.onset_s + self.duration_s

    def tau(self, t: float) -> float:
        return (t - self.onset_s) / self.duration_s

    def position(self, t: float) -> np.ndarray:
        s, _, _ = min_jerk(self.tau(t))
        return self.start + (self.target - self.start) * s + self.bump * (4.0 * s * (1.0 - s))

    def velocity(self, t: float) -> np.ndarray:
        tau = self.tau(t)
        if tau <= 0.0 or tau >= 1.0:
            return np.zeros(3)
        s, ds, _ = min_jerk(tau)
        ds_dt = ds / self.duration_s
        return (self.target - self.start) * ds_dt + self.bump * (4.0 * (1.0 - 2.0 * s) * ds_dt)

    def acceleration(self, t: float) -> np.ndarray:
        tau = self.tau(t)
        if tau <= 0.0 or tau >= 1.0:
            return np.zeros(3)
        s, ds, dds = min_jerk(tau)
        T = self.duration_s
        sd, sdd = ds / T, dds / (T * T)
        return (self.target - self.start) * sdd + self.bump * (4.0 * ((1.0 - 2.0 * s) * sdd - 2.0 * sd * sd))

    def progress(self, t: float) -> float:
        """Path progress s in [0, 1] (0 before onset, 1 at and after the stop)."""
        return min_jerk(self.tau(t))[0]


def plan_reach(start_nominal: np.ndarray, target_nominal: np.ndarray, rng: np.random.Generator,
               params: ReachParams | HumanReachParams | None = None) -> ReachPlan | HumanReachPlan:
    """Draw one reach (start/target variation, speed, curvature) from ``rng``; the model
    follows the type of ``params`` (None = "minjerk" ``ReachParams()``)."""
    if isinstance(params, HumanReachParams):
        return plan_human_reach(start_nominal, target_nominal, rng, params)
    p = params or ReachParams()
    start = start_nominal + np.array([rng.normal(0, p.start_sigma_m), 0.0, rng.normal(0, p.start_sigma_m)])
    target = target_nominal + np.array(
        [rng.normal(0, p.end_sigma_m), rng.normal(0, p.end_sigma_m * 0.5), rng.normal(0, p.end_sigma_m)]
    )
    duration = float(rng.uniform(*p.duration_range_s))
    onset = float(rng.uniform(*p.onset_range_s))
    d = target - start
    horiz = np.array([d[0], 0.0, d[2]])
    horiz /= max(np.linalg.norm(horiz), 1e-9)
    lateral = np.array([horiz[2], 0.0, -horiz[0]])  # horizontal, perpendicular to the path
    bump = lateral * rng.uniform(*p.lateral_range_m) + np.array([0.0, -rng.uniform(*p.lift_range_m), 0.0])
    return ReachPlan(start=start, target=target, onset_s=onset, duration_s=duration, bump=bump)


def beta_profile(tau: float, a: int, b: int) -> tuple[float, float, float]:
    """(s, ds/dtau, d2s/dtau2) of the profile ds/dtau ~ tau^a (1 - tau)^b, normalised so
    that s(1) = 1 (integers a, b >= 1; tau clipped to [0, 1]). s is the regularised
    incomplete beta function I_tau(a + 1, b + 1), a polynomial for integer a, b."""
    t = min(max(tau, 0.0), 1.0)
    n = a + b + 1
    c = math.factorial(n) / (math.factorial(a) * math.factorial(b))
    s = 0.0
    for j in range(a + 1, n + 1):
        s += math.comb(n, j) * t**j * (1.0 - t) ** (n - j)
    ds = c * t**a * (1.0 - t) ** b
    dds = c * (a * t ** (a - 1) * (1.0 - t) ** b - b * t**a * (1.0 - t) ** (b - 1))
    return s, ds, dds


@dataclass(frozen=True)
class HumanReachParams:
    """The "human" model's parameters (defaults: ``rt.sim.reach_stats``, real data)."""

    duration_s: tuple[float, float] = reach_stats.KINESIS_DURATION_S  # healthy reach: mean, sd
    duration_range_s: tuple[float, float] = reach_stats.KINESIS_DURATION_RANGE_S  # clip (healthy)
    slowdown: float = 1.5  # a prosthesis wearer's reach takes this much longer
    onset_range_s: tuple[float, float] = (0.4, 0.8)
    profile_ab: tuple[int, int] = reach_stats.SPEED_PROFILE_AB
    start_sd_m: tuple[float, float] = reach_stats.KINESIS_START_SD_M  # lateral (x), depth (z)
    bow_frac: tuple[float, float] = reach_stats.KINESIS_BOW_FRAC  # mean, sd, toward the hand's side ("kinesis")
    lateral: str = "grab"  # lateral profile: "grab" (w1, w2) ~ N(lateral_w, lateral_cov); "kinesis" w1 ~ N(bow_frac), w2 = 0
    lateral_w: tuple[float, float] = reach_stats.GRAB_LATERAL_W  # mean (early, late), toward the hand's side
    lateral_cov: tuple[tuple[float, float], tuple[float, float]] = reach_stats.GRAB_LATERAL_COV
    lift_frac: tuple[float, float] = reach_stats.GRAB_LIFT_FRAC  # mean, sd, above the chord
    end_sigma_m: float = 0.003  # where the user stops around the pre-grasp point
    hand_side: str = "right"

    def __post_init__(self) -> None:
        a, b = self.profile_ab
        if int(a) != a or int(b) != b or a < 2 or b < 2:
            raise ValueError(f"profile_ab must be integers >= 2 (smooth start and stop), got {self.profile_ab}")
        if self.slowdown <= 0:
            raise ValueError(f"slowdown must be > 0, got {self.slowdown}")
        if self.hand_side not in ("right", "left"):
            raise ValueError(f"hand_side must be 'right' or 'left', got {self.hand_side!r}")
        if self.lateral not in LATERAL_MODELS:
            raise ValueError(f"lateral must be one of {', '.join(LATERAL_MODELS)}, got {self.lateral!r}")
        cov = np.asarray(self.lateral_cov, dtype=float)
        if cov.shape != (2, 2) or not np.allclose(cov, cov.T) or np.linalg.eigvalsh(cov).min() < 0:
            raise ValueError(f"lateral_cov must be a symmetric positive semi-definite 2x2, got {self.lateral_cov}")


@dataclass(frozen=True)
class HumanReachPlan:
    """One "human" reach; the same interface as ``ReachPlan``."""

    start: np.ndarray  # world (m)
    target: np.ndarray  # pre-grasp wrist point, world (m)
    onset_s: float
    duration_s: float
    bow: np.ndarray  # (27/4) s (1 - s)^2 term (m): the early lateral deviation
    lift: np.ndarray  # 4 s (1 - s) term (m): the arc above the chord
    profile_ab: tuple[int, int] = (2, 7)
    bow_late: np.ndarray = field(default_factory=lambda: np.zeros(3))  # (27/4) s^2 (1 - s) term (m)

    @property
    def end_s(self) -> float:
        return self.onset_s + self.duration_s

    def tau(self, t: float) -> float:
        return (t - self.onset_s) / self.duration_s

    def _shape(self, s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Path point, d/ds, d2/ds2 at progress s."""
        d = self.target - self.start
        bw, bw1, bw2 = 6.75 * s * (1.0 - s) ** 2, 6.75 * (1.0 - s) * (1.0 - 3.0 * s), 6.75 * (6.0 * s - 4.0)
        lf, lf1, lf2 = 4.0 * s * (1.0 - s), 4.0 * (1.0 - 2.0 * s), -8.0
        x, x1, x2 = (self.start + d * s + self.bow * bw + self.lift * lf, d + self.bow * bw1 + self.lift * lf1,
                     self.bow * bw2 + self.lift * lf2)
        if self.bow_late.any():
            x = x + self.bow_late * (6.75 * s * s * (1.0 - s))
            x1 = x1 + self.bow_late * (6.75 * s * (2.0 - 3.0 * s))
            x2 = x2 + self.bow_late * (6.75 * (2.0 - 6.0 * s))
        return x, x1, x2

    def position(self, t: float) -> np.ndarray:
        s, _, _ = beta_profile(self.tau(t), *self.profile_ab)
        return self._shape(s)[0]

    def velocity(self, t: float) -> np.ndarray:
        tau = self.tau(t)
        if tau <= 0.0 or tau >= 1.0:
            return np.zeros(3)
        s, ds, _ = beta_profile(tau, *self.profile_ab)
        return self._shape(s)[1] * (ds / self.duration_s)

    def acceleration(self, t: float) -> np.ndarray:
        tau = self.tau(t)
        if tau <= 0.0 or tau >= 1.0:
            return np.zeros(3)
        s, ds, dds = beta_profile(tau, *self.profile_ab)
        T = self.duration_s
        _, x1, x2 = self._shape(s)
        return x2 * (ds / T) ** 2 + x1 * (dds / (T * T))

    def progress(self, t: float) -> float:
        """Path progress s in [0, 1] (0 before onset, 1 at and after the stop)."""
        return beta_profile(self.tau(t), *self.profile_ab)[0]


def plan_human_reach(start_nominal: np.ndarray, target_nominal: np.ndarray, rng: np.random.Generator,
                     params: HumanReachParams | None = None) -> HumanReachPlan:
    """Draw one "human" reach from ``rng`` (see the module docstring)."""
    p = params or HumanReachParams()
    start = np.asarray(start_nominal, dtype=float) + np.array(
        [rng.normal(0.0, p.start_sd_m[0]), 0.0, rng.normal(0.0, p.start_sd_m[1])])
    target = np.asarray(target_nominal, dtype=float) + np.array(
        [rng.normal(0, p.end_sigma_m), rng.normal(0, p.end_sigma_m * 0.5), rng.normal(0, p.end_sigma_m)])
    healthy = float(np.clip(rng.normal(*p.duration_s), *p.duration_range_s))
    onset = float(rng.uniform(*p.onset_range_s))
    d = target - start
    horiz = np.array([d[0], 0.0, d[2]])
    l_h = max(float(np.linalg.norm(horiz)), 1e-9)
    a = horiz / l_h
    side = 1.0 if p.hand_side == "right" else -1.0
    right = side * np.array([a[2], 0.0, -a[0]])  # world y is down: right of the travel direction seen from above
    if p.lateral == "kinesis":
        w = np.array([float(rng.normal(*p.bow_frac)), 0.0])
    else:  # (w1, w2) ~ N(lateral_w, lateral_cov), from two standard normals
        u_, sv, _ = np.linalg.svd(np.asarray(p.lateral_cov, dtype=float))
        w = np.asarray(p.lateral_w, dtype=float) + (u_ * np.sqrt(sv)) @ rng.normal(0.0, 1.0, 2)
    lift = np.array([0.0, -1.0, 0.0]) * (float(np.linalg.norm(d)) * max(0.0, float(rng.normal(*p.lift_frac))))
    return HumanReachPlan(start=start, target=target, onset_s=onset, duration_s=healthy * p.slowdown,
                          bow=right * (l_h * float(w[0])), lift=lift, profile_ab=(int(p.profile_ab[0]), int(p.profile_ab[1])),
                          bow_late=right * (l_h * float(w[1])))


def reach_params(model: str, slowdown: float | None = None) -> ReachParams | HumanReachParams:
    """The parameters of reach model ``model`` ("human" | "human-kinesis" | "minjerk");
    ``slowdown`` for the two "human" ones."""
    if model in ("human", "human-kinesis"):
        kw = {} if slowdown is None else {"slowdown": float(slowdown)}
        return HumanReachParams(lateral="grab" if model == "human" else "kinesis", **kw)
    if model == "minjerk":
        return ReachParams()
    raise ValueError(f"unknown reach model {model!r} (known: {', '.join(REACH_MODELS)})")
