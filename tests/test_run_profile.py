"""`prosthand profile --recording`: the real-camera code path (folder recording, the real
ONNX detector, phase-locked loop, emulated hand on a pty) and its JSON keys."""

from __future__ import annotations

import json

import pytest

from rt.cli import main
from rt.runtime.clock import SimClock
from rt.sim.camera import SimCamera
from rt.sim.world import SimWorld

KEYS = {"host", "source", "rate_hz", "frames", "budget_ms", "deadline_misses", "skipped_slots", "frame_ms",
        "per_stage", "frame_to_command_ms", "detector", "hand_bus", "startup", "jitter", "histogram_png"}


def test_profile_on_a_folder_recording(tmp_path, capsys):
    from rt.camera.recorder import record

    world = SimWorld(seed=2)
    world.new_trial(0, 0.0)
    rec = tmp_path / "rec"
    assert record(SimCamera(world, SimClock()), rec, 60) == 60
    out = tmp_path / "prof"
    code = main(["profile", "--recording", str(rec), "--frames", "45", "--report", str(out), "--json"])
    assert code == 0
    doc = json.loads(capsys.readouterr().out.splitlines()[-1])
    assert KEYS <= set(doc)
    assert doc["source"] == f"recording:{rec}"
    assert doc["frames"] >= 40
    assert doc["host"]["cores"] >= 1 and doc["host"]["cpu_model"]
    assert doc["detector"]["runs"] >= 1 and doc["detector"]["simulated"] is False
    assert doc["frame_to_command_ms"]["n"] > 0  # the hand got commands (semi-fist in INTENT)
    # frame-to-command in its parts adds up, per command, to the whole
    path = doc["hand_bus"]["command_path_ms"]
    assert path["to_post"]["n"] == path["bus_wait"]["n"] == path["write"]["n"] == doc["frame_to_command_ms"]["n"]
    parts = sum(path[k]["mean_ms"] for k in ("to_post", "bus_wait", "write"))
    assert parts == pytest.approx(doc["frame_to_command_ms"]["mean_ms"], abs=0.01)
    assert path["write"]["p50_ms"] > 0 and doc["command_data_age_ms"]["n"] > 0
    assert (out / "latency.png").exists() and json.loads((out / "profile.json").read_text())["frames"] == doc["frames"]
    assert set(doc["per_stage"]) >= {"acquire", "objects", "marker", "intent", "control", "command"}


def test_profile_rejects_bad_input(capsys, tmp_path):
    assert main(["profile", "--frames", "3"]) == 1
    assert "--frames 3" in capsys.readouterr().err
    assert main(["profile", "--recording", str(tmp_path / "missing")]) == 1
    assert "no such file" in capsys.readouterr().err
