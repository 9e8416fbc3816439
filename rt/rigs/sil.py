"""``SilRig``: the software-in-the-loop world as a rig.

- camera: ``rt.sim.SimCamera``, the ray-cast D455 model of a table scene with the paper's
  objects (``rt.sim.world.SimWorld``: scene, reach model, head, contact);
- detect: the SIMULATED detector stage (``rt.sim.detector.SimDetector``: projected boxes
  with noise and misses, since the COCO-trained ONNX detector cannot recognise rendered
  primitives), then the real ``ObjectEstimator`` on the rendered depth;
- hand: the EMULATED RH56 on a real pty, driven through the same bridge a real hand uses:
  in this process on the session's ``SimClock`` with ``--fast`` (lockstep, reproducible),
  in its own process in real time;
- after each frame: the hand's read-back angles into the world (what the camera renders),
  and the world's contact into the emulator (the fingers stop on the object);
- trials: the world draws each trial's table and intended object, and judges a grasp by
  its contact rule (ground truth);
- render (``[sim] render``, docs/sim.md "Render modes"): in lockstep the camera renders only
  what the pipeline reads (around the marker; the objects and the boxes' depth when the
  detector runs, asked for from ``detect``), unless a listener reads whole frames.

Timing: frame k is captured at ``camera.t0_ns + k period`` on the loop clock. In real time
the camera renders it ``loop.sim_render_ahead_ms`` early (``AheadClock``) and the grabber
publishes it at its capture time, like a camera whose frames reach the host then; in
lockstep a frame is read once its capture time has come.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import numpy as np

from rt.camera.base import Frame
from rt.errors import ProsthandError
from rt.perception.tracking_frame import SharedTracker
from rt.rigs.base import FoundObject, GraspVerdict, Rig, RigInfo, TrialScene
from rt.runtime.clock import MonotonicClock, SimClock
from rt.runtime.hand_io import HandFeedback

SIL_NOTES = [
    "SIL session: the camera is SIMULATED (rt.sim: ray-cast D455 model of a table scene with the paper's objects)",
    "the hand is the EMULATED RH56 (firmware_bridge.emulator) on a real pty, driven through the same "
    "InspireHand bridge code a real hand uses; finger contact comes from the SIL world",
    "point clouds, k-means, sizes, marker tracking, intent, library lookup and grasp control run on the "
    "rendered frames",
    "the user's arm is SIMULATED: reaches to the intended object (drawn at random; docs/sim.md, reach model)",
]


IDENTITY_M = 0.10  # an estimate this close to a world object's centre is that object


class AheadClock:
    """The SIL camera's clock: the loop clock read ``offset_ns`` ahead (render-ahead).

    The SIL camera renders frame k (the world at its capture time t_k) ``offset_ns`` before
    t_k, and the grabber publishes it at t_k: a camera whose frames reach the host at their
    capture time. Set ``offset_ns`` after ``open()`` so the capture grid stays on the
    loop clock. 0 (``--fast``) = the loop clock itself."""

    def __init__(self, base: Any, offset_ns: int = 0) -> None:
        self.base = base
        self.offset_ns = int(offset_ns)
        self.simulated = base.simulated

    def now_ns(self) -> int:
        return self.base.now_ns() + self.offset_ns

    def sleep_until_ns(self, deadline_ns: int) -> None:
        self.base.sleep_until_ns(deadline_ns - self.offset_ns)

    def sleep_ns(self, duration_ns: int) -> None:
        self.base.sleep_ns(duration_ns)


def near_an_object(world: Any, t: float, radius_m: float = 0.30) -> bool:
    """Whether the wrist is within ``radius_m`` of any object's grip point (contact can only
    happen there; the contact computation is skipped elsewhere), or a contact is still set."""
    tr = getattr(world, "_trial", None)
    if tr is None or getattr(world, "_contact", None) is not None:
        return True
    w = world.wrist_world(t)
    return any(float(np.linalg.norm(g - w)) < radius_m for g in tr.grips)


class SilRig(Rig):
    """See the module docstring. ``fast``: lockstep on a ``SimClock`` (deterministic for a
    seed); ``layout``: None = config ``sim.layout``."""

    def __init__(self, cfg: Any, *, fast: bool, rate_hz: int, seed: int, layout: str | None = None,
                 hand_port: str | None = None) -> None:
        from calib.angle_map import AngleMap
        from rt.perception.detector_path import DetectorPath, proposal_settings
        from rt.perception.detector_zoom import ZoomSchedule
        from rt.perception.objects import ObjectEstimator
        from rt.sim.camera import SimCamera
        from rt.sim.detector import SimDetector
        from rt.sim.world import SimWorld

        self.cfg = cfg
        self.seed = int(seed)
        # the hand on [hand] port instead of the SIL's own emulator (run --sim with hand.port set)
        self.hand_port = hand_port or None
        if self.hand_port and fast:
            raise ProsthandError(
                f"{cfg.source}: hand.port = {self.hand_port!r} with --sim --fast: the hand on that port runs in real "
                "time and cannot follow the simulated clock; drop --fast to drive it in the SIL world, or add "
                "--emulated-hand to use the SIL's own emulated hand")
        self.clock = SimClock() if fast else MonotonicClock()
        self.lead_ns = 5_000_000 if fast else 2_000_000
        self.render_width = int(cfg.camera.width)
        self.default_trials: int | None = int(cfg.sim.trials)
        # the world and the detector stage from [sim] and [camera] (``layout``: --layout over sim.layout)
        self.world = SimWorld.from_config(cfg, seed=self.seed, layout=layout)
        self.ahead_ns = 0 if fast else int(float(cfg.loop.sim_render_ahead_ms) * 1e6)
        self.cam_clock = AheadClock(self.clock)
        self.camera = SimCamera(self.world, self.cam_clock, fps=rate_hz)
        self.angle_map = AngleMap.load(cfg.hand.calibration or None)
        self.sim_detector = SimDetector.from_config(self.world, cfg)
        # the detector stage's boxes -> the real object estimator on the rendered depth
        self.path = DetectorPath(self._sim_detections, ObjectEstimator(), tracker=_tracker(cfg),
                                 zoom=ZoomSchedule.from_config(cfg.models), **proposal_settings(cfg.models),
                                 grid_depth=self._grid_depth, box_depth=self._box_depth)
        # [sim] render: "roi" renders only what the pipeline reads (lockstep only: the detector
        # runs on the frame just rendered); a listener that reads whole frames needs "full"
        self.render_setting = str(getattr(cfg.sim, "render", "auto"))
        if self.render_setting == "roi" and not fast:
            from rt.errors import ConfigError

            raise ConfigError(f"{cfg.source}: sim.render = 'roi' needs --fast (a real-time SIL's detector thread reads "
                              "frames the camera has already moved past); use 'auto' or 'full'")
        self.world.render_mode = "roi" if fast and self.render_setting in ("auto", "roi") else "full"
        self.whole_frame_readers: list[str] = []
        self.lock = threading.RLock()
        self.link: Any = None
        self.hand: Any = None
        self.model: Any = None
        self.hand_io: Any = None
        self.spec: Any = None  # the current trial's rt.sim.world.TrialSpec
        self._fb = HandFeedback()
        self._state_fb = HandFeedback()

    # ---------------------------------------------------------------- life cycle
    def open(self) -> None:
        from rt.rigs.hand_link import HandLink

        hand_cfg = self.cfg.hand
        if self.hand_port:
            # a real hand or an external emulator on hand.port: the world reads it back over the bus
            self.link = HandLink.configured(hand_cfg, self.angle_map, source=self.cfg.source, sil=True)
        elif self.clock.simulated:
            # lockstep: the emulator's physics run on the session's SimClock, so it stays in process
            self.link = HandLink.emulated_in_process(hand_cfg, self.angle_map, seed=self.seed, clock=self.clock,
                                                     timeout_s=max(float(hand_cfg.timeout_s), 0.5),
                                                     hand_model=str(self.cfg.sim.hand_model))
        else:
            # real time: the emulated hand in its own process, like real hardware (rt.rigs.sil_hand)
            self.link = HandLink.emulated_process(hand_cfg, self.angle_map, seed=self.seed,
                                                  hand_model=str(self.cfg.sim.hand_model))
        self.hand = self.link.hand
        self.hand_description = self.link.description  # report.json rig.hand, also after close()
        self.model = self.link.model
        if hasattr(self.model, "state_source"):
            self.model.state_source = self._read_back_state
        self.camera.open()
        self.cam_clock.offset_ns = self.ahead_ns

    def attach(self, hand_io: Any) -> None:
        self.hand_io = hand_io

    def whole_frames_read_by(self, readers: list[str]) -> None:
        """The pipeline's listeners that read whole frames (``reads_frames``; a recorder, a
        viewer): with any, ``sim.render = "auto"`` renders every pixel."""
        self.whole_frame_readers = list(readers)
        if not readers:
            return
        if self.render_setting == "roi":
            from rt.errors import ConfigError

            raise ConfigError(f"{self.cfg.source}: sim.render = 'roi': listener(s) {', '.join(readers)} read whole "
                              "frames; use 'auto' or 'full'")
        self.world.render_mode = "full"

    def render_note(self) -> str:
        if self.world.render_mode == "roi":
            return ("SIL render 'roi' (sim.render): each frame renders only what the pipeline reads (colour + depth "
                    "around the wrist marker; the objects' visibility and the detection boxes' depth when the detector "
                    "runs); every other pixel is black with depth 0; a rendered pixel equals the full render's")
        why = f" (listeners reading whole frames: {', '.join(self.whole_frame_readers)})" if self.whole_frame_readers else ""
        return f"SIL render 'full' (sim.render = {self.render_setting!r}): every pixel of every frame{why}"

    def describe(self) -> RigInfo:
        notes = [*SIL_NOTES, self.sim_detector.description]
        if self.hand_port:
            notes[1] = (f"the hand is the one on hand.port = {self.hand_port} (a real RH56 or an emulator another "
                        "process serves), driven through the InspireHand bridge; the SIL world's contact cannot reach "
                        "it: the simulated object does not stop its fingers (a real object or the emulator's "
                        "--obstacle does), and the world judges grasps from its read-back")
        return RigInfo(kind="sil", camera="SIMULATED D455 (rt.sim ray-cast world)", detector=self.sim_detector.description,
                       hand=getattr(self, "hand_description", None) or (
                           f"hand on hand.port {self.hand_port}" if self.hand_port else "EMULATED RH56"),
                       simulated_camera=True, simulated_detector=True, emulated_hand=not self.hand_port,
                       ground_truth=True, notes=[*notes, self.render_note()])

    def selftest_checks(self) -> list[tuple[str, Callable[[], str]]]:
        from rt.runtime.selftest import check_hand

        return [("hand", check_hand(self.hand))]

    # ---------------------------------------------------------------- frames
    def _sim_detections(self, frame: Frame, window: tuple[int, int, int, int] | None = None) -> list:
        with self.lock:
            dets = self.sim_detector.detect_frame(frame, window)
            if dets:
                self._box_depth(frame, [d.box for d in dets])
            return dets

    def _grid_depth(self, frame: Frame, step: int) -> np.ndarray | None:
        with self.lock:  # the depth proposals' coarse grid ("roi" render: cast here)
            return self.world.render_grid(frame, step)

    def _box_depth(self, frame: Frame, boxes: list) -> None:
        with self.lock:  # "roi" render: the depth the estimates of these boxes read (no-op in "full")
            self.world.render_depth(frame, boxes, grow=max(0.5, float(self.path.estimator.plane_margin)))

    def detect(self, frame: Frame) -> list[FoundObject]:
        return self.path(frame)

    def world_time_s(self) -> float:
        """SIL session time (the world's and the SIL camera's time base) of now."""
        return (self.clock.now_ns() - self.camera.t0_ns) * 1e-9

    def capture_time_ns(self, frame: Frame, arrival_ns: int) -> int:
        # real time publishes at it (render-ahead; later only when the render ran late,
        # counted), lockstep reads the frame at the tick ``lead`` after it
        return self.camera.t0_ns + int(round(frame.timestamp_s * 1e9))

    def _next_index(self, last_index: int) -> int:
        k = last_index + 1
        while self.world.frame_dropped(k):
            k += 1
        return k

    def next_capture_ns(self, last_index: int) -> int | None:
        # real time: start rendering ``ahead_ns`` before the capture time
        return self.camera.t0_ns + self._next_index(last_index) * self.camera.period_ns - self.ahead_ns

    def frame_due(self, last_index: int) -> bool:
        return self.next_capture_ns(last_index) <= self.clock.now_ns()

    def publish_at_ns(self, frame: Frame) -> int | None:
        return self.capture_time_ns(frame, 0)

    def after_frame(self, frame: Frame) -> None:
        io = self.hand_io
        if io is not None:
            io.feedback(self._fb)
            if self._fb.t_ns >= 0:
                self.world.set_hand_angles(self._fb.angles_rad)
        if near_an_object(self.world, frame.timestamp_s):
            self.world.apply_contact(self.model, frame.timestamp_s, self.angle_map)

    def _read_back_state(self) -> tuple[np.ndarray, np.ndarray]:
        """(angle_raw, force_raw) of the emulated hand from the latest bus read-back (the
        world reads the hand through this when the emulator runs in its own process)."""
        io = self.hand_io
        if io is None:
            return np.full(6, 1000.0), np.zeros(6)
        io.feedback(self._state_fb)
        if self._state_fb.t_ns < 0:
            return np.full(6, 1000.0), np.zeros(6)
        return (self.angle_map.to_raw_float(self._state_fb.angles_rad, clip=True),
                self.angle_map.force_raw(self._state_fb.forces_n))

    def loop_start_ns(self, ring: Any, period_ns: int) -> int:
        """The camera's grid: ``lead_ns`` after a capture time, two periods ahead."""
        now = self.clock.now_ns()
        t_open = self.camera.t0_ns
        k = (now - t_open) // period_ns + 2
        return t_open + k * period_ns + self.lead_ns

    # ---------------------------------------------------------------- trials
    def new_scene(self, index: int) -> TrialScene:
        # the previous trial's object out of the emulated hand at once (a stale contact would
        # stop the fingers of the next reach on a phantom object)
        spec = self.world.new_trial(index, self.world_time_s(), hand_model=self.model)
        self.spec = spec
        return TrialScene(index=index, intended=spec.intended_class, layout=spec.layout, spacing_m=spec.spacing_m,
                          objects=[{"id": o.id, "class": o.class_name} for o in spec.objects])

    def judge_grasp(self, record: Any, feedback: Any) -> GraspVerdict | None:
        # never wait for the SIL camera inside a stage: while it renders (it holds the lock)
        # the judgement moves to the next frame
        if not self.lock.acquire(blocking=False):
            return None
        try:
            ok, why = self.world.grasp_success(feedback.forces_n, feedback.angles_rad, t=self.world_time_s())
        finally:
            self.lock.release()
        if not record.intent_correct:  # the committed object is not the one the user reaches for
            return GraspVerdict(False, f"wrong object decided ({record.decided}, not the intended "
                                f"{record.intended}); {why}")
        return GraspVerdict(bool(ok), why)

    def is_intended(self, xyz: Any, frame_ns: int) -> bool | None:
        """By identity, not class (a detector may name the right object wrongly): the world
        object nearest to ``xyz`` at the frame's time, within ``IDENTITY_M``, is the intended one."""
        spec = self.spec
        if spec is None:
            return None
        # no lock: the trial (set by the loop thread itself, in new_scene) and the head pose are
        # only read here, and waiting for the camera thread's render (~10 ms, under the lock)
        # inside the control stage cost a deadline miss at every commit at 90 Hz
        objs = self.world.objects_in_camera((frame_ns - self.camera.t0_ns) * 1e-9)
        p = np.asarray(xyz, dtype=float)
        d = [float(np.linalg.norm(np.asarray(o.xyz) - p)) for o in objs]
        i = int(np.argmin(d))
        return bool(objs[i].id == spec.intended_id and d[i] <= IDENTITY_M)

    def decision_doc(self, commit_frame_ns: int | None) -> float | None:
        """DoC (0..1) of the commit: (D_start - D_commit) / (D_start - D_end) of the world's
        true wrist path to the INTENDED object (the paper's definition, measured with ground
        truth: neither the tracked wrist nor the decided object)."""
        spec = self.spec
        if spec is None or commit_frame_ns is None:
            return None
        world = self.world
        with self.lock:
            t0 = spec.start_time_s + spec.onset_s
            ts = np.linspace(t0, t0 + spec.reach_duration_s, 60)
            obj = next(o for o in spec.objects if o.id == spec.intended_id)
            target = world.camera_pose_at(spec.start_time_s).to_world(np.asarray(obj.xyz))
            d = np.array([np.linalg.norm(world.wrist_world(tt) - target) for tt in ts])
            tc = (commit_frame_ns - self.camera.t0_ns) * 1e-9  # world time
            dc = float(np.linalg.norm(world.wrist_world(tc) - target))
        span = d[0] - d[-1]
        return None if span <= 0 else round(float(np.clip((d[0] - dc) / span, 0.0, 1.0)), 4)

    def user_input(self, now_ns: int) -> Any:
        """The simulated user: selects the gesture of the object they reach for, and triggers the
        close ``sim.emg_trigger_delay_s`` after the wrist has arrived (Static-MC)."""
        from rt.control.static_session import UserInput

        spec = self.spec
        if spec is None:
            return None
        arrived = spec.start_time_s + spec.onset_s + spec.reach_duration_s + float(self.cfg.sim.emg_trigger_delay_s)
        return UserInput(spec.intended_class, (now_ns - self.camera.t0_ns) * 1e-9 >= arrived)

    def reach_end_ns(self) -> int | None:
        """Loop-clock time the simulated wrist stops at the grasp point (the reach's end)."""
        spec = self.spec
        if spec is None:
            return None
        return self.camera.t0_ns + int(round((spec.start_time_s + spec.onset_s + spec.reach_duration_s) * 1e9))

    def trial_limit_s(self, max_trial_s: float) -> float:
        """Give up a reach after --max-trial-s, or 4 s after the reach's planned end."""
        if self.spec is not None:
            return min(max_trial_s, float(self.spec.end_s) + 4.0)
        return max_trial_s


def _tracker(cfg: Any) -> SharedTracker | None:
    """The box tracker the detector path feeds (``models.detector_tracker``), shared with the loop."""
    return SharedTracker() if bool(cfg.models.detector_tracker) else None
