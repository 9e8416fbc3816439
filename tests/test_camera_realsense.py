"""RealSense source: clear errors with the real pyrealsense2 (no device attached), real
playback of a recording made with librealsense's software device, and ring/timestamp
handling against a mock pipeline."""

from __future__ import annotations

import os
import platform
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from rt.camera.open import open_camera
from rt.camera.realsense import INSTALL_HINT, NO_DEVICE, RealSenseSource, import_pyrealsense2
from rt.errors import CameraEndOfStream, CameraError, ConfigError


def _runtime_required() -> bool:
    """CI (``REQUIRE_SHARED_DATA=1``, set by ``.ci/run``, which installs libusb-1.0) on a
    machine where pyproject.toml installs pyrealsense2:
    pyrealsense2 and its native libraries must load, so a broken runtime fails there
    instead of skipping the playback tests."""
    # pyproject.toml installs pyrealsense2 where PyPI has wheels for it (x86_64)
    return os.environ.get("REQUIRE_SHARED_DATA") == "1" and platform.machine() in ("x86_64", "AMD64")


def _real_rs():
    try:
        return import_pyrealsense2()
    except CameraError as exc:
        if _runtime_required():
            pytest.fail(f"pyrealsense2 not loadable under REQUIRE_SHARED_DATA=1 (CI installs its runtime): {exc}")
        pytest.skip(f"pyrealsense2 not loadable here: {exc}")


# ------------------------------------------------------------------ real pyrealsense2


def test_no_device_gives_clear_error() -> None:
    try:
        rs = import_pyrealsense2()
    except CameraError:  # pyrealsense2 (or libusb) missing: the error says what to install
        if _runtime_required():
            raise
        rs = None
    if rs is not None and len(rs.context().query_devices()) > 0:
        pytest.skip("a RealSense device is attached")
    with pytest.raises(CameraError) as err:
        RealSenseSource().open()
    if rs is None:
        assert INSTALL_HINT in str(err.value)
    else:
        assert str(err.value) == NO_DEVICE


def test_missing_pyrealsense2_says_what_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pyrealsense2", None)  # import raises ImportError
    with pytest.raises(CameraError) as err:
        RealSenseSource().open()
    assert "pip install pyrealsense2" in str(err.value) and "librealsense" in str(err.value)
    assert INSTALL_HINT in str(err.value)
    # the rest of the camera package still works without it
    assert open_camera({"source": "folder", "path": "x"}).path == Path("x")


def test_missing_recording_and_bad_modes() -> None:
    with pytest.raises(CameraError, match="recording not found: .*nope.bag"):
        RealSenseSource(bag_path="/nonexistent/nope.bag").open()
    with pytest.raises(CameraError, match="1280x720"):
        RealSenseSource(1280, 720)
    with pytest.raises(CameraError, match="fps 15"):
        RealSenseSource(640, 480, 15)


def _make_recording(rs, path: Path, n: int, w: int = 640, h: int = 480) -> None:
    """Record n colour+depth frames through librealsense's software device."""
    dev = rs.software_device()
    ds = dev.add_sensor("Depth")
    cs = dev.add_sensor("Color")
    intr = rs.intrinsics()
    intr.width, intr.height, intr.fx, intr.fy, intr.ppx, intr.ppy = w, h, 380.0, 381.0, 318.5, 241.0
    intr.model = rs.distortion.none
    intr.coeffs = [0.0] * 5

    def stream(kind, uid, bpp, fmt):
        vs = rs.video_stream()
        vs.type, vs.index, vs.uid, vs.width, vs.height, vs.fps = kind, 0, uid, w, h, 30
        vs.bpp, vs.fmt, vs.intrinsics = bpp, fmt, intr
        return vs

    dp = ds.add_video_stream(stream(rs.stream.depth, 0, 2, rs.format.z16))
    cp = cs.add_video_stream(stream(rs.stream.color, 1, 3, rs.format.bgr8))
    ds.add_read_only_option(rs.option.depth_units, 0.001)
    ex = rs.extrinsics()
    ex.rotation = [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0]
    ex.translation = [0.0, 0.0, 0.0]
    dp.register_extrinsics_to(cp, ex)
    recorder = rs.recorder(str(path), dev)
    ds.open(dp)
    cs.open(cp)
    queue = rs.frame_queue(10)
    ds.start(queue)
    cs.start(queue)
    depth = np.zeros((h, w), np.uint16)
    color = np.zeros((h, w, 3), np.uint8)
    for i in range(n):
        depth[:] = 700 + i
        color[:] = (i * 10, 5, 200)
        for sensor, prof, pix, bpp in ((ds, dp, depth, 2), (cs, cp, color, 3)):
            f = rs.software_video_frame()
            f.pixels, f.stride, f.bpp = pix, w * bpp, bpp
            f.timestamp, f.domain, f.frame_number = 5000.0 + 33.0 * i, rs.timestamp_domain.hardware_clock, i
            f.profile = prof.as_video_stream_profile()
            sensor.on_video_frame(f)
        time.sleep(0.02)
    ds.stop()
    cs.stop()
    ds.close()
    cs.close()
    del recorder


def test_recording_playback_through_real_pyrealsense2(tmp_path: Path) -> None:
    rs = _real_rs()
    path = tmp_path / "rec.db3"  # librealsense 2.59 records ROS 2 bags (.db3)
    # 10 frames, >= 5 read back: the software device's recorder may drop a frame or two on a
    # busy machine (4 of 6 came back once while a soak ran beside CI); the checks below hold
    # for every frame that does
    try:
        _make_recording(rs, path, 10)
    except RuntimeError as exc:
        if "db3" not in str(exc):
            raise
        path = tmp_path / "rec.bag"
        _make_recording(rs, path, 10)
    src = open_camera({"source": "bag", "path": str(path)})
    frames = []
    with src:
        assert src.intrinsics.fx == pytest.approx(380.0) and src.intrinsics.ppy == pytest.approx(241.0)
        assert src.intrinsics.depth_scale == pytest.approx(0.001)
        with pytest.raises(CameraEndOfStream):
            for _ in range(30):
                f = src.read(0.5)
                frames.append((f.timestamp_s, f.timestamp_domain, int(f.color[0, 0, 0]), int(f.depth[240, 320])))
    assert len(frames) >= 5  # the first frame may be lost while the pipeline starts
    ts = [t for t, *_ in frames]
    assert all(b > a for a, b in zip(ts, ts[1:], strict=False))
    for t, dom, c, d in frames:
        i = round((t - 5.0) / 0.033)
        assert t == pytest.approx(5.0 + 0.033 * i)  # ms -> s
        assert dom == "hardware_clock"
        assert c == 10 * i and d == 700 + i  # colour and depth of the same frame


# ------------------------------------------------------------------------- mock pipeline


class _Enum:
    def __init__(self, name: str) -> None:
        self.name = name


class _Frame:
    def __init__(self, data, number, ts_ms, domain="hardware_clock") -> None:
        self.data, self.number, self.ts_ms, self.domain = data, number, ts_ms, _Enum(domain)

    def __bool__(self) -> bool:
        return True

    def get_data(self):
        return self.data

    def get_frame_number(self):
        return self.number

    def get_timestamp(self):
        return self.ts_ms

    def get_frame_timestamp_domain(self):
        return self.domain


class _FrameSet:
    def __init__(self, color, depth) -> None:
        self.color, self.depth = color, depth

    def get_color_frame(self):
        return self.color

    def get_depth_frame(self):
        return self.depth


def _mock_rs(framesets, color_fmt="bgr8", devices=("123",)):
    fmt = SimpleNamespace(bgr8=_Enum("bgr8"), rgb8=_Enum("rgb8"), z16=_Enum("z16"))
    stream = SimpleNamespace(color="color", depth="depth")
    info = SimpleNamespace(name="name", serial_number="serial", firmware_version="fw", usb_type_descriptor="usb")
    log = {"enabled": [], "stopped": 0, "device": None}

    class Device:
        def __init__(self, serial):
            self.serial = serial

        def get_info(self, key):
            return {"name": "Intel RealSense D455", "serial": self.serial, "fw": "5.16", "usb": "3.2"}[key]

        def first_depth_sensor(self):
            return SimpleNamespace(get_depth_scale=lambda: 0.0001)

    class Profile:
        def get_device(self):
            return Device("123")

        def get_stream(self, kind):
            intr = SimpleNamespace(width=640, height=480, fx=390.1, fy=389.9, ppx=321.0, ppy=238.5, coeffs=[0.1, 0, 0, 0, 0])
            vsp = SimpleNamespace(format=lambda: getattr(fmt, color_fmt), get_intrinsics=lambda: intr, fps=lambda: 60)
            return SimpleNamespace(as_video_stream_profile=lambda: vsp)

    class Pipeline:
        def __init__(self):
            self.queue = list(framesets)

        def start(self, config):
            return Profile()

        def try_wait_for_frames(self, ms):
            if not self.queue:
                return False, None
            return True, self.queue.pop(0)

        def stop(self):
            log["stopped"] += 1

    class Config:
        def enable_stream(self, *args):
            log["enabled"].append(args)

        def enable_device(self, serial):
            log["device"] = serial

    rs = SimpleNamespace(
        format=fmt, stream=stream, camera_info=info,
        playback_status=SimpleNamespace(stopped=_Enum("stopped"), unknown=_Enum("unknown")),
        pipeline=Pipeline, config=Config,
        context=lambda: SimpleNamespace(query_devices=lambda: [Device(s) for s in devices]),
        align=lambda to: SimpleNamespace(process=lambda fs: fs),
    )
    return rs, log


def _sets(n, start_number=10, dup_every=0):
    out = []
    number = start_number
    for i in range(n):
        color = np.full((480, 640, 3), i, np.uint8)
        color[..., 2] = 100 + i
        depth = np.full((480, 640), 1000 + i, np.uint16)
        out.append(_FrameSet(_Frame(color, number, 123456.0 + 16.7 * i), _Frame(depth, number, 0.0)))
        if dup_every and i % dup_every == 0:
            out.append(_FrameSet(_Frame(color, number, 123456.0 + 16.7 * i), _Frame(depth + 1, number + 1, 0.0)))
        number += 1
    return out


def test_mock_pipeline_ring_timestamps_and_intrinsics() -> None:
    rs, log = _mock_rs(_sets(7))
    src = RealSenseSource(848, 480, 90, ring_size=3, rs_module=rs)
    with src:
        assert src.intrinsics.depth_scale == 0.0001 and src.intrinsics.fx == 390.1
        assert src.intrinsics.coeffs[0] == 0.1 and src.fps == 60
        assert ("color", 848, 480, rs.format.bgr8, 90) in log["enabled"]
        assert ("depth", 848, 480, rs.format.z16, 90) in log["enabled"]
        frames = [src.read(0.1) for _ in range(7)]
        with pytest.raises(CameraError, match="no frame within 0.1 s"):
            src.read(0.1)
    assert log["stopped"] == 1
    assert [f.index for f in frames] == list(range(7))
    for i, f in enumerate(frames):
        assert f.timestamp_s == pytest.approx((123456.0 + 16.7 * i) / 1000.0)
        assert f.timestamp_domain == "hardware_clock"
        assert f.intrinsics is src.intrinsics
    # the ring: three preallocated slots, reused in turn, contents of the last 3 intact
    assert frames[0].color is not frames[1].color
    assert np.shares_memory(frames[0].color, frames[3].color)
    assert not np.shares_memory(frames[4].color, frames[5].color)
    for f in frames[-3:]:
        assert f.color[0, 0, 0] == f.index and f.depth[0, 0] == 1000 + f.index
    assert src.last_frame_number == 16


def test_mock_pipeline_rgb8_is_converted_and_duplicates_skipped() -> None:
    rs, _ = _mock_rs(_sets(4, dup_every=2), color_fmt="rgb8")
    with RealSenseSource(ring_size=4, rs_module=rs) as src:
        frames = [src.read(0.1) for _ in range(4)]
        for i, f in enumerate(frames):
            assert f.color[0, 0, 0] == 100 + i and f.color[0, 0, 2] == i  # RGB -> BGR
            assert f.depth[0, 0] == 1000 + i  # the duplicate colour frameset was skipped


def test_mock_serial_selection_and_missing_serial() -> None:
    rs, log = _mock_rs(_sets(1), devices=("111", "222"))
    with RealSenseSource(serial="222", rs_module=rs) as src:
        src.read()
    assert log["device"] == "222"
    with pytest.raises(CameraError, match="serial '333' not found .*111, 222"):
        RealSenseSource(serial="333", rs_module=rs).open()
    rs0, _ = _mock_rs([], devices=())
    with pytest.raises(CameraError) as err:
        RealSenseSource(rs_module=rs0).open()
    assert str(err.value) == NO_DEVICE


def test_open_camera_factory(tmp_path: Path) -> None:
    rs, _ = _mock_rs(_sets(1))
    live = open_camera({"source": "auto", "width": 848, "fps": 60, "serial": "123"}, rs_module=rs)
    assert isinstance(live, RealSenseSource) and live.width == 848 and live.fps == 60 and live.serial == "123"
    rs0, _ = _mock_rs([], devices=())
    with pytest.raises(CameraError) as err:
        open_camera({"source": "auto"}, rs_module=rs0)
    assert str(err.value) == NO_DEVICE
    (tmp_path / "rec").mkdir()
    assert open_camera({"source": "auto", "path": str(tmp_path / "rec")}, rs_module=rs0).path == tmp_path / "rec"
    bag = open_camera({"source": "auto", "path": str(tmp_path / "x.bag")}, rs_module=rs0)
    assert isinstance(bag, RealSenseSource) and bag.bag_path == tmp_path / "x.bag"
    with pytest.raises(CameraError, match="neither a recording folder"):
        open_camera({"source": "auto", "path": str(tmp_path / "x.txt")}, rs_module=rs0)
    with pytest.raises(ConfigError, match="camera.path is empty"):
        open_camera({"source": "folder"})
    with pytest.raises(ConfigError, match="camera.path is empty"):
        open_camera({"source": "bag"})
    with pytest.raises(CameraError, match="SIL camera"):
        open_camera({"source": "sim"})
    sentinel = object()
    assert open_camera({"source": "sim"}, sim_factory=lambda: sentinel) is sentinel
    with pytest.raises(ConfigError, match="camera.source = 'usb'"):
        open_camera({"source": "usb"})


def test_open_camera_accepts_the_validated_config_section() -> None:
    from rt.config import load_config

    cfg = load_config(None, overrides={"camera": {"source": "realsense", "fps": 90}})
    src = open_camera(cfg.camera, rs_module=_mock_rs([])[0])
    assert isinstance(src, RealSenseSource) and (src.width, src.height, src.fps) == (640, 480, 90)


def test_mock_start_failure_and_read_before_open() -> None:
    rs, _ = _mock_rs([])

    class FailingPipeline(rs.pipeline):
        def start(self, config):
            raise RuntimeError("Couldn't resolve requests")

    rs.pipeline = FailingPipeline
    src = RealSenseSource(848, 480, 90, rs_module=rs)
    with pytest.raises(CameraError, match=r"cannot start streaming: Couldn't resolve requests; .*848x480 and 90 fps"):
        src.open()
    with pytest.raises(CameraError, match="read\\(\\) before open\\(\\)"):
        src.read()
