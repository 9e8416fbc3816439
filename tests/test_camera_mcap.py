"""MCAP camera recordings: McapFrameWriter -> McapSource round trips (png exact, jpeg close,
depth exact, index / timestamp / domain kept), the factory, `prosthand record --out FILE.mcap`,
`library build --recording FILE.mcap`, and clear errors for files that are not camera MCAPs."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from rt.camera.base import Frame, Intrinsics
from rt.camera.mcap_recorder import McapFrameWriter
from rt.camera.mcap_source import McapSource
from rt.camera.open import open_camera, open_recording, recording_kind
from rt.cli import main
from rt.errors import CameraEndOfStream, CameraError, InputError

pytest.importorskip("mcap", reason="mcap is a project dependency (pyproject.toml); CI installs it")

INTR = Intrinsics(width=64, height=48, fx=50.5, fy=51.0, ppx=31.5, ppy=23.25, depth_scale=0.0005,
                  coeffs=(0.1, -0.02, 0.001, 0.0, 0.003))


def _frames(n: int, skip: tuple[int, ...] = ()) -> list[Frame]:
    rng = np.random.default_rng(1)
    out = []
    for i in range(n + len(skip)):
        if i in skip:
            continue
        color = np.zeros((48, 64, 3), np.uint8)
        color[..., 0] = np.arange(64, dtype=np.uint8) * 3  # smooth: jpeg stays close
        color[..., 1] = (np.arange(48, dtype=np.uint8) * 4)[:, None]
        color[..., 2] = 40 + i
        out.append(Frame(i, 100.0 + i / 30.0, color, rng.integers(0, 65536, (48, 64), dtype=np.uint16), INTR,
                         host_time_s=5.0 + i, timestamp_domain="hardware_clock"))
    return out


def _write(path: Path, frames: list[Frame], **kw) -> None:
    with McapFrameWriter(path, INTR, **kw) as rec:
        for f in frames:
            rec.write(f)


def _read_all(src) -> list[Frame]:
    out = []
    with src:
        while True:
            try:
                f = src.read()
            except CameraEndOfStream:
                return out
            out.append(Frame(f.index, f.timestamp_s, f.color.copy(), f.depth.copy(), f.intrinsics, f.host_time_s,
                             f.timestamp_domain))


def test_png_round_trip_is_exact_and_keeps_the_frame_fields(tmp_path):
    frames = _frames(7, skip=(3,))
    _write(tmp_path / "a.mcap", frames, color_format="png")
    src = McapSource(tmp_path / "a.mcap")
    back = _read_all(src)
    assert len(back) == len(frames) == 7
    for a, b in zip(frames, back, strict=True):
        assert np.array_equal(a.color, b.color) and np.array_equal(a.depth, b.depth)
        assert (b.index, b.timestamp_domain) == (a.index, "hardware_clock")
        assert b.timestamp_s == pytest.approx(a.timestamp_s)
    assert back[0].intrinsics == INTR  # K, distortion and the depth scale survive
    assert src.unpaired == 0


def test_jpeg_is_close_depth_exact_loop_and_len(tmp_path):
    frames = _frames(4)
    _write(tmp_path / "b.mcap", frames)  # jpg by default
    src = McapSource(tmp_path / "b.mcap", loop=True, ring_size=2)
    src.open()
    assert len(src) == 4
    got = [src.read() for _ in range(6)]  # loops after the 4th
    assert [f.index for f in got] == [0, 1, 2, 3, 0, 1]
    assert np.array_equal(got[4].depth, frames[0].depth)
    assert np.abs(got[4].color.astype(int) - frames[0].color).mean() < 3
    src.close()
    with pytest.raises(CameraError, match="before open"):
        src.read()


def test_factory_picks_mcap_by_suffix_and_source(tmp_path):
    _write(tmp_path / "c.mcap", _frames(2))
    assert recording_kind(tmp_path / "c.mcap") == "mcap" and recording_kind(tmp_path) == "folder"
    assert recording_kind("x.bag") == "bag"
    assert isinstance(open_recording(tmp_path / "c.mcap"), McapSource)
    assert isinstance(open_camera({"source": "mcap", "path": str(tmp_path / "c.mcap")}), McapSource)
    assert isinstance(open_camera({"source": "auto", "path": str(tmp_path / "c.mcap")}, rs_module=_NoRs()), McapSource)
    assert len(_read_all(open_recording(tmp_path / "c.mcap"))) == 2


class _NoRs:
    """A pyrealsense2 with no device connected (the auto source then reads camera.path)."""

    camera_info = type("camera_info", (), {"name": 0, "serial_number": 1, "firmware_version": 2})

    class context:  # noqa: N801 - pyrealsense2's name
        def query_devices(self):
            return []


def test_files_that_are_not_camera_mcaps_are_named(tmp_path):
    with pytest.raises(CameraError, match="not found"):
        McapSource(tmp_path / "none.mcap").open()
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all" * 10)
    with pytest.raises(InputError, match=r"junk\.mcap: not a readable MCAP file"):
        McapSource(junk).open()
    from rt.camera.mcap_format import McapOut

    other = tmp_path / "other.mcap"
    out = McapOut(other)
    out.json_channel("/control", {"title": "x", "type": "object"})
    out.write("/control", b"{}", 1)
    out.finish()
    with pytest.raises(InputError, match=r"no /camera/color, /camera/depth, /camera/calibration channel .*/control"):
        McapSource(other).open()
    _write(tmp_path / "d.mcap", _frames(1))
    with pytest.raises(InputError, match="recording file exists"):
        _write(tmp_path / "d.mcap", _frames(1))
    with pytest.raises(InputError, match="color_format"):
        McapFrameWriter(tmp_path / "e.mcap", INTR, color_format="bmp")


def test_record_cli_writes_mcap_by_suffix(tmp_path, capsys):
    out = tmp_path / "sim.mcap"
    assert main(["record", "--out", str(out), "--source", "sim", "--frames", "4"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["format"] == "mcap" and summary["frames"] == 4 and summary["out"] == str(out)
    back = _read_all(open_recording(out))
    assert len(back) == 4 and back[0].intrinsics.to_dict() == summary["intrinsics"]
    for f in back:  # the SIL camera's frame k at k / fps (simulated time)
        assert f.timestamp_s == pytest.approx(f.index / 30, abs=1e-6)
    # --format folder overrides the suffix; an existing file needs --overwrite
    assert main(["record", "--out", str(tmp_path / "f.mcap"), "--format", "folder", "--source", "sim",
                 "--frames", "2"]) == 0
    assert json.loads(capsys.readouterr().out)["format"] == "folder" and (tmp_path / "f.mcap" / "frames.jsonl").is_file()
    assert main(["record", "--out", str(out), "--source", "sim", "--frames", "2"]) == 1
    assert "recording file exists" in capsys.readouterr().err
    assert main(["record", "--out", str(out), "--source", "sim", "--frames", "2", "--overwrite"]) == 0


def test_library_build_reads_an_mcap_recording_like_a_folder(tmp_path):
    """The same grasp as a folder and as an MCAP file (png colour) gives the same demonstration."""
    from test_gesture_recording import INTR as GINTR
    from test_gesture_recording import N, ScriptedDetector, ScriptedPipeline, _write_recording

    from rt.camera.folder import FolderSource
    from rt.gesture.recording import demonstration_from_recording
    from rt.perception.objects import estimate_object

    folder = tmp_path / "grasp"
    _write_recording(folder)
    mcap = tmp_path / "grasp.mcap"
    with McapFrameWriter(mcap, GINTR, color_format="png") as rec:
        src = FolderSource(folder)
        for f in _read_all(src):
            rec.write(f)
    depth = np.full((120, 160), 1200, np.uint16)
    depth[50:90, 60:100] = 500
    truth = estimate_object(depth, GINTR, (60.0, 50.0, 100.0, 90.0)).position
    a = demonstration_from_recording(folder, ScriptedPipeline(truth), ScriptedDetector())
    b = demonstration_from_recording(mcap, ScriptedPipeline(truth), ScriptedDetector(), source_factory=open_recording)
    assert b.n_frames == a.n_frames == N - 1 and b.class_name == a.class_name == "cup"
    assert np.array_equal(a.t, b.t) and np.array_equal(a.alpha_rad, b.alpha_rad) and np.array_equal(a.obj, b.obj)


def test_library_build_cli_runs_the_real_models_on_an_mcap(tmp_path, capsys):
    from test_gesture_recording import INTR as GINTR

    from rt.errors import ModelError
    from rt.perception.detector import Detector
    from rt.perception.hand_pipeline import HandPipeline

    try:
        Detector()
        HandPipeline()
    except ModelError as exc:
        if os.environ.get("REQUIRE_SHARED_DATA") == "1":
            pytest.fail(f"the shipped ONNX models must load under REQUIRE_SHARED_DATA=1 (they are in models_onnx/): {exc}")
        pytest.skip(f"shipped ONNX models not available: {exc}")
    mcap = tmp_path / "grasp04.mcap"
    with McapFrameWriter(mcap, GINTR) as rec:
        for k in range(12):
            rec.write(Frame(k, k / 30, np.full((120, 160, 3), 90, np.uint8), np.full((120, 160), 800, np.uint16), GINTR))
    code = main(["library", "build", "--recording", str(mcap), "--out", str(tmp_path / "lib.json")])
    err = capsys.readouterr().err
    # every frame was read and run through the real palm detector, which finds no hand in grey
    assert code == 1 and "grasp04.mcap: the hand was found" in err and len(err.strip().splitlines()) == 1
