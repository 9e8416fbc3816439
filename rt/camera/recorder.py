"""Writer of folder recordings (the layout ``rt.camera.folder.FolderSource`` reads).

Colour as PNG (lossless), JPEG, or ``npy`` (colour and depth as uncompressed ``.npy``
arrays: a replay reads them at memory speed, where decoding a 640x480 PNG pair costs
~10 ms of CPU a frame, most of a core at 90 Hz). Frames that carry IMU samples
(``Frame.imu``) add them to ``imu.csv`` (``rt.camera.imu_stream``)."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from rt.camera.base import CameraSource, Frame, Intrinsics
from rt.camera.folder import FORMAT, VERSION
from rt.camera.imu_stream import IMU_FILE, ImuWriter
from rt.errors import CameraEndOfStream, InputError


class FolderRecorder:
    """Writes frames as ``color/NNNNNN.{png|jpg}`` + ``depth/NNNNNN.png`` (16-bit) +
    ``frames.jsonl``; ``intrinsics.json`` is written on open. Use as a context manager."""

    def __init__(
        self,
        path: str | Path,
        intrinsics: Intrinsics,
        *,
        color_format: str = "png",
        jpeg_quality: int = 95,
        overwrite: bool = False,
    ) -> None:
        if color_format not in ("png", "jpg", "npy"):
            raise InputError(f"recorder color_format = {color_format!r}: must be 'png', 'jpg' or 'npy'")
        self.path = Path(path)
        self.intrinsics = intrinsics
        self.color_format = color_format
        self.jpeg_quality = int(jpeg_quality)
        self.overwrite = bool(overwrite)
        self.count = 0
        self._index_file = None
        self._imu: ImuWriter | None = None

    def open(self) -> None:
        if self.path.exists() and not self.path.is_dir():
            raise InputError(f"recording path exists and is not a folder: {self.path}")
        if self.path.is_dir() and any(self.path.iterdir()) and not self.overwrite:
            raise InputError(f"recording folder is not empty: {self.path} (choose a new folder or overwrite)")
        (self.path / "color").mkdir(parents=True, exist_ok=True)
        (self.path / "depth").mkdir(parents=True, exist_ok=True)
        meta = {"format": FORMAT, "version": VERSION, **self.intrinsics.to_dict()}
        (self.path / "intrinsics.json").write_text(json.dumps(meta, indent=2) + "\n")
        self._index_file = open(self.path / "frames.jsonl", "w")  # noqa: SIM115 - closed in close()
        self._imu = ImuWriter(self.path / IMU_FILE)
        self.count = 0

    def write(self, frame: Frame) -> None:
        if self._index_file is None:
            raise InputError(f"recorder {self.path}: write() before open()")
        h, w = self.intrinsics.height, self.intrinsics.width
        if frame.color.shape != (h, w, 3) or frame.color.dtype != np.uint8:
            raise InputError(f"recorder {self.path}: colour must be uint8 ({h}, {w}, 3), got {frame.color.dtype} {frame.color.shape}")
        if frame.depth.shape != (h, w) or frame.depth.dtype != np.uint16:
            raise InputError(f"recorder {self.path}: depth must be uint16 ({h}, {w}), got {frame.depth.dtype} {frame.depth.shape}")
        name = f"{self.count:06d}"
        cname = f"color/{name}.{self.color_format}"
        dname = f"depth/{name}.{'npy' if self.color_format == 'npy' else 'png'}"
        if self.color_format == "npy":
            try:
                np.save(self.path / cname, np.ascontiguousarray(frame.color))
                np.save(self.path / dname, np.ascontiguousarray(frame.depth))
            except OSError as exc:
                raise InputError(f"cannot write {self.path / cname}: {exc}") from exc
        else:
            params = [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality] if self.color_format == "jpg" else []
            if not cv2.imwrite(str(self.path / cname), frame.color, params):
                raise InputError(f"cannot write {self.path / cname}")
            if not cv2.imwrite(str(self.path / dname), frame.depth):
                raise InputError(f"cannot write {self.path / dname}")
        if frame.imu is not None and self._imu is not None:
            self._imu.write(frame.imu)
        entry = {
            "index": int(frame.index),
            "timestamp_s": float(frame.timestamp_s),
            "host_time_s": float(frame.host_time_s),
            "timestamp_domain": frame.timestamp_domain,
            "color": cname,
            "depth": dname,
        }
        self._index_file.write(json.dumps(entry) + "\n")
        self._index_file.flush()
        self.count += 1

    def close(self) -> None:
        if self._imu is not None:
            self._imu.close()
            self._imu = None
        if self._index_file is not None:
            self._index_file.close()
            self._index_file = None

    def __enter__(self) -> FolderRecorder:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def record(source: CameraSource, path: str | Path, n_frames: int, *, color_format: str = "png",
           overwrite: bool = False, timeout_s: float = 1.0) -> int:
    """Record up to ``n_frames`` from an open-able ``source`` into ``path``; returns the
    number written (fewer when a recording source ends)."""
    with source:
        with FolderRecorder(path, source.intrinsics, color_format=color_format, overwrite=overwrite) as rec:
            for _ in range(n_frames):
                try:
                    frame = source.read(timeout_s)
                except CameraEndOfStream:
                    break
                rec.write(frame)
            return rec.count
