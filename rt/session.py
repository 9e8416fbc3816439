"""The main job: one grasp session, real (D455 + hand) or SIL (rendered world + emulated hand).

Wiring (docs/runtime.md has the picture and every definition):

- threads: the loop (caller's thread), ``camera`` (``CameraGrabber``: the only blocking
  camera read; SIL: renders the world), ``detector`` (``DetectorWorker`` at
  ``models.detector_rate_hz``), ``hand-io`` (``HandIO`` mailbox) and, in SIL, the emulator's
  pty server. ``--fast`` runs all of them in lockstep on a ``SimClock`` inside the loop
  thread (same seed -> same result).
- stages per frame (fixed at start, timed in ns): acquire, objects, marker, intent,
  control, command, [hand: lockstep only], trial, telemetry (optional).
- a trial: wait for the first detector result of the new scene -> reach (intent + grasp
  control) -> ``grasp_done`` (SIL: success judged by the world's contact rule) -> release
  -> next trial. Timeout, safe stop or SIGTERM end a trial early.
"""

from __future__ import annotations

import math
import os
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from rt.clock import MonotonicClock, SimClock
from rt.config import Config
from rt.deadline import DeadlineMonitor, Level
from rt.errors import CameraError, ProsthandError
from rt.events import EventLog
from rt.frame_ring import FrameRing
from rt.hand_io import HandCommand, HandFeedback, HandIO, boottime_s
from rt.intent.base import SceneObject
from rt.jitter import (
    IdleCollector,
    apply_gc_freeze,
    apply_jitter_settings,
    apply_sched_fifo,
    release_gc_freeze,
)
from rt.loop import FixedRateLoop, Stage, StallInjector, percentiles
from rt.service import Notifier
from rt.trial_log import TRIALS_FILE, TrialLog
from rt.workers import CameraGrabber, DetectorWorker

STAGES_RT = ("acquire", "objects", "marker", "intent", "control", "command", "trial", "telemetry")
STAGES_LOCKSTEP = ("acquire", "objects", "marker", "intent", "control", "command", "hand", "trial", "telemetry")
OPTIONAL_STAGES = ("telemetry",)
MAX_PLOTTED_TRIALS = 12  # traces kept for the plots (the last ones)
EVENTS_HELD = 400  # events held in memory (the first and last halves): what report.json keeps
EVENTS_FILE = "events.jsonl"  # the full event log, in the report folder
MAX_HELD_TRIALS = 1000  # --trials up to this: every record in memory without a report folder
HELD_TRIALS = 8  # an unbounded session without a report folder: the last records only
HELD_TRIALS_WITH_FILE = 1  # with a report folder the records are read back from trials.jsonl
STATE_CODES = {"INTENT": 0, "GRASPING": 1, "TIGHTENING": 2, "HOLD": 3, "RELEASE": 4, "SAFE": 5}

SIL_NOTES = [
    "SIL session: the camera is SIMULATED (rt.sim: ray-cast D455 model of a table scene with the paper's objects)",
    "the hand is the EMULATED RH56 (firmware_bridge.emulator) on a real pty, driven through the same "
    "InspireHand bridge code a real hand uses; finger contact comes from the SIL world",
    "the object detector stage is SIMULATED: boxes of the rendered objects with noise and misses "
    "(the ONNX detector cannot recognise rendered primitives); point clouds, k-means, sizes, marker "
    "tracking, MTR-GIE, library lookup and grasp control run on the rendered frames",
    "the user's arm is SIMULATED: minimum-jerk reaches to the intended object (drawn at random)",
]


class SessionStop(ProsthandError):
    """Raised inside the session when it must end (SIGTERM)."""


def process_start_boottime_s() -> float | None:
    """Start time of this process in CLOCK_BOOTTIME seconds (from /proc/self/stat)."""
    try:
        fields = Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()
        return int(fields[19]) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None


@dataclass
class RunOptions:
    sim: bool = False
    fast: bool = False
    trials: int | None = None  # None: config sim.trials (SIL) / unlimited (real)
    rate_hz: int | None = None  # None: config loop.rate_hz
    seed: int | None = None  # None: config sim.seed
    report_dir: Path | None = None
    stall_ms: float | None = None
    stall_every: int = 1
    stall_stage: str = "intent"
    max_frames: int | None = None  # stop after this many frames (profile)
    exit_after_first_command: bool = False  # start-up measurement
    exit_after_first_detection: bool = False  # start-up measurement, detector included
    recording: str | None = None  # profile --recording
    layout: str = "multi"
    max_trial_s: float = 12.0
    release_timeout_s: float = 2.0
    real_release_after_s: float = 2.0
    progress: bool = True
    plots: bool = True
    forced_sim_reason: str | None = None  # why SIL runs without --sim


@dataclass
class TrialRecord:
    index: int
    object: str | None = None  # intended object's class (SIL) / committed class (real)
    intended: str | None = None
    decided: str | None = None
    success: bool | None = None
    success_reason: str = ""
    outcome: str = "running"  # grasp_done | timeout | safe_stop | hand_fault | bus_fault | stopped | no_objects
    duration_s: float | None = None
    r2: float | None = None
    rmse_deg: float | None = None
    r2_per_dof: list[float] | None = None
    rmse_deg_per_dof: list[float] | None = None
    # each DOF only up to where contact stopped it (its own grasping stage; see finish_trial)
    r2_to_contact: float | None = None
    rmse_deg_to_contact: float | None = None
    r2_per_dof_to_contact: list[float | None] | None = None
    decision_doc: float | None = None
    decision_time_s: float | None = None
    spacing_m: float | None = None
    layout: str | None = None
    objects: list[dict[str, Any]] = field(default_factory=list)
    frames: int = 0
    grasp_samples: int = 0
    locked_dofs: list[int] = field(default_factory=list)
    t_start_ns: int = 0
    t_end_ns: int = 0

    def to_dict(self) -> dict[str, Any]:
        d = {k: v for k, v in self.__dict__.items() if not k.startswith("t_")}
        d["trial_time_s"] = round((self.t_end_ns - self.t_start_ns) * 1e-9, 4)
        return d


class ObjectIds:
    """Stable object ids across detector runs (the head camera turns, so positions move).

    A detection of class c takes the id of the known object of class c when there is
    exactly one; among several, the nearest within ``match_m``; otherwise a new id
    (``c``, ``c#2``, ...). ``known`` keeps every object seen in this scene with its latest
    estimate (a missed detection does not make an object vanish)."""

    def __init__(self, match_m: float = 0.15) -> None:
        self.match_m = match_m
        self._known: dict[str, SceneObject] = {}

    @property
    def known(self) -> list[SceneObject]:
        return list(self._known.values())

    def reset(self) -> None:
        self._known = {}

    def assign(self, found: list[tuple[str, np.ndarray, np.ndarray]]) -> list[SceneObject]:
        out: list[SceneObject] = []
        used: set[str] = set()
        for cls, xyz, size in found:
            cands = [o for o in self._known.values() if o.class_name == cls and o.id not in used]
            best = None
            if len(cands) == 1 and sum(1 for c, _, _ in found if c == cls) == 1:
                best = cands[0]
            elif cands:
                d = [float(np.linalg.norm(np.asarray(o.xyz) - xyz)) for o in cands]
                i = int(np.argmin(d))
                best = cands[i] if d[i] < self.match_m else None
            if best is not None:
                oid = best.id
            else:
                taken = set(self._known) | used
                oid, n = cls, 2
                while oid in taken:
                    oid, n = f"{cls}#{n}", n + 1
            used.add(oid)
            obj = SceneObject(oid, cls, tuple(float(v) for v in xyz), tuple(float(v) for v in size))
            self._known[oid] = obj
            out.append(obj)
        return out


class Trace:
    """Per-trial telemetry, preallocated (one row per frame)."""

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self.t_s = np.zeros(capacity)
        self.state = np.zeros(capacity, dtype=np.int8)
        self.d_m = np.full(capacity, np.nan)
        self.target = np.full((capacity, 6), np.nan)  # F(D) (rad) while GRASPING
        self.actual = np.full((capacity, 6), np.nan)  # read back over the bus (rad)
        self.fb_age_s = np.full(capacity, np.nan)
        self.locked = np.zeros((capacity, 6), dtype=np.bool_)  # DOF stopped by contact (GRASPING)
        self.running: list[str | None] = [None] * capacity
        self.n = 0

    def reset(self) -> None:
        self.n = 0
        self.d_m[:] = np.nan
        self.target[:] = np.nan
        self.actual[:] = np.nan
        self.locked[:] = False


class Pipeline:
    """Components + the per-frame stages + the trial state machine."""

    def __init__(self, *, cfg: Config, opts: RunOptions, clock: Any, events: EventLog, rate_hz: int,
                 camera: Any, hand: Any, detect: Callable[[Any], list[tuple[str, np.ndarray, np.ndarray]]],
                 angle_map: Any, time_of: Callable[[Any, int], int], lead_ns: int,
                 next_capture_ns: Callable[[int], int] | None, after_frame: Callable[[Any], None] | None,
                 frame_ready: Callable[[int], bool] | None = None,
                 publish_at: Callable[[Any], int] | None = None, world: Any = None, world_lock: threading.RLock | None = None) -> None:
        from rt.control.grasp import GraspController
        from rt.geometry.marker import MarkerTracker
        from rt.gesture.library import GestureLibrary
        from rt.intent.mtr_gie import MtrGie

        self.cfg = cfg
        self.opts = opts
        self.clock = clock
        self.events = events
        self.lockstep = bool(clock.simulated)
        self.rate_hz = rate_hz
        self.world = world
        self.world_lock = world_lock if world_lock is not None else threading.RLock()
        self.camera = camera
        self.hand = hand
        self.angle_map = angle_map
        self.lead_ns = int(lead_ns)
        intr = camera.intrinsics
        self.ring = FrameRing(4, intr.height, intr.width)
        self.grabber = CameraGrabber(camera, self.ring, clock, time_of, events, timeout_s=float(cfg.camera.timeout_s),
                                     lock=self.world_lock, next_capture_ns=next_capture_ns, after_frame=after_frame,
                                     frame_ready=frame_ready, publish_at=publish_at)
        self.detector = DetectorWorker(detect, self.ring, clock, float(cfg.models.detector_rate_hz), events,
                                       lockstep=self.lockstep)
        period = int(round(1e9 / rate_hz))
        names = STAGES_LOCKSTEP if self.lockstep else STAGES_RT
        self.monitor = DeadlineMonitor(period, int(cfg.loop.margin_ms * 1e6), names,
                                       max_consecutive_misses=int(cfg.loop.max_consecutive_misses),
                                       recover_frames=int(cfg.loop.recover_frames), events=events)
        fifo = None
        if bool(cfg.loop.sched_fifo):
            def fifo() -> str:
                return apply_sched_fifo(True, int(cfg.loop.sched_priority))
        self.hand_io = HandIO(hand, clock, max_age_ns=self.monitor.budget_ns, events=events, lockstep=self.lockstep,
                              poll_s=2.0 / rate_hz,  # commands pace the bus; poll only when they stop
                              thread_init=fifo)
        self.tracker = MarkerTracker(intr.width, intr.height)
        self.intent = MtrGie.from_config(cfg.intent)
        self.library = GestureLibrary.load(cfg.library.path or None)
        self.controller = GraspController(cfg.control, self.library, angle_map, hand_side=cfg.intent.hand_side,
                                          events=events)
        self.ids = ObjectIds()
        self.gc = IdleCollector()
        self.notifier = Notifier()
        self.status_cb: Callable[[], None] | None = None
        self._last_status_ns = 0
        stall = None
        if opts.stall_ms:
            if opts.stall_stage not in names:
                raise ProsthandError(f"--inject-stage {opts.stall_stage!r}: not a stage (stages: {', '.join(names)})")
            stall = StallInjector(opts.stall_stage, int(opts.stall_ms * 1e6), int(opts.stall_every))
        stages = [Stage(n, getattr(self, f"_st_{n}"), optional=n in OPTIONAL_STAGES) for n in names]
        self.loop = FixedRateLoop(clock, rate_hz, stages, monitor=self.monitor, idle=self._idle, stall=stall,
                                  capacity=1 << 17)
        # per-frame state (preallocated)
        self.fb = HandFeedback()
        self.wrist = np.zeros(3)
        self.wrist_ok = False
        self.slot = -1
        self.last_seq = -1
        self.min_seq = -1
        self.frame = None
        self.frame_ns = 0
        self.have_frame = False
        self.no_frame = 0
        self.est = None
        self.cmd_angles: np.ndarray | None = None
        self.cmd_state = "INTENT"
        self._pool = np.zeros((4, 6))
        self._pool_i = 0
        self.seq = 0
        self.det_seen = -1
        self.trace = Trace(int(rate_hz * (opts.max_trial_s + opts.release_timeout_s + 10)))
        self.trial: TrialRecord | None = None
        self.spec: Any = None
        self.phase = "idle"
        self.phase_since_ns = 0
        self.stop_requested = False
        self.first_command_boottime_s: float | None = None
        self._t_move_ns: int | None = None
        self._t0_wrist: np.ndarray | None = None
        self._commit_frame_t: float | None = None
        self._commit_frame_ns: int | None = None
        self._grasp_rows: list[int] = []
        self._hold_ns: int | None = None
        self._grasp_pending = False  # grasp_done seen, success not judged yet (world busy)
        self.detector_frames_seen = 0
        self._intent_objects = 0
        self.detector_path: Any = None  # rt.warmup.DeferredDetectorPath while a cold start compiles it

    # ------------------------------------------------------------------ lifecycle
    def warm_up(self, children: list | None = None) -> float:
        """Run every per-frame kernel once before the loop (numba JIT compile / cache load,
        ONNX warm-up) so none of it lands in a budgeted stage; returns the seconds it took.

        ``children``: the warm-up children the session started (cold numba cache). The
        renderer's is waited for before the first frame. The detector path's are waited for
        here in lockstep mode (results must not depend on compile times); in real time
        the loop starts without them and the detector thread is held until they are done
        and their kernels are loaded (``detector_path``), so the hand is commanded while
        they compile."""
        from rt.warmup import (
            DeferredDetectorPath,
            split_children,
            wait_for,
            warm_marker_tracker,
            warm_object_estimator,
        )

        t = time.perf_counter()
        render_children, detector_children = split_children(children or [])
        self._warm_control()
        wait_for(render_children)
        with self.world_lock:
            frame = self.camera.read(max(2.0, float(self.cfg.camera.timeout_s)))
            self.ring.put(frame, self.clock.now_ns(), self.clock.now_ns())
        slot = self.ring.acquire_latest()
        try:
            f = self.ring.frame(slot)
            self.tracker.update(f)
            warm_marker_tracker(f.intrinsics.width, f.intrinsics.height)  # all of it, marker seen or not
            if detector_children and not self.lockstep and bool(self.cfg.loop.defer_detector_warmup):
                self.detector_path = DeferredDetectorPath(detector_children)
                self.detector.hold_until(self.detector_path.ready)
            else:
                wait_for(detector_children)
                warm_object_estimator()  # both estimator paths: loaded now, never compiled on the detector thread
                self.detector.fn(f)
        finally:
            self.ring.release(slot)
        self.tracker.reset()
        self.last_seq = self.ring.published - 1
        return time.perf_counter() - t

    def _warm_control(self) -> None:
        # the gesture function F(D) the controller evaluates from GRASPING on (the made-up
        # reach below does not commit); the types of SGGMFunction.evaluate_into
        from rt.gesture.sggm import DEGREE, N_DOF, eval_poly6_into

        eval_poly6_into(np.zeros((N_DOF, DEGREE + 1)), 0.0, 1.0, 0.5, np.empty(N_DOF))
        # the control path: intent estimator and grasp controller on a made-up reach
        obj = SceneObject("warm-up", "cup", (0.0, 0.1, 0.7), (0.08, 0.1, 0.08))
        self.intent.reset([obj])
        self.controller.reset([obj])
        fb = HandFeedback()
        fb.angles_rad[:] = self.controller.semi_fist
        fb.t_ns = self.clock.now_ns()
        now = self.clock.now_ns() * 1e-9
        for k in range(12):
            wrist = np.array([0.25 - 0.02 * k, 0.1, 0.45 + 0.02 * k])
            est = self.intent.update(now + k / 30, wrist)
            self.controller.step(now + k / 30, wrist, now + k / 30, est, fb)
        self.intent.reset([])
        self.controller.reset([])

    def start_threads(self) -> None:
        self.hand_io.start()
        if not self.lockstep:
            self.grabber.start()
            self.detector.start()

    def stop_threads(self) -> None:
        self.detector.stop()
        self.grabber.stop()
        self.hand_io.stop()

    def _idle(self, slack_ns: int) -> None:
        self.notifier.watchdog()
        self.gc(slack_ns)
        if self.status_cb is not None and slack_ns > 5_000_000:
            now = time.monotonic_ns()
            if now - self._last_status_ns > 250_000_000:
                self._last_status_ns = now
                self.status_cb()

    def now_s(self) -> float:
        return self.clock.now_ns() * 1e-9

    def world_time_s(self) -> float:
        """SIL session time (the world's and the SIL camera's time base) of now."""
        return (self.clock.now_ns() - self.camera.t0_ns) * 1e-9

    def frame_time_s(self) -> float:
        return self.frame_ns * 1e-9

    # ------------------------------------------------------------------ trials
    def begin_trial(self, index: int) -> TrialRecord:
        with self.world_lock:
            spec = None
            if self.world is not None:
                spec = self.world.new_trial(index, self.world_time_s())
            self.min_seq = self.grabber.first_seq_after_now() - 1  # frames of the old scene are refused
        self.spec = spec
        tr = TrialRecord(index=index)
        if spec is not None:
            tr.object = spec.intended_class
            tr.intended = spec.intended_class
            tr.spacing_m = spec.spacing_m
            tr.layout = spec.layout
            tr.objects = [{"id": o.id, "class": o.class_name} for o in spec.objects]
        tr.t_start_ns = self.clock.now_ns()
        self.trial = tr
        self.ids.reset()
        self.tracker.reset()
        self.intent.reset([])
        self.controller.reset([])
        self.detector.reset()
        self.det_seen = -1
        self.est = None
        self.trace.reset()
        self.phase = "wait_objects"
        self.phase_since_ns = tr.t_start_ns
        self._t_move_ns = None
        self._t0_wrist = None
        self._commit_frame_t = None
        self._commit_frame_ns = None
        self._hold_ns = None
        self._grasp_pending = False
        self.monitor.rearm(tr.t_start_ns)
        return tr

    def _set_phase(self, phase: str, **detail: Any) -> None:
        self.phase = phase
        self.phase_since_ns = self.clock.now_ns()
        self.events.log(self.phase_since_ns, f"trial.{phase}", self.loop.frames,
                        trial=self.trial.index if self.trial else -1, **detail)

    def _end_trial(self, ctx: Any, outcome: str) -> None:
        tr = self.trial
        if tr is not None and tr.outcome == "running":
            tr.outcome = outcome
        self.phase = "done"
        ctx.stop = True

    # ------------------------------------------------------------------ stages
    def _st_acquire(self, ctx: Any) -> None:
        if self.lockstep:
            # read the hand back at this frame's time (nothing is pending: a read-only cycle),
            # so control sees angles of now, not of the previous frame's write
            self.hand_io.cycle()
            self.grabber.grab_once()
        if self.slot >= 0:
            self.ring.release(self.slot)
            self.slot = -1
        slot = self.ring.acquire_latest(max(self.last_seq, self.min_seq))
        if slot < 0:
            self.have_frame = False
            self.no_frame += 1
            return
        self.slot = slot
        self.have_frame = True
        self.last_seq = int(self.ring.seq[slot])
        self.frame_ns = int(self.ring.t_ns[slot])
        self.frame = self.ring.frame(slot)

    def _st_objects(self, ctx: Any) -> None:
        if self.lockstep:
            self.detector.poll(self.clock.now_ns())
        res = self.detector.latest()
        if res is None or res.seq == self.det_seen or res.frame_seq <= self.min_seq or self.phase == "warming":
            return
        self.det_seen = res.seq
        self.detector_frames_seen += 1
        n_known = len(self.ids.known)
        if not self.ids.assign(res.value):
            return
        known = self.ids.known
        if self.phase == "wait_objects":
            self.intent.reset(known)
            self._set_objects_confirmed(False)  # until a second detector result agrees
            self.controller.reset(known)
            self._intent_objects = len(known)
            self._set_phase("reach", objects=[o.id for o in known])
            return
        self.controller.update_objects(known, self.now_s())
        if len(known) == n_known:
            self._set_objects_confirmed(True)
        est = self.est
        if len(known) > n_known and (est is None or (est.committed is None and est.travel_m < 0.05)):
            # an object missed by the first detection, seen before the reach got going:
            # restart the estimate with the full table
            self.intent.reset(known)
            self.est = None
            self.events.log(self.clock.now_ns(), "trial.objects_added", self.loop.frames, objects=[o.id for o in known])

    def _set_objects_confirmed(self, ok: bool) -> None:
        if hasattr(self.intent, "objects_confirmed"):  # MTR-GIE's single-object commit
            self.intent.objects_confirmed = ok

    def _st_marker(self, ctx: Any) -> None:
        if not self.have_frame:
            return
        w = self.tracker.update(self.frame)
        if w is None:
            self.wrist_ok = False
            return
        self.wrist[:] = w
        self.wrist_ok = True
        if self.phase == "reach":
            if self._t0_wrist is None:
                self._t0_wrist = self.wrist.copy()
            elif self._t_move_ns is None and float(np.linalg.norm(self.wrist - self._t0_wrist)) > 0.02:
                self._t_move_ns = self.frame_ns

    def _st_intent(self, ctx: Any) -> None:
        if self.have_frame and self.wrist_ok and self.phase == "reach":
            self.est = self.intent.update(self.frame_time_s(), self.wrist)

    def _st_control(self, ctx: Any) -> None:
        self.cmd_angles = None
        # before the first detection the controller is in INTENT: it holds the semi-fist
        if not self.have_frame or self.phase in ("done", "idle"):
            return
        self.hand_io.feedback(self.fb)
        cmd = self.controller.step(self.now_s(), self.wrist if self.wrist_ok else None, self.frame_time_s(),
                                   self.est, self.fb)
        self.cmd_state = cmd.state
        self.cmd_angles = cmd.angles_rad
        for ev in cmd.events:
            self._control_event(ev)

    def _control_event(self, ev: Any) -> None:
        tr = self.trial
        if tr is None:
            return
        if ev.kind == "state" and ev.detail.get("new") == "GRASPING":
            target = ev.detail.get("target")
            obj = next((o for o in self.ids.known if o.id == target), None)
            tr.decided = obj.class_name if obj is not None else target
            self._commit_frame_t = self.frame_time_s()
            self._commit_frame_ns = self.frame_ns
            if self.world is None and tr.object is None:
                tr.object = tr.decided
        elif ev.kind == "state" and ev.detail.get("new") == "HOLD":
            self._hold_ns = self.clock.now_ns()
        elif ev.kind == "grasp_done" and self.phase == "reach":
            self._grasp_done()
        elif ev.kind == "released" and self.phase == "release":
            self._set_phase("released")

    def _grasp_done(self) -> None:
        tr = self.trial
        assert tr is not None
        self._grasp_pending = False
        tr.locked_dofs = [int(j) for j in np.flatnonzero(self.controller.locked)]
        if self.world is not None:
            # never wait for the SIL camera inside a stage: while it renders (it holds the
            # world lock) the judgement moves to the next frame
            if not self.world_lock.acquire(blocking=False):
                self._grasp_pending = True
                return
            try:
                ok, why = self.world.grasp_success(self.fb.forces_n, self.fb.angles_rad, t=self.world_time_s())
            finally:
                self.world_lock.release()
            tr.success = bool(ok and tr.decided == tr.intended)
            tr.success_reason = why if tr.decided == tr.intended else f"wrong object decided ({tr.decided} != {tr.intended}); {why}"
        elif tr.decided is not None:
            # a real hand: judged from the forces it reads back (no ground truth of the object)
            from rt.sim.contact import grasp_success_forces

            ok, why = grasp_success_forces(tr.decided, self.fb.forces_n, float(self.cfg.control.success_min_force_n))
            tr.success = bool(ok)
            tr.success_reason = why + " (judged from the hand's forces)"
        tr.outcome = "grasp_done"
        end = self._hold_ns if self._hold_ns is not None else self.clock.now_ns()
        start = self._t_move_ns if self._t_move_ns is not None else tr.t_start_ns
        tr.duration_s = round((end - start) * 1e-9, 4)
        self._set_phase("grasped", success=tr.success)

    def _next_buffer(self, src: np.ndarray) -> np.ndarray:
        buf = self._pool[self._pool_i]
        self._pool_i = (self._pool_i + 1) % len(self._pool)
        buf[:] = src
        return buf

    def _st_command(self, ctx: Any) -> None:
        now = self.clock.now_ns()
        if ctx.level >= Level.SAFE_STOP:
            if self.trial is not None and self.trial.outcome == "running":
                self.hand_io.feedback(self.fb)
                hold = self.fb.angles_rad if np.all(np.isfinite(self.fb.angles_rad)) else self.controller.semi_fist
                self.seq += 1
                self.hand_io.post(HandCommand(self._next_buffer(self.controller.limits.clip_into(hold, np.empty(6))),
                                              now, now, self.seq, kind="safe_stop", frame=ctx.n))
                self.trial.outcome = "safe_stop"
                self.events.log(now, "trial.safe_stop", ctx.n, trial=self.trial.index)
            return
        if self.cmd_angles is None:
            return
        if not self.monitor.command_allowed(self.frame_ns, now, ctx.n):
            return
        self.seq += 1
        self.hand_io.post(HandCommand(self._next_buffer(self.cmd_angles), self.frame_ns, now, self.seq, frame=ctx.n))

    def _st_hand(self, ctx: Any) -> None:
        self.hand_io.cycle()

    def _st_trial(self, ctx: Any) -> None:
        if self.first_command_boottime_s is None and self.hand_io.first_write_boottime_s is not None:
            self.first_command_boottime_s = self.hand_io.first_write_boottime_s
            if self.opts.exit_after_first_command:
                self.stop_requested = True
        if (self.opts.exit_after_first_detection and self.first_command_boottime_s is not None
                and self.detector.first_result_boottime_s is not None):
            self.stop_requested = True
        if self.stop_requested:
            self._end_trial(ctx, "stopped")
            return
        if self.phase == "warming":  # before the first trial of a cold start (Session.run)
            if self.detector.ready:
                ctx.stop = True
            return
        if self.grabber.end_of_stream and not self.have_frame:
            self.stop_requested = True  # a finished recording ends the session
            self._end_trial(ctx, "end_of_recording")
            return
        if self.opts.max_frames is not None and self.loop.frames + 1 >= self.opts.max_frames:
            self._end_trial(ctx, "frame_limit")
            return
        tr = self.trial
        if tr is None:
            return
        if self._grasp_pending and self.phase == "reach":
            self._grasp_done()
        tr.frames += 1
        now = self.clock.now_ns()
        in_phase = (now - self.phase_since_ns) * 1e-9
        in_trial = (now - tr.t_start_ns) * 1e-9
        if tr.outcome == "safe_stop":
            self._end_trial(ctx, "safe_stop")
        elif self.cmd_state == "SAFE" and self.phase in ("reach", "grasped", "release"):
            # the hand faulted (bus fault, or an error latched in the hand): the controller
            # holds the open pose; the trial ends here and the session recovers the hand
            fb = self.fb
            cause = "hand_fault" if fb.hand_fault else "bus_fault"
            if tr.outcome == "running":
                tr.outcome = cause
                tr.success = False
                tr.success_reason = _fault_reason(fb) if fb.hand_fault else "hand bus fault"
            self._end_trial(ctx, tr.outcome)
        elif self.phase == "wait_objects" and in_phase > 5.0:
            self._end_trial(ctx, "no_objects")
        elif self.phase == "reach" and in_trial > self._trial_limit_s():
            tr.outcome = "timeout"
            tr.success = False if self.world is not None else None
            tr.success_reason = f"no grasp_done within {self._trial_limit_s():.1f} s (state {self.cmd_state})"
            self.controller.request_release()
            self._set_phase("release")
        elif self.phase == "grasped":
            if self.world is not None or in_phase >= self.opts.real_release_after_s:
                self.controller.request_release()
                self._set_phase("release")
        elif self.phase == "release" and in_phase > self.opts.release_timeout_s:
            self._end_trial(ctx, tr.outcome if tr.outcome != "running" else "released")
        elif self.phase == "released":
            self._end_trial(ctx, tr.outcome if tr.outcome != "running" else "released")

    def _trial_limit_s(self) -> float:
        """Give up a reach after --max-trial-s, or (SIL) 4 s after the reach's planned end."""
        if self.spec is not None:
            return min(self.opts.max_trial_s, float(self.spec.end_s) + 4.0)
        return self.opts.max_trial_s

    def _st_telemetry(self, ctx: Any) -> None:
        tr = self.trace
        if not self.have_frame or tr.n >= tr.capacity or self.phase in ("wait_objects", "warming", "idle", "done"):
            return
        i = tr.n
        tr.t_s[i] = self.frame_time_s()
        tr.state[i] = STATE_CODES.get(self.cmd_state, -1)
        tr.running[i] = getattr(self.est, "running", None)
        fb = self.fb
        if fb.t_ns >= 0:
            tr.actual[i] = fb.angles_rad
            tr.fb_age_s[i] = (self.clock.now_ns() - fb.t_ns) * 1e-9
        c = self.controller
        if self.cmd_state == "GRASPING" and c.function is not None and c.d_m is not None:
            tr.d_m[i] = c.d_m
            tr.target[i] = c.limits.clip_into(c.function.evaluate(c.d_m), np.empty(6))
            c.locked_into(tr.locked[i])
        tr.n += 1

    # ------------------------------------------------------------------ trial metrics
    def finish_trial(self) -> TrialRecord:
        from rt.metrics import anthropomorphism
        from rt.report import TrialTrace

        tr = self.trial
        assert tr is not None
        tr.t_end_ns = self.clock.now_ns()
        if tr.outcome == "running":
            tr.outcome = "stopped"
        if tr.success is None and self.world is not None:
            tr.success = False
            tr.success_reason = tr.success_reason or tr.outcome
        t = self.trace
        n = t.n
        rows = np.flatnonzero(np.isfinite(t.d_m[:n]) & np.all(np.isfinite(t.actual[:n]), axis=1))
        tr.grasp_samples = int(rows.size)
        trace = TrialTrace(label=f"trial {tr.index}", intended=tr.intended, committed=tr.decided)
        if rows.size >= 3:
            # R² and RMSE do not change under a common shift per DOF; shifting by the first
            # observed value makes a constant observed DOF exactly 0 (no round-off spread)
            obs = t.actual[rows] - t.actual[rows[0]]
            tgt = t.target[rows] - t.actual[rows[0]]
            a = anthropomorphism(obs, tgt)  # the paper's metric: every GRASPING frame, all DOFs
            tr.r2 = round(float(a.r2), 4)
            tr.rmse_deg = round(math.degrees(a.rmse), 4)
            tr.r2_per_dof = [round(float(x), 4) for x in a.r2_per_dof]
            tr.rmse_deg_per_dof = [round(math.degrees(float(x)), 4) for x in a.rmse_per_dof]
            # beside it: each DOF only up to where contact stopped that finger (from there the
            # object, not F(D), sets its angle), which one early-stopped DOF cannot swamp
            tr.r2_to_contact, tr.rmse_deg_to_contact, tr.r2_per_dof_to_contact, _ = _metric_per_dof(
                obs, tgt, ~t.locked[rows])
            d = t.d_m[rows]
            span = d[0] - d.min()
            doc = (d[0] - d) / span * 100.0 if span > 0 else np.zeros_like(d)
            trace.doc_pct = doc
            trace.target_deg = np.degrees(t.target[rows])
            trace.actual_deg = np.degrees(t.actual[rows])
        if self._commit_frame_t is not None and n:
            tr.decision_time_s = round(self._commit_frame_t - t.t_s[0], 4)
            # DoC at the decision (paper eq. 16) from the wrist-to-target distance series
            tr.decision_doc = self._decision_doc()
        t0 = t.t_s[0] if n else 0.0
        trace.intent_t_s = t.t_s[:n] - t0
        trace.intent_running = [self._class_of(x) for x in t.running[:n]]
        if self._commit_frame_t is not None:
            trace.committed_t_s = self._commit_frame_t - t0
        self.last_trace = trace
        return tr

    def _class_of(self, oid: str | None) -> str | None:
        if oid is None:
            return None
        o = next((o for o in self.ids.known if o.id == oid), None)
        return o.class_name if o is not None else oid

    def _decision_doc(self) -> float | None:
        """DoC (0..1) of the commit: (D_start - D_commit) / (D_start - D_end) of the wrist's
        distance to the decided object over the reach (trial frames with a tracked wrist)."""
        if self.world is not None and self.spec is not None:
            # the world's true wrist path and intended object: the paper's definition
            spec = self.spec
            with self.world_lock:
                ts = np.linspace(spec.start_time_s + spec.onset_s, spec.start_time_s + spec.onset_s + spec.reach_duration_s, 60)
                obj = next(o for o in spec.objects if o.id == spec.intended_id)
                target = np.asarray(obj.xyz)
                d = np.array([np.linalg.norm(self.world.wrist_world(tt) - self.world.camera_pose_at(spec.start_time_s).to_world(target)) for tt in ts])
                if self._commit_frame_ns is None:
                    return None
                tc = (self._commit_frame_ns - self.camera.t0_ns) * 1e-9  # world time
                dc = float(np.linalg.norm(self.world.wrist_world(tc) - self.world.camera_pose_at(spec.start_time_s).to_world(target)))
            span = d[0] - d[-1]
            return None if span <= 0 else round(float(np.clip((d[0] - dc) / span, 0.0, 1.0)), 4)
        return None


def _fault_reason(fb: Any) -> str:
    """'hand fault: dof 4 over_current (31 C)' from a HandFeedback."""
    from firmware_bridge.registers import error_names

    parts = [f"dof {j} {'+'.join(error_names(int(fb.errors[j])))} ({fb.temp_c[j]:.0f} C)"
             for j in np.flatnonzero(fb.errors)]
    return "hand fault: " + ", ".join(parts)


def _metric_per_dof(obs: np.ndarray, tgt: np.ndarray, window: np.ndarray,
                    min_samples: int = 3) -> tuple[float | None, float | None, list[float | None], list[float | None]]:
    """Mean R², mean RMSE (deg) and the per-DOF lists over the DOFs with ``min_samples`` or
    more samples in their ``window`` (a DOF stopped by contact at once has none: null)."""
    from rt.metrics import anthropomorphism

    ok = window.sum(axis=0) >= min_samples
    r2: list[float | None] = [None] * obs.shape[1]
    e: list[float | None] = [None] * obs.shape[1]
    if not ok.any():
        return None, None, r2, e
    a = anthropomorphism(obs[:, ok], tgt[:, ok], window[:, ok])
    for k, j in enumerate(np.flatnonzero(ok)):
        r2[j] = round(float(a.r2_per_dof[k]), 4)
        e[j] = round(math.degrees(float(a.rmse_per_dof[k])), 4)
    return round(float(a.r2), 4), round(math.degrees(a.rmse), 4), r2, e


# ====================================================================== builders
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


def _near_an_object(world: Any, t: float, radius_m: float = 0.30) -> bool:
    """Whether the wrist is within ``radius_m`` of any object's grip point (contact can only
    happen there; the contact computation is skipped elsewhere), or a contact is still set."""
    tr = getattr(world, "_trial", None)
    if tr is None or getattr(world, "_contact", None) is not None:
        return True
    w = world.wrist_world(t)
    return any(float(np.linalg.norm(g - w)) < radius_m for g in tr.grips)


def _sil_components(cfg: Config, opts: RunOptions, clock: Any, rate: int, seed: int, events: EventLog) -> dict[str, Any]:
    from calib.angle_map import AngleMap
    from firmware_bridge import open_hand
    from firmware_bridge.emulator import EmulatorServer, HandModel
    from rt.perception.objects import ObjectEstimator
    from rt.sim.camera import SimCamera
    from rt.sim.detector import SimDetector
    from rt.sim.world import SimWorld

    world = SimWorld(seed=seed, layout=opts.layout, camera_width=int(cfg.camera.width))
    ahead_ns = 0 if clock.simulated else int(float(cfg.loop.sim_render_ahead_ms) * 1e6)
    cam_clock = AheadClock(clock)
    camera = SimCamera(world, cam_clock, fps=rate)
    angle_map = AngleMap.load(cfg.hand.calibration or None)
    tmp = tempfile.mkdtemp(prefix="prosthand-sil-")
    link = Path(tmp) / "hand"

    def clock_s() -> float:
        return clock.now_ns() * 1e-9

    if clock.simulated:
        # lockstep: the emulator's physics run on the session's SimClock, so it stays in process
        model = HandModel(clock=clock_s, hand_id=int(cfg.hand.id))
        server = EmulatorServer(model, link, protocol=cfg.hand.protocol, baud=int(cfg.hand.baud),
                                hand_id=int(cfg.hand.id), faults=None, seed=seed, clock=clock_s, realtime_bytes=False)
        server.start()
    else:
        # real time: the emulated hand in its own process, like real hardware (rt.sim_hand)
        from rt.sim_hand import HandProcess

        server = HandProcess(link, protocol=cfg.hand.protocol, baud=int(cfg.hand.baud), hand_id=int(cfg.hand.id),
                             seed=seed).start()
        model = server.model
    timeout = max(float(cfg.hand.timeout_s), 0.5) if clock.simulated else float(cfg.hand.timeout_s)
    hand = open_hand(str(link), protocol=cfg.hand.protocol, transport="serial", baud=int(cfg.hand.baud),
                     hand_id=int(cfg.hand.id), calibration=angle_map, timeout_s=timeout, retries=int(cfg.hand.retries))
    sim_det = SimDetector(world, seed=seed)
    estimator = ObjectEstimator()
    world_lock = threading.RLock()

    def detect(frame: Any) -> list[tuple[str, np.ndarray, np.ndarray]]:
        with world_lock:
            dets = sim_det.detect_frame(frame)
        out = []
        for det in dets:
            est = estimator.estimate(frame.depth, frame.intrinsics, det.box)
            if est is None:
                continue
            out.append((det.class_name, est.position.copy(), est.size.copy()))
        return out

    fb = HandFeedback()
    hand_io_ref: dict[str, HandIO] = {}
    state_fb = HandFeedback()
    n_per_unit = np.asarray(angle_map.force_n_per_unit, dtype=float)

    def read_back_state() -> tuple[np.ndarray, np.ndarray]:
        """(angle_raw, force_raw) of the emulated hand from the latest bus read-back."""
        io = hand_io_ref.get("io")
        if io is None:
            return np.full(6, 1000.0), np.zeros(6)
        io.feedback(state_fb)
        if state_fb.t_ns < 0:
            return np.full(6, 1000.0), np.zeros(6)
        return angle_map.to_raw_float(state_fb.angles_rad, clip=True), state_fb.forces_n / n_per_unit

    if hasattr(model, "state_source"):
        model.state_source = read_back_state

    def after_frame(frame: Any) -> None:
        io = hand_io_ref.get("io")
        if io is not None:
            io.feedback(fb)
            if fb.t_ns >= 0:
                world.set_hand_angles(fb.angles_rad)
        if _near_an_object(world, frame.timestamp_s):
            world.apply_contact(model, frame.timestamp_s, angle_map)

    def capture_ns(frame: Any) -> int:
        return camera.t0_ns + int(round(frame.timestamp_s * 1e9))  # loop clock

    def time_of(frame: Any, arrival_ns: int) -> int:
        # the capture time: real time publishes at it (render-ahead; later only when the
        # render ran late, counted), lockstep reads the frame at the tick ``lead`` after it
        return capture_ns(frame)

    def next_index(last_index: int) -> int:
        k = last_index + 1
        while world.frame_dropped(k):
            k += 1
        return k

    def next_capture_ns(last_index: int) -> int:
        # real-time: start rendering ``ahead_ns`` before the capture time
        return camera.t0_ns + next_index(last_index) * camera.period_ns - ahead_ns

    def frame_ready(last_index: int) -> bool:
        return next_capture_ns(last_index) <= clock.now_ns()

    return {
        "frame_ready": frame_ready, "publish_at": capture_ns, "ahead_ns": ahead_ns, "cam_clock": cam_clock,
        "world": world, "camera": camera, "hand": hand, "server": server, "model": model, "angle_map": angle_map,
        "detect": detect, "after_frame": after_frame, "time_of": time_of, "next_capture_ns": next_capture_ns,
        "world_lock": world_lock, "hand_io_ref": hand_io_ref, "tmp": tmp, "detector_description": sim_det.description,
    }


def _real_components(cfg: Config, opts: RunOptions, clock: Any, rate: int, events: EventLog) -> dict[str, Any]:
    from calib.angle_map import AngleMap
    from firmware_bridge import open_hand
    from firmware_bridge.emulator import EmulatorServer, HandModel
    from rt.camera.open import open_camera
    from rt.perception.detector import Detector
    from rt.perception.objects import ObjectEstimator

    angle_map = AngleMap.load(cfg.hand.calibration or None)
    section = cfg.camera
    if opts.recording:
        p = Path(opts.recording)
        section = {**cfg.camera.as_dict(), "source": "bag" if p.suffix.lower() in (".bag", ".db3") else "folder",
                   "path": str(p)}
    camera = open_camera(section)
    server = None
    tmp = None
    if opts.recording and not cfg.hand.port:
        tmp = tempfile.mkdtemp(prefix="prosthand-profile-")
        link = Path(tmp) / "hand"
        model = HandModel(hand_id=int(cfg.hand.id))
        server = EmulatorServer(model, link, protocol=cfg.hand.protocol, baud=int(cfg.hand.baud),
                                hand_id=int(cfg.hand.id), seed=0)
        server.start()
        port = str(link)
    else:
        if not cfg.hand.port:
            raise ProsthandError(f"{cfg.source}: hand.port is empty: configure the hand's serial port (or use --sim)")
        port = cfg.hand.port
    hand = open_hand(port, protocol=cfg.hand.protocol, transport=cfg.hand.transport, baud=int(cfg.hand.baud),
                     hand_id=int(cfg.hand.id), calibration=angle_map, timeout_s=float(cfg.hand.timeout_s),
                     retries=int(cfg.hand.retries), can_interface=cfg.hand.can_interface)
    detector = Detector.from_config(cfg.models)
    estimator = ObjectEstimator()

    def detect(frame: Any) -> list[tuple[str, np.ndarray, np.ndarray]]:
        out = []
        for det in detector.detect(frame.color):
            est = estimator.estimate(frame.depth, frame.intrinsics, det.box)
            if est is not None:
                out.append((det.class_name, est.position.copy(), est.size.copy()))
        return out

    period = int(round(1e9 / rate))
    state = {"t0": None}

    def next_capture_ns(last_index: int) -> int:
        if not opts.recording:
            return 0  # a live camera paces itself
        if state["t0"] is None:
            state["t0"] = clock.now_ns()
        state["t0"] += period
        return state["t0"]

    return {
        "world": None, "camera": camera, "hand": hand, "server": server, "angle_map": angle_map, "detect": detect,
        "after_frame": None, "time_of": lambda frame, arrival: arrival, "next_capture_ns": next_capture_ns,
        "world_lock": threading.RLock(), "hand_io_ref": {}, "tmp": tmp, "detector": detector,
        "detector_description": f"ONNX detector {cfg.models.detector}",
    }


def camera_available(cfg: Config) -> tuple[bool, str]:
    """Whether a real session can start: a RealSense (or configured recording) and a hand port."""
    from rt.camera.realsense import list_devices

    if cfg.camera.source == "sim":
        return False, "camera.source = 'sim'"
    if cfg.camera.source in ("bag", "folder") and cfg.camera.path:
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


# ====================================================================== session
class Session:
    def __init__(self, cfg: Config, opts: RunOptions, out: TextIO | None = None, err: TextIO | None = None) -> None:
        self.cfg = cfg
        self.opts = opts
        self.out = out if out is not None else sys.stdout
        self.err = err if err is not None else sys.stderr
        self.sim = opts.sim or opts.forced_sim_reason is not None
        self.rate = int(opts.rate_hz or cfg.loop.rate_hz)
        if self.rate not in (30, 60, 90):
            raise ProsthandError(f"--rate {self.rate}: the loop runs at 30, 60 or 90 Hz")
        self.seed = int(opts.seed if opts.seed is not None else cfg.sim.seed)
        self.trials = opts.trials if opts.trials is not None else (int(cfg.sim.trials) if self.sim else None)
        if self.trials is not None and self.trials < 1:
            raise ProsthandError(f"--trials {self.trials}: must be >= 1")
        self.fast = bool(opts.fast)
        if self.fast and not self.sim:
            raise ProsthandError("--fast runs the SIL world faster than real time: it needs --sim")
        self.clock = SimClock() if self.fast else MonotonicClock()
        # bounded memory over a session of hours: the full logs stream to the report folder
        rdir = opts.report_dir
        self.events = EventLog(capacity=EVENTS_HELD, sink=rdir / EVENTS_FILE if rdir is not None else None)
        unbounded = self.trials is None or self.trials > MAX_HELD_TRIALS
        self.trial_log = TrialLog(rdir / TRIALS_FILE if rdir is not None else None,
                                  keep=HELD_TRIALS_WITH_FILE if rdir is not None else (HELD_TRIALS if unbounded else None))
        self.traces: list[Any] = []
        self._stop = False
        self.stopped_reason: str | None = None  # the session ended early on a fault

    def _say(self, text: str) -> None:
        print(text, file=self.out, flush=True)

    def request_stop(self, *_: Any) -> None:
        self._stop = True
        pipe = getattr(self, "pipe", None)
        if pipe is not None:
            pipe.stop_requested = True
            pipe.loop.stop()

    # ------------------------------------------------------------------
    def run(self) -> dict[str, Any]:
        from rt.selftest import check_camera, check_hand, check_models, run_selftest
        from rt.warmup import start_background_warmup, stop_children, wait_for

        t_wall0 = time.monotonic()
        boot0 = boottime_s()
        proc_start = process_start_boottime_s()
        events = self.events
        # cold numba cache: children compile the detector path from now on, forked before
        # this process starts any thread (the emulator, the camera, ONNX Runtime's pools)
        warm_children = start_background_warmup(int(self.cfg.camera.width) if self.sim else None)
        try:
            if self.sim:
                comps = _sil_components(self.cfg, self.opts, self.clock, self.rate, self.seed, events)
                lead_ns = 5_000_000 if self.fast else 2_000_000
            else:
                comps = _real_components(self.cfg, self.opts, self.clock, self.rate, events)
                lead_ns = 2_000_000
        except BaseException:
            stop_children(warm_children)
            raise
        self.comps = comps
        camera = comps["camera"]
        handlers_installed = False
        old_handlers: dict[int, Any] = {}
        pipe: Pipeline | None = None
        try:
            camera.open()
            if "cam_clock" in comps:
                comps["cam_clock"].offset_ns = comps["ahead_ns"]
            pipe = Pipeline(cfg=self.cfg, opts=self.opts, clock=self.clock, events=events, rate_hz=self.rate,
                            camera=camera, hand=comps["hand"], detect=comps["detect"], angle_map=comps["angle_map"],
                            time_of=comps["time_of"], lead_ns=lead_ns, next_capture_ns=comps["next_capture_ns"],
                            after_frame=comps["after_frame"], frame_ready=comps.get("frame_ready"),
                            publish_at=comps.get("publish_at"),
                            world=comps["world"], world_lock=comps["world_lock"])
            self.pipe = pipe
            comps["hand_io_ref"]["io"] = pipe.hand_io
            hand = comps["hand"]
            hand.set_speeds_raw([int(self.cfg.hand.speed)] * 6)
            hand.set_force_limits_raw([int(self.cfg.hand.force_limit)] * 6)
            # --- self-test (models, camera, hand ping): failures go to stderr / the journal
            checks = [("hand", check_hand(hand))]
            if not self.sim:
                checks.insert(0, ("models", check_models([str(self.cfg.models.detector)])))
                checks.insert(1, ("camera", check_camera(camera, float(self.cfg.camera.timeout_s) * 3)))
            selftest = run_selftest(checks)
            if not selftest.ok:
                selftest.report(self.err)
                raise ProsthandError("start-up self-test failed: " + "; ".join(f"{c.name}: {c.detail}" for c in selftest.failures))
            if threading.current_thread() is threading.main_thread():
                for sig in (signal.SIGTERM, signal.SIGINT):
                    old_handlers[sig] = signal.signal(sig, self.request_stop)
                handlers_installed = True
            # --- jitter hygiene (loop thread), then the threads
            jitter = apply_jitter_settings(self.cfg.loop, gc_freeze=False)  # frozen after start-up, below
            old_switch = sys.getswitchinterval()
            sys.setswitchinterval(0.0005)
            jitter["switch_interval"] = "0.5 ms (was %.1f ms)" % (old_switch * 1e3)
            first_trial = pipe.begin_trial(0)  # the SIL world needs a scene before the camera runs
            warm_s = pipe.warm_up(warm_children)
            first_trial.t_start_ns = pipe.phase_since_ns = self.clock.now_ns()
            pipe.start_threads()
            if bool(self.cfg.loop.gc_freeze):  # everything start-up made is out of the collector's view
                jitter["gc_freeze"] = apply_gc_freeze(True)
            pipe.notifier.ready(f"running {'SIL' if self.sim else 'real'} session at {self.rate} Hz")
            t_ready = time.monotonic()
            progress = self._progress()
            live = progress is not None and getattr(self.err, "isatty", lambda: False)()
            pipe.status_cb = (lambda: progress.set_postfix_str(self._live(pipe), refresh=True)) if live else None
            index = 0
            while not self._stop and (self.trials is None or index < self.trials):
                tr = first_trial if index == 0 else pipe.begin_trial(index)
                self._anchor(pipe, lead_ns)
                if index == 0 and not pipe.detector.ready:
                    # cold start: the loop commands the hand while the detector path compiles;
                    # the first trial starts once the detector runs
                    pipe.phase = "warming"
                    pipe.events.log(self.clock.now_ns(), "startup.warming", pipe.loop.frames)
                    pipe.loop.run()
                    if pipe.phase == "warming" and not (pipe.stop_requested or self._stop):
                        tr = first_trial = pipe.begin_trial(0)
                        self._anchor(pipe, lead_ns)
                if tr.outcome == "running":
                    pipe.loop.run()
                tr = pipe.finish_trial()
                self.trial_log.add(tr.to_dict())
                self.traces.append(pipe.last_trace)
                if len(self.traces) > MAX_PLOTTED_TRIALS:  # a long (service) session: bounded memory
                    del self.traces[0]
                if progress is not None:
                    progress.update(1)
                if progress is not None:
                    progress.write(self._trial_line(tr), file=self.out)
                else:
                    self._say(self._trial_line(tr))
                pipe.notifier.status(self._trial_line(tr))
                # between trials: the hand back to the open pose, out of any degrade level
                self._open_hand(pipe, timeout_s=1.0)
                if not self._recover_hand(pipe):
                    break
                self.events.flush()  # the trial's events to events.jsonl, while no deadline runs
                pipe.gc.between_trials()  # the full collection, while no deadline runs
                index += 1
                if pipe.stop_requested or (self.opts.max_frames is not None and pipe.loop.frames + 1 >= self.opts.max_frames):
                    break
            if progress is not None:
                progress.close()
            wait_for(warm_children)  # a cold start that ended early: let them fill the cache
        finally:
            if pipe is not None:
                pipe.notifier.stopping()
                try:
                    self._open_hand(pipe, timeout_s=1.0)  # SIGTERM / end: safe open pose
                finally:
                    pipe.stop_threads()
                    if pipe.slot >= 0:
                        pipe.ring.release(pipe.slot)
                        pipe.slot = -1
            stop_children(warm_children)  # a session that failed or was stopped while they ran
            self.events.close()
            self.trial_log.close()
            release_gc_freeze()
            if handlers_installed:
                for sig, h in old_handlers.items():
                    signal.signal(sig, h)
            self._close(comps)
        wall = time.monotonic() - t_wall0
        first = pipe.first_command_boottime_s if pipe is not None else None
        startup = {
            "process_to_first_command_s": None if first is None or proc_start is None else round(first - proc_start, 3),
            "session_to_first_command_s": None if first is None else round(first - boot0, 3),
            "session_to_ready_s": round(t_ready - t_wall0, 3),
            "warm_up_s": round(warm_s, 3),
            "numba_cache_dir": os.environ.get("NUMBA_CACHE_DIR", ""),
            "warm_up_children": [c.job for c in warm_children],
            "detector_deferred": pipe is not None and pipe.detector_path is not None,
            "process_to_detector_ready_s": None,
            "process_to_first_detection_s": None,
        }
        if pipe is not None and proc_start is not None:
            dp = pipe.detector_path
            if dp is not None and dp.ready_boottime_s is not None:
                startup["process_to_detector_ready_s"] = round(dp.ready_boottime_s - proc_start, 3)
            if pipe.detector.first_result_boottime_s is not None:
                startup["process_to_first_detection_s"] = round(pipe.detector.first_result_boottime_s - proc_start, 3)
        return self._report(pipe, jitter, selftest, startup, wall)

    def _anchor(self, pipe: Pipeline, lead_ns: int) -> None:
        """Anchor the loop grid ``lead_ns`` after a camera capture time (SIL: the camera grid)."""
        now = self.clock.now_ns()
        period = pipe.loop.period_ns
        if self.sim:
            t_open = self.comps["camera"].t0_ns
            k = (now - t_open) // period + 2
            pipe.loop.start(t_open + k * period + lead_ns)
        else:
            # phase-lock to the camera: tick ``lead_ns`` after a frame's arrival (a free-running
            # camera at the loop rate would otherwise deliver frames up to a period old)
            ring = pipe.ring
            if ring.wait_newer(ring.published - 1, max(1.0, float(self.cfg.camera.timeout_s))):
                slot = ring.acquire_latest()
                arrival = int(ring.arrival_ns[slot]) if slot >= 0 else now
                if slot >= 0:
                    ring.release(slot)
                now = self.clock.now_ns()
                k = max(1, -(-(now - arrival - lead_ns) // period))
                pipe.loop.start(arrival + lead_ns + k * period)
            else:
                pipe.loop.start(now + period)

    def _open_hand(self, pipe: Pipeline, timeout_s: float) -> None:
        now = self.clock.now_ns()
        pipe.seq += 1
        ok = pipe.hand_io.send_and_wait(HandCommand(pipe.controller.open_pose.copy(), now, now, pipe.seq, kind="safe_open"),
                                        timeout_s=timeout_s)
        pipe.events.log(self.clock.now_ns(), "hand.safe_open", written=ok)
        if self.fast:
            self._wait_hand(pipe, 0.6)  # let the emulated hand arrive (simulated time)

    def _recover_hand(self, pipe: Pipeline) -> bool:
        """After an error latched in the hand: keep it open (cooling, no load) and write
        CLEAR_ERROR every second until the hand reports no error; after a bus fault: wait
        for valid replies again. For up to ``hand.fault_recovery_s``; False (and
        ``stopped_reason``) when the hand did not recover."""
        from rt.hand_io import HandFeedback

        io = pipe.hand_io
        fb = io.feedback(HandFeedback())
        if not fb.hand_fault and not fb.faulted:
            return True
        limit_s = float(self.cfg.hand.fault_recovery_s)
        events = pipe.events

        def why() -> str:
            return _fault_reason(fb) if fb.hand_fault else "hand bus fault: no valid reply"

        events.log(self.clock.now_ns(), "hand.recovering", reason=why(), limit_s=limit_s)
        t0 = self.clock.now_ns()
        tries = 0
        while not self._stop and (self.clock.now_ns() - t0) * 1e-9 < limit_s:
            tries += 1
            if fb.hand_fault:
                io.request_clear_errors()  # the bus thread keeps polling a faulted bus by itself
            self._wait_hand(pipe, 1.0)
            io.feedback(fb)
            if not fb.hand_fault and not fb.faulted and fb.t_ns > t0:
                events.log(self.clock.now_ns(), "hand.recovered", tries=tries,
                           after_s=round((self.clock.now_ns() - t0) * 1e-9, 3))
                return True
        self.stopped_reason = f"the hand did not recover within hand.fault_recovery_s = {limit_s:g} s ({why()})"
        events.log(self.clock.now_ns(), "hand.not_recovered", reason=self.stopped_reason, tries=tries)
        return False

    def _wait_hand(self, pipe: Pipeline, seconds: float) -> None:
        """Let ``seconds`` pass for the hand: real time sleeps (the hand thread polls it);
        lockstep advances the simulated clock and runs the bus cycles."""
        if not self.fast:
            time.sleep(seconds)
            return
        for _ in range(max(1, int(seconds * self.rate))):
            self.clock.advance_ns(pipe.loop.period_ns)
            pipe.hand_io.cycle()

    def _close(self, comps: dict[str, Any]) -> None:
        for key in ("camera", "hand"):
            obj = comps.get(key)
            try:
                if obj is not None:
                    obj.close()
            except (OSError, ProsthandError, CameraError):
                pass
            except Exception:  # noqa: BLE001 - closing must not mask the session's outcome
                pass
        server = comps.get("server")
        if server is not None:
            server.stop()
        tmp = comps.get("tmp")
        if tmp:
            for p in Path(tmp).glob("*"):
                try:
                    p.unlink()
                except OSError:
                    pass
            try:
                Path(tmp).rmdir()
            except OSError:
                pass

    def _progress(self) -> Any:
        if not self.opts.progress or self.trials is None:
            return None
        try:
            from tqdm import tqdm
        except ImportError:  # pragma: no cover - tqdm ships with the test extras
            return None
        return tqdm(total=self.trials, desc="trials", unit="trial", file=self.err, leave=True, dynamic_ncols=True)

    def _live(self, pipe: Pipeline) -> str:
        est = pipe.est
        running = pipe._class_of(getattr(est, "running", None)) if est is not None else None
        return (f"trial {pipe.trial.index if pipe.trial else '-'} {pipe.phase} {pipe.cmd_state} "
                f"intent={running or '-'} misses={pipe.monitor.misses}")

    @staticmethod
    def _trial_line(tr: TrialRecord) -> str:
        r2 = "-" if tr.r2 is None else f"{tr.r2:.3f}"
        rmse = "-" if tr.rmse_deg is None else f"{tr.rmse_deg:.2f}"
        dur = "-" if tr.duration_s is None else f"{tr.duration_s:.2f}s"
        succ = {True: "success", False: "FAIL", None: "n/a"}[tr.success]
        doc = "-" if tr.decision_doc is None else f"{tr.decision_doc:.2f}"
        return (f"trial {tr.index + 1}: intended={tr.intended or '-'} decided={tr.decided or '-'} {succ} "
                f"({tr.outcome}) duration={dur} R2={r2} RMSE={rmse}deg DoC@decision={doc}")

    # ------------------------------------------------------------------ report
    def _report(self, pipe: Pipeline | None, jitter: dict, selftest: Any, startup: dict, wall_s: float) -> dict[str, Any]:
        from rt.report import cpu_info

        assert pipe is not None
        loop = pipe.loop
        mon = pipe.monitor
        wall_timing = self.fast  # under a SimClock the loop-clock stage times are simulated
        frame_ms = loop.frame_ms()
        f2c = pipe.hand_io.frame_to_command_ms()
        per_stage = {k: percentiles(v) for k, v in loop.stage_ms(wall=wall_timing).items()}
        if wall_timing:
            idx = loop.times.valid()
            w = loop.times.wall_ns[idx]
            frame_cost = np.where(w >= 0, w, 0).sum(axis=1) * 1e-6
            frame_pct = percentiles(frame_cost)
        else:
            frame_pct = percentiles(frame_ms)
        bridge = pipe.hand_io.stats().get("bridge", {})
        io = pipe.hand_io.stats()
        tlog = self.trial_log
        latency = {
            "clock": "simulated (SimClock, --fast): per-stage figures are host compute time (perf_counter)"
            if wall_timing else "monotonic (real time)",
            "rate_hz": self.rate,
            "budget_ms": round(mon.budget_ns * 1e-6, 4),
            "frames": loop.frames,
            "deadline_misses": mon.misses,
            "skipped_slots": loop.skipped_slots,
            "late_starts": loop.late_starts,
            "p50_ms": frame_pct["p50_ms"],
            "p95_ms": frame_pct["p95_ms"],
            "p99_ms": frame_pct["p99_ms"],
            "max_ms": frame_pct["max_ms"],
            "per_stage": per_stage,
            "frame_to_command_ms": percentiles(f2c),
            "misses_by_stage": mon.summary()["misses_by_stage"],
            "frames_without_new_camera_frame": pipe.no_frame,
        }
        hand_bus = {
            "frames": bridge.get("frames", io["cycles"]),
            "retries": bridge.get("retries", 0),
            "errors": bridge.get("errors", io["errors"]),
            "timeouts": bridge.get("timeouts", 0),
            "checksum_errors": bridge.get("checksum_errors", 0),
            "rtt_ms_p50": bridge.get("rtt_ms_p50"),
            "rtt_ms_p99": bridge.get("rtt_ms_p99"),
            "cycles": io["cycles"],
            "commands_written": io["writes"],
            "commands_posted": io["posted"],
            "commands_overwritten": io["overwritten"],
            "stale_dropped": io["stale_dropped"],
            "rejected": io["rejected"],
            "faults": io["faults"],
            "readbacks": io["reads"],
            "hand_faults": io["hand_faults"],
            "clear_errors": io["clear_errors"],
            "max_temp_c": io["max_temp_c"],
        }
        det = pipe.detector
        detector = {
            "description": self.comps.get("detector_description", ""),
            "simulated": self.sim,
            "runs": det.runs,
            "errors": det.errors,
            "rate_hz_config": float(self.cfg.models.detector_rate_hz),
            "rate_hz_achieved": None if det.achieved_rate_hz() is None else round(det.achieved_rate_hz(), 3),
            "cost_ms": percentiles(det.cost_ms()),
        }
        notes = list(SIL_NOTES) if self.sim else ["real session: RealSense camera and the configured hand"]
        if self.opts.forced_sim_reason:
            notes.insert(0, f"no camera/hand for a real session ({self.opts.forced_sim_reason}): ran the SIL world")
        if self.fast:
            notes.append("--fast: simulated clock (SimClock) in lockstep; same seed -> same trials and results")
        if self.opts.stall_ms:
            notes.append(f"stall injection: {self.opts.stall_ms:g} ms in stage {self.opts.stall_stage!r} every "
                         f"{self.opts.stall_every} frame(s)")
        if not self.sim:
            notes.append("success is not judged in a real session (no ground truth); duration and R2/RMSE are")
        report = {
            "format": "prosthand-run-report",
            "version": 1,
            "mode": "sim" if self.sim else "real",
            "fast": self.fast,
            "seed": self.seed if self.sim else None,
            "rate_hz": self.rate,
            "config": self.cfg.source,
            "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "host": cpu_info(),
            "notes": notes,
            "trials": tlog.records(),
            "trials_not_held": tlog.not_held,
            "summary": tlog.summary(),
            "logs": {"trials": None if tlog.path is None else tlog.path.name,
                     "events": None if self.events.sink is None else self.events.sink.name,
                     "write_errors": tlog.write_errors + self.events.sink_errors,
                     "events_not_written": self.events.sink_dropped},
            "latency": latency,
            "hand_bus": hand_bus,
            "detector": detector,
            "degrade": mon.summary(),
            "jitter": {**jitter, "hand_thread_sched_fifo": pipe.hand_io.thread_init_result or "off",
                       "idle_gc": pipe.gc.summary()},
            "selftest": selftest.to_dict(),
            "startup": startup,
            "stopped_reason": self.stopped_reason,
            "wall_s": round(wall_s, 3),
            "events": events_summary(self.events),
        }
        self.frame_ms = frame_ms
        self.f2c_ms = f2c
        return report


def events_summary(log: EventLog, keep: int = EVENTS_HELD) -> dict[str, Any]:
    items = log.events()
    if len(items) > keep:  # the first and the last events (start-up and shutdown both matter)
        items = items[: keep // 2] + items[-(keep // 2):]
    return {"counts": log.counts(), "dropped": len(log) - len(items) + log.dropped, "kept": len(items),
            "log": [e.to_dict() for e in items]}


def write_report(session: Session, report: dict[str, Any], directory: Path, plots: bool = True) -> list[Path]:
    from rt.report import plot_angles, plot_intent, plot_latency, write_json

    directory.mkdir(parents=True, exist_ok=True)
    files = []
    if plots:
        budget = report["latency"]["budget_ms"]
        frame_ms = session.frame_ms
        if session.fast:
            loop = session.pipe.loop
            idx = loop.times.valid()
            w = loop.times.wall_ns[idx]
            frame_ms = np.where(w >= 0, w, 0).sum(axis=1) * 1e-6
        files.append(plot_latency(frame_ms, session.f2c_ms, budget, directory / "latency.png",
                                  title=f"{report['mode']} session, {report['rate_hz']} Hz, {report['host']['cpu_model']}"))
        files.append(plot_angles(session.traces, directory / "angles.png"))
        files.append(plot_intent(session.traces, directory / "intent.png"))
    report["plots"] = [p.name for p in files]
    files.insert(0, write_json(directory / "report.json", report))
    # the logs the session streamed there while it ran (rt.trial_log, rt.events)
    files[1:1] = [directory / name for name in (TRIALS_FILE, EVENTS_FILE) if (directory / name).exists()]
    return files
