"""Statistics of one wrist path that matter for goal inference, and their summary over many.

Used to compare the SIL's simulated reaches with real ones (``tools/reach_compare.py``,
``tools/reach_stats.py``, docs/sim.md "Reach model"). Frame: x right, y down, z forward
(the world frame of the SIL, the level head camera of grab_dev); "horizontal" is the x-z
plane. A path ``xyz`` (n, 3) with times ``t`` (n,) runs from its first to its last sample;
``goal`` is the intended object's centre.

- ``bow``: the largest horizontal deviation from the start-to-stop chord over the chord's
  horizontal length, signed (+ = toward the hand's side: right of the direction of travel
  for a right hand); ``bow_at``: where it sits, as progress along the chord (0..1).
- ``lateral_w``: least-squares weights (w1, w2) of the lateral profile lat(s) / L on the
  two shapes ``(27/4) s (1 - s)^2`` (largest a third of the way) and ``(27/4) s^2 (1 - s)``
  (two thirds of the way), s = progress along the chord; ``lateral_r2`` how much of the
  profile they explain. The SIL's "human" model draws its lateral profile from these.
- ``heading_err_deg[DoC]``: the horizontal direction of motion minus the direction to
  the stop point, at the first sample with that degree of completion (DoC: paper eq. 16 on
  the horizontal distance to ``goal``), signed (+ = to the hand's side); ``heading_obj_deg``
  the same against the direction to the object's centre.
- speed: ``peak_speed_doc`` (DoC of the peak horizontal speed), ``start_speed`` (the first
  sample's speed / the peak: 0 for a reach from rest), ``speed_at[DoC]`` (speed / peak);
  ``decel_speed_at[f]`` the speed / peak once the wrist has covered the fraction ``f`` of
  its horizontal path from the peak to the stop (the deceleration's shape, comparable
  between a reach from rest and a path picked up at its peak speed, as grab_dev's).
- stop: the last sample relative to ``goal`` in the start-to-object frame: ``stop_right``,
  ``stop_along`` (negative = short of it), ``stop_up`` (m), ``stop_horizontal_m``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

DOC_LEVELS = (0.1, 0.2, 0.3, 0.5, 0.7)
SPEED_LEVELS = (0.5, 0.7, 0.9)
STRONG_BOW = 0.18  # reach-goal's known weak spot (docs/intent.md): a bow of this much of the chord


def lateral_basis(s: np.ndarray) -> np.ndarray:
    """(n, 2): the early and the late lateral shape at chord progress ``s`` (each peaks at 1)."""
    s = np.asarray(s, dtype=float)
    return np.stack([6.75 * s * (1.0 - s) ** 2, 6.75 * s * s * (1.0 - s)], axis=-1)


def _wrap_deg(a: float) -> float:
    return math.degrees((a + math.pi) % (2.0 * math.pi) - math.pi)


def _heading(v: np.ndarray) -> float:
    return math.atan2(float(v[0]), float(v[2]))


def path_stats(t: np.ndarray, xyz: np.ndarray, goal: np.ndarray, hand_side: str = "right") -> dict[str, Any]:
    """The statistics of one path (module docstring). Raises ValueError on a path that does
    not move horizontally or does not come closer to ``goal``."""
    t = np.asarray(t, dtype=float)
    p = np.asarray(xyz, dtype=float)
    goal = np.asarray(goal, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] != t.shape[0] or p.shape[0] < 5:
        raise ValueError(f"path_stats: need (n >= 5, 3) positions and n times, got {p.shape} and {t.shape}")
    side = 1.0 if hand_side == "right" else -1.0
    q = p - p[0]
    chord = np.array([q[-1, 0], 0.0, q[-1, 2]])
    length = float(np.linalg.norm(chord))
    if length < 1e-3:
        raise ValueError("path_stats: the path does not move horizontally")
    a = chord / length
    right = side * np.array([a[2], 0.0, -a[0]])
    lat = q @ right / length
    s = q @ a / length
    i = int(np.argmax(np.abs(lat)))
    w, *_ = np.linalg.lstsq(lateral_basis(s), lat, rcond=None)
    ss = float(np.sum(lat**2))
    r2 = 1.0 - float(np.sum((lat - lateral_basis(s) @ w) ** 2)) / ss if ss > 0 else 1.0
    dh = np.hypot(p[:, 0] - goal[0], p[:, 2] - goal[2])
    span = dh[0] - dh[-1]
    if span <= 1e-3:
        raise ValueError("path_stats: the path does not come closer to the goal")
    doc = (dh[0] - dh) / span
    v = np.gradient(p, t, axis=0)
    speed = np.hypot(v[:, 0], v[:, 2])
    k_pk = int(np.argmax(speed))
    heading_err, heading_obj, speed_at = {}, {}, {}
    for lv in DOC_LEVELS:
        k = int(np.flatnonzero(doc >= lv)[0])
        h = _heading(v[k])
        heading_err[lv] = side * _wrap_deg(h - _heading(p[-1] - p[k]))
        heading_obj[lv] = side * _wrap_deg(h - _heading(goal - p[k]))
    for lv in SPEED_LEVELS:
        speed_at[lv] = float(speed[int(np.flatnonzero(doc >= lv)[0])] / speed[k_pk])
    arc = np.r_[0.0, np.cumsum(np.hypot(np.diff(p[:, 0]), np.diff(p[:, 2])))]
    after = (arc - arc[k_pk]) / max(arc[-1] - arc[k_pk], 1e-9)
    decel_at = {lv: float(speed[max(k_pk, int(np.flatnonzero(after >= lv)[0]))] / speed[k_pk]) for lv in SPEED_LEVELS}
    ao = goal - p[0]
    ao = np.array([ao[0], 0.0, ao[2]]) / math.hypot(ao[0], ao[2])
    ro = side * np.array([ao[2], 0.0, -ao[0]])
    off = p[-1] - goal
    return {
        "chord_m": length, "bow": float(lat[i]), "bow_at": float(s[i]),
        "lateral_w": (float(w[0]), float(w[1])), "lateral_r2": r2,
        "heading_err_deg": heading_err, "heading_obj_deg": heading_obj,
        "peak_speed_doc": float(doc[k_pk]), "start_speed": float(speed[0] / speed[k_pk]), "speed_at": speed_at,
        "decel_speed_at": decel_at,
        "stop_right": float(off @ ro), "stop_along": float(off @ ao), "stop_up": float(-off[1]),
        "stop_horizontal_m": float(math.hypot(off[0], off[2])), "duration_s": float(t[-1] - t[0]),
    }


def summarise(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Means, spreads and tails of ``path_stats`` rows (JSON-ready)."""
    if not rows:
        raise ValueError("summarise: no paths")

    def col(key: str) -> np.ndarray:
        return np.array([r[key] for r in rows], dtype=float)

    bow = col("bow")
    w = np.array([r["lateral_w"] for r in rows], dtype=float)
    out: dict[str, Any] = {
        "paths": len(rows),
        "chord_m": float(col("chord_m").mean()),
        "bow": {"mean": float(bow.mean()), "sd": float(bow.std()), "abs_p90": float(np.percentile(np.abs(bow), 90)),
                "strong_frac": float(np.mean(np.abs(bow) >= STRONG_BOW)), "toward_hand_frac": float(np.mean(bow > 0))},
        "bow_at": float(np.median(col("bow_at"))),
        "lateral_w": {"mean": [float(x) for x in w.mean(axis=0)], "sd": [float(x) for x in w.std(axis=0)]},
        "lateral_r2_median": float(np.median(col("lateral_r2"))),
        "peak_speed_doc": float(col("peak_speed_doc").mean()),
        "start_speed": float(col("start_speed").mean()),
        "duration_s": float(col("duration_s").mean()),
        "stop_m": {k: float(col(f"stop_{k}").mean()) for k in ("right", "along", "up")},
        "stop_horizontal_m": float(col("stop_horizontal_m").mean()),
    }
    for key in ("heading_err_deg", "heading_obj_deg"):
        out[key] = {}
        for lv in DOC_LEVELS:
            e = np.array([r[key][lv] for r in rows], dtype=float)
            out[key][f"{lv:.1f}"] = {"mean": float(e.mean()), "rms": float(np.sqrt(np.mean(e**2)))}
    for key in ("speed_at", "decel_speed_at"):
        out[key] = {f"{lv:.1f}": float(np.mean([r[key][lv] for r in rows])) for lv in SPEED_LEVELS}
    return out
