"""``RerunView``: the session live in a Rerun viewer (``run --view``: spawned) or saved to a
``.rrd`` file (``--view-save FILE.rrd``, headless), from its own thread behind a bounded
queue (``rt.record.queued.QueuedListener``: the same rules as the MCAP recorder).

Entities (docs/recording.md): ``world`` is the camera frame (right, down, forward; m);
``world/camera`` its pinhole with ``image`` (jpeg), ``depth`` (every ``depth_every``-th
image) and the detector's ``image/detections`` boxes; ``world/objects`` (boxes, labelled,
committed green, running orange), ``world/wrist`` and ``world/wrist_path``,
``world/intent/line`` (the estimator's predicted line); time series ``plots/command``,
``plots/angles``, ``plots/gesture`` (rad, per DOF), ``plots/forces`` (N), ``plots/d_m``,
``plots/level``, ``plots/scores/<id>`` (where the estimator gives scores); text logs
``events`` and ``trials``. Timelines: ``session`` (s since the session's start, loop clock)
and ``frame``.

``rerun-sdk`` is an optional extra (``pip install 'prosthand[view]'``: its wheel carries the
viewer, ~190 MB); without it ``--view`` fails at once with that line.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

from rt.errors import ProsthandError
from rt.record import scene
from rt.record.channels import DOF_NAMES
from rt.record.queued import QUEUE_ITEMS, FrameRow, QueuedListener

MISSING = ("--view / --view-save need the optional package rerun-sdk: pip install 'prosthand[view]' "
           "(or pip install rerun-sdk)")
WRIST_EVERY = 9  # the wrist path is re-sent every this many tracked frames
LEVELS = {2: "INFO", 3: "WARN", 4: "ERROR"}


def import_rerun() -> Any:
    try:
        import rerun as rr
    except ImportError as exc:
        raise ProsthandError(f"{MISSING} ({exc})") from None
    return rr


def layout(rr: Any) -> Any:
    """The viewer's default layout: the 3D scene and the camera image beside the time series."""
    import rerun.blueprint as rrb

    camera = rrb.Spatial2DView(origin="world/camera", name="camera + detections",
                               contents=["world/camera", "world/camera/image", "world/camera/image/detections"])
    plots = [rrb.TimeSeriesView(origin=f"plots/{n}", name=title) for n, title in
             (("angles", "angles read back (rad)"), ("command", "commanded (rad)"), ("forces", "forces (N)"),
              ("d_m", "D (m)"))]
    return rrb.Blueprint(rrb.Horizontal(
        rrb.Vertical(rrb.Spatial3DView(origin="world", name="scene: objects, wrist path, intent line"), camera),
        rrb.Vertical(*plots, rrb.TextLogView(origin="events", name="events")),
        column_shares=[3, 2]), collapse_panels=True)


def _rgba(c: tuple[float, ...]) -> list[int]:
    return [int(round(255 * v)) for v in c]


class RerunView(QueuedListener):
    """See the module docstring. ``spawn``: start a viewer and stream to it; ``save``: also
    (or only) write a ``.rrd`` file; ``frame_hz``: frames logged per second (the loop's
    others are skipped on the loop thread, before anything is copied); ``image_hz``."""

    report_key = "view"
    wants_images = True

    def __init__(self, *, spawn: bool = False, save: str | Path | None = None, frame_hz: float = 30.0,
                 image_hz: float | None = 15.0, depth_every: int = 10, queue_items: int = QUEUE_ITEMS,
                 application_id: str = "prosthand") -> None:
        if not spawn and save is None:
            raise ProsthandError("RerunView: give spawn=True (--view) or a save path (--view-save FILE.rrd)")
        rr = import_rerun()
        super().__init__(queue_items=queue_items, image_hz=image_hz)
        self.rr = rr
        self.spawn = bool(spawn)
        self.save = None if save is None else Path(save)
        self.frame_hz = float(frame_hz)
        self.depth_every = max(1, int(depth_every))
        self.rec = rr.RecordingStream(application_id)
        sinks = []
        if self.save is not None:
            if self.save.is_dir():
                raise ProsthandError(f"--view-save {self.save}: is a folder; give a FILE.rrd")
            try:
                self.save.parent.mkdir(parents=True, exist_ok=True)
                self.save.open("wb").close()
            except OSError as exc:
                raise ProsthandError(f"--view-save {self.save}: cannot write ({exc.strerror or exc})") from None
            sinks.append(rr.FileSink(str(self.save)))
        if self.spawn:
            if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
                raise ProsthandError("--view: no display (DISPLAY / WAYLAND_DISPLAY unset) to show the Rerun viewer "
                                     "on; use --view-save FILE.rrd and open it with `rerun FILE.rrd` elsewhere")
            try:
                rr.spawn(connect=False, hide_welcome_screen=True)
            except Exception as exc:  # noqa: BLE001 - the viewer binary failed to start
                raise ProsthandError(f"--view: the Rerun viewer did not start ({type(exc).__name__}: {exc}); "
                                     "use --view-save FILE.rrd") from None
            sinks.append(rr.GrpcSink())
        self.rec.set_sinks(*sinks)
        self.rec.send_blueprint(layout(rr))
        self.t0_ns = 0
        self.logged = 0
        self._objects: dict[str, Any] = {}
        self._key: tuple = (None, None)
        self._path: list[list[float]] = []
        self._path_sent = 0
        self._state = ""
        self._line_shown = False
        self._trial = -1

    # ------------------------------------------------------------------ worker
    def _time(self, loop_ns: int, frame: int | None = None) -> None:
        self.rec.set_time("session", duration=max(0, int(loop_ns) - self.t0_ns) * 1e-9)
        if frame is not None:
            self.rec.set_time("frame", sequence=int(frame))

    def _log(self, path: str, *args: Any, static: bool = False) -> None:
        self.rec.log(path, *args, static=static)
        self.logged += 1

    def on_session_start(self, pipe: Any) -> None:
        self.frame_every = max(1, int(round(pipe.rate_hz / self.frame_hz))) if self.frame_hz > 0 else 1
        super().on_session_start(pipe)

    def start(self, pipe: Any) -> None:
        rr = self.rr
        self.t0_ns = int(pipe.clock.now_ns())
        intr = pipe.camera.intrinsics
        self._log("world", rr.ViewCoordinates.RDF, static=True)
        self._log("world/camera", rr.Pinhole(focal_length=[intr.fx, intr.fy], principal_point=[intr.ppx, intr.ppy],
                                             width=intr.width, height=intr.height, camera_xyz=rr.ViewCoordinates.RDF,
                                             image_plane_distance=0.25), static=True)
        for name in ("command", "angles", "gesture"):
            self._log(f"plots/{name}", rr.SeriesLines(names=[f"{d} (rad)" for d in DOF_NAMES]), static=True)
        self._log("plots/forces", rr.SeriesLines(names=[f"{d} (N)" for d in DOF_NAMES]), static=True)
        self._time(self.t0_ns, 0)
        self._log("events", rr.TextLog(f"session at {pipe.rate_hz} Hz on {pipe.rig.describe().kind} rig", level="INFO"))

    def finish(self) -> None:
        try:
            self.rec.flush()
        finally:
            self.rec.disconnect()

    def handle(self, kind: str, item: Any) -> None:
        rr = self.rr
        if kind == "frame":
            self._frame(item)
        elif kind == "event":
            self._time(int(item.t_ns) or self.t0_ns)
            detail = json.dumps({"frame": item.frame, **item.detail} if item.frame >= 0 else item.detail, default=str)
            self._log("events", rr.TextLog(f"{item.kind} {detail}", level=LEVELS.get(scene.log_level(item.kind), "INFO")))
        elif kind == "detections":
            self._time(int(item.done_ns))
            found = list(item.value or [])
            self._log("world/camera/image/detections",
                      rr.Boxes2D(array=[list(f.box) for f in found] or None, array_format=rr.Box2DFormat.XYXY,
                                 labels=[f"{f.class_name} {float(f.score):.2f}" for f in found] or None,
                                 colors=_rgba(scene.BOX)) if found else rr.Clear(recursive=False))
        elif kind == "objects":
            t, objects, _ = item
            self._objects = {o.id: o for o in objects}
            self._time(t)
            self._log_objects(None)
        elif kind == "trial_begin":
            t = item["t_ns"]
            self._time(t)
            self._trial = int(item["index"])
            self._objects, self._key, self._path, self._path_sent = {}, (None, None), [], 0
            for path in ("world/objects", "world/wrist_path", "world/wrist", "world/intent/line",
                         "world/camera/image/detections"):
                self._log(path, rr.Clear(recursive=False))
            self._log("trials", rr.TextLog(f"trial {self._trial + 1} begins: intended {item.get('intended') or '-'}",
                                           level="INFO"))
        elif kind == "trial_end":
            self._time(item["t_ns"])
            self._send_path()
            self._log("trials", rr.TextLog(
                f"trial {int(item['index']) + 1} ends: {item.get('outcome')} decided={item.get('decided') or '-'} "
                f"success={item.get('success')} R2={item.get('r2')}", level="INFO"))

    def _log_objects(self, scores: dict[str, float] | None) -> None:
        rr = self.rr
        objs = list(self._objects.values())
        if not objs:
            return
        running, committed = self._key
        labels = []
        for o in objs:
            label = o.id if o.id == o.class_name else f"{o.id} ({o.class_name})"
            if scores and o.id in scores:
                label += f" {scores[o.id]:.2f}"
            labels.append(label)
        colors = [_rgba(scene.COMMITTED if o.id == committed else scene.RUNNING if o.id == running else scene.GREY)
                  for o in objs]
        self._log("world/objects", rr.Boxes3D(centers=[list(o.xyz) for o in objs],
                                              sizes=[list(o.size) if o.size is not None else [0.05] * 3 for o in objs],
                                              labels=labels, colors=colors))

    def _frame(self, row: FrameRow) -> None:
        rr = self.rr
        self._time(row.t_ns, row.frame)
        if row.wrist_ok:
            self._log("world/wrist", rr.Points3D([row.wrist], radii=0.01, colors=_rgba(scene.WRIST)))
            self._path.append(row.wrist)
            if len(self._path) - self._path_sent >= WRIST_EVERY:
                self._send_path()
        intent = row.intent
        if intent is not None:
            scores = intent.scores
            if scores is not None and not isinstance(scores, dict):
                ids = list(self._objects)
                scores = dict(zip(ids, scores, strict=False)) if len(ids) == len(scores) else None
            if (intent.running, intent.committed) != self._key or scores:
                self._key = (intent.running, intent.committed)
                self._log_objects(scores)
            if scores:
                for oid, v in scores.items():
                    self._log(f"plots/scores/{oid}", rr.Scalars(float(v)))
            if intent.valid_line:
                self._log("world/intent/line", rr.LineStrips3D([scene.intent_line(intent.line_point, intent.line_dir)],
                                                               colors=_rgba(scene.LINE), radii=0.004))
                self._line_shown = True
            elif self._line_shown:
                self._log("world/intent/line", rr.Clear(recursive=False))
                self._line_shown = False
        if all(math.isfinite(v) for v in row.command):
            self._log("plots/command", rr.Scalars(row.command))
        if all(math.isfinite(v) for v in row.angles):
            self._log("plots/angles", rr.Scalars(row.angles))
            self._log("plots/forces", rr.Scalars(row.forces))
        if math.isfinite(row.d_m):
            self._log("plots/d_m", rr.Scalars(row.d_m))
            if row.lookup is not None:
                self._log("plots/gesture", rr.Scalars(row.lookup.entry.function.evaluate(row.d_m)))
        self._log("plots/level", rr.Scalars(float(row.level)))
        if row.state != self._state:
            self._state = row.state
            self._log("events", rr.TextLog(f"controller state {row.state} (phase {row.phase})", level="INFO"))

    def _send_path(self) -> None:
        if len(self._path) >= 2 and len(self._path) > self._path_sent:
            self._log("world/wrist_path", self.rr.LineStrips3D([self._path], colors=_rgba(scene.WRIST), radii=0.003))
        self._path_sent = len(self._path)

    def image(self, pipe: Any, slot: int) -> None:
        import cv2

        rr = self.rr
        ring = pipe.ring
        self._time(int(ring.t_ns[slot]))
        ok, buf = cv2.imencode(".jpg", ring.color[slot], [cv2.IMWRITE_JPEG_QUALITY, 80])
        if ok:
            self._log("world/camera/image", rr.EncodedImage(contents=buf.tobytes(), media_type="image/jpeg"))
        if self.images % self.depth_every == 0:
            intr = ring.intrinsics
            self._log("world/camera/depth", rr.DepthImage(ring.depth[slot].copy(), meter=1.0 / intr.depth_scale))

    def summary(self) -> dict[str, Any]:
        """report.json ``view``."""
        q = self.queue_summary()
        size = self.save.stat().st_size if self.save is not None and self.save.exists() else None
        return {"spawned": self.spawn, "file": None if self.save is None else str(self.save), "bytes": size,
                "logged": self.logged, "frame_every": self.frame_every, "image_hz": self.image_hz,
                "dropped": q["dropped"], "dropped_by_kind": q["dropped_by_kind"],
                "queue": {"items": q["queue_items"], "queued": q["queued"], "max_depth": q["max_depth"],
                      "after_end": q["after_end"], "worker_nice": q["worker_nice"]},
                "images": q["images"], "images_missed": q["images_missed"], "errors": q["errors"], "error_count": q["error_count"]}
