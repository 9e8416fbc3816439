"""The per-frame pipeline: the components a session runs and the stages of one frame.

Stages (fixed at start, timed in ns by ``rt.runtime.loop``; ``docs/runtime.md``):

==========  ==================================================================
acquire     the newest camera frame from the ring (lockstep: read the hand back,
            grab a frame)
objects     the detector worker's newest result -> stable object ids -> the intent
            estimator and the controller (lockstep: run the detector when due)
marker      the white wrist marker -> wrist xyz (camera frame)
intent      the intent estimator's update on the wrist track
control     the grasp controller's step: F(D) of the committed target, limits,
            tightening on the hand's forces
command     post the command to the hand thread's mailbox (never a stale one; the
            safe pose at the monitor's safe stop)
hand        lockstep only: one hand bus cycle
trial       the trial's phases (``rt.session.trial.TrialFlow``): where a trial ends
telemetry   optional: one row of the trial's trace (dropped first when late)
notify      optional, only with listeners (``rt.session.listeners``: recorders,
            viewers, shadow estimators): the frame's snapshot to each of them
==========  ==================================================================

Threads beside the loop (``rt.runtime``): ``camera`` (``CameraGrabber``, the only blocking
camera read; the rig's ``FrameSchedule``), ``detector`` (``DetectorWorker`` at
``models.detector_rate_hz``, running the rig's ``detect``) and ``hand-io`` (``HandIO``
mailbox). A rig on a simulated clock runs them in lockstep inside the loop thread.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from rt.config import Config
from rt.errors import ConfigError, ProsthandError
from rt.intent.base import SceneObject
from rt.perception.head_motion import HeadOrientation
from rt.perception.tracking_frame import SharedTracker, TrackingFrame
from rt.rigs.base import Rig
from rt.runtime.deadline import DeadlineMonitor, Level
from rt.runtime.events import EventLog
from rt.runtime.frame_ring import FrameRing
from rt.runtime.hand_io import HandCommand, HandFeedback, HandIO
from rt.runtime.jitter import IdleCollector, apply_sched_fifo
from rt.runtime.loop import FixedRateLoop, Stage, StallInjector
from rt.runtime.safety import CameraHoldMeter
from rt.runtime.service import Notifier
from rt.runtime.workers import CameraGrabber, DetectorWorker
from rt.session.listeners import FrameSnapshot, Listeners, PipelineListener
from rt.session.trial import STATE_CODES, ObjectIds, Trace, TrialFlow, TrialRecord
from rt.session.wrist_path import WristPath

STAGES_RT = ("acquire", "objects", "marker", "intent", "control", "command", "trial", "telemetry")
STAGES_LOCKSTEP = ("acquire", "objects", "marker", "intent", "control", "command", "hand", "trial", "telemetry")
OPTIONAL_STAGES = ("telemetry", "notify")


def shared_tracker(rig: Rig) -> SharedTracker | None:
    """The box tracker the rig's detector path feeds (``DetectorPath(tracker=SharedTracker)``), if any."""
    tr = getattr(getattr(rig, "path", None), "tracker", None)
    return tr if isinstance(tr, SharedTracker) else None


class Pipeline:
    """The components of a session on ``rig`` and the per-frame stages (module docstring)."""

    def __init__(self, *, cfg: Config, opts: Any, rig: Rig, events: EventLog, rate_hz: int,
                 listeners: list[PipelineListener] | None = None) -> None:
        from rt.control.grasp import GraspController
        from rt.geometry.marker import MarkerTracker
        from rt.gesture.library import GestureLibrary
        from rt.intent import make_estimator

        self.cfg = cfg
        self.opts = opts
        self.rig = rig
        self.clock = clock = rig.clock
        self.events = events
        self.lockstep = bool(clock.simulated)
        self.rate_hz = rate_hz
        self.camera = rig.camera
        self.hand = rig.hand
        self.angle_map = rig.angle_map
        self.lead_ns = int(rig.lead_ns)
        intr = self.camera.intrinsics
        # a listener that reads frames from the ring itself (a recorder) is one more reader
        readers = sum(1 for item in listeners or [] if getattr(item, "wants_images", False))
        self.ring = FrameRing(4 + readers, intr.height, intr.width)
        # head motion (docs/perception.md, "Head motion"): the IMU orientation per frame, and the
        # frame the wrist and objects are kept in (gravity-aligned when the frames have it)
        self.head = HeadOrientation() if bool(cfg.camera.imu) else None
        self.tframe = TrackingFrame(bool(cfg.camera.head_compensation) and self.head is not None,
                                    tracker=shared_tracker(rig), imu_seen=lambda: self.grabber.imu_frames > 0)
        self.grabber = CameraGrabber(self.camera, self.ring, clock, rig, events, timeout_s=float(cfg.camera.timeout_s),
                                     lock=rig.lock, head=self.head)
        self.detector = DetectorWorker(rig.detect, self.ring, clock, float(cfg.models.detector_rate_hz), events,
                                       lockstep=self.lockstep, thread_init=rig.detector_thread_init)
        period = int(round(1e9 / rate_hz))
        self.listeners = Listeners(listeners, events)
        if hasattr(rig, "whole_frames_read_by"):
            # a listener reads whole camera frames unless it says otherwise (``reads_frames =
            # False``): the SIL then renders every pixel (docs/sim.md, "Render modes")
            rig.whole_frames_read_by([type(x).__name__ for x in self.listeners.items if getattr(x, "reads_frames", True)])
        self.snap = FrameSnapshot()
        names = STAGES_LOCKSTEP if self.lockstep else STAGES_RT
        if self.listeners:
            names = (*names, "notify")
            events.tap = self.listeners.on_event
        self.monitor = DeadlineMonitor(period, int(cfg.loop.margin_ms * 1e6), names,
                                       max_consecutive_misses=int(cfg.loop.max_consecutive_misses),
                                       recover_frames=int(cfg.loop.recover_frames), events=events)
        fifo = None
        if bool(cfg.loop.sched_fifo):
            def fifo() -> str:
                return apply_sched_fifo(True, int(cfg.loop.sched_priority))
        self.hand_io = HandIO(self.hand, clock, max_age_ns=self.monitor.budget_ns, events=events, lockstep=self.lockstep,
                              poll_s=2.0 / rate_hz,  # commands pace the bus; poll only when they stop
                              thread_init=fifo, bus_lost_ms=float(cfg.hand.bus_lost_ms),
                              supersede=bool(cfg.hand.supersede_late_commands), period_ns=int(period))
        self.camera_hold = CameraHoldMeter(period)  # report.json safety.camera_loss_to_hold_ms
        self.tracker = MarkerTracker(intr.width, intr.height)
        try:
            self.intent = make_estimator(str(cfg.intent.method), cfg.intent)
        except ValueError as exc:
            raise ConfigError(f"{cfg.source}: intent.method = {cfg.intent.method!r}: {exc}") from None
        self.library = GestureLibrary.load(cfg.library.path or None)
        self.library.unknown_class = str(cfg.library.unknown_class)
        self.library.unknown_size_tolerance = float(cfg.library.unknown_size_tolerance)
        self.user_controlled = str(cfg.control.controller) == "static-mc"
        if self.user_controlled:
            from rt.control.static_session import StaticMcSession

            if rig.user_input(0) is None and not rig.describe().ground_truth:
                raise ConfigError(f"{cfg.source}: control.controller = 'static-mc' needs the user's myoelectric "
                                  "selection and trigger: only the SIL's simulated user gives them (use --sim)")
            self.controller: Any = StaticMcSession(cfg.control, self.library, self.angle_map, events=events)
        else:
            self.controller = GraspController(cfg.control, self.library, self.angle_map, hand_side=cfg.intent.hand_side,
                                              events=events, hand_speed=int(cfg.hand.speed))
        # one object named by several classes is one object, the library's classes preferred
        self.ids = ObjectIds(prefer=self.library.classes())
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
        self.wrist_cam = np.full(3, np.nan)  # the marker's last wrist, camera frame (the depth proposals' hand rule)
        path = getattr(rig, "path", None)
        if path is not None and hasattr(path, "wrist"):
            path.wrist = self._wrist_for_proposals
            path.proposals_wanted = self._proposals_wanted
        # the trial's wrist path, fed to the estimator through it (intent.replay_late_objects): 60 s at 90 Hz
        self.replay_late = bool(cfg.intent.replay_late_objects)
        self.wrist_path = WristPath(self.intent, capacity=5400)
        self.slot = -1
        self.last_seq = -1
        self.min_seq = -1
        self.frame = None
        self.frame_ns = 0
        self.have_frame = False
        self.no_frame = 0
        self.est = None
        self.cmd_angles: np.ndarray | None = None
        self.cmd_speeds: np.ndarray | None = None
        self.cmd_forces: np.ndarray | None = None
        self.cmd_state = "INTENT"
        self._pool = np.zeros((4, 6))
        self._speed_pool = np.zeros((4, 6), dtype=np.int64)
        self._force_pool = np.zeros((4, 6), dtype=np.int64)
        self._pool_i = 0
        self.full_speed = np.full(6, int(cfg.hand.speed), dtype=np.int64)  # safe poses open at the hand's speed
        self.seq = 0
        self.det_seen = -1
        self.trace = Trace(int(rate_hz * (opts.max_trial_s + opts.release_timeout_s + 10)))
        self.trials = TrialFlow(self)
        self.stop_requested = False
        self.first_command_boottime_s: float | None = None
        self.detector_frames_seen = 0
        self._intent_objects = 0
        self.detector_path: Any = None  # rt.runtime.warmup.DeferredDetectorPath while a cold start compiles it
        self.loop_thread_pin = "off"
        self.cpu = CpuAccount()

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
        from rt.runtime.warmup import (
            DeferredDetectorPath,
            split_children,
            wait_for,
            warm_marker_tracker,
            warm_object_estimator,
        )

        t = time.perf_counter()
        render_children, detector_children = split_children(children or [])
        wait_for(render_children)  # they compile the loop's kernels (marker, gesture function) too
        self._warm_control()
        with self.rig.lock:
            frame = self.camera.read(max(2.0, float(self.cfg.camera.timeout_s)))
            self.ring.put(frame, self.clock.now_ns(), self.clock.now_ns())
        slot = self.ring.acquire_latest()
        try:
            f = self.ring.frame(slot)
            self.tracker.update(f)
            warm_marker_tracker(f.intrinsics.width, f.intrinsics.height)  # all of it, marker seen or not
            if detector_children and not self.lockstep and bool(self.cfg.loop.defer_detector_warmup):
                self.detector_path = DeferredDetectorPath(detector_children)
                path = getattr(self.rig, "path", None)
                if path is not None and hasattr(path, "defer_jit"):
                    # the detector runs at once, its objects estimated by the numpy reference until
                    # the children have compiled the kernels (rt.perception.detector_path)
                    path.defer_jit(self.detector_path.ready)
                else:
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
            # the loop (this thread) on its own core, after the other threads started (a new
            # thread inherits its creator's CPUs): ``loop.thread_cpus``
            self.loop_thread_pin = pin_loop_thread(self.cfg.loop.thread_cpus)
        self.cpu.start()

    def stop_threads(self) -> None:
        self.cpu.stop(self.loop.frames, self.detector.runs)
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

    def frame_time_s(self) -> float:
        return self.frame_ns * 1e-9

    # ------------------------------------------------------------------ trials
    @property
    def trial(self) -> TrialRecord | None:
        return self.trials.record

    @property
    def phase(self) -> str:
        return self.trials.phase

    def begin_trial(self, index: int) -> TrialRecord:
        return self.trials.begin(index)

    def finish_trial(self) -> TrialRecord:
        return self.trials.finish()

    def new_scene(self) -> None:
        """Forget everything about the last table (a new trial begins)."""
        self.ids.reset()
        self.tracker.reset()
        self.intent.reset([])
        self.controller.reset([])
        self.detector.reset()
        path = getattr(self.rig, "path", None)
        if path is not None and hasattr(path, "new_scene"):
            path.new_scene()  # the zoomed detector window forgets the last table
        self.det_seen = -1
        self.est = None
        self.wrist_path.clear()
        self.trace.reset()
        self.tframe.new_scene()  # (the head orientation was re-anchored by TrialFlow.begin, under the rig's lock)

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
        self.tframe.set_frame(self.ring.rot[slot], bool(self.ring.rot_ok[slot]))

    def _st_objects(self, ctx: Any) -> None:
        if self.lockstep:
            self.detector.poll(self.clock.now_ns())
        res = self.detector.latest()
        phase = self.trials.phase
        if res is None or res.seq == self.det_seen or res.frame_seq <= self.min_seq or phase == "warming":
            if self.have_frame and phase not in ("warming", "wait_objects") and \
                    self.tframe.predict(self.frame.timestamp_s, self.ids.table):
                # between detector results (camera frame): the box tracker's positions, now
                self.controller.update_objects(self.ids.known, self.now_s())
            return
        self.det_seen = res.seq
        self.detector_frames_seen += 1
        listeners = self.listeners
        if listeners:
            listeners.on_detections(self, res)
        n_known = len(self.ids.known)
        found = self.tframe.found(res)  # into the tracking frame
        if found is None:
            return
        # the hand guard needs objects that stand still: the gravity-aligned frame (in the
        # camera frame a head turn moves them too, which it cannot tell from the hand)
        assigned = self.ids.assign(found, self.wrist if self.wrist_ok and self.tframe.gravity else None)
        if not assigned:
            return
        self.tframe.assigned(found, assigned)
        known = self.ids.known
        if phase == "wait_objects":
            self.intent.reset(known)
            self._set_objects_confirmed(False)  # until a second detector result agrees
            self.controller.reset(known)
            self._intent_objects = len(known)
            self.trials.set_phase("reach", objects=[o.id for o in known])
            if listeners:
                listeners.on_objects(self, known, True)
            return
        self.controller.update_objects(known, self.now_s())
        update = getattr(self.intent, "update_objects", None)
        if update is not None:  # the estimator compensates the head's turn from re-detected objects
            update(known)
        if len(known) == n_known:
            self._set_objects_confirmed(True)
        est = self.est
        restart = len(known) > n_known and (est is None or (est.committed is None and est.travel_m < 0.05))
        late = (not restart and len(known) > n_known and est is not None and est.committed is None
                and self.replays())
        if restart and not self.replays():
            # an object missed by the first detection, seen before the reach got going:
            # restart the estimate with the full table
            self.intent.reset(known)
            self.est = None
            self.events.log(self.clock.now_ns(), "trial.objects_added", self.loop.frames, objects=[o.id for o in known])
        elif restart or late:
            # (intent.replay_late_objects) found after the first detection, before the commit:
            # the whole table, and the wrist path so far replayed over the next frames
            # (rt.session.wrist_path), as if known from the start
            self.wrist_path.restart(known)
            self.est = None
            self.events.log(self.clock.now_ns(), "trial.objects_added", self.loop.frames,
                            objects=[o.id for o in known], replayed=self.wrist_path.n, late=late)
        if listeners:
            listeners.on_objects(self, known, restart or late)

    def _set_objects_confirmed(self, ok: bool) -> None:
        if hasattr(self.intent, "objects_confirmed"):  # MTR-GIE's single-object commit
            self.intent.objects_confirmed = ok

    def _st_marker(self, ctx: Any) -> None:
        if not self.have_frame:
            return
        w = self.tracker.update(self.frame)
        if w is None or not self.tframe.wrist(w, self.wrist):  # into the tracking frame
            self.wrist_ok = False
            return
        self.wrist_cam[:] = w
        self.wrist_ok = True
        if self.trials.phase == "reach":
            self.trials.wrist_seen(self.wrist, self.frame_ns)

    def _wrist_for_proposals(self) -> np.ndarray | None:
        """The wrist where the marker was last seen (camera frame) for the detector path's
        depth proposals (the detector thread: a copy; NaN before the first sighting: no
        hand rule)."""
        return self.wrist_cam.copy()

    def _proposals_wanted(self) -> bool:
        """Depth proposals only matter while the intended object is still open: waiting for
        objects, or reaching before the commit (the detector thread asks; after the commit
        they would only cost the loop's machine CPU)."""
        if self.trials.phase not in ("wait_objects", "reach"):
            return False
        est = self.est
        return est is None or getattr(est, "committed", None) is None

    def _st_intent(self, ctx: Any) -> None:
        if self.have_frame and self.wrist_ok and self.trials.phase == "reach":
            # one sample a frame; after a restart on a grown table, the path again in chunks
            self.est = self.wrist_path.step(self.frame_time_s(), self.wrist)

    def replays(self) -> bool:
        """Whether a table that grows restarts the estimator with a replay of the wrist path
        (``intent.replay_late_objects``, in the gravity-aligned frame, where the path and the
        objects share one frame however the head turned)."""
        return self.replay_late and self.tframe.gravity and self.wrist_path.n > 0 and not self.wrist_path.full

    def wrist_history(self) -> np.ndarray:
        """The current trial's wrist samples fed to the estimator: [n, 4] (t s, x, y, z m,
        tracking frame), a view valid until the next frame."""
        return self.wrist_path.history()

    def _st_control(self, ctx: Any) -> None:
        self.cmd_angles = None
        # before the first detection the controller is in INTENT: it holds the semi-fist
        if not self.have_frame or self.trials.phase in ("done", "idle"):
            return
        self.hand_io.feedback(self.fb)
        if self.user_controlled:
            self.controller.user = self.rig.user_input(self.clock.now_ns())
        cmd = self.controller.step(self.now_s(), self.wrist if self.wrist_ok else None, self.frame_time_s(),
                                   self.est, self.fb)
        self.cmd_state = cmd.state
        self.cmd_angles = cmd.angles_rad
        self.cmd_speeds = getattr(cmd, "speeds_raw", None)
        self.cmd_forces = getattr(cmd, "force_limits_raw", None)
        for ev in cmd.events:
            self.trials.control_event(ev)

    def _next_buffer(self, src: np.ndarray, speeds: np.ndarray | None = None,
                     forces: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """Copies of a command's angles, speeds and force limits into the next slot of a small
        pool (the hand thread may still hold the previous command's arrays)."""
        i = self._pool_i
        self._pool_i = (i + 1) % len(self._pool)
        buf = self._pool[i]
        buf[:] = src
        sp = fl = None
        if speeds is not None:
            sp = self._speed_pool[i]
            sp[:] = speeds
        if forces is not None:
            fl = self._force_pool[i]
            fl[:] = forces
        return buf, sp, fl

    def _st_command(self, ctx: Any) -> None:
        seq = self.seq
        self._post_command(ctx)
        self.camera_hold.tick(self.clock.now_ns(), self.have_frame, self.frame_ns,
                              self.seq != seq and ctx.level < Level.SAFE_STOP)

    def _post_command(self, ctx: Any) -> None:
        now = self.clock.now_ns()
        if ctx.level >= Level.SAFE_STOP:
            tr = self.trials.record
            if tr is not None and tr.outcome == "running":
                self.hand_io.feedback(self.fb)
                hold = self.fb.angles_rad if np.all(np.isfinite(self.fb.angles_rad)) else self.controller.semi_fist
                self.seq += 1
                angles, speeds, _ = self._next_buffer(self.controller.limits.clip_into(hold, np.empty(6)), self.full_speed)
                self.hand_io.post(HandCommand(angles, now, now, self.seq, kind="safe_stop", frame=ctx.n,
                                              speeds_raw=speeds))
                tr.outcome = "safe_stop"
                self.events.log(now, "trial.safe_stop", ctx.n, trial=tr.index)
            return
        if self.cmd_angles is None:
            return
        if not self.monitor.command_allowed(self.frame_ns, now, ctx.n):
            return
        self.seq += 1
        angles, speeds, forces = self._next_buffer(self.cmd_angles, self.cmd_speeds, self.cmd_forces)
        self.hand_io.post(HandCommand(angles, self.frame_ns, now, self.seq, frame=ctx.n, speeds_raw=speeds,
                                      force_limits_raw=forces))

    def _st_hand(self, ctx: Any) -> None:
        self.hand_io.cycle()

    def _st_trial(self, ctx: Any) -> None:
        """Session-level stops first (start-up measurements, a stop request, the end of a
        recording, the frame limit), then the trial's own phases."""
        trials = self.trials
        if self.first_command_boottime_s is None and self.hand_io.first_write_boottime_s is not None:
            self.first_command_boottime_s = self.hand_io.first_write_boottime_s
            if self.opts.exit_after_first_command:
                self.stop_requested = True
        if (self.opts.exit_after_first_detection and self.first_command_boottime_s is not None
                and self.detector.first_result_boottime_s is not None):
            self.stop_requested = True
        if self.stop_requested:
            trials.end(ctx, "stopped")
            return
        if trials.phase == "warming":  # before the first trial of a cold start (Session.run)
            if self.detector.ready:
                ctx.stop = True
            return
        if self.grabber.end_of_stream and not self.have_frame:
            self.stop_requested = True  # a finished recording ends the session
            trials.end(ctx, "end_of_recording")
            return
        if self.opts.max_frames is not None and self.loop.frames + 1 >= self.opts.max_frames:
            trials.end(ctx, "frame_limit")
            return
        trials.step(ctx)

    def _st_telemetry(self, ctx: Any) -> None:
        tr = self.trace
        if not self.have_frame or tr.n >= tr.capacity or self.trials.phase in ("wait_objects", "warming", "idle", "done"):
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
            row = tr.target[i]
            c.function.evaluate_into(c.d_m, row)  # no allocation per frame
            c.limits.clip_into(row, row)
            c.locked_into(tr.locked[i])
        tr.n += 1

    def _st_notify(self, ctx: Any) -> None:
        """The frame's snapshot to the listeners (they return at once: a recorder queues)."""
        snap = self.snap
        snap.frame = ctx.n
        snap.t_ns = self.clock.now_ns()
        snap.have_frame = self.have_frame
        snap.frame_seq = self.last_seq
        snap.frame_time_ns = self.frame_ns
        snap.wrist[:] = self.wrist
        snap.wrist_ok = self.wrist_ok and self.have_frame
        snap.estimate = self.est
        snap.state = self.cmd_state
        if self.cmd_angles is None:
            snap.command[:] = np.nan
        else:
            snap.command[:] = self.cmd_angles
        snap.angles[:] = self.fb.angles_rad
        snap.forces[:] = self.fb.forces_n
        c = self.controller
        snap.d_m = float(c.d_m) if getattr(c, "d_m", None) is not None else float("nan")
        snap.target_id = getattr(c, "target_id", None)
        snap.target_class = self.ids.class_of(snap.target_id)
        snap.phase = self.trials.phase
        self.listeners.on_frame(self, snap)


def pin_loop_thread(cpus: list) -> str:
    """Pin the calling (loop) thread to ``cpus`` (``loop.thread_cpus``); what happened, for the report."""
    if not cpus:
        return "off"
    from rt.perception.affinity import pin_current_thread

    try:
        return f"pinned to {sorted(int(c) for c in cpus)}" if pin_current_thread(cpus) else "not supported"
    except (ValueError, OSError) as exc:
        return f"failed: {exc}"


class CpuAccount:
    """Process and loop-thread CPU time between ``start`` and ``stop`` (report.json ``cpu``):
    what the session costs the machine per frame, little changed by other processes' load
    (wall-clock latencies are)."""

    def __init__(self) -> None:
        self._t0: tuple[float, float, float] | None = None
        self.summary: dict[str, Any] = {}

    def start(self) -> None:
        import os

        tm = os.times()
        self._t0 = (tm.user + tm.system, time.thread_time(), time.monotonic())

    def stop(self, frames: int, detector_runs: int) -> None:
        import os

        if self._t0 is None:
            return
        tm = os.times()
        proc = tm.user + tm.system - self._t0[0]
        loop = time.thread_time() - self._t0[1]
        wall = time.monotonic() - self._t0[2]
        try:
            load = [round(x, 2) for x in os.getloadavg()]
        except OSError:
            load = None
        self.summary = {
            "process_cpu_s": round(proc, 3),
            "wall_s": round(wall, 3),
            "process_cpu_cores": round(proc / wall, 3) if wall > 0 else None,
            "frames": int(frames),
            "process_cpu_ms_per_frame": round(proc * 1e3 / frames, 3) if frames else None,
            "loop_thread_cpu_ms_per_frame": round(loop * 1e3 / frames, 3) if frames else None,
            "detector_runs": int(detector_runs),
            "load_avg_at_end": load,
        }
        self._t0 = None
