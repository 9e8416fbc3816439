"""Clocks and the fixed-rate loop's absolute-deadline scheduling (no drift)."""

from __future__ import annotations

import numpy as np
import pytest

from rt.runtime.clock import MonotonicClock, SimClock, make_clock
from rt.runtime.loop import FixedRateLoop, Stage


class OvershootClock(SimClock):
    """A simulated clock whose sleeps return late by a random 0..max_ns, like a real kernel."""

    def __init__(self, max_ns: int, seed: int) -> None:
        super().__init__()
        self.rng = np.random.default_rng(seed)
        self.max_ns = max_ns

    def sleep_until_ns(self, deadline_ns: int) -> None:
        super().sleep_until_ns(deadline_ns + int(self.rng.integers(0, self.max_ns)))


def test_simclock_moves_only_forward_and_only_when_asked():
    c = SimClock(5)
    assert c.now_ns() == 5
    c.sleep_until_ns(3)  # in the past: no change
    assert c.now_ns() == 5
    c.sleep_until_ns(100)
    assert c.now_ns() == 100
    c.sleep_ns(50)
    assert c.now_ns() == 150
    c.advance_ns(1)
    assert c.now_s() == pytest.approx(151e-9)
    with pytest.raises(ValueError):
        c.advance_ns(-1)
    assert c.simulated and not MonotonicClock.simulated
    assert isinstance(make_clock(True), SimClock)
    assert isinstance(make_clock(False), MonotonicClock)


def test_monotonic_clock_never_returns_before_the_deadline():
    c = MonotonicClock()
    for spin in (0, 200_000):
        c.spin_ns = spin
        for _ in range(5):
            deadline = c.now_ns() + 1_000_000
            c.sleep_until_ns(deadline)
            assert c.now_ns() >= deadline
    past = c.now_ns() - 10
    c.sleep_until_ns(past)  # returns at once
    with pytest.raises(ValueError):
        MonotonicClock(spin_ns=-1)


@pytest.mark.parametrize("rate", [30, 60, 90])
def test_loop_deadlines_do_not_drift_with_late_wakeups(rate):
    """Wake-ups late by up to 1 ms never accumulate: slot k always starts within 1 ms of
    t0 + k*period, over a simulated hour at 30 Hz (108000 frames at 30 Hz take < 2 s)."""
    clock = OvershootClock(max_ns=1_000_000, seed=rate)
    frames = rate * 3600 // 30  # same number of frames for each rate: 3600 s at 30 Hz
    loop = FixedRateLoop(clock, rate, [Stage("noop", lambda ctx: None)], capacity=1024)
    loop.start(t0_ns=1_000)
    loop.run(max_frames=frames)
    assert loop.frames == frames
    assert loop.skipped_slots == 0
    idx = loop.times.valid()
    lateness = loop.times.begin_ns[idx] - loop.times.deadline_ns[idx]
    assert lateness.min() >= 0 and lateness.max() < 1_000_000
    # the last slot's deadline is exactly on the integer grid
    assert loop.times.deadline_ns[idx[-1]] == 1_000 + (frames - 1) * loop.period_ns
    assert loop.times.slot[idx[-1]] == frames - 1


def test_period_is_integer_ns_of_the_rate():
    loop = FixedRateLoop(SimClock(), 30, [Stage("a", lambda ctx: None)])
    assert loop.period_ns == 33_333_333
    with pytest.raises(ValueError):
        FixedRateLoop(SimClock(), 0, [Stage("a", lambda ctx: None)])
    with pytest.raises(ValueError):
        FixedRateLoop(SimClock(), 30, [Stage("a", lambda ctx: None), Stage("a", lambda ctx: None)])
