"""The hand read-back the controllers act on, and the events they emit."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class Feedback:
    """Latest hand read-back: measured angles (rad), forces (N), status, bus health, age (s)."""

    angles_rad: np.ndarray
    forces_n: np.ndarray
    status: Any = None
    bus_ok: bool = True
    age_s: float = 0.0
    hand_fault: bool = False  # an error latched in the hand (ERROR register non-zero)


def as_feedback(fb: Any, now_s: float) -> Feedback | None:
    """Accept a :class:`Feedback`, an ``rt.runtime.hand_io.HandFeedback`` (t_ns on the loop clock,
    ``faulted``), or None. A HandFeedback that was never filled (t_ns < 0) has infinite age."""
    if fb is None or isinstance(fb, Feedback):
        return fb
    if hasattr(fb, "faulted") and hasattr(fb, "t_ns"):
        age = math.inf if fb.t_ns < 0 else now_s - fb.t_ns * 1e-9
        return Feedback(fb.angles_rad, fb.forces_n, fb.status, not fb.faulted, age,
                        bool(getattr(fb, "hand_fault", False)))
    raise TypeError(f"feedback must be Feedback, HandFeedback or None, got {type(fb).__name__}")


@dataclass(frozen=True)
class ControlEvent:
    t: float
    kind: str
    detail: dict[str, Any] = field(default_factory=dict)


@dataclass
class Command:
    """One controller step's output.

    angles_rad  the pose to command (rad [6], inside the hand's limits), or None = send
                nothing (hold what the hand has). The array is the controller's buffer,
                overwritten by the next step: copy it to keep it.
    state       the controller state after this step
    events      events of this step (also logged to the controller's EventLog, if any)
    speeds_raw  SPEED_SET the hand should run at (int [6], 0..1000; the controller's buffer),
                or None = leave the hand's speed as it is. Written to the hand before the
                angles (rt.control.closing: two-stage closing)
    force_limits_raw  FORCE_SET the hand should stop at (int [6], 0..1000; the controller's
                buffer: the grasp's force targets, rt.control.grip.GripPlan), or None = leave
                it as it is. Written before the speeds and angles when it changed
    """

    angles_rad: np.ndarray | None
    state: str
    events: list[ControlEvent] = field(default_factory=list)
    speeds_raw: np.ndarray | None = None
    force_limits_raw: np.ndarray | None = None
