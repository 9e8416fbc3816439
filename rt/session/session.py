"""A session: trials on a rig, from start-up to the report.

``Session(cfg, opts, rig=None, listeners=None).run()``: fork the cold-start warm-up children (before any
thread), open the rig (``rt.rigs``: the SIL world or real hardware), build the pipeline
(``rt.session.pipeline``), set the hand's speeds and force limits, run the start-up
self-test, then trial after trial (``rt.session.trial.TrialFlow``) with the hand opened
and, after a fault, recovered between them; on SIGTERM / SIGINT the current trial ends and
the hand goes to its open pose. Each finished trial is streamed to ``trials.jsonl`` (report
folder) at once. ``run`` returns ``report.json``'s document (``rt.session.report``).
"""

from __future__ import annotations

import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from rt.config import Config
from rt.errors import ProsthandError
from rt.rigs import Rig, rig_for
from rt.runtime.events import EventLog
from rt.runtime.hand_io import HandCommand, HandFeedback
from rt.runtime.host import boottime_s, process_start_boottime_s
from rt.runtime.jitter import apply_gc_freeze, apply_jitter_settings, release_gc_freeze
from rt.runtime.trial_log import TRIALS_FILE, TrialLog
from rt.session.listeners import PipelineListener
from rt.session.pipeline import Pipeline
from rt.session.report import EVENTS_FILE, EVENTS_HELD, build_report, startup_figures
from rt.session.trial import TrialRecord, fault_reason

MAX_PLOTTED_TRIALS = 12  # traces kept for the plots (the last ones)
MAX_HELD_TRIALS = 1000  # --trials up to this: every record in memory without a report folder
HELD_TRIALS = 8  # an unbounded session without a report folder: the last records only
HELD_TRIALS_WITH_FILE = 1  # with a report folder the records are read back from trials.jsonl


class SessionStop(ProsthandError):
    """Raised inside the session when it must end (SIGTERM)."""


@dataclass
class RunOptions:
    sim: bool = False
    fast: bool = False
    trials: int | None = None  # None: the rig's default (SIL: config sim.trials; hardware: until stopped)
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
    layout: str | None = None  # None: config sim.layout
    max_trial_s: float = 12.0
    release_timeout_s: float = 2.0
    real_release_after_s: float = 2.0
    progress: bool = True
    plots: bool = True
    forced_sim_reason: str | None = None  # why SIL runs without --sim
    faults: Any = None  # rt.rigs.faults.FaultPlan: --bus-faults / --camera-faults / --detector-faults
    emulated_hand: bool = False  # --sim: the SIL's own emulated hand even when hand.port is set


class Session:
    """See the module docstring. ``rig``: what to run on; None = the one ``opts`` names
    (``rt.rigs.rig_for``: SIL with ``opts.sim`` or a forced SIL, else hardware)."""

    def __init__(self, cfg: Config, opts: RunOptions, out: TextIO | None = None, err: TextIO | None = None,
                 rig: Rig | None = None, listeners: list[PipelineListener] | None = None) -> None:
        self.cfg = cfg
        self.opts = opts
        self.out = out if out is not None else sys.stdout
        self.err = err if err is not None else sys.stderr
        self.rate = int(opts.rate_hz or cfg.loop.rate_hz)
        if self.rate not in (30, 60, 90):
            raise ProsthandError(f"--rate {self.rate}: the loop runs at 30, 60 or 90 Hz")
        seed = int(opts.seed if opts.seed is not None else cfg.sim.seed)
        if rig is None:
            rig = rig_for(cfg, sim=opts.sim or opts.forced_sim_reason is not None, fast=bool(opts.fast),
                          rate_hz=self.rate, seed=seed, layout=opts.layout, recording=opts.recording,
                          hand_port=opts.sim and not opts.emulated_hand)
        self.rig = rig
        self.faults: Any = None  # rt.rigs.faults.FaultInjector: installed on the rig once it is open
        if opts.faults is not None and opts.faults.any:
            from rt.rigs.faults import FaultInjector

            self.faults = FaultInjector(opts.faults, rig.clock, seed)
        self.listeners = list(listeners or [])
        self.clock = rig.clock
        self.fast = bool(rig.clock.simulated)
        self.trials = opts.trials if opts.trials is not None else rig.default_trials
        if self.trials is not None and self.trials < 1:
            raise ProsthandError(f"--trials {self.trials}: must be >= 1")
        # bounded memory over a session of hours: the full logs stream to the report folder
        rdir = opts.report_dir
        self.events = EventLog(capacity=EVENTS_HELD, sink=rdir / EVENTS_FILE if rdir is not None else None)
        unbounded = self.trials is None or self.trials > MAX_HELD_TRIALS
        self.trial_log = TrialLog(rdir / TRIALS_FILE if rdir is not None else None,
                                  keep=HELD_TRIALS_WITH_FILE if rdir is not None else (HELD_TRIALS if unbounded else None))
        self.traces: list[Any] = []
        self.pipe: Pipeline | None = None
        self._stop = False
        self.stopped_reason: str | None = None  # the session ended early on a fault
        self.stopped_cause: str | None = None  # "hand_fault" | "bus_lost" (rt.commands.run: exit 3 | 4)

    def _say(self, text: str) -> None:
        print(text, file=self.out, flush=True)

    def request_stop(self, *_: Any) -> None:
        self._stop = True
        pipe = self.pipe
        if pipe is not None:
            pipe.stop_requested = True
            pipe.loop.stop()

    # ------------------------------------------------------------------
    def run(self) -> dict[str, Any]:
        from rt.runtime.selftest import run_selftest
        from rt.runtime.warmup import start_background_warmup, stop_children, wait_for

        t_wall0 = time.monotonic()
        boot0 = boottime_s()
        proc_start = process_start_boottime_s()
        events = self.events
        rig = self.rig
        # cold numba cache: children compile the detector path from now on, forked before
        # this process starts any thread (the emulator, the camera, ONNX Runtime's pools)
        warm_children = start_background_warmup(rig.render_width)
        handlers_installed = False
        old_handlers: dict[int, Any] = {}
        pipe: Pipeline | None = None
        try:
            rig.open()
            if self.faults is not None:
                self.faults.install(rig)  # wraps the hand link, the camera, detect (before the pipeline uses them)
            pipe = Pipeline(cfg=self.cfg, opts=self.opts, rig=rig, events=events, rate_hz=self.rate,
                            listeners=self.listeners)
            self.pipe = pipe
            if pipe.listeners:
                pipe.listeners.on_session_start(pipe)
            rig.attach(pipe.hand_io)
            hand = rig.hand
            hand.set_speeds_raw([int(self.cfg.hand.speed)] * 6)
            # FORCE_SET: the grip target through the calibration (control.force_set_from_target),
            # else hand.force_limit
            limits = getattr(pipe.controller, "force_limits_raw", None)
            limits = limits if limits is not None else [int(self.cfg.hand.force_limit)] * 6
            hand.set_force_limits_raw(limits)
            pipe.hand_io.written_at_start(limits)
            # --- self-test (models, camera, hand ping): failures go to stderr / the journal
            selftest = run_selftest(rig.selftest_checks())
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
            first_trial.t_start_ns = pipe.trials.phase_since_ns = self.clock.now_ns()
            if self.faults is not None:
                self.faults.arm(self.clock.now_ns())  # faults count from the loop's start
            pipe.start_threads()
            if bool(self.cfg.loop.gc_freeze):  # everything start-up made is out of the collector's view
                jitter["gc_freeze"] = apply_gc_freeze(True)
            pipe.notifier.ready(f"running {rig.describe().kind} session at {self.rate} Hz")
            t_ready = time.monotonic()
            self._trials(pipe, first_trial)
            wait_for(warm_children)  # a cold start that ended early: let them fill the cache
        finally:
            if pipe is not None:
                pipe.notifier.stopping()
                try:
                    self._open_hand(pipe, timeout_s=1.0)  # SIGTERM / end: safe open pose
                finally:
                    if pipe.listeners:  # after the safe open, so a recorder has the session's last event
                        pipe.listeners.on_session_end(pipe)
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
            rig.close()
        wall = time.monotonic() - t_wall0
        startup = startup_figures(pipe, proc_start, boot0, t_ready - t_wall0, warm_s, warm_children)
        return build_report(self, pipe, jitter, selftest, startup, wall)

    def _trials(self, pipe: Pipeline, first_trial: TrialRecord) -> None:
        """Trial after trial until ``self.trials``, a stop request or a hand that does not recover."""
        progress = self._progress()
        live = progress is not None and getattr(self.err, "isatty", lambda: False)()
        pipe.status_cb = (lambda: progress.set_postfix_str(self._live(pipe), refresh=True)) if live else None
        index = 0
        while not self._stop and (self.trials is None or index < self.trials):
            tr = first_trial if index == 0 else pipe.begin_trial(index)
            self._anchor(pipe)
            if index == 0 and not pipe.detector.ready:
                # cold start: the loop commands the hand while the detector path compiles;
                # the first trial starts once the detector runs
                pipe.trials.phase = "warming"
                pipe.events.log(self.clock.now_ns(), "startup.warming", pipe.loop.frames)
                pipe.loop.run()
                if pipe.phase == "warming" and not (pipe.stop_requested or self._stop):
                    tr = first_trial = pipe.begin_trial(0)
                    self._anchor(pipe)
            if tr.outcome == "running":
                pipe.loop.run()
            tr = pipe.finish_trial()
            if pipe.listeners:
                pipe.listeners.on_trial_end(pipe, tr)
            self.trial_log.add(tr.to_dict())
            self.traces.append(pipe.trials.last_trace)
            if len(self.traces) > MAX_PLOTTED_TRIALS:  # a long (service) session: bounded memory
                del self.traces[0]
            if progress is not None:
                progress.update(1)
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

    def _anchor(self, pipe: Pipeline) -> None:
        """Start the loop grid where the rig says (``lead_ns`` after a capture time)."""
        pipe.loop.start(self.rig.loop_start_ns(pipe.ring, pipe.loop.period_ns))

    def _open_hand(self, pipe: Pipeline, timeout_s: float) -> None:
        now = self.clock.now_ns()
        pipe.seq += 1
        ok = pipe.hand_io.send_and_wait(HandCommand(pipe.controller.open_pose.copy(), now, now, pipe.seq, kind="safe_open",
                                                    speeds_raw=pipe.full_speed.copy()), timeout_s=timeout_s)
        pipe.events.log(self.clock.now_ns(), "hand.safe_open", written=ok)
        if self.fast:
            self._wait_hand(pipe, 0.6)  # let the emulated hand arrive (simulated time)

    def _recover_hand(self, pipe: Pipeline) -> bool:
        """After an error latched in the hand: keep it open (cooling, no load) and write
        CLEAR_ERROR every second until the hand reports no error; after a bus fault: wait
        for valid replies again. For up to ``hand.fault_recovery_s``; False (and
        ``stopped_reason``) when the hand did not recover."""
        io = pipe.hand_io
        fb = io.feedback(HandFeedback())
        if not fb.hand_fault and not fb.faulted:
            return True
        # an error latched in the hand may need cooling; a hand that stopped answering gets its own, shorter wait
        limit_s = float(self.cfg.hand.fault_recovery_s if fb.hand_fault else self.cfg.hand.bus_recovery_s)
        key = "hand.fault_recovery_s" if fb.hand_fault else "hand.bus_recovery_s"
        events = pipe.events

        def why() -> str:
            return fault_reason(fb) if fb.hand_fault else "hand bus fault: no valid reply"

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
        if fb.hand_fault:
            self.stopped_cause = "hand_fault"
            self.stopped_reason = f"the hand did not recover within {key} = {limit_s:g} s ({why()})"
        else:
            self.stopped_cause = "bus_lost"
            self.stopped_reason = (f"the hand stopped answering: no valid reply within {key} = {limit_s:g} s "
                                   f"after a bus fault")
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
        running = pipe.ids.class_of(getattr(est, "running", None)) if est is not None else None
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
