"""DeadlineMonitor: misses, blame per stage, degrade order, recovery, stale-frame gate."""

from __future__ import annotations

import numpy as np
import pytest

from rt.runtime.deadline import DeadlineMonitor, Level
from rt.runtime.events import EventLog

P = 33_333_333
M = 2_000_000


def _frame(mon: DeadlineMonitor, n: int, stage_ns: list[int], late_ns: int = 0) -> bool:
    deadline = n * P
    mon.start_frame(n, deadline, deadline + late_ns)
    return mon.end_frame(n, deadline, deadline + late_ns + sum(stage_ns), np.array(stage_ns))


def test_budget_is_period_minus_margin_and_misses_are_counted():
    mon = DeadlineMonitor(P, M, ["a", "b"])
    assert mon.budget_ns == P - M
    assert not _frame(mon, 0, [10_000_000, 21_333_333])  # exactly the budget: on time
    assert _frame(mon, 1, [10_000_000, 21_333_334])
    assert mon.misses == 1 and mon.frames == 2
    assert mon.summary()["misses_by_stage"] == {"b": 1}


def test_late_start_is_blamed_when_it_dominates():
    mon = DeadlineMonitor(P, M, ["a"])
    assert _frame(mon, 0, [1_000_000], late_ns=40_000_000)
    assert mon.summary()["misses_by_stage"] == {"late_start": 1}


def test_degrade_policy_steps_in_order_each_logged_then_safe_stop_latches():
    log = EventLog()
    mon = DeadlineMonitor(P, M, ["work"], max_consecutive_misses=4, events=log)
    levels = []
    for n in range(6):
        _frame(mon, n, [40_000_000])
        levels.append(mon.level)
    assert levels == [Level.SKIP_OPTIONAL, Level.HOLD, Level.HOLD, Level.SAFE_STOP, Level.SAFE_STOP, Level.SAFE_STOP]
    assert log.kinds() == ["degrade.skip_optional", "degrade.hold", "degrade.safe_stop"]
    assert [e.frame for e in log.events()] == [0, 1, 3]
    assert log.events()[2].detail["consecutive_misses"] == 4
    # on-time frames do not leave a safe stop; only rearm() does
    for n in range(6, 12):
        _frame(mon, n, [1_000_000])
    assert mon.level == Level.SAFE_STOP and mon.safe_stops == 1
    mon.rearm(0)
    assert mon.level == Level.NORMAL and log.kinds()[-1] == "degrade.rearm"


def test_levels_recover_after_on_time_frames():
    log = EventLog()
    mon = DeadlineMonitor(P, M, ["work"], max_consecutive_misses=10, recover_frames=3, events=log)
    _frame(mon, 0, [40_000_000])
    _frame(mon, 1, [40_000_000])
    assert mon.level == Level.HOLD
    _frame(mon, 2, [1_000_000])
    _frame(mon, 3, [1_000_000])
    assert mon.level == Level.HOLD
    _frame(mon, 4, [1_000_000])
    assert mon.level == Level.NORMAL
    assert log.kinds() == ["degrade.skip_optional", "degrade.hold", "degrade.recover"]
    # a new miss starts again from step 1
    _frame(mon, 5, [40_000_000])
    assert mon.level == Level.SKIP_OPTIONAL and mon.max_consecutive == 2


def test_one_allowed_miss_still_walks_every_step_in_order():
    log = EventLog()
    mon = DeadlineMonitor(P, M, ["work"], max_consecutive_misses=1, events=log)
    _frame(mon, 0, [40_000_000])
    assert mon.level == Level.SAFE_STOP
    assert log.kinds() == ["degrade.skip_optional", "degrade.hold", "degrade.safe_stop"]


def test_command_gate_refuses_stale_frames_and_holds():
    log = EventLog()
    mon = DeadlineMonitor(P, M, ["work"], events=log)
    assert mon.command_allowed(frame_time_ns=0, now_ns=P - M)
    assert not mon.command_allowed(frame_time_ns=0, now_ns=P - M + 1)
    assert mon.stale_refused == 1 and log.kinds() == ["stale_frame"]
    _frame(mon, 0, [40_000_000])
    _frame(mon, 1, [40_000_000])
    assert mon.level == Level.HOLD
    assert not mon.command_allowed(frame_time_ns=10, now_ns=11)
    assert mon.hold_refused == 1


def test_invalid_parameters():
    with pytest.raises(ValueError):
        DeadlineMonitor(P, P, ["a"])
    with pytest.raises(ValueError):
        DeadlineMonitor(0, 0, ["a"])
    with pytest.raises(ValueError):
        DeadlineMonitor(P, M, ["a"], max_consecutive_misses=0)
