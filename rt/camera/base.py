"""The camera interface every source implements (RealSense, .bag, folder, SIL).

Conventions: colour is BGR uint8 (H, W, 3); depth is uint16 (H, W) in device units,
``depth_m = depth * intrinsics.depth_scale``; depth is aligned to colour, so one
``Intrinsics`` describes both. Coordinates are the RealSense camera frame
(x right, y down, z forward, metres). Timestamps are seconds.

IMU (the D455's motion module, where the source has one): ``Frame.imu`` holds the
gyro and accelerometer samples that arrived since the previous frame (``ImuSamples``),
already rotated into the colour camera's axes, on the clock of ``Frame.timestamp_s``;
None = the source has no motion streams.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of the (colour-aligned) image, as pyrealsense2 reports them."""

    width: int
    height: int
    fx: float
    fy: float
    ppx: float
    ppy: float
    depth_scale: float = 0.001  # metres per depth unit (D455 default: 1 mm)
    coeffs: tuple[float, ...] = field(default=(0.0, 0.0, 0.0, 0.0, 0.0))

    def as_array(self) -> np.ndarray:
        """[fx, fy, ppx, ppy] as float64, the form the numba kernels take."""
        return np.array([self.fx, self.fy, self.ppx, self.ppy], dtype=np.float64)

    def to_dict(self) -> dict:
        return {
            "width": self.width,
            "height": self.height,
            "fx": self.fx,
            "fy": self.fy,
            "ppx": self.ppx,
            "ppy": self.ppy,
            "depth_scale": self.depth_scale,
            "coeffs": list(self.coeffs),
        }

    @classmethod
    def from_dict(cls, data: dict) -> Intrinsics:
        return cls(
            width=int(data["width"]),
            height=int(data["height"]),
            fx=float(data["fx"]),
            fy=float(data["fy"]),
            ppx=float(data["ppx"]),
            ppy=float(data["ppy"]),
            depth_scale=float(data.get("depth_scale", 0.001)),
            coeffs=tuple(float(c) for c in data.get("coeffs", (0.0,) * 5)),
        )


NO_SAMPLES = np.zeros((0, 4), dtype=np.float64)


@dataclass(frozen=True)
class ImuSamples:
    """Motion samples of one frame interval: ``gyro`` [n, 4] = (t_s, wx, wy, wz) in rad/s,
    ``accel`` [m, 4] = (t_s, ax, ay, az) in m/s^2 (specific force: a camera at rest reads
    +9.81 m/s^2 *up*, i.e. about (0, -9.81, 0) when level, y being down), both in the colour
    camera frame (x right, y down, z forward), rows in time order, ``t_s`` on the clock of
    ``Frame.timestamp_s``. Either may have no rows (the streams run at their own rates)."""

    gyro: np.ndarray = field(default_factory=lambda: NO_SAMPLES)
    accel: np.ndarray = field(default_factory=lambda: NO_SAMPLES)

    def __len__(self) -> int:
        return int(self.gyro.shape[0] + self.accel.shape[0])


@dataclass
class Frame:
    """One RGB-D frame. Arrays may be views into a source's preallocated ring:
    consumers copy what they must keep beyond the next ``read``."""

    index: int
    timestamp_s: float  # device/hardware timestamp where available, else host monotonic
    color: np.ndarray  # (H, W, 3) uint8 BGR
    depth: np.ndarray  # (H, W) uint16, depth units (see intrinsics.depth_scale)
    intrinsics: Intrinsics
    host_time_s: float = 0.0  # monotonic host time the frame arrived
    # clock of timestamp_s: RealSense "hardware_clock" | "global_time" | "system_time"
    # (live and .bag), the recorded domain for folder playback, or "host" (monotonic)
    timestamp_domain: str = "host"
    # motion samples since the previous frame (ImuSamples); None = the source has no IMU
    imu: ImuSamples | None = None


class CameraSource(abc.ABC):
    """A source of aligned RGB-D frames. Use as a context manager."""

    intrinsics: Intrinsics

    @abc.abstractmethod
    def open(self) -> None:
        """Start streaming. Raises rt.errors.CameraError with a clear reason."""

    @abc.abstractmethod
    def read(self, timeout_s: float = 1.0) -> Frame:
        """Next frame. Raises rt.errors.CameraError on timeout or end of stream
        (``CameraEndOfStream`` for a finished recording)."""

    @abc.abstractmethod
    def close(self) -> None:
        """Stop streaming and release the device/file."""

    def __enter__(self) -> CameraSource:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
