"""``SimCamera``: the SIL world as a ``CameraSource`` (the head-mounted D455 model).

Frames are captured at ``fps`` on the clock's time base: frame k has capture time
t_k = t_open + k / fps (``Frame.timestamp_s`` = t_k - t_open, seconds of session time,
the time the world is rendered at; ``host_time_s`` = the clock's reading when ``read``
returned). ``read`` returns the newest frame whose capture time has come, waiting on
the clock (``sleep_until_ns``) for the next one if the last was already delivered.

Dropped frames (the sensor's, seeded): a dropped index is never delivered; ``read``
returns the next one, so the consumer sees a gap in ``Frame.index``, and
``world.dropped_frames`` counts them. Frames the consumer was too slow to read are
skipped too (like a RealSense queue of one) and counted in ``skipped_frames``.

``poll()`` never waits: the newest due frame, or None. With a simulated clock, use
fps = the loop rate (or ``poll``) so that a wait inside ``read`` does not move the
loop's time.

The colour and depth arrays are the world's render buffers: valid until the next
``read`` (copy what must be kept).
"""

from __future__ import annotations

import time

from rt.camera.base import CameraSource, Frame
from rt.errors import CameraError
from rt.sim.world import SimWorld


class _WallClock:
    simulated = False

    def now_ns(self) -> int:
        return time.monotonic_ns()

    def sleep_until_ns(self, deadline_ns: int) -> None:
        while True:
            rem = deadline_ns - time.monotonic_ns()
            if rem <= 0:
                return
            time.sleep(rem * 1e-9)


class SimCamera(CameraSource):
    """See the module docstring. ``clock``: an ``rt.runtime.clock`` clock (None = host monotonic)."""

    def __init__(self, world: SimWorld, clock=None, fps: int = 30) -> None:  # noqa: ANN001 - rt.runtime.clock.Clock
        if fps not in (30, 60, 90):
            raise CameraError(f"SimCamera: fps must be 30, 60 or 90, got {fps}")
        self.world = world
        self.clock = clock or _WallClock()
        self.fps = int(fps)
        self.intrinsics = world.intrinsics
        self.period_ns = round(1e9 / self.fps)
        self._t0_ns: int | None = None
        self._last = -1
        self._last_t = float("-inf")  # capture time of the last delivered frame (its IMU interval starts there)
        self.skipped_frames = 0
        self.frames_delivered = 0

    def open(self) -> None:
        self._t0_ns = self.clock.now_ns()
        self._last = -1
        self._last_t = float("-inf")

    def close(self) -> None:
        self._t0_ns = None

    @property
    def is_open(self) -> bool:
        return self._t0_ns is not None

    @property
    def t0_ns(self) -> int:
        """The camera clock's time of ``open`` (ns): frame k is captured at t0_ns + k period_ns."""
        if self._t0_ns is None:
            raise CameraError("SimCamera is not open")
        return self._t0_ns

    def time_s(self) -> float:
        """Session time (s since ``open``) on the camera's clock: what world queries take."""
        if self._t0_ns is None:
            raise CameraError("SimCamera is not open")
        return (self.clock.now_ns() - self._t0_ns) * 1e-9

    def poll(self) -> Frame | None:
        """The newest due frame if one newer than the last delivered has come, else None
        (never waits; for loops that must not block on the camera)."""
        if self._t0_ns is None:
            raise CameraError("SimCamera.poll: camera is not open (call open() first)")
        due = (self.clock.now_ns() - self._t0_ns) // self.period_ns
        k = due
        while k > self._last and self.world.frame_dropped(k):
            k -= 1
        if k <= self._last:
            return None
        return self.read(0.0)

    def read(self, timeout_s: float = 1.0) -> Frame:
        if self._t0_ns is None:
            raise CameraError("SimCamera.read: camera is not open (call open() first)")
        now = self.clock.now_ns()
        due = (now - self._t0_ns) // self.period_ns  # newest index whose time has come
        k = max(self._last + 1, due)
        while self.world.frame_dropped(k):
            self.world.dropped_frames += 1
            k += 1
        t_k = self._t0_ns + k * self.period_ns
        if t_k > now:
            if (t_k - now) * 1e-9 > timeout_s:
                raise CameraError(f"SimCamera: no frame within {timeout_s} s")
            self.clock.sleep_until_ns(t_k)
        self.skipped_frames += max(0, due - (self._last + 1)) if due > self._last + 1 else 0
        self._last = k
        t_s = (t_k - self._t0_ns) * 1e-9
        color, depth = self.world.render(t_s, k)
        imu = self.world.imu_between(self._last_t, t_s)  # the D455's motion samples since the last frame
        self._last_t = t_s
        self.frames_delivered += 1
        return Frame(index=k, timestamp_s=t_s, color=color, depth=depth, intrinsics=self.intrinsics,
                     host_time_s=self.clock.now_ns() * 1e-9, imu=imu)
