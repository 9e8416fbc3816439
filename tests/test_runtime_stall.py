"""Stall injection through a loop wired like the session's (camera -> work -> command -> hand):
the monitor counts the misses, the degrade policy acts in order, the hand never receives a
command computed from a frame older than the budget."""

from __future__ import annotations

import numpy as np

from rt.runtime.clock import SimClock
from rt.runtime.deadline import DeadlineMonitor, Level
from rt.runtime.events import EventLog
from rt.runtime.hand_io import HandCommand, HandIO
from rt.runtime.loop import FixedRateLoop, Stage, StallInjector
from tests.test_runtime_hand_io import FakeHand

RATE = 30
LEAD_NS = 5_000_000  # camera capture this long before the slot


def _pipeline(stall_ms: float, every: int, max_misses: int = 5, frames: int = 60):
    clock = SimClock()
    events = EventLog()
    names = ["acquire", "work", "telemetry", "command", "hand"]
    period = int(round(1e9 / RATE))
    mon = DeadlineMonitor(period, 2_000_000, names, max_consecutive_misses=max_misses, events=events)
    hand = FakeHand(clock)
    io = HandIO(hand, clock, max_age_ns=mon.budget_ns, events=events, lockstep=True)
    state = {"frame_t": 0, "seq": 0, "posted_from": []}
    telemetry: list[int] = []

    def acquire(ctx):
        state["frame_t"] = ctx.deadline_ns - LEAD_NS
        clock.advance_ns(1_000_000)

    def work(ctx):
        clock.advance_ns(3_000_000)

    def command(ctx):
        if ctx.level >= Level.SAFE_STOP:
            return
        if mon.command_allowed(state["frame_t"], clock.now_ns(), ctx.n):
            state["seq"] += 1
            io.post(HandCommand(np.full(6, 0.1), state["frame_t"], clock.now_ns(), state["seq"], frame=ctx.n))
            state["posted_from"].append(ctx.n)

    def hand_stage(ctx):
        io.cycle()

    stages = [
        Stage("acquire", acquire),
        Stage("work", work),
        Stage("telemetry", lambda ctx: telemetry.append(ctx.n), optional=True),
        Stage("command", command),
        Stage("hand", hand_stage),
    ]
    stall = StallInjector("work", int(stall_ms * 1e6), every)
    loop = FixedRateLoop(clock, RATE, stages, monitor=mon, stall=stall)
    loop.run(max_frames=frames)
    return loop, mon, io, hand, events, state, telemetry


def test_isolated_stalls_are_counted_skip_optional_then_recover():
    loop, mon, io, hand, events, state, telemetry = _pipeline(stall_ms=45, every=10)
    assert loop.stall.injected == 6
    assert mon.misses == 6  # every stalled frame misses, no other
    assert mon.summary()["misses_by_stage"] == {"work": 6}
    missed = np.flatnonzero(loop.times.missed[: loop.frames])
    assert missed.tolist() == [9, 19, 29, 39, 49, 59]
    # the frame after each miss ran degraded: telemetry (optional) skipped
    for m in missed[:-1]:
        assert m + 1 not in telemetry
    assert events.kinds().count("degrade.skip_optional") == 6
    assert "degrade.hold" not in events.kinds()
    # the stalled frames' commands were refused: computed from frames older than the budget
    assert set(missed.tolist()).isdisjoint(state["posted_from"])
    assert mon.stale_refused == 6
    _assert_never_stale(io, hand, mon)


def test_consecutive_stalls_hold_then_safe_stop_in_order():
    loop, mon, io, hand, events, state, telemetry = _pipeline(stall_ms=45, every=1, max_misses=4, frames=10)
    degrade = [e for e in events.events() if e.kind.startswith("degrade.")]
    assert [e.kind for e in degrade] == ["degrade.skip_optional", "degrade.hold", "degrade.safe_stop"]
    assert [e.frame for e in degrade] == [0, 1, 3]
    assert mon.level == Level.SAFE_STOP and mon.misses == loop.frames
    # nothing was posted after the hold step began
    assert all(n < 1 for n in state["posted_from"])
    _assert_never_stale(io, hand, mon)


def _assert_never_stale(io: HandIO, hand: FakeHand, mon: DeadlineMonitor) -> None:
    w = io.written()
    ages = w["write_ns"] - w["frame_ns"]
    assert len(hand.received) == io.writes
    assert (ages <= mon.budget_ns).all()


def test_same_seed_same_result():
    a = _pipeline(stall_ms=45, every=7)
    b = _pipeline(stall_ms=45, every=7)
    assert a[0].times.stage_ns.tolist() == b[0].times.stage_ns.tolist()
    assert a[4].kinds() == b[4].kinds()
