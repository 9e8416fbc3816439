"""Camera grabber and detector worker: latest-result slot, rate, lockstep behaviour."""

from __future__ import annotations

import numpy as np

from rt.camera.base import CameraSource, Frame, Intrinsics
from rt.errors import CameraEndOfStream, CameraError
from rt.runtime.clock import MonotonicClock, SimClock
from rt.runtime.frame_ring import FrameRing
from rt.runtime.workers import ArrivalSchedule, CameraGrabber, DetectorWorker

INTR = Intrinsics(8, 4, 5.0, 5.0, 4.0, 2.0)


class ListCamera(CameraSource):
    """Frames 0..n-1, one CameraError at index ``bad``, then end of stream. Test double."""

    intrinsics = INTR

    def __init__(self, n: int, bad: int = -1) -> None:
        self.n, self.bad, self.i = n, bad, 0

    def open(self) -> None:
        self.i = 0

    def close(self) -> None:
        pass

    def read(self, timeout_s: float = 1.0) -> Frame:
        if self.i >= self.n:
            raise CameraEndOfStream("end")
        i = self.i
        self.i += 1
        if i == self.bad:
            raise CameraError("usb hiccup")
        return Frame(i, i / 30, np.full((4, 8, 3), i, np.uint8), np.full((4, 8), i, np.uint16), INTR)


class CaptureStamps(ArrivalSchedule):
    """Frames stamped with their own capture time (as the SIL rig does)."""

    def capture_time_ns(self, frame, arrival_ns):
        return int(frame.timestamp_s * 1e9)


class DueEvery(ArrivalSchedule):
    """Lockstep: frame k is due at k * ``period_ns`` on ``clock``."""

    def __init__(self, clock, period_ns):
        self.clock, self.period_ns = clock, period_ns

    def frame_due(self, last_index):
        return (last_index + 1) * self.period_ns <= self.clock.now_ns()


def test_grabber_copies_frames_counts_errors_and_stops_at_end():
    clock = SimClock()
    ring = FrameRing(3, 4, 8)
    grab = CameraGrabber(ListCamera(5, bad=2), ring, clock, schedule=CaptureStamps())
    results = [grab.grab_once() for _ in range(6)]
    assert results == [True, True, True, True, True, False]
    assert grab.frames == 4 and grab.errors == 1 and grab.end_of_stream
    assert [e.kind for e in grab.events.events()] == ["camera.error", "camera.end_of_stream"]
    slot = ring.acquire_latest()
    assert ring.index[slot] == 4 and ring.t_ns[slot] == int(4 / 30 * 1e9)
    ring.release(slot)


def test_grabber_in_lockstep_never_reads_before_a_frame_is_due():
    clock = SimClock()
    ring = FrameRing(3, 4, 8)
    cam = ListCamera(10)
    grab = CameraGrabber(cam, ring, clock, schedule=DueEvery(clock, 1000))
    assert grab.grab_once() and grab.frames == 1  # frame 0 due at t = 0
    assert grab.grab_once() and grab.frames == 1  # frame 1 due at 1000 ns: not yet
    clock.advance_ns(1000)
    assert grab.grab_once() and grab.frames == 2


def test_detector_lockstep_runs_at_its_rate_on_the_newest_frame():
    clock = SimClock()
    ring = FrameRing(3, 4, 8)
    seen: list[int] = []

    def detect(frame):
        seen.append(frame.index)
        return [frame.index]

    det = DetectorWorker(detect, ring, clock, rate_hz=10.0, lockstep=True)
    assert det.latest() is None
    for k in range(30):  # 1 s at 30 Hz
        ring.put(Frame(k, k / 30, np.zeros((4, 8, 3), np.uint8), np.zeros((4, 8), np.uint16), INTR), clock.now_ns(), clock.now_ns())
        det.poll(clock.now_ns())
        clock.advance_ns(33_333_334)
    assert det.runs == 10
    assert seen == [0, 3, 6, 9, 12, 15, 18, 21, 24, 27]
    res = det.latest()
    assert res is not None and res.value == [27] and res.seq == 9
    assert det.achieved_rate_hz() is not None and abs(det.achieved_rate_hz() - 10.0) < 0.5
    det.reset()
    assert det.latest() is None


def test_detector_thread_publishes_results_and_counts_errors():
    clock = MonotonicClock()
    ring = FrameRing(3, 4, 8)
    calls = {"n": 0}

    def detect(frame):
        calls["n"] += 1
        if calls["n"] == 1:
            raise ValueError("bad box")
        return frame.index

    det = DetectorWorker(detect, ring, clock, rate_hz=50.0)
    det.start()
    try:
        for k in range(3):
            ring.put(Frame(k, 0.0, np.zeros((4, 8, 3), np.uint8), np.zeros((4, 8), np.uint16), INTR), clock.now_ns(), clock.now_ns())
            assert ring.wait_newer(k - 1, 1.0)
            deadline = clock.now_ns() + 2_000_000_000
            while det.latest() is None or det.latest().frame_seq < k:
                if clock.now_ns() > deadline or (k == 0 and det.errors == 1):
                    break
                clock.sleep_ns(1_000_000)
    finally:
        det.stop()
    assert det.errors == 1 and det.events.kinds()[0] == "detector.error"
    assert det.latest() is not None and det.latest().value == 2


def test_detector_thread_is_held_until_its_gate_opens():
    clock = MonotonicClock()
    ring = FrameRing(3, 4, 8)
    gate = {"open": False, "asked": 0}

    def ready() -> bool:
        gate["asked"] += 1
        return gate["open"]

    det = DetectorWorker(lambda frame: frame.index, ring, clock, rate_hz=50.0)
    det.hold_until(ready)
    assert not det.ready
    ring.put(Frame(0, 0.0, np.zeros((4, 8, 3), np.uint8), np.zeros((4, 8), np.uint16), INTR), clock.now_ns(), clock.now_ns())
    det.start()
    try:
        clock.sleep_ns(200_000_000)
        assert det.latest() is None and det.runs == 0 and gate["asked"] >= 2  # held, asking every 50 ms
        gate["open"] = True
        deadline = clock.now_ns() + 2_000_000_000
        while det.latest() is None and clock.now_ns() < deadline:
            clock.sleep_ns(5_000_000)
    finally:
        det.stop()
    assert det.ready and det.latest() is not None and det.latest().value == 0
    assert det.events.kinds()[0] == "startup.detector_ready"
    assert det.first_result_boottime_s is not None
