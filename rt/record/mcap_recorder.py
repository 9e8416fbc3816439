"""``McapRecorder``: one MCAP file per session, Foxglove's well-known schemas, written on
its own thread (``rt.record.queued.QueuedListener``: bounded queue, drops counted, never a
wait on the loop). The channels are ``rt.record.channels.CHANNELS`` (docs/recording.md).

Times: a message's ``log_time`` is the pipeline's loop clock at the moment it describes,
moved to the Unix epoch by the offset taken at the session's start (a ``--fast`` session's
simulated clock starts at that wall time), and made non-decreasing so the file is in
log-time order; the header ``timestamp`` of images, detections and the wrist is the
camera frame's capture time. The ``prosthand`` metadata record says which clock it was.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

from rt.camera.mcap_format import (
    FORMAT,
    METADATA_NAME,
    TF_TOPIC,
    VERSION,
    McapOut,
    frame_info,
    json_bytes,
    register_camera_channels,
    tf_message,
    write_camera_frame,
)
from rt.record import scene
from rt.record.channels import DOF_NAMES, json_schema
from rt.record.queued import QUEUE_ITEMS, FrameRow, QueuedListener

WRIST_SEGMENT = 9  # wrist samples per path segment entity
SCORES_REFRESH_NS = 100_000_000  # object labels with scores: at most 10 updates a second

JSON_CHANNELS = {
    "/detections/objects": json_schema("prosthand.Detections", "a detector result: class, score, box (px), "
                                       "centre and size (m, camera frame)"),
    "/objects": json_schema("prosthand.Objects", "the objects the intent estimator works with"),
    "/intent": json_schema("prosthand.Intent", "the intent estimate: running target, commit, line, scores"),
    "/library": json_schema("prosthand.LibraryEntry", "the gesture-library entry of the committed target"),
    "/control": json_schema("prosthand.Control", "controller state, commanded and read-back angles (rad), "
                            "forces (N), D (m), F(D) (rad), deadline-monitor level"),
    "/trials": json_schema("prosthand.Trial", "trial boundaries: begin, and the scored record at the end"),
}


def _num(x: Any, nd: int = 6) -> float | None:
    """A JSON number (None for NaN / inf / None), rounded to ``nd`` decimals."""
    if x is None:
        return None
    x = float(x)
    return round(x, nd) if math.isfinite(x) else None


def _vec(v: Any, nd: int = 6) -> list[float | None]:
    return [_num(x, nd) for x in v]


def clean(obj: Any) -> Any:
    """A JSON-able copy: non-finite floats -> None, numpy scalars and arrays -> Python, other
    objects -> str."""
    if obj is None or isinstance(obj, (bool, str, int)):
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [clean(v) for v in obj]
    if hasattr(obj, "tolist"):  # numpy scalar or array
        return clean(obj.tolist())
    return str(obj)


class McapRecorder(QueuedListener):
    """See the module docstring. The file is created here (a bad path fails before the
    session starts) and finished at the session's end (``close``; a valid MCAP file even
    when the session failed early).

    ``image_hz``: colour (+ depth) frames per second of capture time (0: no images; None:
    every camera frame); ``depth``: record depth with them (needed to replay the file);
    ``jpeg_quality``; ``compression``: MCAP chunk compression (zstd, lz4, none);
    ``queue_items``: the bounded queue's size."""

    report_key = "recording"
    wants_images = True

    def __init__(self, path: str | Path, *, image_hz: float | None = 30.0, depth: bool = True, jpeg_quality: int = 85,
                 compression: str = "zstd", queue_items: int = QUEUE_ITEMS, out: McapOut | None = None) -> None:
        if image_hz is not None and image_hz < 0:
            raise ValueError(f"image_hz must be >= 0, got {image_hz}")
        super().__init__(queue_items=queue_items, image_hz=image_hz)
        self.path = Path(path)
        self.depth = bool(depth)
        self.jpeg_quality = int(jpeg_quality)
        self.out = out if out is not None else McapOut(self.path, compression=compression, overwrite=False)
        self.offset_ns = time.time_ns()
        self.intrinsics: Any = None
        self.image_bytes = 0
        self._objects: dict[str, Any] = {}
        self._intent_key: tuple = (None, None)
        self._scores_ns = 0
        self._lookup: Any = None
        self._line_shown = False
        self._path: list[list[float]] = []
        self._path_sent = 0
        self._segment = 0
        self._trial = -1
        self._t0_log_ns: int | None = None
        self._last_log_ns = 0

    # ------------------------------------------------------------------ helpers
    def wall(self, loop_ns: int) -> int:
        return int(loop_ns) + self.offset_ns

    def _proto(self, topic: str, msg: Any, loop_ns: int) -> None:
        ns = self.wall(loop_ns)
        self._mark(self.out.write_proto(topic, msg, ns, ns))

    def _json(self, topic: str, doc: dict, loop_ns: int) -> None:
        ns = self.wall(loop_ns)
        self._mark(self.out.write(topic, json_bytes(doc), ns, ns))

    def _mark(self, log_ns: int) -> None:
        if self._t0_log_ns is None:
            self._t0_log_ns = log_ns
        self._last_log_ns = log_ns

    def _class(self, oid: str | None) -> str | None:
        o = self._objects.get(oid) if oid is not None else None
        return None if o is None else o.class_name

    # ------------------------------------------------------------------ worker: start / finish
    def start(self, pipe: Any) -> None:
        from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
        from foxglove_schemas_protobuf.Log_pb2 import Log
        from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
        from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

        out = self.out
        self.offset_ns = time.time_ns() - int(pipe.clock.now_ns())
        self.intrinsics = pipe.camera.intrinsics
        register_camera_channels(out, depth=self.depth)
        out.proto_channel("/detections", ImageAnnotations)
        for topic in ("/scene/objects", "/scene/wrist_path", "/scene/intent"):
            out.proto_channel(topic, SceneUpdate)
        out.proto_channel("/wrist", PoseInFrame)
        out.proto_channel("/events", Log)
        for topic, schema in JSON_CHANNELS.items():
            out.json_channel(topic, schema)
        rig = pipe.rig.describe()
        out.metadata(METADATA_NAME, {
            "format": FORMAT, "version": VERSION, "kind": "session",
            "rate_hz": pipe.rate_hz, "rig": rig.to_dict(), "seed": getattr(pipe.rig, "seed", None),
            "config": str(pipe.cfg.source), "intent_method": str(pipe.cfg.intent.method),
            "clock": "simulated (SimClock, --fast): log times are simulated time from the session's start"
            if pipe.lockstep else "monotonic (real time)",
            "loop_clock_offset_ns": self.offset_ns, "depth_scale": self.intrinsics.depth_scale,
            "intrinsics": self.intrinsics.to_dict(), "dof_names": list(DOF_NAMES),
            "image_hz": self.image_hz, "depth": self.depth,
            "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        })
        now = int(pipe.clock.now_ns())
        self._proto(TF_TOPIC, tf_message(self.wall(now)), now)

    def finish(self) -> None:
        self._flush_path(self._last_loop_ns())
        self.out.finish()
        if not self._started and self.pipe is None:  # no session ever started: no empty file left
            self.path.unlink(missing_ok=True)

    def _last_loop_ns(self) -> int:
        return self._last_log_ns - self.offset_ns

    # ------------------------------------------------------------------ worker: items
    def handle(self, kind: str, item: Any) -> None:
        if kind == "frame":
            self._frame(item)
        elif kind == "event":
            t = int(item.t_ns) or self._last_loop_ns()
            text = json.dumps(clean({"frame": item.frame, **item.detail} if item.frame >= 0 else item.detail))
            self._proto("/events", scene.log_message(self.wall(t), item.kind, text), t)
        elif kind == "detections":
            self._detections(item)
        elif kind == "objects":
            t, objects, reset = item
            self._objects = {o.id: o for o in objects}
            self._json("/objects", {"reset": reset, "objects": [
                {"id": o.id, "class": o.class_name, "xyz_m": _vec(o.xyz), "size_m": None if o.size is None else _vec(o.size)}
                for o in objects]}, t)
            self._scene_objects(t, None)
        elif kind == "trial_begin":
            t = item.pop("t_ns")
            self._trial = int(item["index"])
            self._path, self._path_sent, self._segment = [], 0, 0
            self._objects = {}
            self._intent_key = (None, None)
            self._lookup = None
            self._json("/trials", clean({"event": "begin", **item}), t)
            for topic in ("/scene/objects", "/scene/wrist_path", "/scene/intent"):
                self._proto(topic, scene.clear_update(self.wall(t)), t)
            self._line_shown = False
        elif kind == "trial_end":
            t = item.pop("t_ns")
            self._flush_path(t)
            self._json("/trials", clean({"event": "end", **item}), t)

    def _detections(self, res: Any) -> None:
        t = int(res.done_ns)
        stamp_ns = self.wall(int(res.frame_time_ns))
        found = list(res.value or [])
        self._proto("/detections", scene.detections_annotations(stamp_ns, found), t)
        self._json("/detections/objects", {
            "seq": int(res.seq), "frame_seq": int(res.frame_seq), "frame_time_ns": stamp_ns,
            "objects": [{"class": f.class_name, "score": _num(f.score, 4), "box_px": _vec(f.box, 2),
                         "xyz_m": _vec(f.xyz), "size_m": _vec(f.size)} for f in found]}, t)

    def _scene_objects(self, t: int, row: FrameRow | None) -> None:
        intent = row.intent if row is not None else None
        running = intent.running if intent is not None else self._intent_key[0]
        committed = intent.committed if intent is not None else self._intent_key[1]
        scores = self._score_map(intent)
        self._intent_key = (running, committed)
        self._scores_ns = t
        self._proto("/scene/objects", scene.objects_update(self.wall(t), self._objects.values(), running, committed,
                                                            scores), t)

    def _score_map(self, intent: Any) -> dict[str, float] | None:
        if intent is None or intent.scores is None:
            return None
        if isinstance(intent.scores, dict):
            return intent.scores
        ids = list(self._objects)
        return dict(zip(ids, intent.scores, strict=False)) if len(ids) == len(intent.scores) else None

    def _frame(self, row: FrameRow) -> None:
        t = row.t_ns
        frame_ns = self.wall(row.frame_time_ns) if row.have_frame else self.wall(t)
        if row.wrist_ok:
            self._proto("/wrist", scene.wrist_pose(frame_ns, row.wrist), t)
            self._path.append(row.wrist)
            if len(self._path) - self._path_sent >= WRIST_SEGMENT:
                self._flush_path(t)
        intent = row.intent
        if intent is not None:
            scores = self._score_map(intent)
            self._json("/intent", {
                "frame": row.frame, "running": intent.running, "running_class": self._class(intent.running),
                "committed": intent.committed, "committed_class": self._class(intent.committed),
                "committed_t_s": _num(intent.committed_t), "reason": intent.reason, "method": intent.method,
                "valid_line": intent.valid_line, "line_point_m": _vec(intent.line_point),
                "line_dir": _vec(intent.line_dir), "travel_m": _num(intent.travel_m), "n_points": intent.n_points,
                "scores": None if scores is None else {k: _num(v, 5) for k, v in scores.items()}}, t)
            if (intent.running, intent.committed) != self._intent_key or (
                    scores is not None and t - self._scores_ns >= SCORES_REFRESH_NS):
                self._scene_objects(t, row)
            if intent.valid_line:
                self._proto("/scene/intent", scene.line_update(self.wall(t), "intent/line",
                                                               scene.intent_line(intent.line_point, intent.line_dir),
                                                               scene.LINE), t)
                self._line_shown = True
            elif self._line_shown:
                self._proto("/scene/intent", scene.clear_update(self.wall(t)), t)
                self._line_shown = False
        lookup = row.lookup
        if lookup is not None and lookup is not self._lookup:
            self._lookup = lookup
            e = lookup.entry
            self._json("/library", {
                "target_id": row.target_id, "class": row.target_class, "entry_class": e.class_name,
                "size_m": _vec(e.size_m), "hand": e.hand, "fitness": _num(lookup.fitness),
                "score": _num(getattr(lookup, "score", None)), "warning": lookup.warning,
                "is_default": bool(getattr(lookup, "is_default", False)),
                "d_range_m": [_num(e.function.d_min), _num(e.function.d_max)]}, t)
        gesture = None
        if self._lookup is not None and row.lookup is not None and math.isfinite(row.d_m):
            gesture = _vec(self._lookup.entry.function.evaluate(row.d_m))
        age = (t - row.frame_time_ns) * 1e-6 if row.have_frame else None
        self._json("/control", {
            "frame": row.frame, "phase": row.phase, "state": row.state, "level": row.level, "misses": row.misses,
            "command_rad": _vec(row.command), "angles_rad": _vec(row.angles), "forces_n": _vec(row.forces, 4),
            "d_m": _num(row.d_m), "gesture_rad": gesture, "target_id": row.target_id, "target_class": row.target_class,
            "frame_age_ms": _num(age, 3)}, t)

    def _flush_path(self, t: int) -> None:
        new = len(self._path) - self._path_sent
        if new <= 0 or self._trial < 0:
            return
        start = max(0, self._path_sent - 1)  # overlap one point: the strip is continuous
        pts = self._path[start:]
        if len(pts) >= 2:
            self._proto("/scene/wrist_path", scene.line_update(self.wall(t), f"wrist/{self._trial}/{self._segment}",
                                                               pts, scene.WRIST, 2.0), t)
            self._segment += 1
        self._path_sent = len(self._path)

    # ------------------------------------------------------------------ worker: images
    def image(self, pipe: Any, slot: int) -> None:
        ring = pipe.ring
        intr = ring.intrinsics or self.intrinsics
        t = int(ring.t_ns[slot])
        ns = self.wall(t)
        info = frame_info(int(ring.index[slot]), float(ring.stamp_s[slot]), "ring", float(ring.arrival_ns[slot]) * 1e-9,
                          intr.depth_scale, int(ring.seq[slot]))
        self.image_bytes += write_camera_frame(self.out, ring.color[slot], ring.depth[slot] if self.depth else None,
                                               intr, ns, info, jpeg_quality=self.jpeg_quality)
        self._mark(self.out.last_log_ns)

    # ------------------------------------------------------------------ report
    def summary(self) -> dict[str, Any]:
        """report.json ``recording`` (docs/recording.md)."""
        out = self.out
        q = self.queue_summary()
        size = out.bytes_written if not out.finished else (self.path.stat().st_size if self.path.exists() else 0)
        span_s = 0.0 if self._t0_log_ns is None else (self._last_log_ns - self._t0_log_ns) * 1e-9
        by_channel = dict(sorted(out.counts.items()))
        return {
            "file": str(self.path), "format": "mcap", "finished": out.finished,
            "messages": int(sum(by_channel.values())), "messages_by_channel": by_channel,
            "dropped": q["dropped"], "dropped_by_kind": q["dropped_by_kind"],
            "queue": {"items": q["queue_items"], "queued": q["queued"], "max_depth": q["max_depth"],
                      "after_end": q["after_end"], "worker_nice": q["worker_nice"]},
            "images": q["images"], "images_missed": q["images_missed"], "image_hz": self.image_hz, "depth": self.depth,
            "image_bytes": self.image_bytes, "bytes": int(size), "span_s": round(span_s, 3),
            "mb_per_min": round(size / 1e6 / (span_s / 60.0), 2) if span_s > 0 else None,
            "errors": q["errors"], "error_count": q["error_count"],
        }
