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


def _late_io(supersede: bool = True, write_est_ms: float = 6.5, period_ms: float = 11.0) -> tuple[HandIO, SimClock]:
    clock = SimClock()
    io = HandIO(FakeHand(clock), clock, max_age_ns=10**9, lockstep=True, supersede=supersede,
                period_ns=int(period_ms * 1e6))
    io._write_est_ns = write_est_ms * 1e6  # as measured by earlier writes
    return io, clock


def test_a_command_taken_too_late_to_write_before_the_next_is_superseded_by_it():
    io, clock = _late_io()
    clock.advance_ns(100_000_000)
    late = _cmd(1, clock.now_ns())
    io.mailbox.post(late)
    assert io.mailbox.take(0.0) is late
    clock.advance_ns(6_000_000)  # the thread was reading back for 6 ms: 5 ms left < a 6.5 ms write
    newer = _cmd(2, clock.now_ns())
    io.mailbox.post(newer)  # the loop's next command is already there
    assert io._freshest(late) is newer
    assert io.superseded == 1 and io.stats()["superseded"] == 1


def test_a_command_in_time_or_with_supersede_off_is_written_as_it_is():
    io, clock = _late_io()
    clock.advance_ns(100_000_000)
    cmd = _cmd(1, clock.now_ns())
    clock.advance_ns(1_000_000)  # 10 ms left before the next post: the write fits
    io.mailbox.post(_cmd(2, clock.now_ns()))
    assert io._freshest(cmd) is cmd
    off, clock2 = _late_io(supersede=False)
    clock2.advance_ns(100_000_000)
    cmd2 = _cmd(1, clock2.now_ns())
    clock2.advance_ns(6_000_000)
    off.mailbox.post(_cmd(2, clock2.now_ns()))
    assert off._freshest(cmd2) is cmd2 and off.superseded == 0
    # a write longer than the interval between posts cannot fit anyway: never held back
    slow, clock3 = _late_io(write_est_ms=12.0)
    clock3.advance_ns(100_000_000)
    cmd3 = _cmd(1, clock3.now_ns())
    clock3.advance_ns(6_000_000)
    slow.mailbox.post(_cmd(2, clock3.now_ns()))
    assert slow._freshest(cmd3) is cmd3
    # safe poses are never superseded
    safe = _cmd(3, clock3.now_ns(), kind="safe_open")
    assert io._freshest(safe) is safe


def test_when_no_newer_command_comes_the_late_one_is_written_and_the_post_interval_is_the_mailboxs():
    io, clock = _late_io(period_ms=2.0, write_est_ms=1.5)  # short waits: the test's wall time
    clock.advance_ns(100_000_000)
    late = _cmd(1, clock.now_ns())
    clock.advance_ns(1_000_000)  # 1 ms left < 1.5 ms
    assert io._freshest(late) is late and io.superseded == 0
    # a loop that posts every 22 ms (no new camera frame every tick): 6 ms late still fits
    io2, clock2 = _late_io()
    for i in range(30):
        io2.mailbox.post(_cmd(i, clock2.now_ns()))
        clock2.advance_ns(22_000_000)
    assert io2.mailbox.track_gap_ns == pytest.approx(22e6)
    cmd = _cmd(99, clock2.now_ns())
    io2.mailbox.post(cmd)
    io2.mailbox.take(0.0)
    clock2.advance_ns(6_000_000)
    io2.mailbox.post(_cmd(100, clock2.now_ns()))
    assert io2._freshest(cmd) is cmd


def test_command_path_and_data_age_logs():
    clock = SimClock()
    hand = FakeHand(clock)
    hand.write_delay_ns = 2_000_000
    io = HandIO(hand, clock, max_age_ns=10**9, lockstep=True)
    for i in range(3):
        t = clock.now_ns()
        clock.advance_ns(1_000_000)  # the loop posts 1 ms after the frame
        io.post(HandCommand(np.full(6, 0.1), frame_time_ns=t, created_ns=clock.now_ns(), seq=i, frame=i))
        io.cycle()
        clock.advance_ns(7_000_000)
    path = io.command_path_ms()
    assert np.allclose(path["to_post"], 1.0) and np.allclose(path["bus_wait"], 0.0) and np.allclose(path["write"], 2.0)
    age = io.command_data_age_ms()
    # between two writes 10 ms apart the age runs from 3 ms (write end - frame) to 13 ms
    assert age.min() == pytest.approx(3.0) and age.max() == pytest.approx(12.0) and len(age) == 20
