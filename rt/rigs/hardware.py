"""``HardwareRig``: a real camera (RealSense live, ``.bag``, MCAP or folder recording), the real
ONNX object detector, and the configured hand (or the emulator when a recording is
profiled without ``hand.port``).

Timing: a live camera paces itself and a frame's capture time is its host arrival time;
a recording plays at its recorded rate (its frames' timestamps), whatever the loop rate. The loop phase-locks to the camera: it ticks
``lead_ns`` after a frame's arrival. There is no ground truth: the user decides which
object they reach for, and a grasp is judged from the forces the hand reads back.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rt.camera.base import Frame
from rt.perception.tracking_frame import SharedTracker
from rt.rigs.base import FoundObject, GraspVerdict, Rig, RigInfo
from rt.runtime.clock import MonotonicClock


def camera_available(cfg: Any) -> tuple[bool, str]:
    """Whether a real session can start: a RealSense (or configured recording) and a hand port."""
    from rt.camera.realsense import list_devices

    if cfg.camera.source == "sim":
        return False, "camera.source = 'sim'"
    if cfg.camera.source in ("bag", "folder", "mcap") and cfg.camera.path:
        ok = True
    else:
        try:
            ok = bool(list_devices())
        except Exception as exc:  # noqa: BLE001 - any librealsense failure means "no camera"
            return False, f"RealSense query failed: {exc}"
        if not ok:
            return False, "no RealSense camera found"
    if not cfg.hand.port:
        return False, "no hand configured (hand.port is empty)"
    return True, ""


class HardwareRig(Rig):
    """See the module docstring. ``recording``: a folder, ``.mcap`` or ``.bag`` to read instead of
    ``[camera]``; without ``hand.port`` its hand is the emulator (a profile of the real
    perception path needs no hand)."""

    def __init__(self, cfg: Any, *, rate_hz: int, recording: str | None = None) -> None:
        from calib.angle_map import AngleMap

        self.cfg = cfg
        self.seed = None
        self.clock = MonotonicClock()
        self.lead_ns = 2_000_000
        self.render_width = None
        self.default_trials: int | None = None  # a real session runs until stopped
        self.recording = recording
        self.period_ns = int(round(1e9 / rate_hz))
        self.angle_map = AngleMap.load(cfg.hand.calibration or None)
        self.lock = threading.RLock()
        self.camera: Any = None
        self.link: Any = None
        self.hand: Any = None
        self.detector: Any = None
        self.path: Any = None  # rt.perception.detector_path.DetectorPath
        self._grid_ns: int | None = None
        self._ts0 = 0.0
        # imported here, not at grasp_done: importing rt.sim there took ~100 ms inside the
        # control stage (a deadline miss at every grasp)
        from rt.sim.contact import grasp_success_forces

        self._success_rule = grasp_success_forces

    def _camera_section(self) -> Any:
        if not self.recording:
            return self.cfg.camera
        from rt.camera.open import recording_kind

        p = Path(self.recording)
        return {**self.cfg.camera.as_dict(), "source": recording_kind(p), "path": str(p)}

    # ---------------------------------------------------------------- life cycle
    def open(self) -> None:
        from rt.camera.open import open_camera
        from rt.perception.detector import Detector
        from rt.perception.detector_path import DetectorPath, proposal_settings
        from rt.perception.detector_zoom import ZoomSchedule
        from rt.perception.objects import ObjectEstimator
        from rt.rigs.hand_link import HandLink

        self.camera = open_camera(self._camera_section())
        # start-up: the detector's ONNX session (and numba's one-off target set-up) on a helper
        # thread while this one starts the hand link (the emulator's process start is a wait)
        made: dict[str, Any] = {}

        def make_detector() -> None:
            try:
                made["detector"] = Detector.from_config(self.cfg.models)
                from rt.runtime.warmup import init_numba_target

                init_numba_target()
            except BaseException as exc:  # noqa: BLE001 - raised on the opening thread below
                made["error"] = exc

        helper = threading.Thread(target=make_detector, name="detector-init", daemon=True)
        helper.start()
        if self.recording and not self.cfg.hand.port:
            # the emulated hand in its own process, like a real hand's firmware (in this process
            # its pty server would compete with the loop and the detector for the GIL)
            self.link = HandLink.emulated_process(self.cfg.hand, self.angle_map, seed=0,
                                                  hand_model=str(self.cfg.sim.hand_model))
        else:
            self.link = HandLink.configured(self.cfg.hand, self.angle_map, source=self.cfg.source)
        self.hand = self.link.hand
        helper.join()
        if "error" in made:
            raise made["error"]
        self.detector = made["detector"]
        self.path = DetectorPath(self.detector, ObjectEstimator(), tracker=_tracker(self.cfg),
                                 zoom=ZoomSchedule.from_config(self.cfg.models), **proposal_settings(self.cfg.models))
        self.camera.open()

    def describe(self) -> RigInfo:
        cam = f"recording {self.recording}" if self.recording else f"RealSense ({self.cfg.camera.source})"
        hand = self.link.description if self.link is not None else f"hand on {self.cfg.hand.port or '-'}"
        emulated = bool(self.link is not None and self.link.emulated)
        notes = [f"hardware rig: camera {cam}, ONNX detector {self.cfg.models.detector}, hand: {hand}",
                 "no ground truth: the committed object is the trial's object; success is judged from the hand's "
                 "forces at grasp_done (control.success_min_force_n)"]
        return RigInfo(kind="hardware", camera=cam, detector=f"ONNX detector {self.cfg.models.detector}", hand=hand,
                       simulated_camera=False, simulated_detector=False, emulated_hand=emulated, ground_truth=False,
                       notes=notes)

    def selftest_checks(self) -> list[tuple[str, Callable[[], str]]]:
        from rt.runtime.selftest import check_camera, check_hand, check_models

        return [("models", check_models([str(self.cfg.models.detector)])),
                ("camera", check_camera(self.camera, float(self.cfg.camera.timeout_s) * 3)),
                ("hand", check_hand(self.hand))]

    # ---------------------------------------------------------------- frames
    def detect(self, frame: Frame) -> list[FoundObject]:
        return self.path(frame)

    def detector_thread_init(self) -> str:
        """Run first on the detector thread: pin it to ``models.detector_cpus``."""
        return "pinned" if self.detector.pin_calling_thread() else "not pinned"

    def capture_time_ns(self, frame: Frame, arrival_ns: int) -> int:
        return arrival_ns

    def next_capture_ns(self, last_index: int) -> int | None:
        return None  # a live camera paces itself; a recording is read ahead and held (publish_at_ns)

    def publish_at_ns(self, frame: Frame) -> int | None:
        """A recording plays at its RECORDED rate: frame k is published at the first grabbed
        frame's arrival + (its timestamp - that frame's timestamp), whatever the loop rate (a
        30 Hz recording gives a 90 Hz loop a new frame every third tick). The grabber reads the
        next frame as soon as the last is published, so reading and decoding it happens while
        the last one is in use, as a camera's exposure does."""
        if not self.recording:
            return None
        if self._grid_ns is None:
            self._grid_ns = self.clock.now_ns()
            self._ts0 = float(frame.timestamp_s)
        return self._grid_ns + int(round((float(frame.timestamp_s) - self._ts0) * 1e9))

    def loop_start_ns(self, ring: Any, period_ns: int) -> int:
        """Phase-lock to the camera: tick ``lead_ns`` after a frame's arrival (a free-running
        camera at the loop rate would otherwise deliver frames up to a period old)."""
        now = self.clock.now_ns()
        if ring.wait_newer(ring.published - 1, max(1.0, float(self.cfg.camera.timeout_s))):
            slot = ring.acquire_latest()
            arrival = int(ring.arrival_ns[slot]) if slot >= 0 else now
            if slot >= 0:
                ring.release(slot)
            now = self.clock.now_ns()
            k = max(1, -(-(now - arrival - self.lead_ns) // period_ns))
            return arrival + self.lead_ns + k * period_ns
        return now + period_ns

    # ---------------------------------------------------------------- trials
    def judge_grasp(self, record: Any, feedback: Any) -> GraspVerdict | None:
        decided = record.decided
        if decided is None:
            return GraspVerdict(None, "")
        ok, why = self._success_rule(decided, feedback.forces_n, float(self.cfg.control.success_min_force_n))
        return GraspVerdict(bool(ok), why + " (judged from the hand's forces)")


def _tracker(cfg: Any) -> SharedTracker | None:
    """The box tracker the detector path feeds (``models.detector_tracker``), shared with the loop."""
    return SharedTracker() if bool(cfg.models.detector_tracker) else None
