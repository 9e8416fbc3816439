"""Benchmark of the session recorder (rt.record, docs/recording.md): prints two tables.

1. The recorder thread's work per camera frame (``McapOut`` + ``write_camera_frame`` on
   rendered SIL frames: JPEG colour, 16UC1 depth, chunk compression): CPU ms and KB per
   frame, per chunk compression.
2. The 90 Hz real-time SIL profile with and without ``--record``, in alternating pairs (the
   machine's load drifts): deadline misses, frame-to-command p50/p99 (n), frame p99, the
   recorder's cost on the loop (``per_stage.notify`` p50/p99) and the file's MB per minute.

Figures are measured on this machine; on a shared machine they are noisy: say so.
Usage: ``python tools/bench_record.py [--pairs 3] [--frames 900] [--rate 90] [--json OUT]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tools.profile_runs import profile_json  # noqa: E402


def encode_table(n: int = 40) -> list[dict]:
    from rt.camera.mcap_format import (
        McapOut,
        frame_info,
        register_camera_channels,
        write_camera_frame,
    )
    from rt.runtime.clock import SimClock
    from rt.sim.camera import SimCamera
    from rt.sim.world import SimWorld

    world = SimWorld(seed=2)
    world.new_trial(0, 0.0)
    clock = SimClock()
    cam = SimCamera(world, clock)
    cam.open()
    frames = []
    for _ in range(n):
        clock.advance_ns(33_333_334)
        f = cam.read()
        frames.append((f.color.copy(), f.depth.copy()))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for comp in ("zstd", "lz4", "none"):
            out = McapOut(Path(tmp) / f"{comp}.mcap", compression=comp)
            register_camera_channels(out)
            t0 = time.process_time()
            for i, (c, d) in enumerate(frames):
                write_camera_frame(out, c, d, cam.intrinsics, 10**18 + i * 33_333_334,
                                   frame_info(i, i / 30, "sim", 0.0, cam.intrinsics.depth_scale))
            out.finish()
            cpu = (time.process_time() - t0) / n * 1e3
            rows.append({"compression": comp, "cpu_ms_per_frame": round(cpu, 2),
                         "kb_per_frame": round(out.path.stat().st_size / n / 1e3, 1)})
    return rows


def profile(record: Path | None, frames: int, rate: int) -> dict:
    args = ["--sim", "--rate", str(rate), "--frames", str(frames)]
    if record is not None:
        args += ["--record", str(record)]
    return profile_json(args, who="bench_record")


def row(doc: dict, mode: str) -> dict:
    f2c = doc["frame_to_command_ms"] or {}
    notify = doc["per_stage"].get("notify", {})
    rec = doc.get("recording", {})
    return {"mode": mode, "misses": doc["deadline_misses"], "skipped_slots": doc["skipped_slots"],
            "f2c_n": f2c.get("n"), "f2c_p50_ms": f2c.get("p50_ms"), "f2c_p99_ms": f2c.get("p99_ms"),
            "frame_p99_ms": doc["frame_ms"]["p99_ms"], "notify_p50_ms": notify.get("p50_ms"),
            "notify_p99_ms": notify.get("p99_ms"), "mb_per_min": rec.get("mb_per_min"), "images": rec.get("images"),
            "dropped": rec.get("dropped")}


def _fmt(v: object) -> str:
    if v is None:
        return "-"
    return f"{v:.3f}" if isinstance(v, float) else str(v)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--pairs", type=int, default=3)
    ap.add_argument("--frames", type=int, default=900)
    ap.add_argument("--rate", type=int, default=90, choices=(30, 60, 90))
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    print("### recorder thread: one camera frame (640x480 SIL, jpeg q85 + 16UC1 depth), measured CPU time")
    enc = encode_table()
    print(f"{'compression':<12}{'CPU ms/frame':>14}{'KB/frame':>10}")
    for r in enc:
        print(f"{r['compression']:<12}{r['cpu_ms_per_frame']:>14.2f}{r['kb_per_frame']:>10.1f}")
    print(f"\n### profile --sim --rate {args.rate} --frames {args.frames}, without / with --record (measured, real clock)")
    cols = ["mode", "misses", "skipped_slots", "f2c_n", "f2c_p50_ms", "f2c_p99_ms", "frame_p99_ms", "notify_p50_ms",
            "notify_p99_ms", "mb_per_min", "images", "dropped"]
    print("".join(f"{c:>14}" for c in cols))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.pairs):
            for mode in ("off", "record"):
                rec = Path(tmp) / f"p{i}.mcap" if mode == "record" else None
                r = row(profile(rec, args.frames, args.rate), mode)
                rows.append(r)
                print("".join(f"{_fmt(r[c]):>14}" for c in cols), flush=True)
    if args.json is not None:
        args.json.write_text(json.dumps({"encode": enc, "profile": rows}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
