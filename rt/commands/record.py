"""``prosthand record``: copy a camera source into an MCAP file or a folder recording."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

from rt.camera.base import CameraSource
from rt.camera.realsense import NO_DEVICE
from rt.camera.recorder import FolderRecorder
from rt.errors import CameraEndOfStream, CameraError, InputError

SOURCES = ("realsense", "bag", "sim")
NO_DEVICE_HINT = (
    "no RealSense device found; connect a D455 (prosthand camera list shows what is connected), "
    "or record the SIL camera with --source sim, or play a recording with --source bag --bag FILE"
)

DESCRIPTION = """\
Record colour + aligned depth from the camera into an MCAP file (--out FILE.mcap, the
recommended format: Foxglove opens it, profile / library build --recording and
camera.source = "mcap" read it back; channels /camera/color, /camera/depth,
/camera/calibration, /camera/frame, /tf in docs/recording.md) or into a folder recording
(any other --out: intrinsics.json, frames.jsonl, color/*.png, depth/*.png; see
docs/perception.md). --format chooses explicitly. The source is --source, else
camera.source of the config (auto: a connected RealSense, else camera.path).
--source sim records the SIL world's head camera (rt.sim.camera.SimCamera, [sim]
section) on a simulated clock: every frame at camera.fps, in simulated time, as fast
as it renders.

It stops after --frames N frames, or when the recording spans --seconds S of frame
time, or at the end of a bag/folder recording, or on Ctrl-C. Progress goes to stderr
about once a second. A JSON summary goes to stdout:
  {"out": DIR | FILE, "format": "mcap" | "folder", "frames": frames written, "dropped": frames the source skipped
   (gaps in the device frame numbers or frame indices), "intrinsics": {width, height,
   fx, fy, ppx, ppy, depth_scale, coeffs}, "duration_s": last minus first frame
   timestamp (s), "source": what was recorded, "interrupted": true on Ctrl-C}
Errors (no device, missing bag, non-empty --out folder, existing --out file) are one line on
stderr, exit 1."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("record", help="record the camera into an MCAP file or a folder recording (JSON summary)",
                       description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, help="FILE.mcap (MCAP), or a new (or empty) folder")
    p.add_argument("--format", choices=("mcap", "folder"), default=None,
                   help="recording format (default: mcap when --out ends in .mcap, else folder)")
    stop = p.add_mutually_exclusive_group()
    stop.add_argument("--frames", type=int, help="number of frames to record")
    stop.add_argument("--seconds", type=float, help="length of the recording in seconds of frame time")
    p.add_argument("--config", help="TOML config file (the [camera] and [sim] sections are used)")
    p.add_argument("--source", choices=SOURCES, help="camera source (default: camera.source of the config)")
    p.add_argument("--bag", help="RealSense .bag/.db3 recording for --source bag (default: camera.path)")
    p.add_argument("--color-format", choices=("png", "jpg", "npy"), default=None,
                   help="colour image format (default: png in a folder, jpg in MCAP; npy, folders only: colour and "
                   "depth as uncompressed arrays, a replay reads them at memory speed)")
    p.add_argument("--overwrite", action="store_true", help="allow writing into a non-empty folder / over a file")
    p.set_defaults(func=_record)


def build_source(cfg: Any, source: str | None, bag: str | None) -> tuple[CameraSource, str]:
    """The unopened source for the command line choice and a one-line description."""
    from rt.camera.open import open_camera

    section = dict(cfg.camera.as_dict())
    if source is not None:
        section["source"] = source
    if bag is not None:
        if source not in (None, "bag"):
            raise InputError(f"--bag {bag}: only used with --source bag (got --source {source})")
        section["source"] = "bag"
        section["path"] = bag
    kind = section["source"]
    if kind == "sim":
        return sim_source(cfg), "SIL world head camera (rt.sim, simulated)"
    cam = open_camera(section)
    what = getattr(cam, "what", None) or f"{kind} {section.get('path', '')}".strip()
    return cam, str(what)


def sim_source(cfg: Any, fps: int | None = None, seed: int | None = None) -> CameraSource:
    """The SIL world's head camera as a recordable source (``rt.sim.recording.SimSceneSource``:
    trial after trial, with the IMU): ``record --source sim`` and ``sim record`` build it here,
    the world through ``SimWorld.from_config`` like every SIL rig."""
    try:
        from rt.sim.recording import SimSceneSource
        from rt.sim.world import SimWorld
    except ImportError as exc:  # pragma: no cover - rt.sim ships with the package
        raise CameraError(f"--source sim: the SIL world is not available ({exc})") from exc

    world = SimWorld.from_config(cfg, seed=seed)
    # simulated time: every frame at the rate is rendered, as fast as the renderer and the
    # image writer go (a wall clock would skip the frames the writer is too slow for)
    return SimSceneSource(world, fps=int(fps if fps is not None else cfg.camera.fps))


class _Progress:
    def __init__(self, stream: Any, every_s: float = 1.0) -> None:
        self.stream = stream
        self.every_s = every_s
        self.last = time.monotonic()

    def update(self, frames: int, span_s: float, dropped: int, force: bool = False) -> None:
        now = time.monotonic()
        if force or now - self.last >= self.every_s:
            self.last = now
            print(f"prosthand record: {frames} frames, {span_s:.1f} s, {dropped} dropped", file=self.stream, flush=True)


def recording_format(out: str | Path, fmt: str | None = None) -> str:
    """``mcap`` or ``folder``: ``fmt`` when given, else by ``out``'s suffix."""
    if fmt is not None:
        if fmt not in ("mcap", "folder"):
            raise InputError(f"--format {fmt!r}: must be mcap or folder")
        return fmt
    return "mcap" if Path(out).suffix.lower() == ".mcap" else "folder"


def record_source(source: CameraSource, out: str | Path, *, frames: int | None = None, seconds: float | None = None,
                  color_format: str | None = None, overwrite: bool = False, timeout_s: float = 1.0,
                  progress: Any = None, fmt: str | None = None) -> dict[str, Any]:
    """Record ``source`` (unopened) into ``out``; returns the summary dict (see the
    command's --help). ``frames``/``seconds``: the stop condition (None: until the
    source ends or Ctrl-C); ``fmt``: ``mcap`` | ``folder`` (None: by ``out``'s suffix)."""
    fmt = recording_format(out, fmt)
    if frames is not None and frames < 1:
        raise InputError(f"--frames {frames}: must be >= 1")
    if seconds is not None and not (seconds > 0 and math.isfinite(seconds)):
        raise InputError(f"--seconds {seconds}: must be a positive number")
    prog = _Progress(progress) if progress is not None else None
    t_first = None
    t_last = None
    dropped = 0
    last_number = None
    interrupted = False
    try:
        source.open()
    except CameraError as exc:
        if str(exc) == NO_DEVICE:
            raise CameraError(NO_DEVICE_HINT) from exc
        raise
    try:
        if fmt == "mcap":
            from rt.camera.mcap_recorder import McapFrameWriter

            rec: Any = McapFrameWriter(out, source.intrinsics, color_format=color_format or "jpg", overwrite=overwrite)
        else:
            rec = FolderRecorder(out, source.intrinsics, color_format=color_format or "png", overwrite=overwrite)
        rec.open()
        try:
            while frames is None or rec.count < frames:
                try:
                    frame = source.read(timeout_s)
                except CameraEndOfStream:
                    break
                except KeyboardInterrupt:
                    interrupted = True
                    break
                if t_first is None:
                    t_first = frame.timestamp_s
                elif seconds is not None and frame.timestamp_s - t_first >= seconds - 1e-6:
                    break
                number = getattr(source, "last_frame_number", None)
                number = frame.index if number is None or number < 0 else number
                if last_number is not None and number > last_number + 1:
                    dropped += number - last_number - 1
                last_number = number
                try:
                    rec.write(frame)
                except KeyboardInterrupt:
                    interrupted = True
                    break
                t_last = frame.timestamp_s
                if prog is not None:
                    prog.update(rec.count, t_last - t_first, dropped)
            count = rec.count
        finally:
            rec.close()
    finally:
        source.close()
    span = 0.0 if t_first is None or t_last is None else float(t_last - t_first)
    if prog is not None:
        prog.update(count, span, dropped, force=True)
    return {
        "out": str(out), "format": fmt, "frames": int(count), "dropped": int(dropped), "intrinsics": source.intrinsics.to_dict(),
        "duration_s": span, "interrupted": interrupted,
    }


def _record(args: argparse.Namespace) -> int:
    from rt.config import load_config

    cfg = load_config(args.config)
    source, what = build_source(cfg, args.source, args.bag)
    summary = record_source(source, args.out, frames=args.frames, seconds=args.seconds,
                            color_format=args.color_format, overwrite=args.overwrite,
                            timeout_s=max(float(cfg.camera.timeout_s), 1.0), progress=sys.stderr, fmt=args.format)
    summary["source"] = what
    print(json.dumps(summary))
    return 130 if summary["interrupted"] else 0
