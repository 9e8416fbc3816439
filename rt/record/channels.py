"""The channels of a session recording (``McapRecorder``): topic, schema, when it is written,
what it holds and in which units. docs/recording.md is this table in words; the tests check
a recording against it."""

from __future__ import annotations

from typing import NamedTuple

from firmware_bridge.registers import DOF_NAMES
from rt.camera.mcap_format import CALIBRATION_TOPIC, COLOR_TOPIC, DEPTH_TOPIC, FRAME_TOPIC, TF_TOPIC


class Channel(NamedTuple):
    topic: str
    schema: str  # foxglove.* (protobuf) or prosthand.* (JSON with a JSON schema)
    when: str
    content: str


CHANNELS = (
    Channel(COLOR_TOPIC, "foxglove.CompressedImage", "camera frames, at most image_hz per s of capture time",
            "colour frame, jpeg (BGR as captured); header stamp = capture time"),
    Channel(DEPTH_TOPIC, "foxglove.RawImage", "with each colour frame (unless depth is off)",
            "16UC1 depth aligned to colour, device units (x depth_scale = m)"),
    Channel(CALIBRATION_TOPIC, "foxglove.CameraCalibration", "with each colour frame",
            "K, P (px), D (plumb_bob), width, height of the colour-aligned image"),
    Channel(FRAME_TOPIC, "prosthand.CameraFrame", "with each colour frame",
            "index, timestamp_s (the source's), timestamp_domain, host_time_s, depth_scale (m/unit), seq"),
    Channel(TF_TOPIC, "foxglove.FrameTransforms", "once at the start",
            "world (x fwd, y left, z up) -> camera (x right, y down, z fwd)"),
    Channel("/detections", "foxglove.ImageAnnotations", "each detector result",
            "2D boxes (px) and 'class score' labels; stamp = the detected frame's capture time"),
    Channel("/detections/objects", "prosthand.Detections", "each detector result",
            "objects[{class, score, box_px[x1,y1,x2,y2], xyz_m, size_m}], frame_seq"),
    Channel("/objects", "prosthand.Objects", "objects of the estimate: a new estimate (reset) or an update",
            "reset, objects[{id, class, xyz_m, size_m}] (camera frame)"),
    Channel("/scene/objects", "foxglove.SceneUpdate", "with /objects and when the intent changes",
            "a cube (m) + label per object; committed green, running orange"),
    Channel("/wrist", "foxglove.PoseInFrame", "each frame the wrist marker is tracked",
            "wrist position (m, camera frame); stamp = the frame's capture time"),
    Channel("/scene/wrist_path", "foxglove.SceneUpdate", "every 9 tracked frames and at the trial's end",
            "the trial's wrist path as line-strip segments (m); cleared at each trial's start"),
    Channel("/intent", "prosthand.Intent", "each frame with an estimate",
            "running, committed (ids + classes), committed_t_s, reason, method, valid_line, line_point_m, "
            "line_dir, travel_m, n_points, scores{id: score} (where the estimator gives them, else null)"),
    Channel("/scene/intent", "foxglove.SceneUpdate", "each frame with a valid line",
            "the estimator's predicted line, 0.6 m from its point along its direction (m)"),
    Channel("/library", "prosthand.LibraryEntry", "when the controller's target entry changes (a commit)",
            "target_id, class, entry_class, size_m, hand, fitness, score, warning, is_default, d_range_m"),
    Channel("/control", "prosthand.Control", "each frame",
            "phase, state, level (deadline monitor: 0 normal .. 3 safe stop), misses, command_rad[6], "
            "angles_rad[6] (read back), forces_n[6], d_m (D), gesture_rad[6] (F(D) of the entry), target_id, "
            "target_class, frame_age_ms"),
    Channel("/events", "foxglove.Log", "each event the session logs",
            "name = event kind (deadline monitor degrade.*, hand./bus faults, trial.* phases, ...), "
            "message = its details as JSON, level by kind"),
    Channel("/trials", "prosthand.Trial", "at each trial's begin and end",
            "event begin|end, index, the trial record at its end (report.json trials[] keys)"),
)

TOPICS = tuple(c.topic for c in CHANNELS)
SCHEMAS = {c.topic: c.schema for c in CHANNELS}
__all__ = ["CHANNELS", "DOF_NAMES", "SCHEMAS", "TOPICS", "Channel", "json_schema"]


def json_schema(title: str, description: str) -> dict:
    """A permissive JSON schema naming the message (Foxglove reads the fields it finds)."""
    return {"title": title, "description": description, "type": "object"}
