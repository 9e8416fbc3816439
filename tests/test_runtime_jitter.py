"""Jitter hygiene: each measure optional, each outcome reported; idle collection."""

from __future__ import annotations

import gc
import os
import threading
import weakref
from types import SimpleNamespace

import pytest

from rt.runtime.jitter import (
    IdleCollector,
    apply_cpu_affinity,
    apply_gc_freeze,
    apply_jitter_settings,
    apply_sched_fifo,
    malloc_trim_fn,
    release_gc_freeze,
)


def test_off_settings_report_off():
    cfg = SimpleNamespace(gc_freeze=False, cpu_affinity=[], sched_fifo=False, sched_priority=10)
    assert apply_jitter_settings(cfg) == {"cpu_affinity": "off", "sched_fifo": "off", "gc_freeze": "off"}


def test_cpu_affinity_is_applied_and_bad_cpu_fails():
    current = sorted(os.sched_getaffinity(0))
    try:
        one = current[-1]
        assert apply_cpu_affinity([one]).startswith("applied")
        assert os.sched_getaffinity(0) == {one}  # what was reported is what the kernel holds
        assert apply_cpu_affinity(current).startswith("applied")
        assert os.sched_getaffinity(0) == set(current)
        assert apply_cpu_affinity([100000]).startswith("failed")
        assert os.sched_getaffinity(0) == set(current)  # a failure changes nothing
    finally:
        os.sched_setaffinity(0, current)


def _fifo_permitted() -> bool:
    """Whether this process may set SCHED_FIFO at all (probed in a throw-away thread)."""
    got: list[bool] = []

    def probe() -> None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
            got.append(True)
        except PermissionError:
            got.append(False)

    t = threading.Thread(target=probe)
    t.start()
    t.join()
    return got[0]


def test_sched_fifo_outcome_is_the_threads_real_policy():
    """The reported outcome matches the kernel's view of the calling thread (and only of
    it: the main thread keeps its policy); which outcome depends on the machine's rights,
    probed independently."""
    if not hasattr(os, "SCHED_FIFO"):
        assert apply_sched_fifo(True, 1) == "unsupported on this OS"
        return
    main_policy = os.sched_getscheduler(0)
    seen: list[tuple[str, int, int]] = []

    def run() -> None:
        msg = apply_sched_fifo(True, 3)
        seen.append((msg, os.sched_getscheduler(0), os.sched_getparam(0).sched_priority))

    t = threading.Thread(target=run)
    t.start()
    t.join()
    msg, policy, prio = seen[0]
    if _fifo_permitted():
        assert msg == "applied SCHED_FIFO priority 3 (loop thread)", msg
        assert policy == os.SCHED_FIFO and prio == 3
    else:
        assert msg.startswith("not permitted"), msg
        assert policy == os.SCHED_OTHER
    assert os.sched_getscheduler(0) == main_policy  # per thread, not the process
    assert apply_sched_fifo(False, 3) == "off"


def test_gc_freeze_and_idle_collection():
    try:
        msg = apply_gc_freeze(True)
        assert msg.startswith("applied") and not gc.isenabled()
        collector = IdleCollector(young_min_slack_ns=1_000_000, mid_every_s=0.0, mid_min_slack_ns=10_000_000)
        _ = [[i] for i in range(1000)]  # make some garbage-tracked objects
        collector(500_000)  # too little slack: nothing
        assert collector.young == 0 and collector.mid == 0
        collector(20_000_000)  # enough for a generation-1 collection
        assert collector.mid == 1 and collector.full == 0  # never a full collection in slack
        _ = [[i] for i in range(1000)]
        collector.mid_every_ns = 10**15
        collector(5_000_000)
        assert collector.young == 1
        # a cycle that became garbage in generation 2 is only reclaimed between trials
        holder = _Holder()
        ref = weakref.ref(holder)
        gc.collect(1)  # survivors of generations 0-1 move to generation 2
        del holder
        collector.mid_every_ns = 0
        collector(20_000_000)  # generations 0-1 only
        assert collector.mid == 2 and ref() is not None
        collector.between_trials()
        assert collector.full == 1 and ref() is None
        assert set(collector.summary()) == {"young_collections", "mid_collections", "full_collections",
                                            "max_collect_ms", "max_full_ms", "malloc_trims", "max_trim_ms"}
        assert collector.summary()["malloc_trims"] == (1 if malloc_trim_fn() is not None else "unavailable (not glibc)")
    finally:
        release_gc_freeze()
    assert gc.isenabled()


class _Holder:
    def __init__(self) -> None:
        self.me = self  # a reference cycle


def test_malloc_trim_returns_freed_heap_memory_to_the_os():
    trim = malloc_trim_fn()
    if trim is None:
        pytest.skip("not glibc: no malloc_trim")

    def rss_kb() -> int:
        for line in open("/proc/self/status"):
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
        raise AssertionError("no VmRSS")

    trim(0)
    # many small blocks (below the mmap threshold: they live in the heap), touched, freed
    blocks = [bytearray(b"x" * 2000) for _ in range(40_000)]  # ~80 MB
    del blocks[::2]  # holes all over the heap: plain free() cannot shrink it
    grown = rss_kb()
    blocks.clear()
    kept = rss_kb()
    assert trim(0) == 1  # memory was released
    assert rss_kb() < kept - 10_000 and rss_kb() < grown - 20_000
