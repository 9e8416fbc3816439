"""Threads beside the loop: the camera grabber and the object-detector worker.

``CameraGrabber`` reads a ``CameraSource`` on its own thread (the only place that blocks on
the camera) and copies each frame into the ``FrameRing``. When frames are read, when they
are published and which capture time they carry is the ``FrameSchedule``'s business (the
session's rig implements it): ``capture_time_ns(frame, arrival_ns)`` maps a frame to its
capture time on the loop clock (SIL: the simulated capture time; a real camera: the host
arrival time, see docs/runtime.md). ``ArrivalSchedule`` is the plain one: read as fast as
the source delivers, publish on arrival, stamp the arrival time.

``DetectorWorker`` runs ``fn(frame) -> result`` (detector + object estimation) on the newest
frame at its own rate (config ``models.detector_rate_hz``; objects are static while the
wrist moves) and publishes the result in a latest-result slot the loop reads without
waiting. ``lockstep=True`` runs no thread: ``poll(now_ns)`` runs ``fn`` synchronously when it
is due, so a ``SimClock`` session is reproducible.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from rt.camera.base import CameraSource, Frame
from rt.errors import CameraEndOfStream, CameraError, ProsthandError
from rt.runtime.clock import Clock
from rt.runtime.events import EventLog
from rt.runtime.frame_ring import FrameRing
from rt.runtime.host import boottime_s
from rt.runtime.prealloc import committed


class FrameSchedule(Protocol):
    """When the camera grabber reads, publishes and stamps frames (a session's rig)."""

    def capture_time_ns(self, frame: Frame, arrival_ns: int) -> int:
        """The frame's capture time on the loop clock."""
        ...

    def next_capture_ns(self, last_index: int) -> int | None:
        """Real time: when to read the frame after ``last_index`` (None: the source paces itself)."""
        ...

    def frame_due(self, last_index: int) -> bool:
        """Lockstep: whether a read would return at once (never wait inside a stage)."""
        ...

    def publish_at_ns(self, frame: Frame) -> int | None:
        """Real time: hold the frame until this loop-clock time (None: publish on arrival)."""
        ...

    def after_frame(self, frame: Frame) -> None:
        """Called under the grabber's lock after each read (SIL: contact, the hand's pose)."""
        ...


class ArrivalSchedule:
    """Read as fast as the source delivers, publish on arrival, stamp the arrival time."""

    def capture_time_ns(self, frame: Frame, arrival_ns: int) -> int:
        return arrival_ns

    def next_capture_ns(self, last_index: int) -> int | None:
        return None

    def frame_due(self, last_index: int) -> bool:
        return True

    def publish_at_ns(self, frame: Frame) -> int | None:
        return None

    def after_frame(self, frame: Frame) -> None:
        return None


class CameraGrabber:
    def __init__(
        self,
        camera: CameraSource,
        ring: FrameRing,
        clock: Clock,
        schedule: FrameSchedule | None = None,
        events: EventLog | None = None,
        timeout_s: float = 1.0,
        lock: threading.RLock | None = None,
        head: Any = None,
    ) -> None:
        self.camera = camera
        # the head orientation from the frames' IMU samples (rt.perception.head_motion.HeadOrientation;
        # None: not tracked): updated with every frame read, in read order, stored in its ring slot
        self.head = head
        self.imu_frames = 0  # frames that came with IMU samples
        self.lock = lock if lock is not None else threading.RLock()
        self.schedule: FrameSchedule = schedule if schedule is not None else ArrivalSchedule()
        self.late_frames = 0  # frames published after their publish time (render too slow)
        self.last_index = -1
        self.ring = ring
        self.clock = clock
        self.events = events if events is not None else EventLog()
        self.timeout_s = float(timeout_s)
        self.frames = 0
        self.rendered = 0  # frames read from the camera (== frames put in the ring, once published)
        self.errors = 0
        self.end_of_stream = False
        self._running = False
        self._thread: threading.Thread | None = None

    def grab_once(self) -> bool:
        """Read one frame into the ring (lockstep use, or the thread body). False at end.

        The wait for the schedule's next capture time happens before taking ``lock``, so
        others (trial set-up, the SIL detector) only wait for the copy."""
        sched = self.schedule
        if self.clock.simulated:
            if not sched.frame_due(self.last_index):
                return True  # lockstep: no frame due yet; never wait inside a stage
        else:
            due = sched.next_capture_ns(self.last_index)
            if due is not None:
                self.clock.sleep_until_ns(due)
        with self.lock:
            try:
                frame = self.camera.read(self.timeout_s)
            except CameraEndOfStream:
                self.end_of_stream = True
                self.events.log(self.clock.now_ns(), "camera.end_of_stream", frames=self.frames)
                return False
            except CameraError as exc:
                self.errors += 1
                if self.errors <= 100:
                    self.events.log(self.clock.now_ns(), "camera.error", error=str(exc), errors=self.errors)
                return True
            self.rendered += 1  # under the lock, where ``first_seq_after_now`` reads it
            self.last_index = frame.index
            sched.after_frame(frame)
        # outside the lock: the wait for the publish time must not block the lock's other users
        if not self.clock.simulated:
            due = sched.publish_at_ns(frame)
            if due is not None:
                if self.clock.now_ns() > due:
                    self.late_frames += 1
                else:
                    self.clock.sleep_until_ns(due)
        rot = None
        head = self.head
        if head is not None:
            if frame.imu is not None:
                self.imu_frames += 1
            if head.update(frame.imu, frame.timestamp_s):
                rot = head.R
        arrival = self.clock.now_ns()
        self.ring.put(frame, sched.capture_time_ns(frame, arrival), arrival, rot)
        self.frames += 1
        return True

    def first_seq_after_now(self) -> int:
        """Ring sequence number of the first frame read from the camera after this call
        (call it holding ``lock``). This thread puts frames in the ring in read order, one
        seq each; a frame read before the call may still be waiting for its publish time
        (``pending``). ``frames`` is read before ``published`` so that a put racing with
        this call can only make the answer one too high (a frame skipped), never too low."""
        done = self.frames
        published = self.ring.published
        pending = self.rendered - done
        return published + pending

    def _run(self) -> None:
        while self._running:
            try:
                if not self.grab_once():
                    break
            except Exception as exc:  # noqa: BLE001
                # a failing source (or SIL world) must not kill the thread silently: an event, retry
                self.errors += 1
                if self.errors <= 100:
                    self.events.log(self.clock.now_ns(), "camera.error", error=f"{type(exc).__name__}: {exc}")
                time.sleep(0.01)

    def start(self) -> None:
        self._running = True
        self._thread = threading.Thread(target=self._run, name="camera", daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 3.0) -> None:
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout_s)
            self._thread = None


@dataclass
class DetectorResult:
    seq: int  # result number (0-based)
    frame_seq: int  # ring sequence number of the frame it came from
    frame_time_ns: int
    done_ns: int
    value: Any
    rot: np.ndarray | None = None  # head orientation of its frame (camera -> tracking frame), None: unknown


class DetectorWorker:
    def __init__(
        self,
        fn: Callable[[Frame], Any],
        ring: FrameRing,
        clock: Clock,
        rate_hz: float,
        events: EventLog | None = None,
        lockstep: bool = False,
        log_capacity: int = 1 << 14,
        thread_init: Callable[[], Any] | None = None,
    ) -> None:
        if rate_hz <= 0:
            raise ValueError(f"detector rate must be > 0 Hz, got {rate_hz}")
        self.fn = fn
        self.thread_init = thread_init  # run first on the detector thread (e.g. pin it to its CPUs)
        self.thread_init_result: Any = None
        self.ring = ring
        self.clock = clock
        self.rate_hz = float(rate_hz)
        self.period_ns = int(round(1e9 / rate_hz))
        self.events = events if events is not None else EventLog()
        self.lockstep = lockstep
        self._lock = threading.Lock()
        self._latest: DetectorResult | None = None
        self._last_frame_seq = -1
        self._next_due_ns: int | None = None
        self._running = False
        self._thread: threading.Thread | None = None
        self.runs = 0
        self.errors = 0
        self.first_run_ns: int | None = None
        self.last_run_ns: int | None = None
        self.cost_ns = committed(log_capacity, dtype=np.int64)  # wall time per run
        self.cpu_ns = committed(log_capacity, dtype=np.int64)  # CPU time of the detector thread per run
        self.log_capacity = log_capacity
        # gate: while it returns False the thread does not run (cold start: the detector
        # path still compiles in the warm-up children); ``ready`` once it returned True
        self.gate: Callable[[], bool] | None = None
        self.ready = True
        self.first_result_boottime_s: float | None = None

    # -- results ---------------------------------------------------------------------------
    def latest(self) -> DetectorResult | None:
        with self._lock:
            return self._latest

    def _run_on_newest(self) -> bool:
        slot = self.ring.acquire_latest(self._last_frame_seq)
        if slot < 0:
            return False
        w0 = time.perf_counter_ns()
        c0 = time.thread_time_ns()
        try:
            frame = self.ring.frame(slot)
            frame_seq = int(self.ring.seq[slot])
            frame_time = int(self.ring.t_ns[slot])
            rot = self.ring.rot[slot].copy() if self.ring.rot_ok[slot] else None
            try:
                value = self.fn(frame)
            except (ProsthandError, ValueError, RuntimeError) as exc:
                self.errors += 1
                if self.errors <= 100:
                    self.events.log(self.clock.now_ns(), "detector.error", error=f"{type(exc).__name__}: {exc}")
                return True
        finally:
            self.ring.release(slot)
        done = self.clock.now_ns()
        self._last_frame_seq = frame_seq
        with self._lock:
            self._latest = DetectorResult(self.runs, frame_seq, frame_time, done, value, rot)
        self.cost_ns[self.runs % self.log_capacity] = time.perf_counter_ns() - w0
        self.cpu_ns[self.runs % self.log_capacity] = time.thread_time_ns() - c0
        self.runs += 1
        if self.first_run_ns is None:
            self.first_run_ns = done
            self.first_result_boottime_s = boottime_s()
        self.last_run_ns = done
        return True

    # -- lockstep --------------------------------------------------------------------------
    def poll(self, now_ns: int) -> bool:
        """Run once if due (lockstep mode); True when it ran."""
        if self._next_due_ns is None:
            self._next_due_ns = now_ns
        if now_ns < self._next_due_ns:
            return False
        ran = self._run_on_newest()
        if ran:
            self._next_due_ns += self.period_ns
            if self._next_due_ns <= now_ns:  # fell behind: back on the grid ahead of now
                self._next_due_ns = now_ns + self.period_ns - (now_ns - self._next_due_ns) % self.period_ns
        return ran

    def reset(self) -> None:
        """Forget the latest result (a new scene); the next poll runs at once."""
        with self._lock:
            self._latest = None
        self._next_due_ns = None

    # -- thread ----------------------------------------------------------------------------
    def _run(self) -> None:
        if self.thread_init is not None:
            try:
                self.thread_init_result = self.thread_init()
            except Exception as exc:  # noqa: BLE001 - a failed pin is reported, not fatal
                self.thread_init_result = f"failed: {type(exc).__name__}: {exc}"
        next_due = time.monotonic_ns()
        while self._running:
            if not self.ready:
                if self.gate is not None and not self.gate():
                    time.sleep(0.05)
                    continue
                self.ready = True
                self.events.log(self.clock.now_ns(), "startup.detector_ready")
                next_due = time.monotonic_ns()
            now = time.monotonic_ns()
            if now < next_due:
                time.sleep((next_due - now) * 1e-9)
                continue
            if not self._run_on_newest():
                self.ring.wait_newer(self._last_frame_seq, 0.05)
                continue
            next_due += self.period_ns
            now = time.monotonic_ns()
            if next_due < now:
                next_due = now + self.period_ns - (now - next_due) % self.period_ns

    def hold_until(self, gate: Callable[[], bool]) -> None:
        """Keep the thread from running until ``gate()`` returns True (it is called on the
        detector thread, every 50 ms)."""
        self.gate = gate
        self.ready = False

    def start(self) -> None:
        if self.lockstep or self._thread is not None:
            return
        self._running = True
        self._thread = threading.Thread(target=self._run, name="detector", daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 3.0) -> None:
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout_s)
            self._thread = None

    def achieved_rate_hz(self) -> float | None:
        if self.runs < 2 or self.first_run_ns is None or self.last_run_ns is None:
            return None
        span = self.last_run_ns - self.first_run_ns
        return (self.runs - 1) / (span * 1e-9) if span > 0 else None

    def cost_ms(self) -> np.ndarray:
        n = min(self.runs, self.log_capacity)
        return self.cost_ns[:n] * 1e-6

    def cpu_ms(self) -> np.ndarray:
        """CPU time of the detector thread per run (ms): what a run costs, whatever else the
        machine runs (``cost_ms`` is wall time)."""
        n = min(self.runs, self.log_capacity)
        return self.cpu_ns[:n] * 1e-6
