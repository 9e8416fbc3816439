"""rt.runtime.events.EventLog: bounded to the first and the last events, counts every event."""

from __future__ import annotations

import threading

from rt.runtime.events import EventLog
from rt.session import events_summary


def test_keeps_the_first_and_the_last_events_and_counts_all() -> None:
    log = EventLog(capacity=10)
    for i in range(100):
        log.log(i, "a" if i % 2 else "b", frame=i)
    held = [e.frame for e in log.events()]
    assert held == [0, 1, 2, 3, 4, 95, 96, 97, 98, 99]  # start-up and the latest, in order
    assert len(log) == 10 and log.dropped == 90
    assert log.count("a") == 50 and log.count("b") == 50 and log.counts() == {"a": 50, "b": 50}
    assert [e.frame for e in log.events("a")] == [1, 3, 95, 97, 99]


def test_small_logs_keep_everything() -> None:
    log = EventLog(capacity=10)
    for i in range(7):
        log.log(i, "x", frame=i)
    assert [e.frame for e in log.events()] == list(range(7)) and log.dropped == 0


def test_threads_lose_no_count() -> None:
    log = EventLog(capacity=50)

    def work() -> None:
        for i in range(1000):
            log.log(i, "t")

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert log.count("t") == 4000 and len(log) == 50 and log.dropped == 3950


def test_report_summary_counts_every_event_and_shows_first_and_last() -> None:
    log = EventLog(capacity=1000)
    for i in range(3000):
        log.log(i, "k", frame=i)
    s = events_summary(log, keep=400)
    assert s["counts"] == {"k": 3000} and s["kept"] == 400 and s["dropped"] == 2600
    assert s["log"][0]["frame"] == 0 and s["log"][-1]["frame"] == 2999
