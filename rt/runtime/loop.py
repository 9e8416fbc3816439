"""Fixed-rate loop on absolute deadlines with per-stage timing of every frame.

Slot ``k`` is scheduled at ``deadline_k = t0_ns + k * period_ns`` (integer nanoseconds, so
no drift accumulates over hours). A frame runs its stages in order; when it overruns past
the start of the next slot(s) by more than ``late_start_tolerance_ns``, those slots are
*skipped* and counted (``skipped_slots``), and the loop resumes on the grid.

Timing: every frame writes into preallocated arrays (``FrameTimes``): slot, deadline,
begin, end, and per stage both the loop-clock duration (``stage_ns``; what the deadline
monitor judges) and the host ``perf_counter_ns`` duration (``wall_ns``; the real compute
cost, meaningful also under a ``SimClock``). ``-1`` marks a skipped stage. The arrays are a
ring of ``capacity`` frames; the counters are for the whole run.

Between frames, with the slack left before the next deadline, the loop calls ``idle(slack_ns)``
(garbage collection, watchdog ping, status line) - never inside a budgeted stage.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rt.runtime.clock import Clock
from rt.runtime.deadline import DeadlineMonitor, Level
from rt.runtime.prealloc import committed

SUPPORTED_RATES_HZ = (30, 60, 90)


@dataclass(frozen=True)
class Stage:
    """One step of a frame. ``optional`` stages are the first dropped under overload."""

    name: str
    fn: Callable[[FrameContext], None]
    optional: bool = False


class FrameContext:
    """Reused for every frame (no per-frame allocation)."""

    __slots__ = ("n", "slot", "deadline_ns", "begin_ns", "budget_end_ns", "level", "stop")

    def __init__(self) -> None:
        self.n = 0  # frames run so far (0-based index of this frame)
        self.slot = 0  # grid slot k of this frame
        self.deadline_ns = 0
        self.begin_ns = 0
        self.budget_end_ns = 0
        self.level = Level.NORMAL
        self.stop = False  # a stage sets this to end the loop after this frame


class FrameTimes:
    """Preallocated per-frame timing ring."""

    def __init__(self, capacity: int, n_stages: int) -> None:
        self.capacity = int(capacity)
        self.slot = committed(capacity, dtype=np.int64)
        self.deadline_ns = committed(capacity, dtype=np.int64)
        self.begin_ns = committed(capacity, dtype=np.int64)
        self.end_ns = committed(capacity, dtype=np.int64)
        self.stage_ns = np.full((capacity, n_stages), -1, dtype=np.int64)
        self.wall_ns = np.full((capacity, n_stages), -1, dtype=np.int64)
        self.missed = committed(capacity, dtype=np.bool_)
        self.count = 0  # frames written in total

    def valid(self) -> slice | np.ndarray:
        """Indices of the frames held, oldest first."""
        if self.count <= self.capacity:
            return np.arange(self.count)
        start = self.count % self.capacity
        return np.concatenate([np.arange(start, self.capacity), np.arange(0, start)])


class StallInjector:
    """Sleep ``stall_ns`` on the loop clock inside ``stage`` on every ``every``-th frame
    (frames ``every-1, 2*every-1, ...``) - a fake slow stage for tests and ``--inject-stall-ms``."""

    def __init__(self, stage: str, stall_ns: int, every: int) -> None:
        if stall_ns <= 0:
            raise ValueError(f"stall must be > 0 ns, got {stall_ns}")
        if every < 1:
            raise ValueError(f"--every must be >= 1, got {every}")
        self.stage = stage
        self.stall_ns = int(stall_ns)
        self.every = int(every)
        self.injected = 0

    def due(self, n: int) -> bool:
        return (n + 1) % self.every == 0


class FixedRateLoop:
    def __init__(
        self,
        clock: Clock,
        rate_hz: float,
        stages: list[Stage],
        monitor: DeadlineMonitor | None = None,
        capacity: int = 1 << 16,
        idle: Callable[[int], None] | None = None,
        stall: StallInjector | None = None,
        late_start_tolerance_ns: int | None = None,
    ) -> None:
        if rate_hz <= 0:
            raise ValueError(f"rate must be > 0 Hz, got {rate_hz}")
        if not stages:
            raise ValueError("a loop needs at least one stage")
        names = [s.name for s in stages]
        if len(set(names)) != len(names):
            raise ValueError(f"stage names must be unique, got {names}")
        self.clock = clock
        self.rate_hz = float(rate_hz)
        self.period_ns = int(round(1e9 / rate_hz))
        self.stages = tuple(stages)
        self.stage_names = tuple(names)
        self.monitor = monitor
        self.idle = idle
        self.stall = stall
        self._stall_index = -1
        if stall is not None:
            if stall.stage not in names:
                raise ValueError(f"stall stage {stall.stage!r} is not one of {names}")
            self._stall_index = names.index(stall.stage)
        self.late_start_tolerance_ns = (
            int(late_start_tolerance_ns) if late_start_tolerance_ns is not None else self.period_ns // 10
        )
        self.times = FrameTimes(capacity, len(stages))
        self.ctx = FrameContext()
        self.t0_ns = 0
        self.frames = 0
        self.skipped_slots = 0
        self.late_starts = 0
        self.next_slot = 0
        self._started = False
        self._stop = False
        self._durations = np.zeros(len(stages), dtype=np.int64)

    def stop(self) -> None:
        """Ask the loop to end after the current frame (thread/signal safe)."""
        self._stop = True

    def deadline_ns(self, slot: int) -> int:
        return self.t0_ns + slot * self.period_ns

    def start(self, t0_ns: int | None = None) -> None:
        """Anchor the grid; default: one period from now."""
        self.t0_ns = int(t0_ns) if t0_ns is not None else self.clock.now_ns() + self.period_ns
        self.next_slot = 0
        self._started = True

    def run(self, max_frames: int | None = None) -> int:
        """Run frames until a stage sets ``ctx.stop``, ``stop()`` is called or ``max_frames``
        frames ran (in this call). Returns the number of frames run in this call."""
        if not self._started:
            self.start()
        self._stop = False
        ran = 0
        clock = self.clock
        ctx = self.ctx
        times = self.times
        durations = self._durations
        monitor = self.monitor
        stages = self.stages
        ctx.stop = False
        while not self._stop and not ctx.stop and (max_frames is None or ran < max_frames):
            slot = self.next_slot
            deadline = self.t0_ns + slot * self.period_ns
            now = clock.now_ns()
            if now < deadline:
                if self.idle is not None:
                    self.idle(deadline - now)
                clock.sleep_until_ns(deadline)
            elif now > deadline:
                self.late_starts += 1  # the previous frame overran into this slot
            begin = clock.now_ns()
            i = self.frames % times.capacity
            ctx.n = self.frames
            ctx.slot = slot
            ctx.deadline_ns = deadline
            ctx.begin_ns = begin
            ctx.budget_end_ns = deadline + (monitor.budget_ns if monitor else self.period_ns)
            level = monitor.start_frame(self.frames, deadline, begin) if monitor else Level.NORMAL
            ctx.level = level
            skip_optional = level >= Level.SKIP_OPTIONAL
            for s, stage in enumerate(stages):
                if stage.optional and skip_optional:
                    durations[s] = -1
                    times.wall_ns[i, s] = -1
                    continue
                w0 = time.perf_counter_ns()
                c0 = clock.now_ns()
                stage.fn(ctx)
                if s == self._stall_index and self.stall is not None and self.stall.due(self.frames):
                    self.stall.injected += 1
                    clock.sleep_ns(self.stall.stall_ns)
                durations[s] = clock.now_ns() - c0
                times.wall_ns[i, s] = time.perf_counter_ns() - w0
            end = clock.now_ns()
            times.slot[i] = slot
            times.deadline_ns[i] = deadline
            times.begin_ns[i] = begin
            times.end_ns[i] = end
            times.stage_ns[i, :] = durations
            missed = monitor.end_frame(self.frames, deadline, end, durations) if monitor else False
            times.missed[i] = missed
            self.frames += 1
            times.count = self.frames
            ran += 1
            # next slot on the grid; slots whose start passed beyond tolerance are skipped
            nxt = slot + 1
            late = end - (self.t0_ns + nxt * self.period_ns)
            if late > self.late_start_tolerance_ns:
                nxt = (end - self.t0_ns) // self.period_ns + 1
                self.skipped_slots += nxt - slot - 1
            self.next_slot = nxt
        return ran

    # -- statistics ------------------------------------------------------------------------
    def frame_ms(self) -> np.ndarray:
        """Frame time (end - deadline) in ms of the frames held, oldest first."""
        idx = self.times.valid()
        return (self.times.end_ns[idx] - self.times.deadline_ns[idx]) * 1e-6

    def stage_ms(self, wall: bool = False) -> dict[str, np.ndarray]:
        """Per-stage durations (ms) of the frames that ran the stage."""
        idx = self.times.valid()
        data = self.times.wall_ns if wall else self.times.stage_ns
        out: dict[str, np.ndarray] = {}
        for s, name in enumerate(self.stage_names):
            col = data[idx, s]
            out[name] = col[col >= 0] * 1e-6
        return out

    def summary(self, wall: bool = False) -> dict:
        total = self.frame_ms()
        return {
            "rate_hz": self.rate_hz,
            "period_ms": self.period_ns * 1e-6,
            "frames": self.frames,
            "skipped_slots": self.skipped_slots,
            "late_starts": self.late_starts,
            "frame_ms": percentiles(total),
            "per_stage": {name: percentiles(v) for name, v in self.stage_ms(wall).items()},
        }


def percentiles(values_ms: np.ndarray) -> dict:
    """{"n", "p50_ms", "p95_ms", "p99_ms", "max_ms", "mean_ms"} of a sample (ms)."""
    v = np.asarray(values_ms, dtype=np.float64)
    if v.size == 0:
        return {"n": 0, "p50_ms": None, "p95_ms": None, "p99_ms": None, "max_ms": None, "mean_ms": None}
    p50, p95, p99 = np.percentile(v, [50, 95, 99])
    return {
        "n": int(v.size),
        "p50_ms": round(float(p50), 4),
        "p95_ms": round(float(p95), 4),
        "p99_ms": round(float(p99), 4),
        "max_ms": round(float(v.max()), 4),
        "mean_ms": round(float(v.mean()), 4),
    }
