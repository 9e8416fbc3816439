"""HandIO: newest-command mailbox, stale-command guard, bus errors as events, logs."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from firmware_bridge.errors import HandTimeoutError, HandValueError
from rt.runtime.clock import MonotonicClock, SimClock
from rt.runtime.hand_io import CommandMailbox, HandCommand, HandIO


class FakeHand:
    """Records what it receives; can fail on demand. Beside the real bridge, tests only."""

    def __init__(self, clock) -> None:
        self.clock = clock
        self.angles = np.zeros(6)
        self.received: list[tuple[int, np.ndarray]] = []
        self.fail_reads = 0
        self.reject_next = False
        self.write_delay_ns = 0

    def set_angles_rad(self, a6):
        if self.reject_next:
            self.reject_next = False
            raise HandValueError("angle out of range")
        if self.write_delay_ns and isinstance(self.clock, SimClock):
            self.clock.advance_ns(self.write_delay_ns)
        self.angles = np.array(a6, dtype=float)
        self.received.append((self.clock.now_ns(), self.angles.copy()))

    def read_angles_rad(self):
        if self.fail_reads > 0:
            self.fail_reads -= 1
            raise HandTimeoutError("hand 1 on /dev/fake: no answer")
        return self.angles.copy()

    def read_forces_n(self):
        return np.full(6, 0.5)

    def read_status(self):
        return "ok"

    def ping(self):
        return True


def _cmd(seq: int, t: int, kind: str = "track") -> HandCommand:
    return HandCommand(np.full(6, seq * 0.01), frame_time_ns=t, created_ns=t, seq=seq, kind=kind, frame=seq)


def test_mailbox_newest_wins():
    box = CommandMailbox()
    for i in range(5):
        box.post(_cmd(i, 0))
    got = box.take()
    assert got is not None and got.seq == 4
    assert box.take() is None
    assert box.posted == 5 and box.overwritten == 4


def test_mailbox_wakes_a_waiting_taker():
    box = CommandMailbox()
    out = []
    t = threading.Thread(target=lambda: out.append(box.take(timeout_s=5.0)))
    t.start()
    box.post(_cmd(7, 0))
    t.join(5.0)
    assert out and out[0].seq == 7


def test_lockstep_cycle_writes_newest_and_reads_back():
    clock = SimClock()
    hand = FakeHand(clock)
    io = HandIO(hand, clock, max_age_ns=31_000_000, lockstep=True)
    io.post(_cmd(1, 0))
    io.post(_cmd(2, 0))
    clock.advance_ns(5_000_000)
    io.cycle()
    assert len(hand.received) == 1 and hand.received[0][1][0] == pytest.approx(0.02)
    fb = io.feedback()
    assert fb.valid and fb.angles_rad[0] == pytest.approx(0.02) and fb.forces_n[0] == 0.5 and fb.status == "ok"
    assert io.frame_to_command_ms().tolist() == [5.0]
    st = io.stats()
    assert st["writes"] == 1 and st["overwritten"] == 1 and st["reads"] == 1


def test_stale_track_command_is_dropped_but_safe_poses_are_not():
    clock = SimClock()
    hand = FakeHand(clock)
    io = HandIO(hand, clock, max_age_ns=31_000_000, lockstep=True)
    clock.advance_ns(40_000_000)
    io.post(_cmd(1, 0))  # computed from a frame 40 ms old
    io.cycle()
    assert hand.received == [] and io.stale_dropped == 1
    assert io.events.kinds() == ["hand.stale_dropped"]
    assert io.send_and_wait(_cmd(2, 0, kind="safe_open"))
    assert len(hand.received) == 1


def test_rejected_value_is_an_event_not_a_crash():
    clock = SimClock()
    hand = FakeHand(clock)
    hand.reject_next = True
    io = HandIO(hand, clock, max_age_ns=31_000_000, lockstep=True)
    io.post(_cmd(1, 0))
    io.cycle()
    assert io.rejected == 1 and io.events.kinds() == ["hand.command_rejected"]
    assert not io.faulted


def test_bus_errors_become_events_then_fault_then_recover():
    clock = SimClock()
    hand = FakeHand(clock)
    hand.fail_reads = 4
    io = HandIO(hand, clock, max_age_ns=31_000_000, lockstep=True, fault_after=3)
    for _ in range(4):
        io.cycle()
    assert io.faulted and io.feedback().faulted
    io.cycle()
    assert not io.faulted
    kinds = io.events.kinds()
    assert kinds.count("hand.bus_error") == 4
    assert kinds.index("hand.bus_fault") < kinds.index("hand.bus_recovered")
    assert io.stats()["errors"] == 4 and io.stats()["faults"] == 1


def test_thread_mode_writes_posted_commands_and_polls():
    clock = MonotonicClock()
    hand = FakeHand(clock)
    io = HandIO(hand, clock, max_age_ns=1_000_000_000, poll_s=0.005)
    with io:
        for i in range(3):
            assert io.send_and_wait(_cmd(i, clock.now_ns()), timeout_s=5.0)
        assert io.last_written_seq == 2
    assert io.writes >= 1 and io.r_count >= 1
    t, angles, forces = io.readbacks()
    assert len(t) == io.r_count and angles.shape == (io.r_count, 6)


def test_logs_are_rings():
    clock = SimClock()
    hand = FakeHand(clock)
    io = HandIO(hand, clock, max_age_ns=10**12, lockstep=True, log_capacity=4)
    for i in range(10):
        clock.advance_ns(1000)
        io.post(_cmd(i, clock.now_ns()))
        io.cycle()
    w = io.written()
    assert w["seq"].tolist() == [6, 7, 8, 9]
    t, _, _ = io.readbacks()
    assert (np.diff(t) > 0).all() and len(t) == 4


def test_unknown_kind_is_rejected():
    with pytest.raises(ValueError):
        HandCommand(np.zeros(6), 0, 0, kind="bogus")
