"""What a session measures about its own safety while it runs (report.json ``safety``).

``CameraHoldMeter`` watches the loop's command stage: per frame, whether the stage had a new
camera frame and whether it posted a tracking command. A *camera loss* starts when the next
frame was due (the newest frame's capture time + the camera's frame interval: the loop
period, or the camera's own longer interval, learned as the median of the last 15 intervals
between new frames, so a 30 Hz camera or a 15 Hz recording under a 90 Hz loop is not a
loss at every tick without a frame) and has not come; the
hold is the first loop frame from then on that posted no command (the hand keeps its last
command). ``camera_loss_to_hold_ms`` is the worst of those delays over the session (a
pipeline that went on commanding from an old frame would show here, and in
``stale_commands``). A tick that posts a command without a new frame during a loss is
counted (``commands_during_camera_loss``; must stay 0).

The bus side (the watchdog, the out-of-range and stale checks at the write) lives in the
hand thread (``rt.runtime.hand_io``), where the commands are written.
"""

from __future__ import annotations

import numpy as np

MAX_INTERVAL_NS = 250_000_000  # a longer gap between frames is a loss, never the camera's cadence
GAP_WINDOW = 15  # the camera's interval: the median of this many recent gaps between frames


class CameraHoldMeter:
    def __init__(self, period_ns: int) -> None:
        self.period_ns = int(period_ns)
        self.interval_ns = float(period_ns)  # the camera's frame interval (learned; >= the loop period)
        self._gaps = np.zeros(GAP_WINDOW, dtype=np.int64)
        self._scratch = np.zeros(GAP_WINDOW, dtype=np.int64)
        self._n_gaps = 0
        self.last_frame_ns: int | None = None
        self.last_tick_ns: int | None = None
        self.in_loss = False
        self.losses = 0
        self.worst_ns: int | None = None
        self.sum_ns = 0
        self.commands_during_loss = 0

    def restart(self) -> None:
        """A new trial (the loop grid is re-anchored; frames of the old scene are refused)."""
        self.last_frame_ns = None
        self.last_tick_ns = None
        self.in_loss = False

    def tick(self, now_ns: int, new_frame: bool, frame_ns: int, posted: bool) -> None:
        if self.last_tick_ns is not None and now_ns - self.last_tick_ns > 3 * self.period_ns:
            self.restart()  # the loop stopped between trials
        self.last_tick_ns = now_ns
        if new_frame:
            if self.last_frame_ns is not None:
                gap = int(frame_ns) - self.last_frame_ns
                if 0 < gap <= MAX_INTERVAL_NS:  # not across a blackout
                    self._gaps[self._n_gaps % GAP_WINDOW] = gap
                    self._n_gaps += 1
                    n = min(self._n_gaps, GAP_WINDOW)
                    self._scratch[:n] = self._gaps[:n]  # in place: no allocation per frame
                    self._scratch[:n].partition(n // 2)
                    self.interval_ns = max(float(self.period_ns), float(self._scratch[n // 2]))
            self.last_frame_ns = int(frame_ns)
            self.in_loss = False
            return
        if self.last_frame_ns is None:
            return
        due = self.last_frame_ns + int(self.interval_ns)
        if now_ns < due:
            return  # the next frame is not due yet
        if posted:
            self.commands_during_loss += 1
            return
        if not self.in_loss:
            self.in_loss = True
            self.losses += 1
            d = now_ns - due
            self.sum_ns += d
            if self.worst_ns is None or d > self.worst_ns:
                self.worst_ns = d

    def summary(self) -> dict[str, float | int | None]:
        return {
            "camera_loss_to_hold_ms": None if self.worst_ns is None else round(self.worst_ns * 1e-6, 3),
            "camera_loss_to_hold_ms_mean": None if not self.losses else round(self.sum_ns / self.losses * 1e-6, 3),
            "camera_losses": self.losses,
            "commands_during_camera_loss": self.commands_during_loss,
        }
