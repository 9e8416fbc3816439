"""Two-stage closing: fast to just before the object, then slow into it.

The RH56's firmware force stop overshoots with the speed a finger meets the object at
(published: peak / FORCE_SET 3.1x at SPEED_SET 1000, 1.05x at 25; docs/protocol.md), and
its commands act ~60 ms late, so a finger that feels the object at full speed has
already pushed far past the force limit. Per DOF, with the final angle a_f of the
committed gesture (F(d_min)) and a zone z (control.approach_zone_deg, 0 = this DOF never
slows):

* stage 1 (fast, SPEED_SET = the hand's speed): the command is clamped at the boundary
  b = a_f - z (closing sense); the DOF moves there at full speed;
* once the measured angle has reached b (within ``REACHED_TOL_RAD``), or the DOF feels
  control.contact_force_n (it met the object early), it is in stage 2: SPEED_SET =
  control.approach_speed; the clamp holds for control.approach_settle_s more (until the
  slow speed certainly acts in the firmware), then the command goes on closing.

Everything before a target is committed, and RELEASE / SAFE, run at the fast speed. Pure
logic on preallocated arrays (no allocation per step).
"""

from __future__ import annotations

import math

import numpy as np

from rt.control.limits import HandLimits

REACHED_TOL_RAD = math.radians(1.0)  # the measured angle is at the boundary within this

FAST, SLOW = 0, 1


class TwoStageClosing:
    def __init__(self, limits: HandLimits, fast_speed: int, slow_speed: int, zone_rad: np.ndarray,
                 settle_s: float, contact_force_n: float, enabled: bool = True) -> None:
        if not 0 <= int(fast_speed) <= 1000 or not 0 <= int(slow_speed) <= 1000:
            raise ValueError(f"speeds must be in 0..1000 (fast {fast_speed}, slow {slow_speed})")
        self.limits = limits
        self.fast = int(fast_speed)
        self.slow = min(int(slow_speed), self.fast)
        self.zone = np.asarray(zone_rad, dtype=np.float64).reshape(6).copy()
        self.zone_now = self.zone.copy()  # the armed target's zone
        self.settle_s = float(settle_s)
        self.contact_force_n = float(contact_force_n)
        self.enabled = bool(enabled)
        self.speeds_raw = np.full(6, self.fast, dtype=np.int64)  # what the hand should run at
        self.boundary = np.zeros(6)
        self._stage = np.zeros(6, dtype=np.int64)
        self._since = np.zeros(6)
        self._armed = False

    @property
    def armed(self) -> bool:
        """A target is committed and two-stage closing is on (``boundary`` holds)."""
        return self._armed

    @property
    def slow_mask(self) -> np.ndarray:
        return self._stage == SLOW

    def reset(self) -> None:
        """No committed target (INTENT, RELEASE, SAFE): every DOF at the fast speed."""
        self._armed = False
        self._stage[:] = FAST
        self.speeds_raw[:] = self.fast

    def arm(self, final_rad: np.ndarray, zone_rad: np.ndarray | None = None) -> None:
        """A target was committed: the fast stage ends ``zone`` (or ``zone_rad``, this
        target's: a gesture borrowed from another object) before its final angles."""
        self.reset()
        if not self.enabled:
            return
        lim = self.limits
        self.zone_now[:] = self.zone if zone_rad is None else zone_rad
        for j in range(6):
            b = final_rad[j] - lim.close_sign[j] * self.zone_now[j]
            self.boundary[j] = min(max(b, lim.lo_rad[j]), lim.hi_rad[j])
        self._armed = True

    def apply(self, now: float, target: np.ndarray, angles_rad: np.ndarray | None,
              forces_n: np.ndarray | None) -> None:
        """Update the stages from the (fresh) read-back, or None, and clamp ``target`` in
        place; ``speeds_raw`` is what to write to SPEED_SET."""
        if not self._armed:
            self.speeds_raw[:] = self.fast
            return
        sign = self.limits.close_sign
        for j in range(6):
            if self.zone_now[j] <= 0.0:
                self.speeds_raw[j] = self.fast
                continue
            b = self.boundary[j]
            beyond = sign[j] * (target[j] - b) > 0.0
            if self._stage[j] == FAST:
                if forces_n is not None and forces_n[j] >= self.contact_force_n:
                    self._stage[j] = SLOW  # met the object early: slow down at once
                    self._since[j] = now
                elif beyond:
                    if angles_rad is not None and sign[j] * (angles_rad[j] - b) >= -REACHED_TOL_RAD:
                        self._stage[j] = SLOW
                        self._since[j] = now
                    else:
                        target[j] = b  # fast up to the boundary, not past it
            if self._stage[j] == SLOW:
                self.speeds_raw[j] = self.slow
                if beyond and now - self._since[j] < self.settle_s:
                    target[j] = b  # until the slow speed acts in the firmware
            else:
                self.speeds_raw[j] = self.fast
