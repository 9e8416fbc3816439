"""Grip force: the hand's FORCE_SET for a grip target, and a trial's peak-force figures.

* :func:`force_limits_raw` turns a force target (N, per DOF or one for all) into FORCE_SET
  register values through the calibration's force map (``calib.angle_map.AngleMap``), so
  the firmware's own force stop sits at the grip target (the fastest stop the hand has:
  a host command acts ~60 ms late).
* :func:`grip_force_stats` gives a trial's ``peak_force_n`` (the largest force read back on
  any DOF the controller locked on the object) and ``force_overshoot_pct`` (how far that
  peak lies above the target, in percent of the target; negative = below).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

RAW_MIN, RAW_MAX = 0, 1000


def force_limits_raw(angle_map: Any, target_n: float | np.ndarray) -> np.ndarray:
    """FORCE_SET (int64[6], 0..1000) that stops each DOF at ``target_n`` newtons."""
    t = np.broadcast_to(np.asarray(target_n, dtype=float), (6,))
    if not np.all(np.isfinite(t)) or np.any(t < 0):
        raise ValueError(f"force target must be finite and >= 0 N, got {t.tolist()}")
    raw = np.asarray(angle_map.force_raw(t), dtype=float)
    return np.clip(np.rint(raw), RAW_MIN, RAW_MAX).astype(np.int64)


def grip_force_stats(forces_n: np.ndarray, locked: np.ndarray, target_n: float) -> dict[str, float | None]:
    """``{"peak_force_n", "force_overshoot_pct"}`` of one trial.

    forces_n   force read-back of the trial, N, shape [T, 6] (T >= 0; NaN rows ignored)
    locked     bool [6]: the DOFs the controller locked on the object (at grasp_done)
    target_n   the grip target (control.force_threshold_n), > 0

    Both are None when no DOF was locked or there is no finite sample of a locked DOF."""
    f = np.asarray(forces_n, dtype=float)
    if f.ndim != 2 or f.shape[1] != 6:
        raise ValueError(f"forces_n must have shape [T, 6], got {f.shape}")
    m = np.asarray(locked, dtype=bool).reshape(-1)
    if m.shape != (6,):
        raise ValueError(f"locked must have 6 values, got {m.size}")
    if not math.isfinite(target_n) or target_n <= 0:
        raise ValueError(f"target_n must be a positive number of newtons, got {target_n}")
    sel = f[:, m]
    if sel.size == 0 or not np.any(np.isfinite(sel)):
        return {"peak_force_n": None, "force_overshoot_pct": None}
    peak = float(np.nanmax(sel))
    return {"peak_force_n": round(peak, 3), "force_overshoot_pct": round((peak - target_n) / target_n * 100.0, 2)}
