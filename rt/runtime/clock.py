"""Clocks for the real-time loop: one interface, two implementations.

``MonotonicClock`` reads ``time.monotonic_ns`` and sleeps until *absolute* deadlines, so a
loop that schedules ``t0 + k * period`` never accumulates drift. ``SimClock`` is the
injectable clock of the SIL world: time only moves when someone sleeps or advances it, so a
``--fast`` run goes as fast as the CPU allows and gives the same result for the same seed.

All times are integer nanoseconds on the clock's own time base.
"""

from __future__ import annotations

import threading
import time
from typing import Protocol


class Clock(Protocol):
    """What the loop, the monitor and the hand thread need from a clock."""

    simulated: bool

    def now_ns(self) -> int:
        """Current time (ns)."""
        ...

    def sleep_until_ns(self, deadline_ns: int) -> None:
        """Return at (or just after) ``deadline_ns``; returns at once if it has passed."""
        ...

    def sleep_ns(self, duration_ns: int) -> None:
        """Sleep ``duration_ns`` from now (used by stall injection and pacing)."""
        ...


class MonotonicClock:
    """The host's monotonic clock (``CLOCK_MONOTONIC``), never stepped by NTP.

    ``spin_ns`` > 0 busy-waits the last part of each sleep for sub-100 µs wake-up
    accuracy; the default 0 relies on the kernel's high-resolution timers (typically
    50-100 µs late) and leaves the CPU to the other threads.
    """

    simulated = False

    def __init__(self, spin_ns: int = 0) -> None:
        if spin_ns < 0:
            raise ValueError(f"spin_ns must be >= 0, got {spin_ns}")
        self.spin_ns = int(spin_ns)

    def now_ns(self) -> int:
        return time.monotonic_ns()

    def now_s(self) -> float:
        return time.monotonic_ns() * 1e-9

    def sleep_until_ns(self, deadline_ns: int) -> None:
        while True:
            remaining = deadline_ns - time.monotonic_ns()
            if remaining <= 0:
                return
            if remaining > self.spin_ns:
                # sleep toward the deadline; re-check because sleep may return early
                time.sleep((remaining - self.spin_ns) * 1e-9)
                if self.spin_ns == 0:
                    continue
            while time.monotonic_ns() < deadline_ns:
                pass
            return

    def sleep_ns(self, duration_ns: int) -> None:
        self.sleep_until_ns(time.monotonic_ns() + int(duration_ns))


class SimClock:
    """A simulated clock: time advances only through ``sleep_*`` and ``advance_ns``.

    Sleeping jumps the clock forward at once (no real waiting), so a fixed-rate loop
    driven by it runs as fast as its stages compute. Single-driver: one thread (the loop)
    moves time; other threads may read it. ``now_ns`` is safe to call from any thread.
    """

    simulated = True

    def __init__(self, start_ns: int = 0) -> None:
        if start_ns < 0:
            raise ValueError(f"start_ns must be >= 0, got {start_ns}")
        self._t = int(start_ns)
        self._lock = threading.Lock()

    def now_ns(self) -> int:
        return self._t

    def now_s(self) -> float:
        return self._t * 1e-9

    def advance_ns(self, duration_ns: int) -> int:
        if duration_ns < 0:
            raise ValueError(f"cannot move a clock backwards ({duration_ns} ns)")
        with self._lock:
            self._t += int(duration_ns)
            return self._t

    def sleep_until_ns(self, deadline_ns: int) -> None:
        with self._lock:
            if deadline_ns > self._t:
                self._t = int(deadline_ns)

    def sleep_ns(self, duration_ns: int) -> None:
        self.advance_ns(max(0, int(duration_ns)))


def make_clock(fast: bool) -> MonotonicClock | SimClock:
    """The clock a session uses: simulated for ``--fast``, the host's otherwise."""
    return SimClock() if fast else MonotonicClock()
