"""``report.json``: a session's document, assembled from its pipeline and rig, and the
report folder (``report.json``, the streamed ``trials.jsonl`` / ``events.jsonl``, PNG
plots). Every key is documented in docs/runtime.md ("report.json")."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rt.runtime.events import EventLog
from rt.runtime.host import cpu_info
from rt.runtime.loop import percentiles
from rt.runtime.trial_log import TRIALS_FILE
from rt.session.safety import safety_section

if TYPE_CHECKING:
    from rt.session.pipeline import Pipeline
    from rt.session.session import Session

EVENTS_HELD = 400  # events held in memory (the first and last halves): what report.json keeps
EVENTS_FILE = "events.jsonl"  # the full event log, in the report folder


def events_summary(log: EventLog, keep: int = EVENTS_HELD) -> dict[str, Any]:
    items = log.events()
    if len(items) > keep:  # the first and the last events (start-up and shutdown both matter)
        items = items[: keep // 2] + items[-(keep // 2):]
    return {"counts": log.counts(), "dropped": len(log) - len(items) + log.dropped, "kept": len(items),
            "log": [e.to_dict() for e in items]}


def startup_figures(pipe: Pipeline | None, proc_start: float | None, boot0: float, ready_s: float, warm_s: float,
                    warm_children: list) -> dict[str, Any]:
    """report.json ``startup``: process start / session start -> first command, detector."""
    first = pipe.first_command_boottime_s if pipe is not None else None
    startup = {
        "process_to_first_command_s": None if first is None or proc_start is None else round(first - proc_start, 3),
        "session_to_first_command_s": None if first is None else round(first - boot0, 3),
        "session_to_ready_s": round(ready_s, 3),
        "warm_up_s": round(warm_s, 3),
        "numba_cache_dir": os.environ.get("NUMBA_CACHE_DIR", ""),
        "warm_up_children": [c.job for c in warm_children],
        "detector_deferred": pipe is not None and pipe.detector_path is not None,
        "process_to_detector_ready_s": None,
        "process_to_first_detection_s": None,
        # detector runs whose objects the numpy reference estimated (cold start: kernels not yet compiled)
        "detector_numpy_frames": getattr(getattr(pipe.rig, "path", None), "reference_frames", None) if pipe else None,
    }
    if pipe is not None and proc_start is not None:
        dp = pipe.detector_path
        if dp is not None and dp.ready_boottime_s is not None:
            startup["process_to_detector_ready_s"] = round(dp.ready_boottime_s - proc_start, 3)
        if pipe.detector.first_result_boottime_s is not None:
            startup["process_to_first_detection_s"] = round(pipe.detector.first_result_boottime_s - proc_start, 3)
    return startup


def _proposal_counts(path: Any) -> dict[str, Any] | None:
    """report.json ``detector.depth_proposals``: None when they are off."""
    prop = getattr(path, "proposals", None)
    if prop is None:
        return None
    return {"runs": prop.runs, "proposed": path.proposed, "every": path.proposal_every, "dropped": dict(prop.dropped)}


def host_frame_ms(pipe: Pipeline) -> np.ndarray:
    """Host compute time per frame (ms, perf_counter: the sum of its stages' wall times):
    what a frame cost on this machine, whatever clock the loop ran on."""
    loop = pipe.loop
    w = loop.times.wall_ns[loop.times.valid()]
    return np.where(w >= 0, w, 0).sum(axis=1) * 1e-6


def build_report(session: Session, pipe: Pipeline | None, jitter: dict, selftest: Any, startup: dict,
                 wall_s: float) -> dict[str, Any]:
    assert pipe is not None
    rig = session.rig
    info = rig.describe()
    loop = pipe.loop
    mon = pipe.monitor
    wall_timing = session.fast  # under a SimClock the loop-clock stage times are simulated
    frame_ms = loop.frame_ms()
    f2c = pipe.hand_io.frame_to_command_ms()
    per_stage = {k: percentiles(v) for k, v in loop.stage_ms(wall=wall_timing).items()}
    frame_pct = percentiles(host_frame_ms(pipe)) if wall_timing else percentiles(frame_ms)
    io = pipe.hand_io.stats()
    bridge = io.get("bridge", {})
    tlog = session.trial_log
    latency = {
        "clock": "simulated (SimClock, --fast): frame and per-stage figures are host compute time (perf_counter); "
        "no frame-to-command latency (the simulated clock only moves by the tick lead); deadline misses count "
        "only injected stalls" if wall_timing else "monotonic (real time)",
        "simulated_clock": wall_timing,
        "rate_hz": session.rate,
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
        "host_frame_ms": percentiles(host_frame_ms(pipe)),
        # a simulated clock's frame-to-command time is its tick lead, a constant: not reported
        "frame_to_command_ms": None if wall_timing else percentiles(f2c),
        # the age of the frame behind the hand's newest command, over time (1 ms samples)
        "command_data_age_ms": None if wall_timing else percentiles(pipe.hand_io.command_data_age_ms()),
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
        "commands_superseded": io["superseded"],
        # frame-to-command in parts (real time; hand_io.command_path_ms): p50/p99 of each
        "command_path_ms": None if wall_timing else {k: percentiles(v) for k, v in pipe.hand_io.command_path_ms().items()},
        "rejected": io["rejected"],
        "faults": io["faults"],
        "readbacks": io["reads"],
        "hand_faults": io["hand_faults"],
        "clear_errors": io["clear_errors"],
        "max_temp_c": io["max_temp_c"],
    }
    det = pipe.detector
    rate = det.achieved_rate_hz()
    detector = {
        "description": info.detector,
        "simulated": info.simulated_detector,
        "runs": det.runs,
        "errors": det.errors,
        "rate_hz_config": float(session.cfg.models.detector_rate_hz),
        "rate_hz_achieved": None if rate is None else round(rate, 3),
        "cost_ms": percentiles(det.cost_ms()),
        "cpu_ms": percentiles(det.cpu_ms()),  # the detector thread's CPU time per run
        "thread_init": det.thread_init_result,
        "depth_proposals": _proposal_counts(getattr(rig, "path", None)),
    }
    opts = session.opts
    notes = list(info.notes)
    if opts.forced_sim_reason:
        notes.insert(0, f"no camera/hand for a real session ({opts.forced_sim_reason}): ran the SIL world")
    if session.fast:
        notes.append("--fast: simulated clock (SimClock) in lockstep; same seed -> same trials and results")
    if session.faults is not None:
        notes.append(f"fault injection (rt.rigs.faults, armed at the loop's start): {session.faults.plan.describe()}")
    if opts.stall_ms:
        notes.append(f"stall injection: {opts.stall_ms:g} ms in stage {opts.stall_stage!r} every "
                     f"{opts.stall_every} frame(s)")
    report = {
        "format": "prosthand-run-report",
        "version": 1,
        "mode": "sim" if info.kind == "sil" else "real",
        "rig": info.to_dict(),
        "fast": session.fast,
        "seed": rig.seed,
        "rate_hz": session.rate,
        "config": session.cfg.source,
        "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "host": cpu_info(),
        "notes": notes,
        "trials": tlog.records(),
        "trials_not_held": tlog.not_held,
        "summary": tlog.summary(),
        "logs": {"trials": None if tlog.path is None else tlog.path.name,
                 "events": None if session.events.sink is None else session.events.sink.name,
                 "write_errors": tlog.write_errors + session.events.sink_errors,
                 "events_not_written": session.events.sink_dropped},
        "latency": latency,
        "hand_bus": hand_bus,
        "detector": detector,
        "degrade": mon.summary(),
        "safety": safety_section(session, pipe),
        "jitter": {**jitter, "hand_thread_sched_fifo": pipe.hand_io.thread_init_result or "off",
                   "loop_thread_cpus": pipe.loop_thread_pin, "idle_gc": pipe.gc.summary()},
        "cpu": pipe.cpu.summary,
        "head": {**pipe.tframe.describe(), "imu": pipe.head is not None, "imu_frames": pipe.grabber.imu_frames,
                 "gyro_bias_deg_s": None if pipe.head is None else [round(float(np.degrees(b)), 3) for b in pipe.head.bias],
                 "imu_samples": None if pipe.head is None else pipe.head.samples},
        "selftest": selftest.to_dict(),
        "startup": startup,
        "stopped_reason": session.stopped_reason,
        "wall_s": round(wall_s, 3),
        "events": events_summary(session.events),
    }
    # listeners with a report section (rt.record: "recording", "view"), finished by now
    for item in session.listeners:
        key = getattr(item, "report_key", None)
        if key and hasattr(item, "summary") and key not in report:
            report[key] = item.summary()
    session.frame_ms = frame_ms
    session.f2c_ms = f2c
    return report


def write_report(session: Session, report: dict[str, Any], directory: Path, plots: bool = True) -> list[Path]:
    from rt.runtime.jsonout import write_json
    from rt.session.plots import plot_angles, plot_intent, plot_latency

    directory.mkdir(parents=True, exist_ok=True)
    files = []
    if plots:
        budget = report["latency"]["budget_ms"]
        if session.fast:  # simulated clock: the host's compute time per frame, no frame-to-command figure
            files.append(plot_latency(host_frame_ms(session.pipe), None, budget, directory / "latency.png",
                                      title=f"{report['mode']} session --fast (SIMULATED clock): host compute time "
                                      f"per frame, {report['host']['cpu_model']}"))
        else:
            files.append(plot_latency(session.frame_ms, session.f2c_ms, budget, directory / "latency.png",
                                      title=f"{report['mode']} session, {report['rate_hz']} Hz, {report['host']['cpu_model']}"))
        files.append(plot_angles(session.traces, directory / "angles.png"))
        files.append(plot_intent(session.traces, directory / "intent.png"))
    report["plots"] = [p.name for p in files]
    files.insert(0, write_json(directory / "report.json", report))
    # the logs the session streamed there while it ran (rt.runtime.trial_log, rt.runtime.events)
    files[1:1] = [directory / name for name in (TRIALS_FILE, EVENTS_FILE) if (directory / name).exists()]
    return files
