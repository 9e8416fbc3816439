"""Folder recording source: plays back what ``rt.camera.recorder.FolderRecorder`` writes.

Layout (docs/perception.md, "Folder recording format")::

    RECORDING/
      intrinsics.json     Intrinsics.to_dict() + {"format": "prosthand-rgbd-folder", "version": 1}
      frames.jsonl        one JSON object per frame, in order:
                          {"index", "timestamp_s", "host_time_s", "timestamp_domain",
                           "color": "color/000000.png", "depth": "depth/000000.png"}
      color/NNNNNN.png|jpg|npy   BGR 8-bit colour
      depth/NNNNNN.png|npy       16-bit single-channel depth in device units (depth_scale)
      imu.csv             optional: gyro and accelerometer samples (rt.camera.imu_stream);
                          each frame gets those since the previous frame (``Frame.imu``)
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import cv2
import numpy as np

from rt.camera.base import CameraSource, Frame, Intrinsics
from rt.camera.imu_stream import IMU_FILE, ImuLog
from rt.errors import CameraEndOfStream, CameraError, InputError

FORMAT = "prosthand-rgbd-folder"
VERSION = 1
_FRAME_KEYS = ("index", "timestamp_s", "color", "depth")
MAX_SIDE_PX = 8192  # a camera image side beyond this is not a D455 frame (and would not fit in memory)


def load_intrinsics(path: Path) -> Intrinsics:
    """Read ``intrinsics.json``; InputError naming the file and key when malformed."""
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError as exc:
        raise CameraError(f"recording has no intrinsics file: {path}") from exc
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: not valid JSON ({exc})") from exc
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected a JSON object")
    if data.get("format", FORMAT) != FORMAT:
        raise InputError(f"{path}: format = {data.get('format')!r}, expected {FORMAT!r}")
    for key in ("width", "height", "fx", "fy", "ppx", "ppy"):
        if key not in data:
            raise InputError(f"{path}: missing key {key!r}")
        if not isinstance(data[key], (int, float)) or isinstance(data[key], bool):
            raise InputError(f"{path}: {key} = {data[key]!r}: expected a number")
        if not math.isfinite(data[key]):
            raise InputError(f"{path}: {key} = {data[key]!r}: expected a finite number")
    for key in ("width", "height"):
        if not 0 < data[key] <= MAX_SIDE_PX:
            raise InputError(f"{path}: {key} = {data[key]!r}: expected 1..{MAX_SIDE_PX} pixels")
    intr = Intrinsics.from_dict(data)
    if intr.width <= 0 or intr.height <= 0 or intr.fx <= 0 or intr.fy <= 0 or intr.depth_scale <= 0:
        raise InputError(f"{path}: width, height, fx, fy and depth_scale must be > 0, got {intr.width}, "
                         f"{intr.height}, {intr.fx}, {intr.fy}, {intr.depth_scale}")
    return intr


def load_frame_list(path: Path) -> list[dict]:
    """Read ``frames.jsonl``; InputError naming file, line and key when malformed."""
    if not path.is_file():
        raise CameraError(f"recording has no frame list: {path}")
    entries = []
    for lineno, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        try:
            entry = json.loads(line)
        except ValueError as exc:
            raise InputError(f"{path}:{lineno}: not valid JSON ({exc})") from exc
        if not isinstance(entry, dict):
            raise InputError(f"{path}:{lineno}: expected a JSON object")
        for key in _FRAME_KEYS:
            if key not in entry:
                raise InputError(f"{path}:{lineno}: missing key {key!r}")
        if not isinstance(entry["timestamp_s"], (int, float)):
            raise InputError(f"{path}:{lineno}: timestamp_s = {entry['timestamp_s']!r}: expected a number")
        entries.append(entry)
    return entries


class FolderSource(CameraSource):
    """Frames of a folder recording, in order; ``CameraEndOfStream`` after the last one
    (or from the start again with ``loop=True``). Frames are copied into a ring of
    ``ring_size`` preallocated slots."""

    def __init__(self, path: str | Path, *, loop: bool = False, ring_size: int = 3) -> None:
        self.path = Path(path)
        self.loop = bool(loop)
        self.ring_size = max(2, int(ring_size))
        self._entries: list[dict] | None = None
        self._pos = 0
        self._count = 0
        self.imu: ImuLog | None = None
        self._imu_t = -np.inf

    def open(self) -> None:
        if not self.path.is_dir():
            raise CameraError(f"recording folder not found: {self.path}")
        self.intrinsics = load_intrinsics(self.path / "intrinsics.json")
        self._entries = load_frame_list(self.path / "frames.jsonl")
        if not self._entries:
            raise CameraError(f"recording has no frames: {self.path / 'frames.jsonl'}")
        h, w = self.intrinsics.height, self.intrinsics.width
        self._color = np.zeros((self.ring_size, h, w, 3), np.uint8)
        self._depth = np.zeros((self.ring_size, h, w), np.uint16)
        imu_path = self.path / IMU_FILE
        self.imu = ImuLog.load(imu_path) if imu_path.is_file() else None
        self._imu_t = -np.inf
        self._pos = 0
        self._count = 0

    def timestamps_s(self) -> list[float]:
        """Every frame's recorded ``timestamp_s``, in order (after ``open``)."""
        return [float(e["timestamp_s"]) for e in self._entries or []]

    def __len__(self) -> int:
        return 0 if self._entries is None else len(self._entries)

    def read(self, timeout_s: float = 1.0) -> Frame:
        if self._entries is None:
            raise CameraError(f"folder recording {self.path}: read() before open()")
        if self._pos >= len(self._entries):
            if not self.loop:
                raise CameraEndOfStream(f"{self.path}: end of recording after {self._pos} frames")
            self._pos = 0
            self._imu_t = -np.inf
        entry = self._entries[self._pos]
        self._pos += 1  # a bad frame raises once; the next read moves on
        slot = self._count % self.ring_size
        h, w = self.intrinsics.height, self.intrinsics.width
        cpath = self.path / str(entry["color"])
        dpath = self.path / str(entry["depth"])
        color = _read_image(cpath, cv2.IMREAD_COLOR, "colour")
        if color.dtype != np.uint8 or color.ndim != 3:
            raise InputError(f"{cpath}: colour must be 8-bit BGR (H, W, 3), got {color.dtype} {color.shape}")
        depth = _read_image(dpath, cv2.IMREAD_UNCHANGED, "depth")
        if depth.dtype != np.uint16 or depth.ndim != 2:
            raise InputError(f"{dpath}: depth must be a 16-bit single-channel PNG, got {depth.dtype} {depth.shape}")
        if color.shape != (h, w, 3) or depth.shape != (h, w):
            raise InputError(
                f"{cpath} / {dpath.name} (frame {entry['index']}): colour {color.shape[1]}x{color.shape[0]} / depth "
                f"{depth.shape[1]}x{depth.shape[0]} do not match intrinsics.json {w}x{h}"
            )
        np.copyto(self._color[slot], color)
        np.copyto(self._depth[slot], depth)
        self._count += 1
        t = float(entry["timestamp_s"])
        imu = None
        if self.imu is not None:
            imu = self.imu.between(self._imu_t, t)
            self._imu_t = t
        return Frame(
            index=int(entry["index"]),
            timestamp_s=float(entry["timestamp_s"]),
            color=self._color[slot],
            depth=self._depth[slot],
            intrinsics=self.intrinsics,
            host_time_s=time.monotonic(),
            timestamp_domain=str(entry.get("timestamp_domain", "host")),
            imu=imu,
        )

    def close(self) -> None:
        self._entries = None


def _read_image(path: Path, flags: int, what: str) -> np.ndarray:
    """A PNG/JPEG (cv2) or an ``.npy`` array (memory-mapped: a replay reads at memory speed)."""
    if path.suffix == ".npy":
        try:
            return np.load(path, mmap_mode="r", allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise CameraError(f"{what} array missing or unreadable: {path} ({exc})") from exc
    img = cv2.imread(str(path), flags)
    if img is None:
        raise CameraError(f"{what} image missing or unreadable: {path}")
    return img
