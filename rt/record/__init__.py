"""Session recordings and live views: pipeline listeners (``rt.session.listeners``) that write
what the controller saw and decided, off the loop's critical path.

- ``McapRecorder`` (``mcap_recorder``): one MCAP file per session, Foxglove's well-known
  schemas (``channels.CHANNELS``; docs/recording.md);
- ``RerunView`` (``rerun_view``): the same streams to a Rerun viewer, or a ``.rrd`` file.

A command attaches them in three lines (``run``, ``profile``; ``bench`` and ``sim record``
the same way)::

    from rt.record import add_arguments, listeners_from_args, close_listeners
    add_arguments(parser, view=True)              # --record FILE.mcap [--view, --view-save]
    listeners = listeners_from_args(args)          # [] without the flags
    try:
        report = Session(cfg, opts, listeners=listeners).run()   # report["recording"], ["view"]
    finally:
        close_listeners(listeners)

or directly: ``recorder_for("session.mcap")`` / ``viewer_for(save="session.rrd")``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from rt.errors import ProsthandError

__all__ = ["add_arguments", "close_listeners", "listeners_from_args", "recorder_for", "viewer_for"]


def recorder_for(path: str | Path, *, image_hz: float | None = 15.0, depth: bool = True, **kw: Any) -> Any:
    """The MCAP recorder listener writing ``path`` (``.mcap``); the file is created now."""
    from rt.record.mcap_recorder import McapRecorder

    p = Path(path)
    if p.suffix.lower() != ".mcap":
        raise ProsthandError(f"--record {path}: the file must end in .mcap")
    if p.is_file():
        raise ProsthandError(f"--record {path}: the file exists (a recording is never overwritten: choose a new name "
                             "or delete it)")
    try:
        return McapRecorder(p, image_hz=image_hz, depth=depth, **kw)
    except ValueError as exc:
        raise ProsthandError(f"--record {path}: {exc}") from None


def viewer_for(*, spawn: bool = False, save: str | Path | None = None, **kw: Any) -> Any:
    """The Rerun listener: a spawned viewer (``spawn``) and/or a ``.rrd`` file (``save``)."""
    from rt.record.rerun_view import RerunView

    if save is not None and Path(save).suffix.lower() != ".rrd":
        raise ProsthandError(f"--view-save {save}: the file must end in .rrd")
    return RerunView(spawn=spawn, save=save, **kw)


def add_arguments(p: argparse.ArgumentParser, *, view: bool = False) -> None:
    """``--record FILE.mcap`` (+ ``--record-image-hz``, ``--record-no-depth``); with ``view``
    also ``--view`` and ``--view-save FILE.rrd``."""
    g = p.add_argument_group("recording (docs/recording.md)")
    g.add_argument("--record", type=Path, default=None, metavar="FILE.mcap",
                   help="write the session to an MCAP file (Foxglove opens it; profile/library --recording read it "
                   "back): camera, detections, objects, wrist, intent, library entry, angles, forces, events, trials")
    g.add_argument("--record-image-hz", type=float, default=15.0, metavar="HZ",
                   help="camera frames recorded per second (default 15, the detector's rate; 30 costs ~1.5 ms "
                   "of frame-to-command p99 at 90 Hz on 2 cores, docs/recording.md; 0: none)")
    g.add_argument("--record-no-depth", action="store_true",
                   help="record colour only (smaller; the file then cannot be replayed as a camera)")
    if view:
        g.add_argument("--view", action="store_true", help="stream the session to a spawned Rerun viewer "
                       "(needs a display and the optional rerun-sdk: pip install 'prosthand[view]')")
        g.add_argument("--view-save", type=Path, default=None, metavar="FILE.rrd",
                       help="write the Rerun stream to FILE.rrd (headless; open it with `rerun FILE.rrd`)")


def listeners_from_args(args: argparse.Namespace) -> list[Any]:
    """The listeners the flags of ``add_arguments`` ask for (built now: bad paths fail before
    the session starts)."""
    out: list[Any] = []
    try:
        if getattr(args, "record", None) is not None:
            if args.record_image_hz < 0:
                raise ProsthandError(f"--record-image-hz {args.record_image_hz}: must be >= 0")
            out.append(recorder_for(args.record, image_hz=args.record_image_hz, depth=not args.record_no_depth))
        if getattr(args, "view", False) or getattr(args, "view_save", None) is not None:
            out.append(viewer_for(spawn=bool(getattr(args, "view", False)), save=getattr(args, "view_save", None)))
    except Exception:
        close_listeners(out)
        raise
    return out


def close_listeners(listeners: list[Any]) -> None:
    """Finish every listener's file (idempotent: a session that ran has done it already)."""
    for item in listeners:
        close = getattr(item, "close", None)
        if close is not None:
            close()
