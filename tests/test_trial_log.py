"""Bounded session logs: rt.runtime.trial_log.TrialLog and EventLog's sink."""

from __future__ import annotations

import json
import math
import tracemalloc

import numpy as np
import pytest

from rt.errors import ProsthandError
from rt.runtime.events import EventLog
from rt.runtime.trial_log import TrialLog


def _record(i: int, **kw) -> dict:
    rng = np.random.default_rng(i)
    rec = {"index": i, "object": "cup", "intended": "cup", "decided": "cup" if i % 4 else "mouse",
           "success": bool(i % 3), "outcome": "grasp_done", "duration_s": 2.5 + 0.1 * (i % 7),
           "r2": float(rng.uniform(-1, 1)), "rmse_deg": float(rng.uniform(1, 9)),
           "r2_per_dof": [float(x) for x in rng.uniform(-1, 1, 6)], "objects": [{"id": "cup", "xyz": [0.1, 0.2, 0.5]}]}
    rec.update(kw)
    return rec


def test_every_trial_is_on_disk_as_it_ends_and_the_summary_covers_all(tmp_path):
    log = TrialLog(tmp_path / "rep" / "trials.jsonl", keep=1)
    recs = [_record(i) for i in range(7)]
    for k, r in enumerate(recs):
        log.add(r)
        # on disk before the next trial starts (a session that dies keeps what it finished)
        assert len((tmp_path / "rep" / "trials.jsonl").read_text().splitlines()) == k + 1
    assert log.records() == recs
    s = log.summary()
    r2 = [r["r2"] for r in recs]
    assert s["trials"] == 7
    assert s["successes"] == sum(r["success"] for r in recs)
    assert s["success_rate"] == pytest.approx(np.mean([r["success"] for r in recs]))
    assert s["intent_accuracy"] == pytest.approx(np.mean([r["decided"] == r["intended"] for r in recs]))
    assert s["r2_mean"] == pytest.approx(np.mean(r2)) and s["r2_median"] == pytest.approx(np.median(r2))
    assert s["rmse_deg_mean"] == pytest.approx(np.mean([r["rmse_deg"] for r in recs]))
    durs = [r["duration_s"] for r in recs]
    assert s["duration_s_mean"] == pytest.approx(np.mean(durs)) and s["duration_s_std"] == pytest.approx(np.std(durs))
    log.close()
    assert log.records() == recs  # still readable after the session closed it


def test_without_a_file_the_last_records_are_held_and_the_rest_counted():
    log = TrialLog(None, keep=2)
    recs = [_record(i) for i in range(6)]
    for r in recs:
        log.add(r)
    assert log.records() == recs[-2:] and log.dropped == 4
    assert log.summary()["trials"] == 6
    assert log.summary()["r2_median"] == pytest.approx(np.median([r["r2"] for r in recs]))


def test_unset_values_stay_out_of_the_summary_and_nan_is_written_as_null(tmp_path):
    log = TrialLog(tmp_path / "trials.jsonl")
    log.add(_record(0, r2=float("nan"), rmse_deg=None, success=None, intended=None, duration_s=None,
                    r2_per_dof=[float("inf"), 0.5]))
    s = log.summary()
    assert s["r2_mean"] is None and s["success_rate"] is None and s["intent_accuracy"] is None
    assert s["duration_s_mean"] is None and s["duration_s_std"] is None
    back = json.loads((tmp_path / "trials.jsonl").read_text())  # strict JSON: no NaN
    assert back["r2"] is None and back["r2_per_dof"] == [None, 0.5]


def test_an_unwritable_report_folder_is_named_before_the_session_starts(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(ProsthandError, match="report folder .*file.*trials.jsonl"):
        TrialLog(blocker / "trials.jsonl")
    with pytest.raises(ProsthandError, match="event log .*events.jsonl"):
        EventLog(sink=blocker / "events.jsonl")


def test_the_event_sink_gets_every_event_while_memory_holds_the_bound(tmp_path):
    log = EventLog(capacity=10, sink=tmp_path / "events.jsonl", max_pending=50)
    for i in range(40):
        log.log(i * 1_000_000, "trial.reach" if i % 2 else "hand.fault", frame=i, value=np.float64(i) / 2)
        if i % 10 == 9:
            assert log.flush() == 10
    assert len(log) == 10 and log.dropped == 30
    for _ in range(60):  # more than max_pending between two flushes
        log.log(0, "storm")
    log.close()
    lines = [json.loads(x) for x in (tmp_path / "events.jsonl").read_text().splitlines()]
    assert len(lines) == 40 + 50 and log.sink_dropped == 10
    assert lines[3] == {"t_s": 0.003, "kind": "trial.reach", "frame": 3, "value": 1.5}
    assert log.count("storm") == 60  # the counts stay exact


def _growth_after_fill(step, fill: int, more: int) -> int:
    """Python heap growth (bytes) over ``more`` steps after ``fill`` steps."""
    tracemalloc.start()  # before the fill: objects it made and later frees count as freed
    try:
        for i in range(fill):
            step(i)
        base = tracemalloc.get_traced_memory()[0]
        for i in range(fill, fill + more):
            step(i)
        return tracemalloc.get_traced_memory()[0] - base
    finally:
        tracemalloc.stop()


def test_memory_stays_flat_over_thousands_of_trials(tmp_path):
    """A long session: after the bounded structures filled, 2000 more trials with ~17 events
    each (the SIL's rate) grow the heap by the summary's one float per trial, no more."""
    events = EventLog(capacity=400, sink=tmp_path / "events.jsonl")
    trials = TrialLog(tmp_path / "trials.jsonl", keep=1)

    def trial(i: int) -> None:
        for k in range(17):
            events.log(i * 10**9 + k, "control.state", frame=i * 100 + k, old="INTENT", new="GRASPING", d_m=0.1 * k)
        events.flush()
        trials.add(_record(i))

    grown = _growth_after_fill(trial, fill=400, more=2000)
    assert grown < 2000 * 8 * 1.25 + 4096, f"{grown} bytes over 2000 trials"
    trials.close()
    events.close()
    assert len((tmp_path / "trials.jsonl").read_text().splitlines()) == 2400
    assert math.isclose(trials.summary()["trials"], 2400)
