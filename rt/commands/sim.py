"""``prosthand sim record``: a folder recording of the SIL world, for any real-path tool."""

from __future__ import annotations

import argparse
import json
import sys

from rt.errors import InputError

DESCRIPTION = """\
Record the SIL world's head camera (the simulated D455: colour, aligned depth, intrinsics
and IMU samples, rt.sim) into a folder recording at a fixed rate, in simulated time: every
frame at --rate is rendered (a sensor-dropped index is a gap, as on the real camera), trial
after trial (a new scene when a reach and its hold are over), whatever the machine's speed.
The world comes from the config's [sim] and [camera] sections (SimWorld.from_config, as
`run --sim` builds it), --seed over sim.seed. The fingers stay in the semi-fist (no hand is
driven). Replay it with the real perception path:
  prosthand profile --recording DIR --rate HZ    (real ONNX detector, emulated hand)
which plays it at its recorded rate.

Files (docs/file-formats.md): intrinsics.json, frames.jsonl, color/, depth/, imu.csv (gyro
200 Hz and accelerometer 62.5 Hz samples in the colour camera frame, rad/s and m/s^2, unless
[sim] imu = false), and sim_trials.jsonl (one line per trial: index, start_time_s,
intended_id, intended_class, layout, spacing_m, onset_s, reach_duration_s, end_s, objects
[{id, class, xyz (camera frame at the trial's start, m)}]: ground truth, SIMULATED).
--format npy (default) stores colour and depth as uncompressed .npy arrays (1.5 MB a frame
at 640x480): a replay reads them at memory speed, where decoding a PNG pair costs ~10 ms of
CPU a frame (most of a core at 90 Hz).

A JSON summary goes to stdout: {"out", "frames", "dropped" (sensor-dropped indices),
"intrinsics", "duration_s", "source", "rate_hz", "seed", "trials", "imu_samples",
"interrupted"}. Errors are one line on stderr, exit 1."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sim", help="the SIL world: record it as a folder recording (sim record)")
    ssub = p.add_subparsers(dest="sim_command", metavar="ACTION", required=True)
    r = ssub.add_parser("record", help="record the SIL head camera (colour, depth, IMU) at a fixed rate",
                        description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    r.add_argument("--out", required=True, help="new (or empty) folder to write the recording to")
    r.add_argument("--seconds", type=float, required=True, help="length of the recording (s of simulated time)")
    r.add_argument("--rate", type=int, default=None, choices=(30, 60, 90), help="frame rate (default camera.fps)")
    r.add_argument("--seed", type=int, default=None, help="SIL seed (default sim.seed)")
    r.add_argument("--config", default=None, help="TOML config ([sim] and [camera] sections)")
    r.add_argument("--format", choices=("npy", "png", "jpg"), default="npy",
                   help="colour (and depth) storage: npy (default, fast to replay), png (lossless, small), jpg")
    r.add_argument("--overwrite", action="store_true", help="allow writing into a non-empty folder")
    r.set_defaults(func=_record)


def _record(args: argparse.Namespace) -> int:
    from rt.commands.record import record_source, sim_source
    from rt.config import load_config

    if not args.seconds > 0:
        raise InputError(f"--seconds {args.seconds}: must be a positive number")
    cfg = load_config(args.config)
    rate = int(args.rate if args.rate is not None else cfg.camera.fps)
    seed = int(args.seed if args.seed is not None else cfg.sim.seed)
    source = sim_source(cfg, fps=rate, seed=seed)
    n_frames = int(round(args.seconds * rate))
    summary = record_source(source, args.out, frames=n_frames, color_format=args.format, overwrite=args.overwrite,
                            progress=sys.stderr)
    trials = source.trials  # type: ignore[attr-defined]
    from pathlib import Path

    from rt.camera.imu_stream import IMU_FILE, ImuLog

    out = Path(args.out)
    with open(out / "sim_trials.jsonl", "w") as f:
        for t in trials:
            f.write(json.dumps(t) + "\n")
    imu_path = out / IMU_FILE
    summary.update({"source": f"SIL world head camera (rt.sim, SIMULATED), seed {seed}", "rate_hz": rate, "seed": seed,
                    "trials": len(trials), "imu_samples": len(ImuLog.load(imu_path)) if imu_path.is_file() else 0})
    print(json.dumps(summary))
    return 130 if summary["interrupted"] else 0
