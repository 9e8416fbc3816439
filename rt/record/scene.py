"""Foxglove messages of a session's scene (``foxglove_schemas_protobuf``): object cubes and
labels, the wrist path, the estimator's line, detection boxes on the image, log lines.
Everything 3D is in the ``camera`` frame (x right, y down, z forward, metres); ``/tf``
places it in a z-up ``world`` (``rt.camera.mcap_format.tf_message``)."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

from rt.camera.mcap_format import CAMERA_FRAME_ID, stamp

GREY = (0.6, 0.6, 0.6, 0.55)
RUNNING = (1.0, 0.6, 0.0, 0.75)  # the estimator's running target
COMMITTED = (0.1, 0.85, 0.2, 0.85)  # the committed target
WRIST = (0.2, 0.6, 1.0, 1.0)
LINE = (1.0, 0.2, 0.8, 1.0)
BOX = (0.1, 1.0, 0.3, 1.0)
LINE_LENGTH_M = 0.6  # how far the estimator's line is drawn ahead of its point

# foxglove.Log levels by event kind (prefix match, first wins); the rest are INFO
LOG_LEVELS = (
    ("degrade.safe_stop", 4), ("trial.safe_stop", 4), ("hand.not_recovered", 4), ("listener.error", 4),
    ("degrade.", 3), ("hand.fault", 3), ("hand.bus", 3), ("hand.stale", 3), ("hand.command_rejected", 3),
    ("hand_fault", 3), ("bus_error", 3), ("camera.error", 3), ("detector.error", 3), ("stale_frame", 3),
    ("tracking_lost", 3), ("library_warning", 3), ("unknown_target", 3), ("hand.recovering", 3),
)


def log_level(kind: str) -> int:
    for prefix, level in LOG_LEVELS:
        if kind.startswith(prefix):
            return level
    return 2


def _color(c: Any, rgba: Sequence[float]) -> None:
    c.r, c.g, c.b, c.a = (float(v) for v in rgba)


def _pose(p: Any, xyz: Sequence[float]) -> None:
    p.position.x, p.position.y, p.position.z = (float(v) for v in xyz)
    p.orientation.w = 1.0


def log_message(ns: int, kind: str, text: str) -> Any:
    from foxglove_schemas_protobuf.Log_pb2 import Log

    msg = Log(level=log_level(kind), message=text, name=kind)
    stamp(msg.timestamp, ns)
    return msg


def objects_update(ns: int, objects: Iterable[Any], running: str | None, committed: str | None,
                   scores: dict[str, float] | None = None) -> Any:
    """``foxglove.SceneUpdate``: one cube + label per object (``SceneObject``), the committed
    one green, the running one orange; everything before is replaced (deletion ALL)."""
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

    msg = SceneUpdate()
    d = msg.deletions.add()
    stamp(d.timestamp, ns)
    d.type = 1  # ALL
    for o in objects:
        e = msg.entities.add()
        stamp(e.timestamp, ns)
        e.frame_id = CAMERA_FRAME_ID
        e.id = f"object/{o.id}"
        kv = e.metadata.add()
        kv.key, kv.value = "class", str(o.class_name)
        size = o.size if o.size is not None else (0.05, 0.05, 0.05)
        cube = e.cubes.add()
        _pose(cube.pose, o.xyz)
        cube.size.x, cube.size.y, cube.size.z = (max(float(v), 1e-3) for v in size)
        _color(cube.color, COMMITTED if o.id == committed else RUNNING if o.id == running else GREY)
        t = e.texts.add()
        _pose(t.pose, (o.xyz[0], o.xyz[1] - 0.5 * float(size[1]) - 0.03, o.xyz[2]))
        t.billboard = True
        t.scale_invariant = True
        t.font_size = 14.0
        label = o.id if o.id == o.class_name else f"{o.id} ({o.class_name})"
        if scores and o.id in scores:
            label += f" {scores[o.id]:.2f}"
        if o.id == committed:
            label += " [committed]"
        t.text = label
        _color(t.color, (1.0, 1.0, 1.0, 1.0))
    return msg


def clear_update(ns: int) -> Any:
    """A ``foxglove.SceneUpdate`` that deletes every entity of its topic."""
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

    msg = SceneUpdate()
    d = msg.deletions.add()
    stamp(d.timestamp, ns)
    d.type = 1
    return msg


def line_update(ns: int, entity_id: str, points: Sequence[Sequence[float]], rgba: Sequence[float],
                thickness_px: float = 3.0) -> Any:
    """A ``foxglove.SceneUpdate`` with one line strip entity (replaces the same id)."""
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

    msg = SceneUpdate()
    e = msg.entities.add()
    stamp(e.timestamp, ns)
    e.frame_id = CAMERA_FRAME_ID
    e.id = entity_id
    line = e.lines.add()
    line.type = 0  # LINE_STRIP
    line.pose.orientation.w = 1.0
    line.thickness = float(thickness_px)
    line.scale_invariant = True
    _color(line.color, rgba)
    for p in points:
        q = line.points.add()
        q.x, q.y, q.z = (float(v) for v in p)
    return msg


def intent_line(point: Sequence[float], direction: Sequence[float]) -> list[list[float]]:
    n = math.sqrt(sum(float(v) ** 2 for v in direction)) or 1.0
    return [list(map(float, point)), [float(p) + LINE_LENGTH_M * float(v) / n for p, v in zip(point, direction, strict=True)]]


def detections_annotations(ns: int, found: Iterable[Any]) -> Any:
    """``foxglove.ImageAnnotations``: each detection's box (pixels) and ``class score``."""
    from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations

    msg = ImageAnnotations()
    stamp(msg.timestamp, ns)
    for f in found:
        x1, y1, x2, y2 = (float(v) for v in f.box)
        pa = msg.points.add()
        stamp(pa.timestamp, ns)
        pa.type = 2  # LINE_LOOP
        for x, y in ((x1, y1), (x2, y1), (x2, y2), (x1, y2)):
            q = pa.points.add()
            q.x, q.y = x, y
        _color(pa.outline_color, BOX)
        pa.thickness = 2.0
        ta = msg.texts.add()
        stamp(ta.timestamp, ns)
        ta.position.x, ta.position.y = x1, max(0.0, y1 - 4.0)
        ta.text = f"{f.class_name} {float(f.score):.2f}"
        ta.font_size = 14.0
        _color(ta.text_color, (1.0, 1.0, 1.0, 1.0))
        _color(ta.background_color, (0.0, 0.0, 0.0, 0.6))
    return msg


def wrist_pose(ns: int, xyz: Sequence[float]) -> Any:
    from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame

    msg = PoseInFrame(frame_id=CAMERA_FRAME_ID)
    stamp(msg.timestamp, ns)
    _pose(msg.pose, xyz)
    return msg
