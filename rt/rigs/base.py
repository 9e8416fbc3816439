"""The ``Rig``: everything a session needs from the world, behind one interface.

A session (``rt.session``) runs the same per-frame pipeline whether the world is a table in
a lab or the SIL. What differs is the rig it runs on (ros2_control calls this the hardware
interface; python-can's ``Bus`` backends are the same idea):

==================  =========================================  ============================
the session needs   ``SilRig`` (``rt.rigs.sil``)                ``HardwareRig`` (``rt.rigs.hardware``)
==================  =========================================  ============================
clock               SimClock (``--fast``, lockstep) or          MonotonicClock
                    MonotonicClock (real-time SIL)
camera              ``SimCamera``: the rendered D455            RealSense live, ``.bag`` or folder recording
detect(frame)       simulated detector stage (projected boxes)  the ONNX detector
                    -> ObjectEstimator on the rendered depth    -> ObjectEstimator on the depth
hand                emulated RH56 on a real pty (in process in  the configured hand (serial / CAN), or the
                    lockstep, its own process in real time)     emulator when a recording has no hand.port
after each frame    contact from the world into the emulator,   nothing
                    the world's hand pose from the read-back
trial scene         the world draws one (ground truth: the      none (the user decides)
                    intended object, spacing, success rule)
==================  =========================================  ============================

The frame-timing methods make a rig a ``rt.runtime.workers.FrameSchedule`` (the camera
grabber asks it when to read and publish, and which capture time a frame has).

Life cycle: construct (no threads, no I/O: the cold-start warm-up children are forked after
this), ``open()`` (hand link, camera), ``attach(hand_io)`` once the session's hand thread
exists, then frames and trials, and ``close()`` (idempotent, never raises).
"""

from __future__ import annotations

import threading
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from rt.camera.base import Frame
from rt.perception.detector_path import FoundObject
from rt.runtime.workers import ArrivalSchedule


@dataclass(frozen=True)
class RigInfo:
    """What a rig says about itself (report.json ``rig`` and ``notes``)."""

    kind: str  # "sil" | "hardware"
    camera: str
    detector: str
    hand: str
    simulated_camera: bool
    simulated_detector: bool
    emulated_hand: bool
    ground_truth: bool  # the rig knows the intended object and judges a grasp's success itself
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items() if k != "notes"}


@dataclass(frozen=True)
class TrialScene:
    """The table of a trial, where the rig knows it (SIL): what the report's trial says."""

    index: int
    intended: str  # class of the object the user reaches for
    layout: str
    spacing_m: float  # 0 for a single object
    objects: list[dict[str, str]]  # [{"id", "class"}]


@dataclass(frozen=True)
class GraspVerdict:
    """A rig's judgement of a finished grasp: ``success`` None = not judged (no ground truth
    and no decided object)."""

    success: bool | None
    reason: str


class Rig(ArrivalSchedule, ABC):
    """See the module docstring. Attributes set by every rig:

    - ``clock``: the loop's clock (``rt.runtime.clock``); ``clock.simulated`` = lockstep;
    - ``camera``: a ``rt.camera.base.CameraSource`` (opened by ``open``);
    - ``link``: the ``rt.rigs.hand_link.HandLink`` behind ``hand`` (set by ``open``);
    - ``hand``: the ``firmware_bridge.InspireHand`` (valid after ``open``);
    - ``angle_map``: the hand's ``calib.angle_map.AngleMap``;
    - ``lock``: held while the world renders or changes (grabber reads, trial set-up,
      success judging); a plain lock where nothing is shared;
    - ``lead_ns``: the loop ticks this long after a frame's capture time;
    - ``render_width``: the SIL renderer's width for the cold-start warm-up children
      (None: the rig renders nothing).
    """

    clock: Any
    hand: Any
    angle_map: Any
    lock: threading.RLock
    lead_ns: int
    render_width: int | None = None
    camera: Any = None
    link: Any = None

    # ---------------------------------------------------------------- life cycle
    @abstractmethod
    def open(self) -> None:
        """Start the hand link and open the camera."""

    def close(self) -> None:
        """Close the camera and the hand link (``self.link``, a ``rt.rigs.hand_link.HandLink``),
        stop what ``open`` started (idempotent, never raises)."""
        if self.camera is not None:
            try:
                self.camera.close()
            except Exception:  # noqa: BLE001 - closing must not mask the session's outcome
                pass
        if self.link is not None:
            self.link.close()
            self.link = None

    def attach(self, hand_io: Any) -> None:
        """The session's hand thread (``rt.runtime.hand_io.HandIO``), once it exists."""
        return None

    @abstractmethod
    def describe(self) -> RigInfo:
        """What this rig is made of (simulated, emulated or real parts)."""

    @abstractmethod
    def selftest_checks(self) -> list[tuple[str, Callable[[], str]]]:
        """The start-up self-test's named checks (``rt.runtime.selftest``)."""

    # ---------------------------------------------------------------- frames
    @abstractmethod
    def detect(self, frame: Frame) -> list[FoundObject]:
        """The object-detection stage on one frame (runs on the detector thread)."""

    path: Any = None  # the rig's rt.perception.detector_path.DetectorPath (detect runs it)

    def detector_thread_init(self) -> str | None:
        """Run first on the detector thread (e.g. pin it to its CPUs); None: nothing to do."""
        return None

    @abstractmethod
    def capture_time_ns(self, frame: Frame, arrival_ns: int) -> int:
        """The frame's capture time on the loop clock."""

    # next_capture_ns, frame_due, publish_at_ns, after_frame: ``FrameSchedule``'s (defaults
    # of ``ArrivalSchedule``: read as the camera delivers, publish on arrival, nothing after)

    @abstractmethod
    def loop_start_ns(self, ring: Any, period_ns: int) -> int:
        """Where a trial's loop grid starts: ``lead_ns`` after a capture time, in the future."""

    # ---------------------------------------------------------------- trials
    def new_scene(self, index: int) -> TrialScene | None:
        """Set up trial ``index``'s table (called under ``lock``); None: the rig has no ground truth."""
        return None

    @abstractmethod
    def judge_grasp(self, record: Any, feedback: Any) -> GraspVerdict | None:
        """Judge the grasp the controller just finished (``record``: the trial's
        ``TrialRecord``, ``feedback``: the latest ``HandFeedback``); None: cannot judge now
        without waiting (retry next frame)."""

    def is_intended(self, xyz: Any, frame_ns: int) -> bool | None:
        """Whether the object estimated at ``xyz`` (camera frame of the frame captured at
        ``frame_ns``) is the one the user reaches for; None: no ground truth."""
        return None

    def decision_doc(self, commit_frame_ns: int | None) -> float | None:
        """DoC (0..1) of the intended object at the commit (ground truth only)."""
        return None

    def reach_end_ns(self) -> int | None:
        """Loop-clock time the user's wrist stops at the grasp point (ground truth only)."""
        return None

    def user_input(self, now_ns: int) -> Any:
        """What the user tells a myoelectric controller now (``rt.control.static_session.UserInput``:
        the selected object, the close trigger); None: this rig has no such user."""
        return None

    def trial_limit_s(self, max_trial_s: float) -> float:
        """How long a reach may last before the trial times out (s)."""
        return max_trial_s
