"""``prosthand record`` and ``prosthand camera list``: record a folder source and the SIL
camera into a new folder and read it back; one-line errors without a device."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import rt.camera.realsense as realsense
import rt.commands.camera as camera_cmd
from rt.camera.base import Frame, Intrinsics
from rt.camera.folder import FolderSource
from rt.camera.recorder import FolderRecorder
from rt.cli import main
from rt.errors import CameraEndOfStream

INTR = Intrinsics(width=64, height=48, fx=50.5, fy=51.0, ppx=31.5, ppy=23.25, depth_scale=0.0005)


def _source_folder(path: Path, indices: list[int]) -> list[Frame]:
    rng = np.random.default_rng(0)
    frames = []
    with FolderRecorder(path, INTR) as rec:
        for i in indices:
            f = Frame(i, 10.0 + i / 30.0, rng.integers(0, 256, (48, 64, 3), dtype=np.uint8),
                      rng.integers(0, 65536, (48, 64), dtype=np.uint16), INTR, host_time_s=1.0 + i,
                      timestamp_domain="hardware_clock")
            rec.write(f)
            frames.append(f)
    return frames


def _config(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "cfg.toml"
    p.write_text(text)
    return p


def _read_all(path: Path) -> list[Frame]:
    out = []
    with FolderSource(path, ring_size=64) as src:
        while True:
            try:
                out.append(src.read())
            except CameraEndOfStream:
                return out


def test_record_a_folder_source_and_read_it_back(tmp_path: Path, capsys) -> None:
    frames = _source_folder(tmp_path / "src", [0, 1, 2, 4, 5, 6])  # index 3 missing: one dropped
    cfg = _config(tmp_path, f'[camera]\nsource = "folder"\npath = "{tmp_path / "src"}"\n')
    out = tmp_path / "out"
    assert main(["record", "--out", str(out), "--frames", "5", "--config", str(cfg)]) == 0
    cap = capsys.readouterr()
    summary = json.loads(cap.out)
    assert set(summary) == {"out", "format", "frames", "dropped", "intrinsics", "duration_s", "source", "interrupted"}
    assert summary["format"] == "folder"
    assert summary["out"] == str(out) and summary["frames"] == 5 and summary["dropped"] == 1
    assert summary["intrinsics"] == INTR.to_dict()
    assert summary["duration_s"] == pytest.approx(5 / 30.0)
    assert "5 frames" in cap.err  # progress on stderr
    back = _read_all(out)
    assert len(back) == 5
    for a, b in zip(frames[:5], back, strict=True):
        assert np.array_equal(a.color, b.color) and np.array_equal(a.depth, b.depth)
        assert b.timestamp_s == pytest.approx(a.timestamp_s) and b.index == a.index
        assert b.timestamp_domain == "hardware_clock"
    assert back[0].intrinsics == INTR


def test_record_stops_after_seconds_and_at_the_end(tmp_path: Path, capsys) -> None:
    _source_folder(tmp_path / "src", list(range(10)))
    cfg = _config(tmp_path, f'[camera]\nsource = "folder"\npath = "{tmp_path / "src"}"\n')
    assert main(["record", "--out", str(tmp_path / "a"), "--seconds", "0.1", "--config", str(cfg)]) == 0
    assert json.loads(capsys.readouterr().out)["frames"] == 3  # t = 0, 1/30, 2/30
    assert main(["record", "--out", str(tmp_path / "b"), "--config", str(cfg)]) == 0  # until the end
    assert json.loads(capsys.readouterr().out)["frames"] == 10
    assert len(_read_all(tmp_path / "b")) == 10


def test_record_the_sil_camera(tmp_path: Path, capsys) -> None:
    from rt.sim.world import SimWorld

    out = tmp_path / "sim"
    assert main(["record", "--out", str(out), "--source", "sim", "--frames", "3"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["frames"] == 3 and "SIL" in summary["source"]
    world = SimWorld()
    assert summary["intrinsics"] == world.intrinsics.to_dict()
    back = _read_all(out)
    for f in back:  # frame k at k / fps, simulated time; a sensor-dropped index is a gap
        assert f.timestamp_s == pytest.approx(f.index / 30, abs=1e-6)
    assert summary["dropped"] == back[-1].index - back[0].index - 2
    assert back[0].depth.dtype == np.uint16 and (back[0].depth > 0).mean() > 0.5  # a rendered table scene
    world.new_trial(0, 0.0)
    color, depth = world.render(back[0].timestamp_s, back[0].index)
    assert np.array_equal(depth, back[0].depth)  # the recording is the world's frame, bit for bit


def _fake_rs(devices: list[dict[str, str]]):
    info = SimpleNamespace(name="name", serial_number="serial", firmware_version="fw", usb_type_descriptor="usb")

    class Device:
        def __init__(self, d):
            self.d = d

        def get_info(self, key):
            if key not in self.d:
                raise RuntimeError("not supported")
            return self.d[key]

    return SimpleNamespace(__version__="2.59.1", camera_info=info,
                           context=lambda: SimpleNamespace(query_devices=lambda: [Device(d) for d in devices]),
                           pipeline=lambda: None, config=lambda: None)


def test_record_without_a_device_is_one_clear_line(tmp_path: Path, capsys, monkeypatch) -> None:
    monkeypatch.setattr(realsense, "import_pyrealsense2", lambda: _fake_rs([]))
    assert main(["record", "--out", str(tmp_path / "x"), "--source", "realsense", "--frames", "3"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0
    assert err.startswith("prosthand record: error: no RealSense device found; connect a D455")
    assert "--source sim" in err
    assert not (tmp_path / "x").exists()  # nothing written


def test_record_errors(tmp_path: Path, capsys) -> None:
    assert main(["record", "--out", str(tmp_path / "x"), "--source", "bag", "--bag", str(tmp_path / "no.bag")]) == 1
    assert "RealSense recording not found" in capsys.readouterr().err
    assert main(["record", "--out", str(tmp_path / "x"), "--source", "sim", "--bag", "a.bag"]) == 1
    assert "only used with --source bag" in capsys.readouterr().err
    _source_folder(tmp_path / "src", [0, 1])
    cfg = _config(tmp_path, f'[camera]\nsource = "folder"\npath = "{tmp_path / "src"}"\n')
    assert main(["record", "--out", str(tmp_path / "src"), "--config", str(cfg)]) == 1
    assert "not empty" in capsys.readouterr().err
    assert main(["record", "--out", str(tmp_path / "y"), "--frames", "0", "--config", str(cfg)]) == 1
    assert "--frames 0" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["record", "--out", "z", "--frames", "3", "--seconds", "1"])  # one stop condition


def test_camera_list(capsys, monkeypatch) -> None:
    d455 = {"name": "Intel RealSense D455", "serial": "123456789012", "fw": "5.16.0.1", "usb": "3.2"}
    monkeypatch.setattr(camera_cmd, "import_pyrealsense2", lambda: _fake_rs([d455, {"name": "D455", "serial": "9"}]))
    assert main(["camera", "list"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines == ["123456789012  Intel RealSense D455  firmware 5.16.0.1  USB 3.2", "9  D455  firmware ?  USB ?"]
    assert main(["camera", "list", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["devices"][0] == {"serial": "123456789012", "name": "Intel RealSense D455", "firmware": "5.16.0.1",
                                  "usb_type": "3.2"}
    assert data["pyrealsense2"] == "2.59.1" and data["error"] is None
    monkeypatch.setattr(camera_cmd, "import_pyrealsense2", lambda: _fake_rs([]))
    assert main(["camera", "list"]) == 0
    assert capsys.readouterr().out.strip() == "no RealSense device connected"

    def broken():
        raise realsense.CameraError("pyrealsense2 cannot be imported (libusb); install it")

    monkeypatch.setattr(camera_cmd, "import_pyrealsense2", broken)
    assert main(["camera", "list", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["devices"] == [] and "libusb" in data["error"]


def test_record_a_realsense_recording_through_real_pyrealsense2(tmp_path: Path, capsys) -> None:
    from tests.test_camera_realsense import _make_recording, _real_rs

    rs = _real_rs()
    bag = tmp_path / "rec.db3"  # librealsense 2.59 records ROS 2 bags
    try:
        _make_recording(rs, bag, 6)
    except RuntimeError as exc:
        if "db3" not in str(exc):
            raise
        bag = tmp_path / "rec.bag"
        _make_recording(rs, bag, 6)
    out = tmp_path / "out"
    assert main(["record", "--out", str(out), "--bag", str(bag)]) == 0  # --bag alone selects the bag source
    summary = json.loads(capsys.readouterr().out)
    # librealsense's syncer may pair the first or last of the 6 recorded framesets late (seen once
    # under load): at least 4 come through, each checked below
    assert summary["frames"] >= 4 and summary["intrinsics"]["fx"] == pytest.approx(380.0)
    assert "RealSense recording" in summary["source"]
    back = _read_all(out)
    assert len(back) == summary["frames"]
    for f in back:
        i = round((f.timestamp_s - 5.0) / 0.033)
        assert int(f.color[0, 0, 0]) == 10 * i and int(f.depth[240, 320]) == 700 + i
        assert f.timestamp_domain == "hardware_clock"
