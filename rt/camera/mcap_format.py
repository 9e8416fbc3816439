"""MCAP files with Foxglove's well-known schemas: the camera channels every prosthand MCAP
file has, and the writer both the camera recorder (``prosthand record``) and the session
recorder (``rt.record``) write through.

Camera channels (docs/recording.md has the whole channel list)::

    /camera/color        foxglove.CompressedImage   jpeg (or png), BGR frame as captured
    /camera/depth        foxglove.RawImage          16UC1, depth units (x depth_scale = m),
                                                    aligned to colour
    /camera/calibration  foxglove.CameraCalibration K, P, D (plumb_bob), width, height
    /camera/frame        JSON prosthand.CameraFrame index, timestamp_s, domain, depth_scale
    /tf                  foxglove.FrameTransforms   world -> camera (z up; once at start)

The three messages of one camera frame carry the same header ``timestamp`` (its capture
time): a reader pairs them on it (``rt.camera.mcap_source.McapSource``). The file's
``prosthand`` metadata record holds the depth scale and what wrote it.

Times: MCAP ``log_time`` is the writer's timeline in ns since the Unix epoch, made
non-decreasing (``McapOut.write`` clamps it), so the file is in log-time order; each
message's own ``timestamp`` keeps the time it describes.
"""

from __future__ import annotations

import json
import threading
from pathlib import Path
from typing import IO, Any

import numpy as np

from rt.camera.base import Intrinsics
from rt.errors import InputError

COLOR_TOPIC = "/camera/color"
DEPTH_TOPIC = "/camera/depth"
CALIBRATION_TOPIC = "/camera/calibration"
FRAME_TOPIC = "/camera/frame"
TF_TOPIC = "/tf"
CAMERA_FRAME_ID = "camera"
WORLD_FRAME_ID = "world"
FORMAT = "prosthand-mcap"
VERSION = 1
METADATA_NAME = "prosthand"
# world (x forward, y left, z up) <- camera (x right, y down, z forward): the optical-frame
# rotation, quaternion (x, y, z, w)
WORLD_FROM_CAMERA_Q = (-0.5, 0.5, -0.5, 0.5)

CAMERA_FRAME_SCHEMA = {
    "title": "prosthand.CameraFrame",
    "type": "object",
    "properties": {
        "index": {"type": "integer", "description": "the camera's frame index"},
        "timestamp_s": {"type": "number", "description": "the source's own timestamp (s)"},
        "timestamp_domain": {"type": "string", "description": "clock of timestamp_s"},
        "host_time_s": {"type": "number", "description": "host arrival time (s)"},
        "depth_scale": {"type": "number", "description": "metres per depth unit of /camera/depth"},
        "seq": {"type": "integer", "description": "session recordings: the frame ring's sequence number"},
    },
}


def require_mcap() -> None:
    """The MCAP packages are dependencies; a clear error when an install lacks them."""
    try:
        import foxglove_schemas_protobuf  # noqa: F401
        import mcap  # noqa: F401
    except ImportError as exc:  # pragma: no cover - both are in pyproject's dependencies
        raise InputError(f"MCAP support needs the packages 'mcap' and 'foxglove-schemas-protobuf' ({exc}); "
                         "reinstall prosthand (pip install -e .)") from exc


def file_descriptor_set(message_cls: Any) -> bytes:
    """The serialized ``FileDescriptorSet`` of a protobuf message class and its imports
    (an MCAP ``protobuf`` schema's data)."""
    from google.protobuf import descriptor_pb2

    fds = descriptor_pb2.FileDescriptorSet()
    seen: set[str] = set()

    def add(fd: Any) -> None:
        if fd.name in seen:
            return
        seen.add(fd.name)
        for dep in fd.dependencies:
            add(dep)
        proto = descriptor_pb2.FileDescriptorProto()
        fd.CopyToProto(proto)
        fds.file.append(proto)

    add(message_cls.DESCRIPTOR.file)
    return fds.SerializeToString()


def stamp(msg_ts: Any, ns: int) -> None:
    """Set a ``google.protobuf.Timestamp`` field from ns since the epoch."""
    ns = max(0, int(ns))
    msg_ts.seconds = ns // 1_000_000_000
    msg_ts.nanos = ns % 1_000_000_000


def stamp_ns(msg_ts: Any) -> int:
    return int(msg_ts.seconds) * 1_000_000_000 + int(msg_ts.nanos)


def json_bytes(doc: Any) -> bytes:
    """Compact JSON (non-finite numbers must already be None: JSON has no NaN)."""
    return json.dumps(doc, separators=(",", ":"), allow_nan=False).encode()


ZSTD_LEVEL = 1  # MCAP chunk compression level: 3x cheaper than zstd's default 3, ~15 % larger on depth


def _use_zstd_level(level: int) -> None:
    """The ``mcap`` writer compresses chunks with ``zstandard.compress(data)`` (level 3, ~7 ms
    of CPU per 640x480 depth frame on the 2-core target); give it ``level`` instead. It looks
    the function up on its module at each chunk, so a proxy there is enough (process-wide:
    every MCAP file prosthand writes)."""
    import functools
    import types

    import mcap.writer as mw
    import zstandard

    if getattr(mw.zstandard, "prosthand_level", None) != level:
        mw.zstandard = types.SimpleNamespace(compress=functools.partial(zstandard.compress, level=level),
                                             prosthand_level=level)


class McapOut:  # 1 MiB chunks (mcap's default): the GIL-held copies at a chunk's end stay short
    """An MCAP file being written: channels registered on first use (protobuf classes with
    their descriptor sets, or JSON with a JSON schema), messages in non-decreasing log
    time, counted per topic. Thread-safe (one lock); the session recorder writes from one
    thread anyway."""

    def __init__(self, path: str | Path, *, compression: str = "zstd", chunk_size: int = 1 << 20,
                 profile: str = "", overwrite: bool = True) -> None:
        require_mcap()
        from mcap.writer import CompressionType, Writer

        self.path = Path(path)
        if self.path.is_dir():
            raise InputError(f"{self.path}: is a folder; give a FILE.mcap")
        if self.path.exists() and not overwrite:
            raise InputError(f"{self.path}: exists (choose a new file or overwrite)")
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}.get(compression)
        if comp is None:
            raise InputError(f"MCAP compression {compression!r}: must be zstd, lz4 or none")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh: IO[bytes] | None = open(self.path, "wb")  # noqa: SIM115 - closed in finish()
        except OSError as exc:
            raise InputError(f"{self.path}: cannot write ({exc.strerror or exc})") from exc
        if compression == "zstd":
            _use_zstd_level(ZSTD_LEVEL)
        self._writer = Writer(self._fh, chunk_size=chunk_size, compression=comp)
        self._writer.start(profile=profile, library="prosthand")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        self.schema_of: dict[str, str] = {}
        self.last_log_ns = 0
        self.finished = False
        self._lock = threading.Lock()

    def _schema_id(self, name: str, encoding: str, data: bytes) -> int:
        sid = self._schemas.get(name)
        if sid is None:
            sid = self._schemas[name] = self._writer.register_schema(name=name, encoding=encoding, data=data)
        return sid

    def proto_channel(self, topic: str, message_cls: Any) -> None:
        if topic in self._channels:
            return
        name = message_cls.DESCRIPTOR.full_name
        sid = self._schema_id(name, "protobuf", file_descriptor_set(message_cls))
        self._channels[topic] = self._writer.register_channel(topic=topic, message_encoding="protobuf", schema_id=sid)
        self.schema_of[topic] = name
        self.counts.setdefault(topic, 0)

    def json_channel(self, topic: str, schema: dict) -> None:
        if topic in self._channels:
            return
        name = str(schema.get("title", topic))
        sid = self._schema_id(name, "jsonschema", json.dumps(schema).encode())
        self._channels[topic] = self._writer.register_channel(topic=topic, message_encoding="json", schema_id=sid)
        self.schema_of[topic] = name
        self.counts.setdefault(topic, 0)

    def write(self, topic: str, data: bytes, log_ns: int, publish_ns: int | None = None) -> int:
        """Write one message; ``log_ns`` is clamped to the last one written (the file stays in
        log-time order). Returns the log time used."""
        with self._lock:
            if self.finished:
                return self.last_log_ns
            log_ns = max(int(log_ns), self.last_log_ns)
            self.last_log_ns = log_ns
            seq = self._seq.get(topic, 0)
            self._seq[topic] = seq + 1
            self._writer.add_message(channel_id=self._channels[topic], log_time=log_ns, data=data,
                                     publish_time=int(publish_ns if publish_ns is not None else log_ns), sequence=seq)
            self.counts[topic] += 1
        return log_ns

    def write_proto(self, topic: str, msg: Any, log_ns: int, publish_ns: int | None = None) -> int:
        self.proto_channel(topic, type(msg))
        return self.write(topic, msg.SerializeToString(), log_ns, publish_ns)

    def metadata(self, name: str, data: dict[str, Any]) -> None:
        with self._lock:
            self._writer.add_metadata(name, {k: v if isinstance(v, str) else json.dumps(v) for k, v in data.items()})

    @property
    def bytes_written(self) -> int:
        fh = self._fh
        try:
            return int(fh.tell()) if fh is not None else self.path.stat().st_size
        except (OSError, ValueError):
            return 0

    def finish(self) -> None:
        """Write the summary and close the file (idempotent)."""
        with self._lock:
            if self.finished:
                return
            self.finished = True
            try:
                self._writer.finish()
            finally:
                if self._fh is not None:
                    self._fh.close()
                    self._fh = None


# ------------------------------------------------------------------ camera messages
def calibration_message(intr: Intrinsics, ns: int) -> Any:
    from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration

    msg = CameraCalibration(frame_id=CAMERA_FRAME_ID, width=int(intr.width), height=int(intr.height),
                            distortion_model="plumb_bob")
    stamp(msg.timestamp, ns)
    coeffs = list(intr.coeffs)[:5]
    msg.D.extend([float(c) for c in coeffs + [0.0] * (5 - len(coeffs))])
    msg.K.extend([intr.fx, 0.0, intr.ppx, 0.0, intr.fy, intr.ppy, 0.0, 0.0, 1.0])
    msg.R.extend([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0])
    msg.P.extend([intr.fx, 0.0, intr.ppx, 0.0, 0.0, intr.fy, intr.ppy, 0.0, 0.0, 0.0, 1.0, 0.0])
    return msg


def intrinsics_from_calibration(msg: Any, depth_scale: float, where: str) -> Intrinsics:
    """``Intrinsics`` from a ``foxglove.CameraCalibration``; InputError naming ``where``."""
    k = list(msg.K)
    if len(k) != 9 or msg.width <= 0 or msg.height <= 0 or k[0] <= 0 or k[4] <= 0:
        raise InputError(f"{where}: {CALIBRATION_TOPIC} has no valid K / width / height "
                         f"(width={msg.width}, height={msg.height}, K={k})")
    d = tuple(float(c) for c in msg.D) or (0.0,) * 5
    return Intrinsics(int(msg.width), int(msg.height), float(k[0]), float(k[4]), float(k[2]), float(k[5]),
                      float(depth_scale), d)


def color_message(color_bgr: np.ndarray, ns: int, fmt: str = "jpeg", jpeg_quality: int = 85) -> Any:
    """``foxglove.CompressedImage`` of a BGR frame (encoded here: call it off the loop)."""
    import cv2
    from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage

    if fmt == "jpeg":
        ok, buf = cv2.imencode(".jpg", color_bgr, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
    elif fmt == "png":
        ok, buf = cv2.imencode(".png", color_bgr, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    else:
        raise InputError(f"colour format {fmt!r}: must be jpeg or png")
    if not ok:
        raise InputError(f"cannot encode a {color_bgr.shape} colour frame as {fmt}")
    msg = CompressedImage(frame_id=CAMERA_FRAME_ID, format=fmt, data=buf.tobytes())
    stamp(msg.timestamp, ns)
    return msg


def depth_message(depth: np.ndarray, ns: int) -> Any:
    """``foxglove.RawImage`` 16UC1 of a uint16 depth frame (device units, little-endian)."""
    from foxglove_schemas_protobuf.RawImage_pb2 import RawImage

    h, w = depth.shape
    data = depth.astype("<u2", copy=False).tobytes()
    msg = RawImage(frame_id=CAMERA_FRAME_ID, width=int(w), height=int(h), encoding="16UC1", step=int(2 * w), data=data)
    stamp(msg.timestamp, ns)
    return msg


def tf_message(ns: int) -> Any:
    """world -> camera (the 3D panel's z-up world; the camera at its origin)."""
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

    msg = FrameTransforms()
    t = msg.transforms.add()
    stamp(t.timestamp, ns)
    t.parent_frame_id = WORLD_FRAME_ID
    t.child_frame_id = CAMERA_FRAME_ID
    qx, qy, qz, qw = WORLD_FROM_CAMERA_Q
    t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w = qx, qy, qz, qw
    return msg


def frame_info(index: int, timestamp_s: float, domain: str, host_time_s: float, depth_scale: float,
               seq: int | None = None) -> bytes:
    doc: dict[str, Any] = {"index": int(index), "timestamp_s": float(timestamp_s), "timestamp_domain": str(domain),
                           "host_time_s": float(host_time_s), "depth_scale": float(depth_scale)}
    if seq is not None:
        doc["seq"] = int(seq)
    return json_bytes(doc)


def register_camera_channels(out: McapOut, *, depth: bool = True) -> None:
    from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
    from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
    from foxglove_schemas_protobuf.RawImage_pb2 import RawImage

    out.proto_channel(TF_TOPIC, FrameTransforms)
    out.proto_channel(CALIBRATION_TOPIC, CameraCalibration)
    out.proto_channel(COLOR_TOPIC, CompressedImage)
    if depth:
        out.proto_channel(DEPTH_TOPIC, RawImage)
    out.json_channel(FRAME_TOPIC, CAMERA_FRAME_SCHEMA)


def write_camera_frame(out: McapOut, color: np.ndarray, depth: np.ndarray | None, intr: Intrinsics, ns: int,
                       info: bytes, *, fmt: str = "jpeg", jpeg_quality: int = 85) -> int:
    """The messages of one camera frame, all stamped ``ns`` (its capture time); returns the
    bytes of image data written."""
    cmsg = color_message(color, ns, fmt, jpeg_quality)
    out.write(FRAME_TOPIC, info, ns, ns)
    out.write_proto(CALIBRATION_TOPIC, calibration_message(intr, ns), ns, ns)
    out.write_proto(COLOR_TOPIC, cmsg, ns, ns)
    n = len(cmsg.data)
    if depth is not None:
        dmsg = depth_message(depth, ns)
        out.write_proto(DEPTH_TOPIC, dmsg, ns, ns)
        n += len(dmsg.data)
    return n
