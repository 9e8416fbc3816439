"""Writer of MCAP camera recordings (``prosthand record --out FILE.mcap``): the camera
channels of ``rt.camera.mcap_format``, which ``rt.camera.mcap_source.McapSource`` reads and
Foxglove opens with no plug-in. Same interface as ``rt.camera.recorder.FolderRecorder``."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from rt.camera.base import Frame, Intrinsics
from rt.camera.mcap_format import (
    FORMAT,
    METADATA_NAME,
    TF_TOPIC,
    VERSION,
    McapOut,
    frame_info,
    register_camera_channels,
    tf_message,
    write_camera_frame,
)
from rt.errors import InputError


class McapFrameWriter:
    """Frames into one MCAP file. Header stamps: the source's own timestamps, anchored at
    the wall-clock time of the first frame (so Foxglove shows dates and the frame spacing is
    the source's); ``/camera/frame`` keeps each frame's index, timestamp and domain."""

    def __init__(self, path: str | Path, intrinsics: Intrinsics, *, color_format: str = "jpg",
                 jpeg_quality: int = 90, overwrite: bool = False, compression: str = "zstd") -> None:
        fmt = {"jpg": "jpeg", "jpeg": "jpeg", "png": "png"}.get(color_format)
        if fmt is None:
            raise InputError(f"recorder color_format = {color_format!r}: must be 'png' or 'jpg'")
        self.path = Path(path)
        self.intrinsics = intrinsics
        self.color_format = fmt
        self.jpeg_quality = int(jpeg_quality)
        self.overwrite = bool(overwrite)
        self.compression = compression
        self.count = 0
        self._out: McapOut | None = None
        self._t0_ns = 0
        self._first_s: float | None = None

    def open(self) -> None:
        if self.path.exists() and not self.path.is_file():
            raise InputError(f"recording path exists and is not a file: {self.path}")
        if self.path.exists() and not self.overwrite:
            raise InputError(f"recording file exists: {self.path} (choose a new file or overwrite)")
        self._out = McapOut(self.path, compression=self.compression, profile="")
        register_camera_channels(self._out)
        self._out.metadata(METADATA_NAME, {"format": FORMAT, "version": VERSION, "kind": "camera",
                                           "depth_scale": self.intrinsics.depth_scale,
                                           "intrinsics": self.intrinsics.to_dict()})
        self._t0_ns = time.time_ns()
        self._first_s = None
        self.count = 0

    def write(self, frame: Frame) -> None:
        out = self._out
        if out is None:
            raise InputError(f"recorder {self.path}: write() before open()")
        h, w = self.intrinsics.height, self.intrinsics.width
        if frame.color.shape != (h, w, 3) or frame.color.dtype != np.uint8:
            raise InputError(f"recorder {self.path}: colour must be uint8 ({h}, {w}, 3), got {frame.color.dtype} {frame.color.shape}")
        if frame.depth.shape != (h, w) or frame.depth.dtype != np.uint16:
            raise InputError(f"recorder {self.path}: depth must be uint16 ({h}, {w}), got {frame.depth.dtype} {frame.depth.shape}")
        if self._first_s is None:
            self._first_s = float(frame.timestamp_s)
            out.write_proto(TF_TOPIC, tf_message(self._t0_ns), self._t0_ns)
        ns = self._t0_ns + int(round((float(frame.timestamp_s) - self._first_s) * 1e9))
        info = frame_info(frame.index, frame.timestamp_s, frame.timestamp_domain, frame.host_time_s,
                          self.intrinsics.depth_scale)
        write_camera_frame(out, frame.color, frame.depth, self.intrinsics, ns, info, fmt=self.color_format,
                           jpeg_quality=self.jpeg_quality)
        self.count += 1

    def close(self) -> None:
        if self._out is not None:
            self._out.finish()
            self._out = None

    def __enter__(self) -> McapFrameWriter:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
