"""Grip force: the hand's FORCE_SET for a grip target, and a trial's peak-force figures.

* :func:`force_limits_raw` turns a force target (N, per DOF or one for all) into FORCE_SET
  register values through the calibration's force map (``calib.angle_map.AngleMap``), so
  the firmware's own force stop sits at the grip target (the fastest stop the hand has:
  a host command acts ~60 ms late).
* :func:`grip_force_stats` gives a trial's ``peak_force_n`` (the largest force read back on
  any DOF the controller locked on the object) and ``force_overshoot_pct`` (how far that
  peak lies above the target, in percent of the target; negative = below).
* :class:`GripPlan` holds the per-DOF force targets of one grasp (control.grip_mode):

  - ``per_dof`` (the paper's): every DOF locks at the grip target G;
  - ``squeeze``: G is the squeeze, the force the thumb bend opposes the fingers with. The
    object is held between them, so the thumb reads the sum of the fingers' pushes
    (Newton's third law): four fingers locking at G each would press it with 4 G. The
    fingers close at a touch share ``max(G / 4, finger_min)``; once the closing is done,
    the n fingers in contact are raised to ``max(G / n, finger_min)`` each, and the thumb to
    n times that (G, unless the floor lifts it), so the thumb carries ~G.

  ``grip_target_n(class)`` is control.grip_force_by_class's entry for the class, else
  control.force_threshold_n.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from firmware_bridge.registers import FINGERS, RAW_MAX, RAW_MIN, THUMB_BEND

N_FINGERS = len(FINGERS)


class GripPlan:
    """Per-DOF force targets (N) of one grasp; see the module docstring. Preallocated:
    ``thresholds_n`` (float [6]) and ``force_set_raw`` (int [6]) are overwritten in place."""

    def __init__(self, cfg_control: Any, angle_map: Any) -> None:
        c = cfg_control
        self.angle_map = angle_map
        self.mode = str(c.grip_mode)
        if self.mode not in ("squeeze", "per_dof"):
            raise ValueError(f"control.grip_mode must be squeeze or per_dof, got {self.mode!r}")
        self.default_n = float(c.force_threshold_n)
        self.by_class = {str(k): float(v) for k, v in dict(c.grip_force_by_class).items()}
        self.finger_min_n = float(c.grip_finger_min_n)
        self.target_n = self.default_n
        self.thresholds_n = np.zeros(6)
        self.force_set_raw = np.zeros(6, dtype=np.int64)
        self.start(None)

    @property
    def effective_n(self) -> float:
        """The grip force this grasp aims at: the thumb bend's target in squeeze mode (G,
        or n x the finger floor when that is more), else G."""
        return float(self.thresholds_n[THUMB_BEND]) if self.mode == "squeeze" else self.target_n

    def grip_target_n(self, class_name: str | None) -> float:
        return self.by_class.get(class_name, self.default_n) if class_name is not None else self.default_n

    def share_n(self, n_fingers: int) -> float:
        """A finger's share of the squeeze with ``n_fingers`` in contact (at most the target)."""
        g = self.target_n
        return min(max(g / max(int(n_fingers), 1), self.finger_min_n), g)

    def start(self, class_name: str | None) -> None:
        """A grasp of ``class_name`` begins (None: no target yet): the closing thresholds."""
        g = self.target_n = self.grip_target_n(class_name)
        self.thresholds_n[:] = g
        if self.mode == "squeeze":
            self.thresholds_n[list(FINGERS)] = self.share_n(N_FINGERS)
        self._to_raw()

    def squeeze(self, fingers: list[int]) -> bool:
        """Raise the fingers in contact to their share (never lower) and the thumb bend to
        their sum; False (nothing to squeeze) in per_dof mode or with no finger in contact."""
        if self.mode != "squeeze" or not fingers:
            return False
        s = self.share_n(len(fingers))
        for j in fingers:
            self.thresholds_n[j] = max(self.thresholds_n[j], s)
        self.thresholds_n[THUMB_BEND] = max(self.thresholds_n[THUMB_BEND], len(fingers) * s)
        self._to_raw()
        return True

    def _to_raw(self) -> None:
        self.force_set_raw[:] = force_limits_raw(self.angle_map, self.thresholds_n)


def force_limits_raw(angle_map: Any, target_n: float | np.ndarray) -> np.ndarray:
    """FORCE_SET (int64[6], 0..1000) that stops each DOF at ``target_n`` newtons."""
    t = np.broadcast_to(np.asarray(target_n, dtype=float), (6,))
    if not np.all(np.isfinite(t)) or np.any(t < 0):
        raise ValueError(f"force target must be finite and >= 0 N, got {t.tolist()}")
    raw = np.asarray(angle_map.force_raw(t), dtype=float)
    return np.clip(np.rint(raw), RAW_MIN, RAW_MAX).astype(np.int64)


def grip_force_stats(forces_n: np.ndarray, locked: np.ndarray, target_n: float) -> dict[str, float | None]:
    """``{"peak_force_n", "force_overshoot_pct", "peak_force_n_per_dof"}`` of one trial
    (``peak_force_n_per_dof``: [6], each locked DOF's own peak, None for the others).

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
        return {"peak_force_n": None, "force_overshoot_pct": None, "peak_force_n_per_dof": [None] * 6}
    peak = float(np.nanmax(sel))
    per_dof: list[float | None] = [None] * 6
    for j in np.flatnonzero(m):
        col = f[:, j]
        if np.any(np.isfinite(col)):
            per_dof[int(j)] = round(float(np.nanmax(col)), 3)
    return {"peak_force_n": round(peak, 3), "force_overshoot_pct": round((peak - target_n) / target_n * 100.0, 2),
            "peak_force_n_per_dof": per_dof}
