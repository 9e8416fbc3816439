"""Anticipation: closing the fingers ahead of the paper's strict sequence.

The paper's controller holds the semi-fist until the estimator commits, then drives F(D)
of the committed object. In clutter the commit comes late in the reach, and the fingers
spend the rest of it catching up with F(D) at the hand's speed (and, on a real RH56, its
~66 ms command-to-motion latency). Two levers, each selectable, both off reproduces the
paper:

- **pre-shaping** (``control.preshape``): before the commit, when the estimator names a
  leading object with confidence ``c`` (``IntentEstimate.confidence``: the reach-goal
  estimator's posterior; MTR-GIE has none and is never pre-shaped), the target moves from
  the semi-fist toward the expected gesture by ``w = clip((c - preshape_from) /
  (preshape_full - preshape_from), 0, 1)``: the posterior-weighted mean of every
  candidate's F(D) (``IntentEstimate.scores``; the leader's F alone without scores).
  While the estimator hesitates the fingers take what the candidates' gestures share; as
  the posterior settles, the leader's. The controller's rate limit smooths every change;
  at the commit the target is F(D) of the committed object, where a correct pre-shape is.
  Before the estimator names a leader at all (``control.preshape_prior`` > 0), and as the
  least weight afterwards, the target is blended by ``prior`` toward the mean F(D) of every
  object on the table, each at its own distance (a uniform posterior): with one object
  that is its own F(D) from the first frame, so the commit finds the hand on F instead of
  at the semi-fist, 20-25 deg past where the shipped gestures start.
- **lead** (``control.lead_s``): F is evaluated at the distance the wrist will have
  ``lead_s`` from now (D + dD/dt * lead_s, dD/dt from a least-squares line through the last
  ``LEAD_WINDOW_S`` of D), never below d_min: the fingers get there when the wrist does.
- **speed envelope** (``control.speed_envelope``, ``SpeedEnvelope``): each DOF is raised
  toward the earliest pose from which it can still follow F at its own speed
  (``control.dof_speed_deg_s``) the rest of the reach; the RH56's thumb bend (62 deg/s) is
  slower than F late in many reaches. Off by default (it did not pay in the SIL bench).

The handover at the commit (``control.handover``: a DOF already closed past F holds until
F reaches it) is in ``rt.control.grasp``. All off (``rt.config.PAPER_OVERRIDES``) is the
paper's controller.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

LEAD_WINDOW_S = 0.15  # D's slope from this much of its history
ENVELOPE_SAMPLES = 12  # distances between d_min and D at which the speed envelope looks ahead
HISTORY = 32  # samples kept (> 90 Hz x LEAD_WINDOW_S)


class Lead:
    """D's recent history and the distance ``lead_s`` ahead (no allocation per call)."""

    def __init__(self, lead_s: float) -> None:
        self.lead_s = float(lead_s)
        self._t = np.zeros(HISTORY)
        self._d = np.zeros(HISTORY)
        self._n = 0
        self._i = 0
        self.speed_m_s = 0.0  # the wrist's approach speed (-dD/dt) of the last ``ahead``; 0 = unknown

    def reset(self) -> None:
        self._n = 0
        self._i = 0
        self.speed_m_s = 0.0

    def ahead(self, t: float, d: float, d_min: float) -> float:
        """Record (t, d); return D ``lead_s`` ahead (d itself without lead or history)."""
        self._t[self._i] = t
        self._d[self._i] = d
        self._i = (self._i + 1) % HISTORY
        self._n = min(self._n + 1, HISTORY)
        self.speed_m_s = 0.0
        if self._n < 3:
            return d
        # least-squares slope over the samples within LEAD_WINDOW_S of t
        st = sd = stt = std = 0.0
        m = 0
        for k in range(self._n):
            tk = self._t[k]
            if t - tk <= LEAD_WINDOW_S:
                x = tk - t
                st += x
                sd += self._d[k]
                stt += x * x
                std += x * self._d[k]
                m += 1
        den = m * stt - st * st
        if m < 3 or den <= 1e-12:
            return d
        slope = (m * std - st * sd) / den
        if slope >= 0.0:  # moving away or still: no lead
            return d
        self.speed_m_s = -slope
        if self.lead_s <= 0.0:
            return d
        return max(d + slope * self.lead_s, d_min)


class SpeedEnvelope:
    """The earliest pose from which each DOF can still follow F the rest of the reach.

    A DOF closes at most at ``v_j`` (the hand's speed); where F_j rises faster than that
    along the approach (the RH56's thumb bend: ~62 deg/s against F's 80-120 deg/s late in
    a reach), following F(D) leaves the finger behind until the grasp ends. With the
    wrist approaching at ``s`` (m/s) and D' between d_min and D reached after (D - D') / s,
    the envelope is ``E_j(D) = max_{D'} F_j(D') - v_j (D - D') / s`` (closing sense): at
    least F_j(D), and more where F_j ahead cannot be caught up with. The command is
    ``F(D) + k (E(D) - F(D))`` (``control.speed_envelope`` = k; 0 = the paper's F(D)).
    No allocation per call."""

    def __init__(self, speed_rad_s: np.ndarray, close_sign: np.ndarray, k: float,
                 samples: int = ENVELOPE_SAMPLES) -> None:
        self.v = np.asarray(speed_rad_s, dtype=np.float64).reshape(6).copy()
        self.sign = np.asarray(close_sign, dtype=np.float64).reshape(6).copy()
        self.k = float(k)
        self.enabled = self.k > 0.0 and bool(np.any(self.v > 0.0))
        self._x = np.zeros((samples, 5))  # powers of the sample distances
        self._a = np.zeros((samples, 6))  # F at them
        self._lag = np.zeros(samples)  # (D - D') / s
        self._u = np.linspace(1.0, 0.0, samples)  # D' = d_min + u (D - d_min), u = 1 first

    def apply(self, f: Any, d: float, speed_m_s: float, out: np.ndarray) -> np.ndarray:
        """``out`` holds F(d) of the gesture ``f``; raise it toward the envelope in place."""
        if not self.enabled or not speed_m_s > 1e-3:
            return out
        lo = f.d_min
        dd = min(max(d, lo), f.d_max)
        if dd - lo <= 1e-6:
            return out
        x = self._x
        x[:, 0] = 1.0
        x[:, 1] = lo + self._u * (dd - lo)
        np.multiply(self._u, (dd - lo) / speed_m_s, out=self._lag)
        self._lag[:] = (dd - lo) / speed_m_s - self._lag  # time to reach each D'
        for p in range(2, 5):
            np.multiply(x[:, p - 1], x[:, 1], out=x[:, p])
        np.dot(x, f.coeffs.T, out=self._a)
        for j in range(6):
            if self.v[j] <= 0.0:
                continue
            sg = self.sign[j]
            best = sg * out[j]
            for i in range(1, self._a.shape[0]):
                e = sg * self._a[i, j] - self.v[j] * self._lag[i]
                if e > best:
                    best = e
            out[j] += self.k * (sg * best - out[j])
        return out


class Preshape:
    """The pre-commit target: the semi-fist blended toward the leading object's F(D)."""

    def __init__(self, library: Any, limits: Any, hand_side: str, enabled: bool, c_from: float, c_full: float,
                 lead_s: float, prior: float = 0.0, envelope: SpeedEnvelope | None = None) -> None:
        self.prior = float(prior)
        self.envelope = envelope
        self._speeds: dict[str, Lead] = {}  # per object id: D's history, for its approach speed
        self.library = library
        self.limits = limits
        self.hand_side = hand_side
        self.enabled = bool(enabled)
        self.c_from = float(c_from)
        self.c_full = max(float(c_full), self.c_from + 1e-6)
        self.lead = Lead(lead_s)
        self._functions: dict[str, Any] = {}  # per object id: the library's F (one lookup per trial)
        self._f = np.zeros(6)
        self._g = np.zeros(6)
        self.weight = 0.0
        self.leading: str | None = None

    def _prior(self, now: float, objects: dict[str, Any], wrist: np.ndarray, semi_fist: np.ndarray,
               out: np.ndarray) -> bool:
        """No leader yet: the semi-fist blended by ``prior`` toward the mean F(D) of every
        object on the table (each at its own distance)."""
        if self.prior <= 0.0 or not self._mean_f(now, ((o, 1.0) for o in objects.values()), wrist, None):
            return False
        return self._blend(semi_fist, self.prior, out)

    def _mean_f(self, now: float, weighted: Any, wrist: np.ndarray, lead_id: str | None) -> bool:
        """``self._f`` = the weighted mean of F(D) over (object or None, weight) pairs, the
        object ``lead_id`` taken ``lead`` ahead; False when no object has a positive weight."""
        self._f[:] = 0.0
        total = 0.0
        for cand, p in weighted:
            if cand is None or not p > 0.0:
                continue
            self._f_at(now, cand, wrist, self.lead if cand.id == lead_id else None, self._g)
            self._f += p * self._g
            total += float(p)
        if total <= 0.0:
            return False
        self._f /= total
        return True

    def _blend(self, semi_fist: np.ndarray, w: float, out: np.ndarray) -> bool:
        out[:] = semi_fist + w * (self._f - semi_fist)
        self.weight = w
        return True

    def reset(self) -> None:
        self.lead.reset()
        self.weight = 0.0
        self.leading = None
        self._functions.clear()
        self._speeds.clear()

    def _function(self, obj: Any) -> Any:
        """The entry the commit would take for this object (class and size, as ``_commit``)."""
        f = self._functions.get(obj.id)
        if f is None:
            size = None if obj.size is None else np.asarray(obj.size)
            f = self.library.lookup(obj.class_name, size_m=size, hand=self.hand_side).entry.function
            self._functions[obj.id] = f
        return f

    def _f_at(self, now: float, obj: Any, wrist: np.ndarray, lead: Lead | None, out: np.ndarray) -> None:
        """``out`` = F of ``obj`` at the wrist's distance (``lead``: that far ahead), in limits."""
        f = self._function(obj)
        d = math.dist((float(wrist[0]), float(wrist[1]), float(wrist[2])), obj.xyz)
        speed = 0.0
        if lead is not None:
            d = lead.ahead(now, d, f.d_min)
            speed = lead.speed_m_s
        elif self.envelope is not None and self.envelope.enabled:
            hist = self._speeds.get(obj.id)
            if hist is None:
                hist = self._speeds[obj.id] = Lead(0.0)
            hist.ahead(now, d, f.d_min)
            speed = hist.speed_m_s
        f.evaluate_into(d, out)
        if self.envelope is not None:
            self.envelope.apply(f, d, speed, out)
        self.limits.clip_into(out, out)

    def into(self, now: float, estimate: Any, objects: dict[str, Any], wrist: np.ndarray, semi_fist: np.ndarray,
             out: np.ndarray) -> bool:
        """``out`` = the pre-shaped target; False (``out`` untouched) when there is none.

        With per-object scores (``estimate.scores`` / ``score_ids``) the shape is the
        posterior-weighted mean of every candidate's F(D): while the estimator hesitates the
        fingers take the gesture the candidates share, and the leader's own once it leads."""
        self.weight = 0.0
        if not self.enabled:
            return False
        conf = None if estimate is None else getattr(estimate, "confidence", None)
        lead_id = None if estimate is None else getattr(estimate, "running", None)
        obj = objects.get(lead_id) if lead_id is not None else None
        if obj is None or conf is None or not math.isfinite(conf):
            return self._prior(now, objects, wrist, semi_fist, out)
        w = min(max((conf - self.c_from) / (self.c_full - self.c_from), 0.0), 1.0)
        w = max(w, self.prior)
        if w <= 0.0:
            return False
        if lead_id != self.leading:
            self.lead.reset()  # another object: its own distance history
            self.leading = lead_id
        scores = getattr(estimate, "scores", None)
        ids = getattr(estimate, "score_ids", None)
        if scores is None or ids is None or len(ids) != len(scores):
            self._f_at(now, obj, wrist, self.lead, self._f)
        elif not self._mean_f(now, ((objects.get(oid), p) for oid, p in zip(ids, scores, strict=True)), wrist,
                              lead_id):
            return False
        return self._blend(semi_fist, w, out)
