"""MCAP recording source: plays back the camera channels of an MCAP file (a session
recording of ``prosthand run --record`` or a ``prosthand record --out FILE.mcap``; any MCAP
with Foxglove ``CompressedImage`` colour and ``RawImage`` 16UC1 depth on the topics below).

Channels read (``rt.camera.mcap_format``): ``/camera/color`` (jpeg or png), ``/camera/depth``
(16UC1), ``/camera/calibration`` (the intrinsics; the first message), ``/camera/frame``
(optional: the frame's index, own timestamp and depth scale). A colour and a depth message
with the same header timestamp are one frame; a colour frame without its depth is skipped
(counted in ``unpaired``). The depth scale comes from ``/camera/frame``, else the file's
``prosthand`` metadata, else 0.001 m (the D455's).
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from rt.camera.base import CameraSource, Frame, Intrinsics
from rt.camera.mcap_format import (
    CALIBRATION_TOPIC,
    COLOR_TOPIC,
    DEPTH_TOPIC,
    FRAME_TOPIC,
    METADATA_NAME,
    intrinsics_from_calibration,
    require_mcap,
    stamp_ns,
)
from rt.errors import CameraEndOfStream, CameraError, InputError

MAX_PENDING = 64  # unmatched colour/depth messages held while pairing


class McapSource(CameraSource):
    """Frames of an MCAP recording in log-time order; ``CameraEndOfStream`` after the last
    (or from the start again with ``loop=True``). Decoded into ``ring_size`` preallocated
    slots."""

    def __init__(self, path: str | Path, *, loop: bool = False, ring_size: int = 3,
                 color_topic: str = COLOR_TOPIC, depth_topic: str = DEPTH_TOPIC) -> None:
        self.path = Path(path)
        self.loop = bool(loop)
        self.ring_size = max(2, int(ring_size))
        self.color_topic = color_topic
        self.depth_topic = depth_topic
        self.what = f"MCAP recording {self.path}"
        self._fh: Any = None
        self._reader: Any = None
        self._it: Iterator[tuple[int, Any, Any, dict | None]] | None = None
        self._count = 0
        self._frames_total = 0
        self.unpaired = 0
        self.depth_scale = 0.001

    # ------------------------------------------------------------------ open
    def open(self) -> None:
        require_mcap()
        from mcap.exceptions import McapError
        from mcap.reader import make_reader

        if not self.path.is_file():
            raise CameraError(f"MCAP recording not found: {self.path}")
        self.close()
        self._fh = open(self.path, "rb")  # noqa: SIM115 - closed in close()
        try:
            self._reader = make_reader(self._fh)
            summary = self._reader.get_summary()
            topics = {} if summary is None else {c.topic: c for c in summary.channels.values()}
            if summary is None:  # an unfinished file (the writer died): read it linearly
                topics = self._scan_topics()
            self._check_topics(topics)
            if summary is not None and summary.statistics is not None:
                counts = summary.statistics.channel_message_counts
                self._frames_total = int(sum(n for cid, n in counts.items()
                                             if cid in summary.channels and summary.channels[cid].topic == self.color_topic))
            self.depth_scale = self._metadata_depth_scale()
            self.intrinsics = self._first_calibration()
        except McapError as exc:
            self.close()
            raise InputError(f"{self.path}: not a readable MCAP file ({type(exc).__name__}: {exc})") from exc
        except (CameraError, InputError):
            self.close()
            raise
        except Exception as exc:  # noqa: BLE001 - a damaged file: one clear line
            self.close()
            raise InputError(f"{self.path}: not a readable MCAP file ({type(exc).__name__}: {exc})") from exc
        h, w = self.intrinsics.height, self.intrinsics.width
        self._color = np.zeros((self.ring_size, h, w, 3), np.uint8)
        self._depth = np.zeros((self.ring_size, h, w), np.uint16)
        self._count = 0
        self._it = self._pairs()

    def _scan_topics(self) -> dict[str, Any]:
        topics = {}
        for _, channel, _ in self._reader.iter_messages(log_time_order=False):
            topics.setdefault(channel.topic, channel)
        return topics

    def _check_topics(self, topics: dict[str, Any]) -> None:
        missing = [t for t in (self.color_topic, self.depth_topic, CALIBRATION_TOPIC) if t not in topics]
        if missing:
            found = ", ".join(sorted(topics)) or "none"
            raise InputError(f"{self.path}: no {', '.join(missing)} channel (a camera recording needs colour, depth "
                             f"and calibration; channels found: {found})")

    def _metadata_depth_scale(self) -> float:
        try:
            for m in self._reader.iter_metadata():
                if m.name == METADATA_NAME and "depth_scale" in m.metadata:
                    return float(json.loads(m.metadata["depth_scale"]))
        except (ValueError, TypeError) as exc:
            raise InputError(f"{self.path}: metadata {METADATA_NAME!r}: depth_scale is not a number ({exc})") from exc
        return 0.001

    def _first_calibration(self) -> Intrinsics:
        from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration

        scale = self.depth_scale
        for _, _, message in self._reader.iter_messages(topics=[FRAME_TOPIC]):
            info = json.loads(message.data)
            if isinstance(info, dict) and isinstance(info.get("depth_scale"), (int, float)):
                scale = float(info["depth_scale"])
            break
        if not scale > 0:
            raise InputError(f"{self.path}: depth_scale = {scale!r}: must be > 0")
        self.depth_scale = scale
        for _, _, message in self._reader.iter_messages(topics=[CALIBRATION_TOPIC]):
            return intrinsics_from_calibration(CameraCalibration.FromString(message.data), scale,
                                               f"{self.path} (log time {message.log_time})")
        raise InputError(f"{self.path}: {CALIBRATION_TOPIC} has no message")

    def __len__(self) -> int:
        return self._frames_total

    # ------------------------------------------------------------------ frames
    def _pairs(self) -> Iterator[tuple[int, Any, Any, dict | None]]:
        """(stamp_ns, CompressedImage, RawImage, frame info) per frame, in log-time order."""
        from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
        from foxglove_schemas_protobuf.RawImage_pb2 import RawImage

        pending: dict[int, list] = {}
        current: int | None = None

        def complete(keep: int | None) -> Iterator[tuple[int, Any, Any, dict | None]]:
            for k in sorted(k for k, v in pending.items() if k != keep and v[0] is not None and v[1] is not None):
                c, d, info = pending.pop(k)
                yield k, c, d, info

        for _, channel, message in self._reader.iter_messages(topics=[self.color_topic, self.depth_topic, FRAME_TOPIC]):
            topic = channel.topic
            if topic == FRAME_TOPIC:
                try:
                    info = json.loads(message.data)
                except ValueError as exc:
                    raise InputError(f"{self.path}: {FRAME_TOPIC} at log time {message.log_time}: not JSON ({exc})") from exc
                key, item, index = int(message.publish_time), info, 2  # publish time = the frame's stamp
            else:
                is_color = topic == self.color_topic
                try:
                    item = (CompressedImage if is_color else RawImage).FromString(message.data)
                except Exception as exc:  # noqa: BLE001 - protobuf's DecodeError
                    kind = "foxglove.CompressedImage" if is_color else "foxglove.RawImage"
                    raise InputError(f"{self.path}: {topic} at log time {message.log_time}: not a {kind} ({exc})") from exc
                key, index = stamp_ns(item.timestamp), 0 if is_color else 1
            if current is not None and key != current:
                # a frame's messages come together: the ones before this stamp are complete
                yield from complete(key)
            current = key
            pending.setdefault(key, [None, None, None])[index] = item
            if len(pending) > MAX_PENDING:
                for k in sorted(pending)[: len(pending) - MAX_PENDING]:
                    pending.pop(k)
                    self.unpaired += 1
        yield from complete(None)
        self.unpaired += len(pending)

    def read(self, timeout_s: float = 1.0) -> Frame:
        if self._it is None:
            raise CameraError(f"MCAP recording {self.path}: read() before open()")
        try:
            key, cmsg, dmsg, info = next(self._it)
        except StopIteration:
            if not self.loop or self._count == 0:
                raise CameraEndOfStream(f"{self.path}: end of recording after {self._count} frames") from None
            self._it = self._pairs()
            return self.read(timeout_s)
        return self._decode(key, cmsg, dmsg, info)

    def _decode(self, key: int, cmsg: Any, dmsg: Any, info: dict | None) -> Frame:
        import cv2

        intr = self.intrinsics
        h, w = intr.height, intr.width
        where = f"{self.path}: frame at {key} ns"
        color = cv2.imdecode(np.frombuffer(cmsg.data, np.uint8), cv2.IMREAD_COLOR)
        if color is None:
            raise CameraError(f"{where}: {self.color_topic} ({cmsg.format}) does not decode")
        if dmsg.encoding not in ("16UC1", "mono16"):
            raise InputError(f"{where}: {self.depth_topic} encoding {dmsg.encoding!r}: expected 16UC1")
        if color.shape != (h, w, 3) or dmsg.width != w or dmsg.height != h or dmsg.step < 2 * w \
                or len(dmsg.data) < dmsg.step * h:
            raise InputError(f"{where}: colour {color.shape[1]}x{color.shape[0]} / depth {dmsg.width}x{dmsg.height} "
                             f"(step {dmsg.step}, {len(dmsg.data)} bytes) do not match the calibration {w}x{h}")
        depth = np.frombuffer(dmsg.data, dtype="<u2", count=(dmsg.step // 2) * h).reshape(h, dmsg.step // 2)[:, :w]
        slot = self._count % self.ring_size
        np.copyto(self._color[slot], color)
        np.copyto(self._depth[slot], depth)
        self._count += 1
        info = info if isinstance(info, dict) else {}
        return Frame(
            index=int(info.get("index", self._count - 1)),
            timestamp_s=float(info.get("timestamp_s", key * 1e-9)),
            color=self._color[slot],
            depth=self._depth[slot],
            intrinsics=intr,
            host_time_s=time.monotonic(),
            timestamp_domain=str(info.get("timestamp_domain", "mcap")),
        )

    def close(self) -> None:
        self._it = None
        self._reader = None
        if self._fh is not None:
            self._fh.close()
            self._fh = None
