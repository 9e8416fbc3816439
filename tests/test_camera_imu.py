"""IMU samples through the camera interface: folder recordings (imu.csv, npy frames) and
RealSense playback of a recording with motion streams (the real pyrealsense2)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from rt.camera.base import Frame, ImuSamples, Intrinsics
from rt.camera.folder import FolderSource
from rt.camera.imu_stream import ImuLog
from rt.camera.realsense import RealSenseSource
from rt.camera.recorder import FolderRecorder
from rt.errors import InputError

INTR = Intrinsics(width=32, height=24, fx=30.0, fy=30.0, ppx=15.5, ppy=11.5)


def _frames_with_imu(n: int, fps: float = 30.0) -> list[Frame]:
    rng = np.random.default_rng(1)
    out = []
    for i in range(n):
        t = 10.0 + i / fps
        g_t = t - np.arange(6, 0, -1) / 200.0  # ~6.7 gyro samples a frame at 200 Hz
        gyro = np.column_stack([g_t, rng.normal(size=(6, 3))])
        accel = np.array([[t - 0.004, 0.1 * i, -9.8, 0.2]])
        out.append(Frame(i, t, rng.integers(0, 256, (24, 32, 3), dtype=np.uint8),
                         rng.integers(0, 4000, (24, 32), dtype=np.uint16), INTR, imu=ImuSamples(gyro, accel)))
    return out


@pytest.mark.parametrize("fmt", ["png", "npy"])
def test_imu_and_frames_round_trip(tmp_path: Path, fmt: str) -> None:
    frames = _frames_with_imu(5)
    with FolderRecorder(tmp_path / "rec", INTR, color_format=fmt) as rec:
        for f in frames:
            rec.write(f)
    assert (tmp_path / "rec" / "imu.csv").read_text().splitlines()[0] == "stream,t_s,x,y,z"
    with FolderSource(tmp_path / "rec") as src:
        assert src.timestamps_s() == [f.timestamp_s for f in frames]
        for want in frames:
            got = src.read()
            np.testing.assert_array_equal(got.color, want.color)
            np.testing.assert_array_equal(got.depth, want.depth)
            assert got.imu is not None
            np.testing.assert_allclose(got.imu.gyro, want.imu.gyro, rtol=1e-6, atol=1e-6)
            np.testing.assert_allclose(got.imu.accel, want.imu.accel, rtol=1e-6, atol=1e-6)
    if fmt == "npy":
        assert (tmp_path / "rec" / "color" / "000000.npy").is_file() and (tmp_path / "rec" / "depth" / "000000.npy").is_file()


def test_a_recording_without_imu_gives_none_and_bad_rows_are_named(tmp_path: Path) -> None:
    frames = [Frame(i, float(i), np.zeros((24, 32, 3), np.uint8), np.zeros((24, 32), np.uint16), INTR) for i in range(2)]
    with FolderRecorder(tmp_path / "plain", INTR) as rec:
        for f in frames:
            rec.write(f)
    assert not (tmp_path / "plain" / "imu.csv").exists()
    with FolderSource(tmp_path / "plain") as src:
        assert src.read().imu is None
    bad = tmp_path / "imu.csv"
    bad.write_text("stream,t_s,x,y,z\ngyro,0.1,0,0,0\nmagnet,0.2,1,2,3\n")
    with pytest.raises(InputError, match=r"imu.csv:3: stream = 'magnet'"):
        ImuLog.load(bad)
    bad.write_text("stream,t_s,x,y,z\naccel,0.1,0,zero,0\n")
    with pytest.raises(InputError, match=r"imu.csv:2: t_s, x, y, z must be numbers"):
        ImuLog.load(bad)
    bad.write_text("t,x\n")
    with pytest.raises(InputError, match=r"imu.csv:1: expected the header"):
        ImuLog.load(bad)


def test_samples_are_split_at_the_frame_times() -> None:
    log = ImuLog(np.array([[0.1, 1, 1, 1], [0.2, 2, 2, 2], [0.3, 3, 3, 3]], float), np.zeros((0, 4)))
    assert len(log.between(-np.inf, 0.2).gyro) == 2 and len(log.between(0.2, 0.3).gyro) == 1
    assert len(log.between(0.3, 9.0)) == 0


# ------------------------------------------------------------------ RealSense playback with motion streams
def _real_rs():
    from tests.test_camera_realsense import _real_rs as real

    return real()


def _record_with_motion(rs, path: Path, n: int, w: int = 640, h: int = 480) -> None:
    """Colour + depth at 30 fps and gyro (7 samples a frame) + accel (1 a frame) through
    librealsense's software device."""
    dev = rs.software_device()
    ds, cs, ms = dev.add_sensor("Depth"), dev.add_sensor("Color"), dev.add_sensor("Motion Module")
    intr = rs.intrinsics()
    intr.width, intr.height, intr.fx, intr.fy, intr.ppx, intr.ppy = w, h, 380.0, 381.0, 318.5, 241.0
    intr.model, intr.coeffs = rs.distortion.none, [0.0] * 5

    def video(kind, uid, bpp, fmt):
        vs = rs.video_stream()
        vs.type, vs.index, vs.uid, vs.width, vs.height, vs.fps, vs.bpp, vs.fmt, vs.intrinsics = \
            kind, 0, uid, w, h, 30, bpp, fmt, intr
        return vs

    def motion(kind, uid, fps):
        m = rs.motion_stream()
        m.type, m.index, m.uid, m.fps, m.fmt = kind, 0, uid, fps, rs.format.motion_xyz32f
        m.intrinsics = rs.motion_device_intrinsic()
        return m

    dp = ds.add_video_stream(video(rs.stream.depth, 0, 2, rs.format.z16))
    cp = cs.add_video_stream(video(rs.stream.color, 1, 3, rs.format.bgr8))
    gp = ms.add_motion_stream(motion(rs.stream.gyro, 2, 200))
    ap = ms.add_motion_stream(motion(rs.stream.accel, 3, 63))
    ds.add_read_only_option(rs.option.depth_units, 0.001)
    ex = rs.extrinsics()
    ex.rotation, ex.translation = [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0], [0.0, 0.0, 0.0]
    dp.register_extrinsics_to(cp, ex)
    recorder = rs.recorder(str(path), dev)
    ds.open(dp)
    cs.open(cp)
    ms.open([gp, ap])
    q = rs.frame_queue(50)
    for s in (ds, cs, ms):
        s.start(q)
    depth, color = np.zeros((h, w), np.uint16), np.zeros((h, w, 3), np.uint8)
    gi = 0
    for i in range(n):
        t = 5000.0 + 33.0 * i
        for k in range(7):
            mf = rs.software_motion_frame()
            v = rs.vector()
            v.x, v.y, v.z = 0.01 * gi, 0.2, 0.3
            mf.data, mf.timestamp, mf.domain, mf.frame_number = v, t - 33.0 + 5.0 * k, rs.timestamp_domain.hardware_clock, gi
            mf.profile = gp.as_motion_stream_profile()
            ms.on_motion_frame(mf)
            gi += 1
        mf = rs.software_motion_frame()
        v = rs.vector()
        v.x, v.y, v.z = 0.0, -9.8, 0.1 * i
        mf.data, mf.timestamp, mf.domain, mf.frame_number = v, t - 10.0, rs.timestamp_domain.hardware_clock, i
        mf.profile = ap.as_motion_stream_profile()
        ms.on_motion_frame(mf)
        depth[:] = 700 + i
        color[:] = (i * 10, 5, 200)
        for sensor, prof, pix, bpp in ((ds, dp, depth, 2), (cs, cp, color, 3)):
            f = rs.software_video_frame()
            f.pixels, f.stride, f.bpp = pix, w * bpp, bpp
            f.timestamp, f.domain, f.frame_number = t, rs.timestamp_domain.hardware_clock, i
            f.profile = prof.as_video_stream_profile()
            sensor.on_video_frame(f)
        time.sleep(0.02)
    for s in (ds, cs, ms):
        s.stop()
        s.close()
    del recorder


def test_bag_playback_delivers_the_motion_samples_of_each_frame(tmp_path: Path) -> None:
    rs = _real_rs()
    path = tmp_path / "imu.db3"
    try:
        _record_with_motion(rs, path, 8)
    except RuntimeError as exc:
        if "db3" not in str(exc):
            raise
        path = tmp_path / "imu.bag"
        _record_with_motion(rs, path, 8)
    src = RealSenseSource(bag_path=path)
    frames = []
    with src:
        assert src.imu_status == "from the recording"
        try:
            for _ in range(20):
                f = src.read(0.5)
                frames.append((f.timestamp_s, f.imu))
        except Exception:  # noqa: BLE001 - the end of the recording
            pass
    assert len(frames) >= 5
    prev = -np.inf
    seen = 0
    for t, imu in frames:
        assert imu is not None
        for arr in (imu.gyro, imu.accel):
            assert np.all(arr[:, 0] <= t + 1e-9) and np.all(arr[:, 0] > prev - 1e-9)  # since the last frame
        if len(imu.accel):
            i = round((t - 5.0) / 0.033)
            assert imu.accel[-1, 3] == pytest.approx(0.1 * i, abs=1e-5)  # this frame's accelerometer sample
        seen += len(imu.gyro)
        prev = t
    # one pipeline passes at least the newest gyro sample a frameset (see the module doc); the
    # playback's first frameset can come before its first motion frame (seen on a loaded host)
    assert seen >= len(frames) - 1


def test_without_motion_streams_a_live_mock_gives_none() -> None:
    from tests.test_camera_realsense import _mock_rs, _sets

    rs, _ = _mock_rs(_sets(2))
    with RealSenseSource(rs_module=rs) as src:
        assert src.read(0.1).imu is None
