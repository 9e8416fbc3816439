"""`prosthand sim record`: a folder recording of the SIL world (colour, depth, intrinsics,
IMU, the trials' ground truth), and its replay at the recorded rate by the hardware rig."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rt.camera.folder import FolderSource
from rt.cli import main
from rt.config import load_config
from rt.sim.recording import SimSceneSource
from rt.sim.world import SimWorld


def test_sim_record_writes_a_replayable_recording_with_imu(tmp_path: Path, capsys) -> None:
    out = tmp_path / "rec"
    assert main(["sim", "record", "--out", str(out), "--seconds", "0.5", "--rate", "60", "--seed", "4",
                 "--format", "png"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["rate_hz"] == 60 and summary["seed"] == 4 and summary["trials"] == 1
    assert summary["frames"] == 30 and "SIMULATED" in summary["source"]
    assert summary["imu_samples"] >= 115  # ~0.48 s of gyro (200 Hz) and accelerometer (62.5 Hz) samples
    trials = [json.loads(x) for x in (out / "sim_trials.jsonl").read_text().splitlines()]
    assert trials[0]["index"] == 0 and trials[0]["intended_class"] and len(trials[0]["objects"]) == 3
    world = SimWorld.from_config(load_config(None), seed=4)
    world.new_trial(0, 0.0)
    with FolderSource(out) as src:
        frames = []
        for _ in range(len(src)):
            f = src.read()
            frames.append((f.index, f.timestamp_s, f.imu, f.depth.copy()))
    t_prev = -np.inf
    for index, t, imu, _ in frames:
        assert t == pytest.approx(index / 60, abs=1e-6)  # frame k at k / rate (a dropped index is a gap)
        assert imu is not None and np.all(imu.gyro[:, 0] > t_prev) and np.all(imu.gyro[:, 0] <= t + 1e-9)
        t_prev = t
    _, depth = world.render(frames[0][1], frames[0][0])
    assert np.array_equal(depth, frames[0][3])  # the world's frame, bit for bit
    g = world.imu_between(frames[0][1], frames[1][1]).gyro
    np.testing.assert_allclose(frames[1][2].gyro, g, rtol=1e-6, atol=1e-6)  # and its IMU


def test_sim_record_chains_trials_and_refuses_bad_input(tmp_path: Path, capsys) -> None:
    world = SimWorld(seed=1, hold_s=0.0)
    src = SimSceneSource(world, fps=30)
    src.open()
    first_end = src.trials[0]["start_time_s"] + src.trials[0]["end_s"]
    t = 0.0
    while len(src.trials) < 2:
        t = src.read().timestamp_s
        assert t < first_end + 0.1
    assert src.trials[1]["start_time_s"] == pytest.approx(t) and t >= first_end
    assert world.trial.index == 1
    src.close()
    assert main(["sim", "record", "--out", str(tmp_path / "x"), "--seconds", "0"]) == 1
    assert "--seconds 0" in capsys.readouterr().err


class _Clock:
    simulated = False

    def __init__(self) -> None:
        self.t = 5_000_000_000

    def now_ns(self) -> int:
        return self.t


def test_a_recording_is_published_at_its_recorded_rate(tmp_path: Path) -> None:
    """The hardware rig holds each frame of a recording until first arrival + (its timestamp
    - the first frame's), whatever the loop rate: a 30 Hz recording under a 90 Hz loop."""
    from rt.camera.base import Frame, Intrinsics
    from rt.rigs.hardware import HardwareRig

    rig = HardwareRig(load_config(None), rate_hz=90, recording=str(tmp_path))
    rig.clock = _Clock()
    intr = Intrinsics(8, 6, 5.0, 5.0, 3.5, 2.5)

    def frame(i: int, t: float) -> Frame:
        return Frame(i, t, np.zeros((6, 8, 3), np.uint8), np.zeros((6, 8), np.uint16), intr)

    assert rig.next_capture_ns(-1) is None  # read ahead, held until its time
    t0 = rig.clock.t
    assert rig.publish_at_ns(frame(0, 100.0)) == t0
    rig.clock.t += 3_000_000  # later reads do not move the grid
    assert rig.publish_at_ns(frame(1, 100.0 + 1 / 30)) == t0 + 33_333_333
    assert rig.publish_at_ns(frame(3, 100.1)) == t0 + 100_000_000  # a dropped frame is a gap
    live = HardwareRig(load_config(None), rate_hz=90, recording=None)
    assert live.publish_at_ns(frame(0, 1.0)) is None  # a live camera publishes on arrival


def test_profile_replays_a_30_hz_recording_under_a_90_hz_loop(tmp_path: Path, capsys) -> None:
    out = tmp_path / "rec30"
    assert main(["sim", "record", "--out", str(out), "--seconds", "3", "--rate", "30", "--seed", "2"]) == 0
    capsys.readouterr()
    assert main(["profile", "--recording", str(out), "--rate", "90", "--frames", "150", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out.splitlines()[-1])
    assert doc["detector"]["simulated"] is False and doc["detector"]["runs"] >= 1
    assert doc["frames"] >= 140
    assert doc["head"]["imu"] and doc["head"]["imu_frames"] >= 40  # the recording's IMU reached the grabber
    assert doc["cpu"]["process_cpu_ms_per_frame"] > 0 and doc["detector"]["cpu_ms"]["n"] >= 1
    # a new camera frame every third tick: at least half of the ticks find none (at the loop
    # rate, nearly none would); the recording's 3 s are not used up by 150 ticks at 90 Hz
    assert doc["frames_without_new_camera_frame"] >= 0.5 * doc["frames"]
