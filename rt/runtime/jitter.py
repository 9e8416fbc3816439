"""Jitter hygiene where the OS allows it; each measure optional and its outcome reported.

- ``gc_freeze``: after start-up (models loaded, kernels compiled, threads started),
  ``gc.freeze()`` moves every live object out of the collector's view and automatic
  collection is disabled; the loop then collects the young generations in idle slack
  (``IdleCollector``), never inside a budgeted stage, and the full collection runs between
  trials, when no deadline is running, followed by glibc's ``malloc_trim(0)``.
- ``cpu_affinity``: ``os.sched_setaffinity(0, cpus)`` pins the process.
- ``sched_fifo``: ``os.sched_setscheduler(0, SCHED_FIFO, priority)`` for the calling (loop)
  thread; needs CAP_SYS_NICE / root, otherwise reported as not permitted.

``apply_jitter_settings(loop_cfg, gc_freeze=True)`` returns {"gc_freeze", "cpu_affinity",
"sched_fifo"} each a short string ("applied ...", "off", "not permitted: ...", "failed:
...", "later: ..." when the caller freezes after start-up with ``apply_gc_freeze``).
"""

from __future__ import annotations

import ctypes
import gc
import os
import time
from collections.abc import Callable
from typing import Any


def malloc_trim_fn() -> Callable[[int], int] | None:
    """glibc's ``malloc_trim(pad)`` (via ctypes), or None where the C library has none."""
    try:
        fn = ctypes.CDLL(None).malloc_trim
    except (OSError, AttributeError):
        return None
    fn.argtypes = [ctypes.c_size_t]
    fn.restype = ctypes.c_int
    return fn


def apply_gc_freeze(enabled: bool) -> str:
    if not enabled:
        return "off"
    gc.collect()
    gc.freeze()
    gc.disable()
    return f"applied (frozen {gc.get_freeze_count()} objects; young-gen collection in idle slack)"


def release_gc_freeze() -> None:
    gc.unfreeze()
    gc.enable()


def apply_cpu_affinity(cpus: list[int]) -> str:
    if not cpus:
        return "off"
    if not hasattr(os, "sched_setaffinity"):
        return "unsupported on this OS"
    try:
        os.sched_setaffinity(0, {int(c) for c in cpus})
    except (OSError, ValueError) as exc:
        return f"failed: {exc} (cpus {cpus}, available {sorted(os.sched_getaffinity(0))})"
    return f"applied {sorted(os.sched_getaffinity(0))}"


def apply_sched_fifo(enabled: bool, priority: int) -> str:
    if not enabled:
        return "off"
    if not hasattr(os, "SCHED_FIFO"):
        return "unsupported on this OS"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
    except PermissionError as exc:
        return f"not permitted: {exc} (needs CAP_SYS_NICE or an rtprio limit)"
    except OSError as exc:
        return f"failed: {exc}"
    return f"applied SCHED_FIFO priority {priority} (loop thread)"


def apply_jitter_settings(loop_cfg: Any, gc_freeze: bool = True) -> dict[str, str]:
    """Apply the [loop] jitter settings in the calling (loop) thread; report each outcome.
    ``gc_freeze=False``: leave the freeze to the caller (after its start-up)."""
    enabled = bool(getattr(loop_cfg, "gc_freeze", False))
    return {
        "cpu_affinity": apply_cpu_affinity(list(getattr(loop_cfg, "cpu_affinity", []))),
        "sched_fifo": apply_sched_fifo(bool(getattr(loop_cfg, "sched_fifo", False)), int(getattr(loop_cfg, "sched_priority", 10))),
        "gc_freeze": apply_gc_freeze(enabled) if gc_freeze or not enabled else "later: after start-up",
    }


class IdleCollector:
    """Collect garbage in the loop's idle slack (only when automatic GC is off).

    In slack: generation 0 with at least ``young_min_slack_ns``; generations 0-1 at most every
    ``mid_every_s`` with at least ``mid_min_slack_ns``. ``between_trials()``: a full
    collection, outside any deadline. Records the longest collection of each kind
    (``max_collect_ms`` is the longest one inside the loop's slack).
    """

    def __init__(
        self,
        young_min_slack_ns: int = 3_000_000,
        mid_every_s: float = 1.0,
        mid_min_slack_ns: int = 8_000_000,
    ) -> None:
        self.young_min_slack_ns = int(young_min_slack_ns)
        self.mid_every_ns = int(mid_every_s * 1e9)
        self.mid_min_slack_ns = int(mid_min_slack_ns)
        self.young = 0
        self.mid = 0
        self.full = 0
        self.max_ns = 0
        self.max_full_ns = 0
        self._last_mid = time.monotonic_ns()
        self._trim = malloc_trim_fn()
        self.trims = 0
        self.max_trim_ns = 0

    def __call__(self, slack_ns: int) -> None:
        if gc.isenabled() or slack_ns < self.young_min_slack_ns:
            return
        t = time.monotonic_ns()
        if slack_ns >= self.mid_min_slack_ns and t - self._last_mid >= self.mid_every_ns:
            gc.collect(1)
            self._last_mid = time.monotonic_ns()
            self.mid += 1
        elif gc.get_count()[0] > 0:
            gc.collect(0)
            self.young += 1
        else:
            return
        self.max_ns = max(self.max_ns, time.monotonic_ns() - t)

    def between_trials(self) -> None:
        """A full collection while no deadline runs (between trials), then ``malloc_trim``:
        the free memory of every malloc arena goes back to the OS, so the allocation churn
        of the threads (per-trial arrays, numpy temporaries) cannot creep up the RSS."""
        if not gc.isenabled():
            t = time.monotonic_ns()
            gc.collect(2)
            self.full += 1
            self.max_full_ns = max(self.max_full_ns, time.monotonic_ns() - t)
        if self._trim is not None:
            t = time.monotonic_ns()
            self._trim(0)
            self.trims += 1
            self.max_trim_ns = max(self.max_trim_ns, time.monotonic_ns() - t)

    def summary(self) -> dict:
        return {"young_collections": self.young, "mid_collections": self.mid, "full_collections": self.full,
                "max_collect_ms": round(self.max_ns * 1e-6, 3), "max_full_ms": round(self.max_full_ns * 1e-6, 3),
                "malloc_trims": self.trims if self._trim is not None else "unavailable (not glibc)",
                "max_trim_ms": round(self.max_trim_ns * 1e-6, 3)}
