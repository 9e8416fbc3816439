"""Deadline monitor: owns the frame budget, counts misses, applies the degrade policy.

Definitions (all times on the loop's clock):

- ``budget_ns = period_ns - margin_ns``.
- A frame *misses* when ``end_ns - deadline_ns > budget_ns``, i.e. its stages finished later
  than the budget after the slot's scheduled start (a late start counts against the frame).
- Each miss is blamed on the stage that took longest in that frame (``late_start`` when the
  start lateness exceeded every stage): ``misses_by_stage``.

Degrade policy, applied strictly in order as consecutive misses ``c`` grow, each step one
event in the log:

1. ``c >= 1``: ``degrade.skip_optional`` - optional stages are skipped;
2. ``c >= hold_after`` (2): ``degrade.hold`` - no new command is sent, the hand holds the last;
3. ``c >= max_consecutive_misses``: ``degrade.safe_stop`` - latched until ``rearm()``.

Levels 1-2 recover to normal after ``recover_frames`` consecutive on-time frames
(``degrade.recover``). Independently of the level, ``command_allowed(frame_time_ns, now_ns)``
refuses any command computed from a frame older than the budget (``stale_refused``).
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np

from rt.runtime.events import EventLog


class Level(IntEnum):
    NORMAL = 0
    SKIP_OPTIONAL = 1
    HOLD = 2
    SAFE_STOP = 3


STEP_EVENTS = {
    Level.SKIP_OPTIONAL: "degrade.skip_optional",
    Level.HOLD: "degrade.hold",
    Level.SAFE_STOP: "degrade.safe_stop",
}


class DeadlineMonitor:
    def __init__(
        self,
        period_ns: int,
        margin_ns: int,
        stage_names: list[str] | tuple[str, ...],
        max_consecutive_misses: int = 5,
        recover_frames: int = 3,
        hold_after: int = 2,
        events: EventLog | None = None,
    ) -> None:
        if period_ns <= 0:
            raise ValueError(f"period_ns must be > 0, got {period_ns}")
        if not 0 <= margin_ns < period_ns:
            raise ValueError(f"margin_ns must be in [0, period), got {margin_ns} (period {period_ns})")
        if max_consecutive_misses < 1:
            raise ValueError(f"max_consecutive_misses must be >= 1, got {max_consecutive_misses}")
        self.period_ns = int(period_ns)
        self.margin_ns = int(margin_ns)
        self.budget_ns = self.period_ns - self.margin_ns
        self.stage_names = tuple(stage_names)
        self.max_consecutive_misses = int(max_consecutive_misses)
        self.hold_after = max(1, min(int(hold_after), self.max_consecutive_misses))
        self.recover_frames = max(1, int(recover_frames))
        self.events = events if events is not None else EventLog()
        self.level = Level.NORMAL
        self.frames = 0
        self.misses = 0
        self.consecutive = 0
        self.max_consecutive = 0
        self.misses_by_stage = np.zeros(len(self.stage_names) + 1, dtype=np.int64)  # + late_start
        self.stale_refused = 0
        self.hold_refused = 0
        self.safe_stops = 0
        self._ok_streak = 0
        self._lateness_ns = 0

    # -- per frame -------------------------------------------------------------------------
    def start_frame(self, frame: int, deadline_ns: int, begin_ns: int) -> Level:
        self._lateness_ns = max(0, begin_ns - deadline_ns)
        return self.level

    def end_frame(self, frame: int, deadline_ns: int, end_ns: int, stage_ns: np.ndarray) -> bool:
        """Account one frame; returns True when it missed. ``stage_ns[i] < 0`` = skipped."""
        self.frames += 1
        elapsed = end_ns - deadline_ns
        if elapsed <= self.budget_ns:
            self.consecutive = 0
            self._ok_streak += 1
            if Level.NORMAL < self.level < Level.SAFE_STOP and self._ok_streak >= self.recover_frames:
                previous = self.level
                self.level = Level.NORMAL
                self.events.log(end_ns, "degrade.recover", frame, from_level=previous.name.lower())
            return False
        self.misses += 1
        self.consecutive += 1
        self.max_consecutive = max(self.max_consecutive, self.consecutive)
        self._ok_streak = 0
        worst = int(np.argmax(stage_ns)) if len(stage_ns) else 0
        blame = worst if len(stage_ns) and stage_ns[worst] >= self._lateness_ns else len(self.stage_names)
        self.misses_by_stage[blame] += 1
        if self.consecutive >= self.max_consecutive_misses:
            target = Level.SAFE_STOP
        elif self.consecutive >= self.hold_after:
            target = Level.HOLD
        else:
            target = Level.SKIP_OPTIONAL
        blamed = self.stage_names[blame] if blame < len(self.stage_names) else "late_start"
        while self.level < target:
            self.level = Level(self.level + 1)
            if self.level == Level.SAFE_STOP:
                self.safe_stops += 1
            self.events.log(
                end_ns,
                STEP_EVENTS[self.level],
                frame,
                consecutive_misses=self.consecutive,
                elapsed_ms=round(elapsed * 1e-6, 3),
                stage=blamed,
            )
        return True

    # -- command gate ----------------------------------------------------------------------
    def command_allowed(self, frame_time_ns: int, now_ns: int, frame: int = -1) -> bool:
        """May a command computed from the frame captured at ``frame_time_ns`` go out now?"""
        if self.level >= Level.HOLD:
            self.hold_refused += 1
            return False
        age = now_ns - frame_time_ns
        if age > self.budget_ns:
            self.stale_refused += 1
            if self.stale_refused <= 100 or self.stale_refused % 1000 == 0:
                self.events.log(now_ns, "stale_frame", frame, age_ms=round(age * 1e-6, 3), refused=self.stale_refused)
            return False
        return True

    def rearm(self, now_ns: int) -> None:
        """Leave a latched safe stop (the session does this between trials)."""
        if self.level != Level.NORMAL:
            self.events.log(now_ns, "degrade.rearm", -1, from_level=self.level.name.lower())
        self.level = Level.NORMAL
        self.consecutive = 0
        self._ok_streak = 0

    # -- summary ---------------------------------------------------------------------------
    def summary(self) -> dict:
        names = list(self.stage_names) + ["late_start"]
        return {
            "budget_ms": self.budget_ns * 1e-6,
            "frames": self.frames,
            "deadline_misses": self.misses,
            "max_consecutive_misses": self.max_consecutive,
            "misses_by_stage": {n: int(c) for n, c in zip(names, self.misses_by_stage, strict=True) if c},
            "stale_refused": self.stale_refused,
            "hold_refused": self.hold_refused,
            "safe_stops": self.safe_stops,
            "level": self.level.name.lower(),
        }
