"""``prosthand run``: the main job (real session, or the SIL world with --sim / no camera)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from rt.config import load_config
from rt.errors import ProsthandError

REPORT_KEYS_HELP = (
    "report.json keys (docs/runtime.md): format, version, mode, fast, seed, rate_hz, config, created_utc, "
    "host{cpu_model, cores, ...}, notes[], trials[{index, object, intended, decided, success, success_reason, "
    "intent_correct, outcome, duration_s, r2, rmse_deg, r2_per_dof, rmse_deg_per_dof, decision_doc, decision_time_s, spacing_m, "
    "layout, objects, frames, grasp_samples, locked_dofs, r2_to_contact, rmse_deg_to_contact, r2_per_dof_to_contact, r2_eq10, "
    "grasp_after_reach_s, peak_force_n, force_overshoot_pct, peak_force_n_per_dof, grip_target_n, trial_time_s}], trials_not_held, logs{trials, events, write_errors, events_not_written}, summary{trials, successes, "
    "success_rate, intent_accuracy, r2_mean, r2_median, r2_to_contact_median, rmse_deg_mean, duration_s_mean, "
    "duration_s_std}, latency{clock, rate_hz, budget_ms, "
    "simulated_clock, frames, deadline_misses, skipped_slots, late_starts, p50_ms, p95_ms, p99_ms, max_ms, "
    "per_stage{stage: {n, p50_ms, p95_ms, p99_ms, max_ms, mean_ms}}, host_frame_ms{...}, frame_to_command_ms{...} "
    "(null with --fast: a simulated clock has no latency), command_data_age_ms{...} (the age of the frame behind the "
    "hand's newest command, 1 ms samples; null with --fast), misses_by_stage}, hand_bus{frames, "
    "retries, errors, timeouts, ..., commands_superseded, command_path_ms{to_post, bus_wait, write} (null with --fast), "
    "hand_faults, clear_errors, max_temp_c}, detector{...}, degrade{...}, jitter{...}, "
    "rig{kind, camera, detector, hand, simulated_camera, simulated_detector, emulated_hand, ground_truth}, selftest{ok, checks}, startup{process_to_first_command_s, ...}, "
    "safety{bus_lost_ms, bus_loss_to_safe_ms, bus_lost_at_end, mute_to_safe_ms, bus_losses, bus_losses_recovered, "
    "bus_loss_recovered_max_ms, commands_held_while_lost, camera_loss_to_hold_ms, camera_loss_to_hold_ms_mean, camera_losses, "
    "commands_during_camera_loss, commands_out_of_range, stale_commands, corrupted_replies_accepted, faults_seen{bus_timeouts, "
    "bus_checksum_errors, bus_retries, bus_failed_transactions, bus_mismatched_replies, bus_faults, bus_losses, hand_faults, "
    "camera_errors, camera_losses, frames_without_new_camera_frame, detector_errors, injected{plan, bus, camera, detector}}, ok}, "
    "stopped_reason, wall_s, events{counts, log}, "
    "plots[], recording{file, format, messages, messages_by_channel, dropped, dropped_by_kind, queue, images, "
    "images_missed, bytes, span_s, mb_per_min, ...} (with --record), view{...} (with --view / --view-save). "
    "With --report DIR the session also writes DIR/trials.jsonl and DIR/events.jsonl as it runs. "
    "Exit status: 0; 1 with a one-line reason on bad input or a failed start-up; 2 on a usage error; 3 when a hand fault did not "
    "clear within hand.fault_recovery_s; 4 when the hand stopped answering (a mute bus) and did not answer again within "
    "hand.bus_recovery_s (3 and 4: the report is written all the same)"
)

FAULTS_HELP = (
    "Fault injection (rt/rigs/faults.py, docs/runtime.md 'Faults'), armed when the loop starts, deterministic for --seed"
)


def add_fault_flags(p: argparse.ArgumentParser) -> None:
    """--bus-faults, --camera-faults, --detector-faults (run, profile, bench paper)."""
    g = p.add_argument_group("fault injection", FAULTS_HELP)
    g.add_argument("--bus-faults", default=None, metavar="SPEC",
                   help="corrupt=P,drop=P,latency-ms=X,mute-after-s=T on the hand link (SIL or a real hand): P = per "
                   "reply; corrupt flips a byte of the reply (the checksum rejects it), drop loses it, latency delays "
                   "every reply, mute: nothing answers from T s on")
    g.add_argument("--camera-faults", default=None, metavar="SPEC",
                   help="drop=P,blackout-after-s=T,blackout-s=D[,blackout-every-s=E]: dropped frames, a blackout "
                   "(reads time out) of D s at T s, repeated every E s")
    g.add_argument("--detector-faults", default=None, metavar="SPEC",
                   help="error=P,stall-ms=X[,stall-p=Q]: a detector run raises with probability P; stalls X ms "
                   "(with probability Q, default 1; real clock only)")


def preflight(cfg) -> None:  # noqa: ANN001 - rt.config.Config
    """Read every input file the session will read (the gesture library, the angle map)
    before the session opens its report folder: a bad file is a one-line error and an
    earlier session's report in that folder is left as it was."""
    from calib.angle_map import AngleMap
    from rt.gesture.library import GestureLibrary

    GestureLibrary.load(cfg.library.path or None)
    AngleMap.load(cfg.hand.calibration or None)


def fault_plan(args: argparse.Namespace, fast: bool):  # noqa: ANN201 - rt.rigs.faults.FaultPlan | None
    from rt.rigs.faults import plan_from_flags

    return plan_from_flags(args.bus_faults, args.camera_faults, args.detector_faults, fast=fast)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="run a grasp session (real camera + hand, or the SIL world)",
        description="Run the controller. With a RealSense connected and a hand configured it runs the real "
        "session; with --sim, or when no camera is found (said on the first line), it runs the SIL world "
        "(rendered D455, emulated hand on a pty). One status line per trial on stdout, a progress bar on "
        "stderr. --json prints report.json to stdout at the end. " + REPORT_KEYS_HELP,
    )
    p.add_argument("--config", default=None, help="TOML config (default: built-in defaults)")
    p.add_argument("--sim", action="store_true", help="run the SIL world even if a camera is connected")
    p.add_argument("--trials", type=int, default=None, help="number of trials (default: config sim.trials; "
                   "real session: until stopped)")
    p.add_argument("--rate", type=int, default=None, choices=(30, 60, 90), help="loop rate in Hz (default: loop.rate_hz)")
    p.add_argument("--seed", type=int, default=None, help="SIL seed (default: sim.seed)")
    p.add_argument("--fast", action="store_true", help="SIL faster than real time on a simulated clock "
                   "(deterministic for a seed)")
    p.add_argument("--report", type=Path, default=None, metavar="DIR", help="write report.json and PNG plots to DIR")
    p.add_argument("--layout", choices=("multi", "single"), default=None,
                   help="SIL table: three objects or one (default: config sim.layout, multi)")
    p.add_argument("--inject-stall-ms", type=float, default=None, metavar="MS",
                   help="testing: stall a stage MS milliseconds ...")
    p.add_argument("--every", type=int, default=1, metavar="N", help="... every N-th frame (with --inject-stall-ms)")
    p.add_argument("--inject-stage", default="intent", metavar="STAGE",
                   help="stage that stalls (default: intent; stages: acquire objects marker intent control "
                   "command [hand] trial telemetry)")
    p.add_argument("--require-hardware", action="store_true",
                   help="never fall back to the SIL world: exit 1 when no camera or hand is found "
                   "(the systemd unit uses this, so the service restarts until the hardware is there)")
    p.add_argument("--max-trial-s", type=float, default=12.0, help="give up a trial after this long (s)")
    p.add_argument("--no-plots", action="store_true", help="with --report: write report.json only")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print report.json to stdout at the end")
    p.add_argument("--exit-after-first-command", action="store_true",
                   help="start-up measurement: stop once the first command reached the hand")
    p.add_argument("--emulated-hand", action="store_true",
                   help="with --sim: the SIL's own emulated hand even when hand.port is set (without it, --sim drives "
                   "the hand on hand.port, real time only)")
    add_fault_flags(p)
    p.add_argument("--exit-after-first-detection", action="store_true",
                   help="start-up measurement: stop once the hand was commanded and the detector gave its first "
                        "result (a cold start defers the detector: startup.process_to_first_detection_s)")
    from rt.record import add_arguments

    add_arguments(p, view=True)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from rt.record import close_listeners, listeners_from_args
    from rt.rigs.hardware import camera_available
    from rt.session import RunOptions, Session, write_report

    cfg = load_config(args.config)
    if args.inject_stall_ms is not None and args.inject_stall_ms <= 0:
        raise ProsthandError(f"--inject-stall-ms {args.inject_stall_ms}: must be > 0")
    if args.every < 1:
        raise ProsthandError(f"--every {args.every}: must be >= 1")
    if args.trials is not None and args.trials < 1:
        raise ProsthandError(f"--trials {args.trials}: must be >= 1")
    faults = fault_plan(args, fast=args.fast)
    preflight(cfg)
    forced = None
    if args.sim and cfg.hand.port and not args.emulated_hand:
        first = (f"prosthand run: SIL world (--sim): simulated camera and scene, the hand on hand.port = "
                 f"{cfg.hand.port} (a real hand moves; --emulated-hand uses the SIL's emulated hand instead)")
    elif args.sim:
        first = "prosthand run: SIL world (--sim): simulated camera and scene, emulated hand on a pty"
    else:
        ok, why = camera_available(cfg)
        if ok:
            first = f"prosthand run: real session: camera {cfg.camera.source}, hand on {cfg.hand.port}"
        elif args.require_hardware:
            raise ProsthandError(f"--require-hardware: {why}")
        else:
            forced = why
            first = f"prosthand run: {why}: running the SIL world (simulated camera and scene, emulated hand)"
    listeners = listeners_from_args(args)  # before the session: a bad --record path fails now
    print(first, flush=True)
    opts = RunOptions(
        sim=args.sim, fast=args.fast, trials=args.trials, rate_hz=args.rate, seed=args.seed,
        report_dir=args.report, stall_ms=args.inject_stall_ms, stall_every=args.every,
        stall_stage=args.inject_stage, layout=args.layout, max_trial_s=args.max_trial_s,
        exit_after_first_command=args.exit_after_first_command,
        exit_after_first_detection=args.exit_after_first_detection, progress=not args.no_progress and not args.json,
        forced_sim_reason=forced, faults=faults, emulated_hand=args.emulated_hand,
    )
    try:
        session = Session(cfg, opts, out=sys.stderr if args.json else sys.stdout, listeners=listeners)
        report = session.run()
    finally:
        close_listeners(listeners)
    if args.report is not None:
        files = write_report(session, report, args.report, plots=not args.no_plots)
    s = report["summary"]
    lat = report["latency"]
    host = lat["host_frame_ms"]
    r2 = "-" if s["r2_median"] is None else f"{s['r2_median']:.2f}"
    head = (f"{s['trials']} trial(s): {s['successes']} success(es); intent accuracy "
            f"{_pct(s['intent_accuracy'])}; R2 median {r2}; frames {lat['frames']}, ")
    if lat["simulated_clock"]:
        summary = head + (f"clock SIMULATED (--fast): host compute per frame p50 {_ms(host['p50_ms'])} ms "
                          f"p99 {_ms(host['p99_ms'])} ms (no latency on a simulated clock)")
    else:
        f2c = lat["frame_to_command_ms"]
        summary = head + (f"deadline misses {lat['deadline_misses']}, frame-to-command p50 {_ms(f2c['p50_ms'])} ms "
                          f"p99 {_ms(f2c['p99_ms'])} ms (measured, real clock)")
    if args.json:
        from rt.runtime.jsonout import json_safe

        print(summary, file=sys.stderr)
        print(json.dumps(json_safe(report)))
    else:
        print(summary)
    for key in ("recording", "view"):
        if report.get(key):
            print(_listener_line(key, report[key]), file=sys.stderr if args.json else sys.stdout)
    if args.report is not None:
        where = f"report folder: {args.report.resolve()} ({', '.join(p.name for p in files)})"
        print(where, file=sys.stderr if args.json else sys.stdout)
    if report.get("stopped_reason"):
        print(f"prosthand run: session stopped early: {report['stopped_reason']}", file=sys.stderr)
        return 4 if session.stopped_cause == "bus_lost" else 3
    return 0


def _listener_line(key: str, sec: dict) -> str:
    """One line on what a recorder / viewer wrote (report.json ``recording`` / ``view``)."""
    if key == "recording":
        mb = sec["bytes"] / 1e6
        rate = "-" if sec.get("mb_per_min") is None else f"{sec['mb_per_min']:.1f}"
        return (f"recording: {sec['file']} ({sec['messages']} messages on {len(sec['messages_by_channel'])} channels, "
                f"{sec['images']} camera frames, {mb:.1f} MB, {rate} MB/min, dropped {sec['dropped']})")
    where = " and ".join(x for x in ("spawned viewer" if sec.get("spawned") else "", sec.get("file") or "") if x)
    return f"view: {where} ({sec['logged']} log calls, {sec['images']} images, dropped {sec['dropped']})"


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.1f}%"


def _ms(x: float | None) -> str:
    return "-" if x is None else f"{x:.2f}"
