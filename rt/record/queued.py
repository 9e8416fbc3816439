"""A pipeline listener that does its work on its own thread behind a bounded queue.

The hooks (``rt.session.listeners``) run on the loop thread (``on_event`` on any thread) and
must return at once. Here each hook copies the few numbers it needs into a small tuple and
appends it to a bounded queue; when the queue is full the item is dropped and counted per
channel (never a wait). The worker thread (``nice`` steps nicer than the process; 0 by
default, see ``WORKER_NICE``) drains the queue and, when the listener wants
images, takes the newest camera frame from the pipeline's ``FrameRing`` itself
(``acquire_latest`` / ``release``, like the detector worker: no frame is copied on the loop
thread) at most ``image_hz`` times a second of capture time, and hands it to ``image``
while it holds the slot (encode there; copy nothing you keep).

Subclasses implement ``start(pipe)`` (on the worker thread, first), ``handle(kind, item)``,
``image(pipe, slot)`` and ``finish()`` (on the worker thread, last). ``summary()`` is the
report section (``report_key``).
"""

from __future__ import annotations

import os
import threading
import time
from collections import deque
from typing import Any, NamedTuple

import numpy as np

from rt.session.listeners import FrameSnapshot, PipelineListener

QUEUE_ITEMS = 1 << 15  # items the queue holds (a frame of a 90 Hz session is one item)
IDLE_S = 0.004  # the worker's wait when there is nothing to do
# the worker thread's niceness above the process's. 0: a niced worker was measured worse on
# the 2-core target (90 Hz SIL profile, 2 pairs: 203-216 deadline misses niced by 10 against
# 172-175 not niced, 109-164 without a recorder): it is descheduled while it holds the GIL
# the loop thread waits for (and it records fewer frames)
WORKER_NICE = 0


def lower_thread_priority(nice: int) -> int | None:
    """Make the calling thread ``nice`` steps nicer (Linux: per-thread niceness through its
    TID; no privilege needed to lower one's priority); its niceness after, None where the
    platform does not allow it."""
    if nice <= 0 or not hasattr(os, "setpriority"):
        return None
    try:
        tid = threading.get_native_id()
        now = os.getpriority(os.PRIO_PROCESS, tid)
        os.setpriority(os.PRIO_PROCESS, tid, min(19, now + int(nice)))
        return os.getpriority(os.PRIO_PROCESS, tid)
    except OSError:
        return None


class IntentRow(NamedTuple):
    running: str | None
    committed: str | None
    committed_t: float | None
    valid_line: bool
    line_point: list[float]
    line_dir: list[float]
    travel_m: float
    n_points: int
    reason: str
    method: str
    scores: dict[str, float] | list[float] | None


class FrameRow(NamedTuple):
    """One frame's snapshot, copied (``rt.session.listeners.FrameSnapshot``) plus what the
    pipeline's controller and monitor say at that frame."""

    t_ns: int
    frame: int
    have_frame: bool
    frame_seq: int
    frame_time_ns: int
    wrist_ok: bool
    wrist: list[float]
    state: str
    command: list[float]
    angles: list[float]
    forces: list[float]
    d_m: float
    target_id: str | None
    target_class: str | None
    phase: str
    intent: IntentRow | None
    lookup: Any  # the controller's LookupResult (the library entry), shared: read only
    level: int  # the deadline monitor's degrade level
    misses: int


def _scores(est: Any) -> dict[str, float] | list[float] | None:
    """The estimator's per-object scores where it exposes them (``est.scores``: a mapping id
    -> score, or a sequence in the order of the objects of its ``reset``)."""
    scores = getattr(est, "scores", None)
    ids = getattr(est, "score_ids", None)
    if scores is not None and ids is not None:
        return {str(k): float(v) for k, v in zip(ids, scores, strict=False)}
    if scores is None:
        return None
    if hasattr(scores, "items"):
        return {str(k): float(v) for k, v in scores.items()}
    return [float(v) for v in np.asarray(scores, dtype=np.float64).ravel()]


def frame_row(pipe: Any, snap: FrameSnapshot) -> FrameRow:
    """Copy what a recorder keeps of a frame (a few microseconds, on the loop thread)."""
    est = snap.estimate
    intent = None
    if est is not None:  # an IntentEstimate; other estimators' extras are optional
        point = getattr(est, "line_point", None)
        direction = getattr(est, "line_dir", None)
        intent = IntentRow(getattr(est, "running", None), getattr(est, "committed", None),
                           getattr(est, "committed_t", None), bool(getattr(est, "valid_line", False)),
                           [0.0, 0.0, 0.0] if point is None else np.asarray(point, dtype=np.float64).tolist(),
                           [0.0, 0.0, 0.0] if direction is None else np.asarray(direction, dtype=np.float64).tolist(),
                           float(getattr(est, "travel_m", 0.0)), int(getattr(est, "n_points", 0)),
                           str(getattr(est, "reason", "")), str(getattr(est, "line_method", "")), _scores(est))
    c = pipe.controller
    mon = pipe.monitor
    return FrameRow(snap.t_ns, snap.frame, snap.have_frame, snap.frame_seq, snap.frame_time_ns, snap.wrist_ok,
                    snap.wrist.tolist(), str(snap.state), snap.command.tolist(), snap.angles.tolist(),
                    snap.forces.tolist(), float(snap.d_m), snap.target_id, snap.target_class, str(snap.phase), intent,
                    getattr(c, "lookup", None) if snap.target_id is not None else None, int(mon.level), int(mon.misses))


class QueuedListener(PipelineListener):
    """See the module docstring. ``image_hz``: images taken from the ring per second of
    capture time (0: none; None: every frame)."""

    report_key = "listener"
    wants_images = False

    def __init__(self, *, queue_items: int = QUEUE_ITEMS, image_hz: float | None = None, frame_every: int = 1,
                 nice: int = WORKER_NICE) -> None:
        if queue_items < 1:
            raise ValueError(f"queue_items must be >= 1, got {queue_items}")
        self.queue_items = int(queue_items)
        self.image_hz = image_hz
        self.frame_every = max(1, int(frame_every))
        self.nice = int(nice)
        self.worker_nice: int | None = None  # the worker thread's niceness, once it runs
        self._q: deque[tuple[str, Any]] = deque()
        self._drop_lock = threading.Lock()
        self.dropped: dict[str, int] = {}
        self.queued = 0
        self.after_close = 0  # items offered after close (the session's shutdown events)
        self.max_depth = 0
        self.images = 0  # frames taken from the ring and handed to image()
        self.images_missed = 0  # published frames the worker never saw (it was busy)
        self.image_errors = 0
        self.errors: list[str] = []  # the first 20 failures of the worker (item kind: error)
        self.error_count = 0
        self.pipe: Any = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._closed = False
        self._last_seq = -1
        self._next_image_ns: int | None = None
        self._t_start = 0.0
        self._t_end = 0.0
        self._last_phase = ""
        self._started = False
        self._close_called = False

    # ------------------------------------------------------------------ loop side
    def put(self, kind: str, item: Any) -> bool:
        """Queue an item; False (and counted) when the queue is full. Never waits."""
        if self._closed:  # after the session's end (its shutdown events): not recorded, not a drop
            self.after_close += 1
            return False
        q = self._q
        n = len(q)
        if n >= self.queue_items:
            with self._drop_lock:
                self.dropped[kind] = self.dropped.get(kind, 0) + 1
            return False
        q.append((kind, item))
        self.queued += 1
        if n >= self.max_depth:
            self.max_depth = n + 1
        return True

    @property
    def dropped_total(self) -> int:
        with self._drop_lock:
            return sum(self.dropped.values())

    def on_session_start(self, pipe: Any) -> None:
        self.pipe = pipe
        self._t_start = time.monotonic()
        self._thread = threading.Thread(target=self._run, name=f"{type(self).__name__}", daemon=True)
        self._thread.start()

    def on_trial_begin(self, pipe: Any, record: Any) -> None:
        self.put("trial_begin", {"index": record.index, "intended": record.intended, "layout": record.layout,
                                 "spacing_m": record.spacing_m, "objects": list(record.objects),
                                 "t_ns": int(record.t_start_ns) or int(pipe.clock.now_ns())})

    def on_objects(self, pipe: Any, objects: list, reset: bool) -> None:
        self.put("objects", (int(pipe.clock.now_ns()), list(objects), bool(reset)))

    def on_detections(self, pipe: Any, result: Any) -> None:
        self.put("detections", result)  # a new DetectorResult per run: shared, read only

    def on_frame(self, pipe: Any, snap: FrameSnapshot) -> None:
        if snap.frame % self.frame_every == 0 or snap.phase != self._last_phase:
            self.put("frame", frame_row(pipe, snap))
        self._last_phase = snap.phase

    def on_event(self, event: Any) -> None:
        self.put("event", event)

    def on_trial_end(self, pipe: Any, record: Any) -> None:
        self.put("trial_end", {**record.to_dict(), "t_ns": int(pipe.clock.now_ns())})

    def on_session_end(self, pipe: Any) -> None:
        self.close()

    # ------------------------------------------------------------------ worker side
    def start(self, pipe: Any) -> None:
        return None

    def handle(self, kind: str, item: Any) -> None:
        return None

    def image(self, pipe: Any, slot: int) -> None:
        return None

    def finish(self) -> None:
        return None

    def _drain(self, limit: int = 256) -> int:
        q = self._q
        n = 0
        while q and n < limit:
            kind, item = q.popleft()
            n += 1
            try:
                self.handle(kind, item)
            except Exception as exc:  # noqa: BLE001 - a bad item is counted, the recording goes on
                self._error(f"{kind}: {type(exc).__name__}: {exc}")
        return n

    def _error(self, text: str) -> None:
        self.error_count += 1
        if len(self.errors) < 20:
            self.errors.append(text)

    def _take_image(self) -> bool:
        """The newest ring frame when one is due (capture-time rate ``image_hz``)."""
        pipe = self.pipe
        if not self.wants_images or self.image_hz == 0 or pipe is None:
            return False
        ring = pipe.ring
        slot = ring.acquire_latest(self._last_seq)
        if slot < 0:
            return False
        try:
            seq = int(ring.seq[slot])
            t_ns = int(ring.t_ns[slot])
            if self._last_seq >= 0 and seq > self._last_seq + 1:
                self.images_missed += seq - self._last_seq - 1
            self._last_seq = seq
            if self.image_hz is not None:
                period = int(1e9 / float(self.image_hz))
                nxt = self._next_image_ns
                if nxt is not None and t_ns < nxt - period // 10:
                    return False  # not due (capture time, with a tenth of a period's tolerance for jitter)
                base = t_ns if nxt is None or t_ns - nxt > period else nxt
                self._next_image_ns = base + period
            try:
                self.image(pipe, slot)
                self.images += 1
            except Exception as exc:  # noqa: BLE001
                self.image_errors += 1
                self._error(f"image: {type(exc).__name__}: {exc}")
            return True
        finally:
            ring.release(slot)

    def _run(self) -> None:
        self.worker_nice = lower_thread_priority(self.nice)
        try:
            try:
                self.start(self.pipe)
                self._started = True
            except Exception as exc:  # noqa: BLE001 - nothing is recorded; the session goes on
                self._error(f"start: {type(exc).__name__}: {exc}")
                self._closed = True
                self._q.clear()
                return
            while True:
                stopping = self._stop.is_set()
                busy = self._drain()
                if not stopping:
                    busy += self._take_image()
                if stopping and not self._q:
                    break
                if not busy:
                    time.sleep(IDLE_S)
        finally:
            self._finish()

    def _finish(self) -> None:
        try:
            self.finish()
        except Exception as exc:  # noqa: BLE001
            self._error(f"finish: {type(exc).__name__}: {exc}")

    def close(self, timeout_s: float = 30.0) -> None:
        """Stop taking items, let the worker write what is queued, then ``finish`` (idempotent;
        called at the session's end, or by the command when the session never started)."""
        if self._close_called:
            return
        self._close_called = True
        self._closed = True
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
            if self._thread.is_alive():
                self._error(f"worker still writing after {timeout_s:g} s")
            self._thread = None
        else:
            self._finish()
        self._t_end = time.monotonic()

    def queue_summary(self) -> dict[str, Any]:
        with self._drop_lock:
            dropped = dict(self.dropped)
        return {"queue_items": self.queue_items, "queued": self.queued, "max_depth": self.max_depth,
                "dropped": sum(dropped.values()), "dropped_by_kind": dropped, "after_end": self.after_close,
                "worker_nice": self.worker_nice,
                "images": self.images, "images_missed": self.images_missed, "errors": list(self.errors),
                "error_count": self.error_count}

    def summary(self) -> dict[str, Any]:
        return self.queue_summary()
