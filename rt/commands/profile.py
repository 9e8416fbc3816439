"""``prosthand profile``: per-stage latency of the real-time loop (SIL or a recording)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from rt.commands.run import add_fault_flags, fault_plan, preflight
from rt.config import load_config
from rt.errors import ProsthandError

JSON_KEYS = (
    'JSON (--json): {"host": {cpu_model, cores, usable_cores, python, platform}, "source": "sim" | '
    '"recording:PATH", "rate_hz", "frames", "budget_ms", "deadline_misses", "misses_by_stage", "skipped_slots", "frames_without_new_camera_frame", "frame_ms": '
    '{n, p50_ms, p95_ms, p99_ms, max_ms, mean_ms}, "per_stage": {stage: {n, p50_ms, p95_ms, p99_ms, max_ms, '
    'mean_ms}}, "frame_to_command_ms": {...}, "command_data_age_ms": {...} (the age of the frame behind the '
    'hand\'s newest command, sampled every 1 ms), "detector": {runs, rate_hz_achieved, cost_ms{...}}, "hand_bus": '
    '{...}, "startup": {...}, "jitter": {...}, "cpu": {process_cpu_ms_per_frame, loop_thread_cpu_ms_per_frame, ...}, '
    '"head": {...}, "safety": {...} (report.json safety), "stopped_reason", '
    '"histogram_png": PATH | null, "recording": {...} (with --record: report.json\'s recording section, '
    'docs/recording.md)}. Exit status 0; 1 with a one-line reason; 3 when a hand fault did not clear, 4 '
    'when the hand stopped answering (as prosthand run; the document is printed all the same)'
)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "profile",
        help="measure per-stage latency, deadline misses and frame-to-command latency",
        description="Run the real-time loop for N frames on the SIL world (--sim, default) or on a recording "
        "(--recording PATH: folder, .mcap or .bag; the real ONNX detector runs, the hand is emulated unless hand.port "
        "is set) and print per-stage p50/p95/p99/max, deadline misses and frame-to-command latency (camera "
        "frame time -> command written to the bus), with the CPU model and core count. " + JSON_KEYS,
    )
    src = p.add_mutually_exclusive_group()
    src.add_argument("--sim", action="store_true", help="profile on the SIL world (default)")
    src.add_argument("--recording", default=None, metavar="PATH",
                     help="camera recording: a folder, an MCAP file (run --record, record --out FILE.mcap) or a .bag")
    p.add_argument("--config", default=None, help="TOML config")
    p.add_argument("--frames", type=int, default=600, help="frames to run (default 600 = 20 s at 30 Hz)")
    p.add_argument("--rate", type=int, default=None, choices=(30, 60, 90), help="loop rate (default loop.rate_hz)")
    p.add_argument("--seed", type=int, default=None, help="SIL seed")
    p.add_argument("--report", type=Path, default=None, metavar="DIR", help="write profile.json and latency.png")
    p.add_argument("--json", action="store_true", help="print the JSON document")
    p.add_argument("--emulated-hand", action="store_true",
                   help="--sim: the SIL's own emulated hand even when hand.port is set")
    p.add_argument("--exit-after-first-detection", action="store_true",
                   help="start-up measurement: stop once the first command reached the hand and the detector gave "
                   "its first result (the JSON's startup keys; tools/bench_runtime.py --recording)")
    add_fault_flags(p)
    from rt.record import add_arguments

    add_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from rt.record import close_listeners, listeners_from_args
    from rt.runtime.host import cpu_info
    from rt.runtime.jsonout import json_safe, write_json
    from rt.session import RunOptions, Session
    from rt.session.plots import plot_latency

    if args.frames < 10:
        raise ProsthandError(f"--frames {args.frames}: need at least 10 frames")
    if args.recording is not None and not Path(args.recording).exists():
        raise ProsthandError(f"--recording {args.recording}: no such file or folder")
    cfg = load_config(args.config)
    preflight(cfg)
    listeners = listeners_from_args(args)
    host = cpu_info()
    head = f"profile on {host['cpu_model']}, {host['cores']} cores ({host['usable_cores']} usable), Python {host['python']}"
    print(head, file=sys.stderr if args.json else sys.stdout, flush=True)
    sim = args.recording is None
    opts = RunOptions(sim=sim, recording=args.recording, rate_hz=args.rate, seed=args.seed, max_frames=args.frames,
                      trials=None if not sim else 10**6, progress=False, max_trial_s=12.0,
                      faults=fault_plan(args, fast=False), emulated_hand=args.emulated_hand,
                      exit_after_first_detection=bool(args.exit_after_first_detection))
    try:
        session = Session(cfg, opts, out=sys.stderr, listeners=listeners)
        report = session.run()
    finally:
        close_listeners(listeners)
    lat = report["latency"]
    doc = {
        "host": host,
        "source": "sim" if sim else f"recording:{args.recording}",
        "rate_hz": report["rate_hz"],
        "frames": lat["frames"],
        "budget_ms": lat["budget_ms"],
        "deadline_misses": lat["deadline_misses"],
        "misses_by_stage": lat["misses_by_stage"],
        "skipped_slots": lat["skipped_slots"],
        "frames_without_new_camera_frame": lat.get("frames_without_new_camera_frame"),
        "frame_ms": {k: lat[k] for k in ("p50_ms", "p95_ms", "p99_ms", "max_ms")},
        "per_stage": lat["per_stage"],
        "frame_to_command_ms": lat["frame_to_command_ms"],
        "command_data_age_ms": lat["command_data_age_ms"],
        "detector": report["detector"],
        "hand_bus": report["hand_bus"],
        "startup": report["startup"],
        "jitter": report["jitter"],
        "cpu": report["cpu"],
        "head": report["head"],
        "safety": report["safety"],
        "stopped_reason": report["stopped_reason"],
        "histogram_png": None,
    }
    if "recording" in report:
        doc["recording"] = report["recording"]
    if args.report is not None:
        args.report.mkdir(parents=True, exist_ok=True)
        png = plot_latency(session.frame_ms, session.f2c_ms, lat["budget_ms"], args.report / "latency.png",
                           title=f"{doc['source']}, {doc['rate_hz']} Hz, {host['cpu_model']}, {host['cores']} cores")
        doc["histogram_png"] = str(png.resolve())
        write_json(args.report / "profile.json", doc)
    code = 0
    if report.get("stopped_reason"):
        print(f"prosthand profile: session stopped early: {report['stopped_reason']}", file=sys.stderr)
        code = 4 if session.stopped_cause == "bus_lost" else 3
    if args.json:
        print(json.dumps(json_safe(doc)))
        return code
    print(f"{doc['source']}: {doc['frames']} frames at {doc['rate_hz']} Hz, budget {doc['budget_ms']:.2f} ms, "
          f"deadline misses {doc['deadline_misses']}, skipped slots {doc['skipped_slots']}")
    print(f"{'stage':<12}{'p50 ms':>10}{'p95 ms':>10}{'p99 ms':>10}{'max ms':>10}")
    rows = list(doc["per_stage"].items()) + [("frame", doc["frame_ms"]), ("frame->cmd", doc["frame_to_command_ms"]),
                                              ("cmd data age", doc["command_data_age_ms"])]
    for name, st in rows:
        print(f"{name:<12}" + "".join(f"{_f(st.get(k)):>10}" for k in ("p50_ms", "p95_ms", "p99_ms", "max_ms")))
    det = doc["detector"]
    print(f"detector: {det['runs']} runs, {_f(det['rate_hz_achieved'])} Hz achieved "
          f"(config {det['rate_hz_config']:g} Hz), p50 {_f(det['cost_ms']['p50_ms'])} ms")
    saf = doc["safety"]
    print(f"safety: out-of-range commands {saf['commands_out_of_range']}, stale commands {saf['stale_commands']}, "
          f"bus losses {saf['bus_losses']} (to safe {_f(saf['bus_loss_to_safe_ms'])} ms), camera losses "
          f"{saf['camera_losses']} (to hold {_f(saf['camera_loss_to_hold_ms'])} ms)")
    if doc["histogram_png"]:
        print(f"histogram: {doc['histogram_png']}")
    if "recording" in doc:
        from rt.commands.run import _listener_line

        print(_listener_line("recording", doc["recording"]))
    return code


def _f(x: float | None) -> str:
    return "-" if x is None else f"{x:.3f}"
