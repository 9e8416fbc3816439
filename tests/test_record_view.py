"""`prosthand run --view-save FILE.rrd`: the Rerun listener writes the session's image, 3D
scene (objects, wrist path, the estimator's line) and time series; the file is loaded back
with the Rerun SDK's own reader and its entities checked. Without a display or without
rerun-sdk, --view is one clear line."""

from __future__ import annotations

import json
import sys

import pytest

from rt.cli import main


def test_view_save_writes_an_rrd_with_the_scene(tmp_path, capsys):
    pytest.importorskip("rerun", reason="rerun-sdk is the optional 'view' extra")
    from rerun.chunk import RrdReader

    path = tmp_path / "session.rrd"
    code = main(["run", "--sim", "--fast", "--trials", "1", "--seed", "3", "--view-save", str(path), "--json",
                 "--no-progress"])
    assert code == 0
    report = json.loads(capsys.readouterr().out.splitlines()[-1])
    view = report["view"]
    assert view["file"] == str(path) and view["dropped"] == 0 and view["images"] > 10
    rows: dict[str, int] = {}
    timelines: set[str] = set()
    for chunk in RrdReader(path).stream():
        rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
        timelines.update(chunk.timeline_names)
    for entity in ("/world", "/world/camera", "/world/camera/image", "/world/camera/depth",
                   "/world/camera/image/detections", "/world/objects", "/world/wrist", "/world/wrist_path",
                   "/world/intent/line", "/plots/command", "/plots/angles", "/plots/forces", "/plots/d_m",
                   "/plots/gesture", "/events", "/trials"):
        assert rows.get(entity, 0) > 0, f"no {entity} in the .rrd"
    assert rows["/world/camera/image"] == view["images"]
    assert rows["/trials"] == 2  # the trial's begin and end
    assert {"session", "frame"} <= timelines
    schema = str(RrdReader(path).store().schema())
    assert "rerun.archetypes.Boxes3D" in schema and "rerun.archetypes.EncodedImage" in schema
    assert "rerun.archetypes.Pinhole" in schema and "rerun.archetypes.LineStrips3D" in schema


def test_view_needs_a_display_and_the_package(tmp_path, capsys, monkeypatch):
    pytest.importorskip("rerun", reason="rerun-sdk is the optional 'view' extra")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["run", "--sim", "--fast", "--trials", "1", "--view"]) == 1
    err = capsys.readouterr().err.strip()
    assert "--view: no display" in err and "--view-save" in err and err.count("\n") == 0
    assert main(["run", "--sim", "--fast", "--trials", "1", "--view-save", str(tmp_path / "x.mcap")]) == 1
    assert "must end in .rrd" in capsys.readouterr().err
    monkeypatch.setitem(sys.modules, "rerun", None)  # rerun-sdk not installed
    assert main(["run", "--sim", "--fast", "--trials", "1", "--view-save", str(tmp_path / "x.rrd")]) == 1
    err = capsys.readouterr().err
    assert "pip install 'prosthand[view]'" in err and not (tmp_path / "x.rrd").exists()
