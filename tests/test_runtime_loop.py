"""FixedRateLoop: stage order, per-stage timing arrays, optional stages, skipped slots."""

from __future__ import annotations

import numpy as np
import pytest

from rt.runtime.clock import SimClock
from rt.runtime.deadline import DeadlineMonitor
from rt.runtime.loop import FixedRateLoop, Stage, StallInjector, percentiles


def _cost(clock: SimClock, ns: int, log: list, name: str):
    def fn(ctx):
        log.append((ctx.n, name))
        clock.advance_ns(ns)

    return fn


def test_stages_run_in_order_and_are_timed_per_frame():
    clock = SimClock()
    log: list = []
    stages = [
        Stage("acquire", _cost(clock, 1_000_000, log, "acquire")),
        Stage("marker", _cost(clock, 2_000_000, log, "marker")),
        Stage("telemetry", _cost(clock, 500_000, log, "telemetry"), optional=True),
    ]
    loop = FixedRateLoop(clock, 30, stages, capacity=8)
    loop.start(t0_ns=0)
    assert loop.run(max_frames=20) == 20
    assert [n for n, _ in log[:3]] == [0, 0, 0]
    assert [s for _, s in log[:3]] == ["acquire", "marker", "telemetry"]
    # ring of 8 keeps the last 8 frames, oldest first
    idx = loop.times.valid()
    assert list(loop.times.slot[idx]) == list(range(12, 20))
    assert (loop.times.stage_ns[idx] == np.array([1_000_000, 2_000_000, 500_000])).all()
    assert (loop.times.wall_ns[idx] >= 0).all()
    ms = loop.frame_ms()
    assert np.allclose(ms, 3.5)
    summary = loop.summary()
    assert summary["frames"] == 20 and summary["skipped_slots"] == 0
    assert summary["per_stage"]["marker"]["p99_ms"] == pytest.approx(2.0)


def test_ctx_stop_ends_the_loop_after_the_frame():
    clock = SimClock()

    def stopper(ctx):
        if ctx.n == 4:
            ctx.stop = True

    loop = FixedRateLoop(clock, 60, [Stage("s", stopper)])
    assert loop.run() == 5
    assert loop.run(max_frames=3) == 3  # a new run continues on the same grid
    assert loop.times.slot[7] == 7


def test_overrun_skips_missed_slots_and_counts_them():
    clock = SimClock()
    period = 33_333_333

    def slow(ctx):
        if ctx.n == 3:
            clock.advance_ns(int(2.5 * period))  # ends 2.5 periods after its deadline

    loop = FixedRateLoop(clock, 30, [Stage("slow", slow)])
    loop.start(t0_ns=0)
    loop.run(max_frames=6)
    slots = list(loop.times.slot[: loop.frames])
    assert slots == [0, 1, 2, 3, 6, 7]  # slots 4 and 5 started too late: skipped
    assert loop.skipped_slots == 2
    # every frame still starts on its own grid point
    assert (loop.times.begin_ns[:6] == loop.times.deadline_ns[:6]).all()


def test_small_overrun_within_tolerance_runs_the_next_slot_late():
    clock = SimClock()
    period = 33_333_333

    def slow(ctx):
        if ctx.n == 0:
            clock.advance_ns(period + 1_000_000)  # 1 ms into the next slot (< 10 % tolerance)

    loop = FixedRateLoop(clock, 30, [Stage("slow", slow)])
    loop.start(t0_ns=0)
    loop.run(max_frames=3)
    assert list(loop.times.slot[:3]) == [0, 1, 2]
    assert loop.skipped_slots == 0 and loop.late_starts == 1


def test_optional_stages_skipped_while_degraded():
    clock = SimClock()
    ran: list[int] = []
    mon = DeadlineMonitor(33_333_333, 2_000_000, ["work", "telemetry"], max_consecutive_misses=50)
    stall = StallInjector("work", 40_000_000, every=5)
    loop = FixedRateLoop(
        clock, 30, [Stage("work", lambda ctx: None), Stage("telemetry", lambda ctx: ran.append(ctx.n), optional=True)],
        monitor=mon, stall=stall,
    )
    loop.run(max_frames=10)
    assert stall.injected == 2  # frames 4 and 9
    assert 5 not in ran  # the frame after the miss skipped telemetry
    assert loop.times.stage_ns[5, 1] == -1
    assert mon.misses == 2


def test_idle_hook_gets_the_slack_before_each_frame():
    clock = SimClock()
    slacks: list[int] = []
    loop = FixedRateLoop(clock, 30, [Stage("w", lambda ctx: clock.advance_ns(3_000_000))], idle=slacks.append)
    loop.start(t0_ns=10_000_000)
    loop.run(max_frames=3)
    assert slacks == [10_000_000, 33_333_333 - 3_000_000, 33_333_333 - 3_000_000]


def test_stall_injector_validates():
    with pytest.raises(ValueError):
        StallInjector("x", 0, 1)
    with pytest.raises(ValueError):
        StallInjector("x", 10, 0)
    with pytest.raises(ValueError):
        FixedRateLoop(SimClock(), 30, [Stage("a", lambda c: None)], stall=StallInjector("b", 10, 1))


def test_percentiles_of_empty_and_known_samples():
    assert percentiles(np.array([]))["n"] == 0
    p = percentiles(np.arange(1, 101, dtype=float))
    assert p["max_ms"] == 100 and p["p50_ms"] == pytest.approx(50.5)
