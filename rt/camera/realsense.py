"""Intel RealSense source (D455): live device or ``.bag`` playback, one code path.

Colour bgr8 and depth z16 at 640x480 or 848x480, 30/60/90 fps; depth aligned to colour
with ``rs.align``; intrinsics (of the colour stream) and depth scale read from the
device or file; timestamps from ``frame.get_timestamp()`` (ms -> s) with their domain
(``hardware_clock``, ``global_time`` or ``system_time``). Frames are copied into a
preallocated ring of ``ring_size`` slots: a returned ``Frame`` stays valid for the next
``ring_size - 1`` reads.

pyrealsense2 is imported lazily (in ``open``), so everything else works where it is not
installed; then ``open`` raises a ``CameraError`` that says what to install.

Motion streams (the D455's IMU: gyro 200 Hz, accelerometer 63 Hz, or 100 Hz on units made
after mid 2022; ``imu=True``, the default): a live device streams them in a second pipeline
with a callback (librealsense delivers few motion frames through ``wait_for_frames`` beside
video, librealsense issues #6031, #12816); a ``.bag`` that holds them plays them in the same
pipeline, collected from every frameset. Each ``Frame.imu`` gets the samples up to the colour
frame's timestamp that came since the previous frame, rotated into the colour camera's axes
(the motion streams' extrinsics to colour). A device or file without motion streams gives
``Frame.imu = None`` (``imu_status`` says why).
"""

from __future__ import annotations

import threading
import time
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np

from rt.camera.base import CameraSource, Frame, ImuSamples, Intrinsics
from rt.errors import CameraEndOfStream, CameraError

NO_DEVICE = "no RealSense device found; connect a D455 or use --sim"
INSTALL_HINT = (
    "install it with `pip install pyrealsense2` (wheels for x86_64 Linux/Windows/macOS); "
    "on ARM boards (Jetson, Raspberry Pi) build librealsense from source with "
    "-DBUILD_PYTHON_BINDINGS=ON, or record elsewhere and use a folder recording"
)
MODES = {(640, 480), (848, 480)}
FPS = {30, 60, 90}
GYRO_HZ = 200
ACCEL_HZ = (63, 100, 250, 200)  # first that resolves: BMI055 units 63 (62.5) Hz, later units 100 Hz
MOTION_BUFFER = 8192  # samples kept per stream between two frames (~40 s of gyro at 200 Hz)


def import_pyrealsense2() -> Any:
    """The pyrealsense2 module, or a CameraError that says what to install."""
    try:
        import pyrealsense2 as rs
    except ImportError as exc:  # missing, or its native library (librealsense/libusb) fails to load
        raise CameraError(f"pyrealsense2 cannot be imported ({exc}); {INSTALL_HINT}") from exc
    return rs


def list_devices(rs: Any = None) -> list[dict[str, str]]:
    """Connected RealSense devices: [{"name", "serial", "firmware", "usb_type"}] (an
    item the device does not report is ""; ``usb_type`` is e.g. "3.2"); [] when none
    or when pyrealsense2 is unavailable."""
    if rs is None:
        try:
            rs = import_pyrealsense2()
        except CameraError:
            return []
    out = []
    usb_key = getattr(rs.camera_info, "usb_type_descriptor", None)
    for dev in rs.context().query_devices():
        def info(key: Any, dev: Any = dev) -> str:
            try:
                return str(dev.get_info(key))
            except RuntimeError:
                return ""

        out.append({
            "name": info(rs.camera_info.name),
            "serial": info(rs.camera_info.serial_number),
            "firmware": info(rs.camera_info.firmware_version),
            "usb_type": info(usb_key) if usb_key is not None else "",
        })
    return out


def _enum_name(value: Any) -> str:
    name = getattr(value, "name", None)
    return str(name) if name else str(value).rsplit(".", 1)[-1]


class RealSenseSource(CameraSource):
    """Live D455 (``bag_path=None``) or ``.bag`` playback (``bag_path`` set).

    ``rs_module`` replaces the pyrealsense2 module (unit tests pass a mock pipeline).
    For playback, ``realtime=False`` (default) delivers every recorded frame as fast as
    it is read; width/height/fps come from the file.
    """

    def __init__(
        self,
        width: int = 640,
        height: int = 480,
        fps: int = 30,
        *,
        serial: str = "",
        bag_path: str | Path | None = None,
        ring_size: int = 3,
        timeout_s: float = 1.0,
        realtime: bool = False,
        imu: bool = True,
        rs_module: Any = None,
    ) -> None:
        self.bag_path = Path(bag_path) if bag_path is not None else None
        if self.bag_path is None:
            if (int(width), int(height)) not in MODES:
                raise CameraError(f"RealSense mode {width}x{height}: must be 640x480 or 848x480")
            if int(fps) not in FPS:
                raise CameraError(f"RealSense fps {fps}: must be 30, 60 or 90")
        if ring_size < 2:
            raise CameraError(f"RealSense ring_size {ring_size}: must be >= 2")
        self.width = int(width)
        self.height = int(height)
        self.fps = int(fps)
        self.serial = str(serial)
        self.ring_size = int(ring_size)
        self.timeout_s = float(timeout_s)
        self.realtime = bool(realtime)
        self._rs = rs_module
        self._pipeline: Any = None
        self._playback: Any = None
        self._align: Any = None
        self._rgb = False
        self._color: np.ndarray | None = None
        self._depth: np.ndarray | None = None
        self._count = 0
        self.device_name = ""
        self.last_frame_number = -1
        self.last_timestamp_domain = ""
        self.imu = bool(imu)
        self.imu_status = "off" if not imu else "not opened"
        self._motion_pipeline: Any = None  # live: the motion streams' own pipeline
        self._motion_in_frames = False  # playback: motion frames arrive in the framesets
        self._motion_lock = threading.Lock()
        self._gyro: deque = deque(maxlen=MOTION_BUFFER)
        self._accel: deque = deque(maxlen=MOTION_BUFFER)
        self._last_motion_t = {"gyro": -np.inf, "accel": -np.inf}
        self._rot_gyro = np.eye(3)  # motion sensor -> colour camera axes
        self._rot_accel = np.eye(3)

    @property
    def what(self) -> str:
        if self.bag_path is not None:
            return f"RealSense recording {self.bag_path}"
        return f"RealSense {self.serial or 'device'} {self.width}x{self.height}@{self.fps}"

    def open(self) -> None:
        if self._pipeline is not None:
            return
        if self.bag_path is not None and not self.bag_path.is_file():
            raise CameraError(f"RealSense recording not found: {self.bag_path}")
        rs = self._rs if self._rs is not None else import_pyrealsense2()
        pipeline = rs.pipeline()
        config = rs.config()
        motion_kinds = _motion_streams(rs) if self.imu else None
        if self.bag_path is not None:
            config.enable_device_from_file(str(self.bag_path), repeat_playback=False)
            config.enable_stream(rs.stream.depth)
            config.enable_stream(rs.stream.color)
            if motion_kinds is not None:
                for kind in motion_kinds:
                    config.enable_stream(kind)
        else:
            devices = rs.context().query_devices()
            if len(devices) == 0:
                raise CameraError(NO_DEVICE)
            if self.serial:
                serials = [str(d.get_info(rs.camera_info.serial_number)) for d in devices]
                if self.serial not in serials:
                    raise CameraError(
                        f"RealSense serial {self.serial!r} not found (connected: {', '.join(serials)})"
                    )
                config.enable_device(self.serial)
            config.enable_stream(rs.stream.color, self.width, self.height, rs.format.bgr8, self.fps)
            config.enable_stream(rs.stream.depth, self.width, self.height, rs.format.z16, self.fps)
        try:
            try:
                profile = pipeline.start(config)
                self._motion_in_frames = self.bag_path is not None and motion_kinds is not None
            except RuntimeError:
                if self.bag_path is None or motion_kinds is None:
                    raise
                # a recording without motion streams: play colour and depth alone
                pipeline = rs.pipeline()
                config = rs.config()
                config.enable_device_from_file(str(self.bag_path), repeat_playback=False)
                config.enable_stream(rs.stream.depth)
                config.enable_stream(rs.stream.color)
                profile = pipeline.start(config)
                self.imu_status = "the recording has no gyro/accel streams"
        except RuntimeError as exc:
            hint = "" if self.bag_path is not None else (
                f"; check that the device streams colour bgr8 and depth z16 at {self.width}x{self.height}"
                f" and {self.fps} fps (try a lower fps)"
            )
            raise CameraError(f"{self.what}: cannot start streaming: {exc}{hint}") from exc
        try:
            device = profile.get_device()
            if self.bag_path is not None:
                self._playback = device.as_playback()
                self._playback.set_real_time(self.realtime)
            try:
                self.device_name = str(device.get_info(rs.camera_info.name))
            except RuntimeError:
                self.device_name = ""
            depth_scale = float(device.first_depth_sensor().get_depth_scale())
            cprof = profile.get_stream(rs.stream.color).as_video_stream_profile()
            fmt = cprof.format()
            if fmt == rs.format.rgb8:
                self._rgb = True
            elif fmt != rs.format.bgr8:
                raise CameraError(f"{self.what}: colour format {_enum_name(fmt)} unsupported (need bgr8 or rgb8)")
            intr = cprof.get_intrinsics()
            self.intrinsics = Intrinsics(
                width=int(intr.width), height=int(intr.height), fx=float(intr.fx), fy=float(intr.fy),
                ppx=float(intr.ppx), ppy=float(intr.ppy), depth_scale=depth_scale,
                coeffs=tuple(float(c) for c in intr.coeffs),
            )
            self.width, self.height = self.intrinsics.width, self.intrinsics.height
            self.fps = int(cprof.fps())
            self._align = rs.align(rs.stream.color)
        except (RuntimeError, CameraError) as exc:
            try:
                pipeline.stop()
            except RuntimeError:
                pass
            if isinstance(exc, CameraError):
                raise
            raise CameraError(f"{self.what}: cannot read the stream profile: {exc}") from exc
        self._color = np.zeros((self.ring_size, self.height, self.width, 3), np.uint8)
        self._depth = np.zeros((self.ring_size, self.height, self.width), np.uint16)
        self._rs_mod = rs
        self._pipeline = pipeline
        self._count = 0
        self._gyro.clear()
        self._accel.clear()
        self._last_motion_t = {"gyro": -np.inf, "accel": -np.inf}
        if self._motion_in_frames:
            self._motion_extrinsics(profile, profile, rs)
            self.imu_status = "from the recording"
        elif motion_kinds is not None and self.bag_path is None:
            self._start_motion_pipeline(rs, profile)

    # ---------------------------------------------------------------- motion streams
    def _start_motion_pipeline(self, rs: Any, video_profile: Any) -> None:
        """Live: gyro + accelerometer in their own pipeline, samples queued by a callback."""
        gyro, accel = _motion_streams(rs)  # type: ignore[misc]
        last: Exception | None = None
        for accel_hz in ACCEL_HZ:
            mp = rs.pipeline()
            mc = rs.config()
            if self.serial:
                mc.enable_device(self.serial)
            mc.enable_stream(gyro, rs.format.motion_xyz32f, GYRO_HZ)
            mc.enable_stream(accel, rs.format.motion_xyz32f, accel_hz)
            try:
                mprof = mp.start(mc, self._on_motion)
            except RuntimeError as exc:  # this unit's accelerometer has other rates, or no IMU (D435)
                last = exc
                continue
            self._motion_pipeline = mp
            self._motion_extrinsics(mprof, video_profile, rs)
            self.imu_status = f"live: gyro {GYRO_HZ} Hz, accel {accel_hz} Hz"
            return
        self.imu_status = f"no motion streams ({last})"

    def _motion_extrinsics(self, motion_profile: Any, video_profile: Any, rs: Any) -> None:
        """Rotations from the gyro's and the accelerometer's axes into the colour camera's."""
        color = video_profile.get_stream(rs.stream.color)
        for kind, attr in ((rs.stream.gyro, "_rot_gyro"), (rs.stream.accel, "_rot_accel")):
            try:
                ext = motion_profile.get_stream(kind).get_extrinsics_to(color)
                rot = np.array(ext.rotation, dtype=np.float64).reshape(3, 3).T  # librealsense: column-major
                if np.allclose(rot @ rot.T, np.eye(3), atol=1e-3):
                    setattr(self, attr, rot)
            except (RuntimeError, AttributeError, ValueError):
                setattr(self, attr, np.eye(3))  # no extrinsics recorded: the D4xx motion axes are the camera's

    def _on_motion(self, frame: Any) -> None:
        """A motion frame (callback thread of the motion pipeline, or the reader for playback)."""
        try:
            mf = frame.as_motion_frame()
            kind = mf.get_profile().stream_type()
            d = mf.get_motion_data()
            t = float(mf.get_timestamp()) * 1e-3
        except RuntimeError:
            return
        rs = self._rs_mod if getattr(self, "_rs_mod", None) is not None else self._rs
        name = "gyro" if kind == rs.stream.gyro else "accel" if kind == rs.stream.accel else None
        if name is None:
            return
        with self._motion_lock:
            if t <= self._last_motion_t[name]:
                return  # the same sample again (playback framesets repeat the latest motion frame)
            self._last_motion_t[name] = t
            (self._gyro if name == "gyro" else self._accel).append((t, float(d.x), float(d.y), float(d.z)))

    def _take_motion(self, t_frame: float) -> ImuSamples | None:
        """The queued samples up to ``t_frame`` (s), in colour camera axes; None without motion streams."""
        if self._motion_pipeline is None and not self._motion_in_frames:
            return None
        out = []
        with self._motion_lock:
            for q, rot in ((self._gyro, self._rot_gyro), (self._accel, self._rot_accel)):
                rows = []
                while q and q[0][0] <= t_frame:
                    rows.append(q.popleft())
                arr = np.array(rows, dtype=np.float64).reshape(-1, 4)
                if len(arr):
                    arr[:, 1:] = arr[:, 1:] @ rot.T
                out.append(arr)
        return ImuSamples(out[0], out[1])

    def read(self, timeout_s: float | None = None) -> Frame:
        if self._pipeline is None or self._color is None or self._depth is None:
            raise CameraError(f"{self.what}: read() before open()")
        rs = self._rs_mod
        timeout = self.timeout_s if timeout_s is None else float(timeout_s)
        deadline = time.monotonic() + timeout
        while True:
            remaining = deadline - time.monotonic()
            ok, frames = self._pipeline.try_wait_for_frames(max(1, int(round(remaining * 1000))))
            if not ok:
                if self._playback is not None:
                    status = self._playback.current_status()
                    if status == rs.playback_status.stopped or status == rs.playback_status.unknown:
                        raise CameraEndOfStream(f"{self.what}: end of recording after {self._count} frames")
                    raise CameraError(f"{self.what}: no frame within {timeout:g} s")
                raise CameraError(
                    f"{self.what}: no frame within {timeout:g} s (check the USB 3 cable/port and power)"
                )
            if self._motion_in_frames:
                for f in frames:
                    if f.is_motion_frame():
                        self._on_motion(f)
                if not frames.get_color_frame() or not frames.get_depth_frame():
                    if time.monotonic() >= deadline:
                        raise CameraError(f"{self.what}: no colour frame within {timeout:g} s")
                    continue  # motion samples only
            aligned = self._align.process(frames)
            cf = aligned.get_color_frame()
            df = aligned.get_depth_frame()
            if not cf or not df:
                raise CameraError(f"{self.what}: incomplete frameset (colour or depth missing)")
            number = int(cf.get_frame_number())
            # a frameset that repeats the last colour frame (only depth advanced) is
            # skipped: every colour frame is delivered once, timestamps increase
            if number != self.last_frame_number or self._count == 0:
                break
            if time.monotonic() >= deadline:
                raise CameraError(f"{self.what}: no new colour frame within {timeout:g} s")
        slot = self._count % self.ring_size
        color = self._color[slot]
        depth = self._depth[slot]
        src = np.asanyarray(cf.get_data())
        if src.shape != color.shape:
            raise CameraError(f"{self.what}: colour frame shape {src.shape}, expected {color.shape}")
        if self._rgb:
            color[...] = src[:, :, ::-1]
        else:
            np.copyto(color, src)
        np.copyto(depth, np.asanyarray(df.get_data()))
        self.last_frame_number = number
        self.last_timestamp_domain = _enum_name(cf.get_frame_timestamp_domain())
        t_frame = float(cf.get_timestamp()) * 1e-3
        frame = Frame(
            index=self._count,
            timestamp_s=t_frame,
            color=color,
            depth=depth,
            intrinsics=self.intrinsics,
            host_time_s=time.monotonic(),
            timestamp_domain=self.last_timestamp_domain,
            imu=self._take_motion(t_frame),
        )
        self._count += 1
        return frame

    def close(self) -> None:
        for pipe in (self._motion_pipeline, self._pipeline):
            if pipe is not None:
                try:
                    pipe.stop()
                except RuntimeError:
                    pass
        self._motion_pipeline = None
        self._motion_in_frames = False
        self._pipeline = None
        self._playback = None


def _motion_streams(rs: Any) -> tuple[Any, Any] | None:
    """(gyro, accel) stream kinds of this pyrealsense2, None where it has none (a mock)."""
    stream = getattr(rs, "stream", None)
    gyro = getattr(stream, "gyro", None)
    accel = getattr(stream, "accel", None)
    return None if gyro is None or accel is None else (gyro, accel)
