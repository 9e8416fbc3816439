"""Benchmark of the real perception path at 90 Hz (issue 14; docs/runtime.md, "The real
detector beside a 90 Hz loop"): prints one table.

It records the SIL world at 90 Hz with its IMU (``prosthand sim record``, into a temporary
folder unless ``--recording DIR`` is given), then runs ``prosthand profile --recording DIR
--rate 90 --frames N --json`` for each configuration, ``--runs`` times, interleaved (the
machine's load drifts): the real ONNX detector, the loop, the emulated RH56 in its own
process. Per run: the detector's achieved rate, deadline misses, frame-to-command p50/p99,
its parts (frame -> post, bus wait, the write transaction, p99), the age of the frame behind
the hand's command (mean / p99), and commands written / dropped as stale / superseded.

Configurations: ``default``; ``no-supersede`` (``hand.supersede_late_commands = false``);
``ideal-hand`` (``[sim] hand_model = "ideal"``: replies after the wire time only);
``no-proposals`` (``[models] depth_proposals = false``: what the depth proposals cost the loop).

Figures are MEASURED on this machine (real clock); on a shared machine they are noisy: say so.
Usage: ``python tools/bench_realpath.py [--runs 3] [--frames 900] [--recording DIR] [--json OUT]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from tools.profile_runs import profile_json  # noqa: E402

CONFIGS = {
    "default": "",
    "no-supersede": "[hand]\nsupersede_late_commands = false\n",
    "ideal-hand": '[sim]\nhand_model = "ideal"\n',
    "no-proposals": "[models]\ndepth_proposals = false\n",
}


def _prosthand(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rt", *args], cwd=ROOT, capture_output=True, text=True)


def record(out: Path, seconds: float = 13.0) -> None:
    r = _prosthand("sim", "record", "--out", str(out), "--seconds", str(seconds), "--rate", "90", "--seed", "3")
    if r.returncode != 0:
        raise SystemExit(f"bench_realpath: sim record failed: {r.stderr.strip().splitlines()[-1:]}")


def profile(rec: Path, frames: int, config: Path | None) -> dict:
    args = ["--recording", str(rec), "--rate", "90", "--frames", str(frames)]
    if config is not None:
        args += ["--config", str(config)]
    return profile_json(args, who="bench_realpath")


def row(name: str, d: dict) -> dict:
    f = d["frame_to_command_ms"]
    age = d.get("command_data_age_ms") or {}
    hb = d["hand_bus"]
    path = hb.get("command_path_ms") or {}
    return {
        "config": name,
        "detector_hz": d["detector"]["rate_hz_achieved"],
        "misses": d["deadline_misses"],
        "f2c_p50_ms": f["p50_ms"], "f2c_p99_ms": f["p99_ms"],
        "to_post_p99_ms": (path.get("to_post") or {}).get("p99_ms"),
        "bus_wait_p99_ms": (path.get("bus_wait") or {}).get("p99_ms"),
        "write_p50_ms": (path.get("write") or {}).get("p50_ms"),
        "write_p99_ms": (path.get("write") or {}).get("p99_ms"),
        "age_mean_ms": age.get("mean_ms"), "age_p99_ms": age.get("p99_ms"),
        "posted": hb["commands_posted"], "written": hb["commands_written"],
        "stale_dropped": hb["stale_dropped"], "superseded": hb.get("commands_superseded"),
    }


def _fmt(v: object) -> str:
    if v is None:
        return "-"
    return f"{v:.2f}" if isinstance(v, float) else str(v)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=3, help="runs per configuration (interleaved)")
    ap.add_argument("--frames", type=int, default=900)
    ap.add_argument("--recording", type=Path, default=None, help="a 90 Hz folder recording (default: make one)")
    ap.add_argument("--json", type=Path, default=None, help="also write the rows here")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        rec = args.recording
        if rec is None:
            rec = Path(tmp) / "rec90"
            print("recording the SIL world at 90 Hz (13 s) ...", file=sys.stderr)
            record(rec)
        cfgs: dict[str, Path | None] = {}
        for name, text in CONFIGS.items():
            if text:
                p = Path(tmp) / f"{name}.toml"
                p.write_text(text)
                cfgs[name] = p
            else:
                cfgs[name] = None
        for k in range(args.runs):
            for name, cfg in cfgs.items():
                print(f"run {k + 1}/{args.runs}: {name}", file=sys.stderr)
                rows.append(row(name, profile(rec, args.frames, cfg)))
    load = os.getloadavg()
    print(f"real perception path at 90 Hz, {args.frames} frames a run (MEASURED; load {load[0]:.1f} {load[1]:.1f} "
          f"{load[2]:.1f})")
    cols = list(rows[0])
    print(" | ".join(cols))
    for r in rows:
        print(" | ".join(_fmt(r[c]) for c in cols))
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
