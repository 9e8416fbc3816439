"""``--recording``: a real folder recording, real object estimation and angle kernel; the hand
pipeline and detector are scripted stand-ins (the real ONNX models find no hand in a
synthetic image) -- except in the CLI test, which runs the real models."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from rt.camera.base import Frame, Intrinsics
from rt.camera.recorder import FolderRecorder
from rt.errors import InputError
from rt.gesture.build import build_entries
from rt.gesture.recording import demonstration_from_recording
from rt.perception.detector import Detection
from rt.perception.objects import estimate_object

INTR = Intrinsics(160, 120, 150.0, 150.0, 80.0, 60.0, 0.001)
OBJ_BOX = (60.0, 50.0, 100.0, 90.0)  # pixels of a flat object face at z = 0.5 m
N = 50


def _write_recording(path, n: int = N) -> None:
    with FolderRecorder(path, INTR) as rec:
        for k in range(n):
            depth = np.full((120, 160), 1200, np.uint16)  # table/background 1.2 m
            depth[50:90, 60:100] = 500
            color = np.full((120, 160, 3), 90, np.uint8)
            rec.write(Frame(k, k / 30.0, color, depth, INTR))


def _hand_keypoints(theta: float) -> np.ndarray:
    """A right hand, palm in the camera's x-y plane, fingers flexed by theta (palm side = -z)."""
    kp = np.zeros((21, 3))
    mcps = {5: (0.03, -0.08), 9: (0.01, -0.085), 13: (-0.01, -0.08), 17: (-0.03, -0.075)}
    n = np.array([0.0, 0.0, -1.0])
    for m, (x, y) in mcps.items():
        base = np.array([x, y, 0.0])
        f = base / np.linalg.norm(base)
        tip = base + 0.07 * (np.cos(theta) * f + np.sin(theta) * n)
        for i, s in enumerate((0.33, 0.66, 1.0), start=1):
            kp[m + i] = base + s * (tip - base)
        kp[m] = base
    kp[1], kp[2] = [0.025, -0.02, 0.0], [0.045, -0.035, 0.0]
    thumb = kp[2] + 0.04 * (np.cos(theta / 2) * np.array([0.6, -0.8, 0]) + np.sin(theta / 2) * n)
    kp[3], kp[4] = (kp[2] + thumb) / 2, thumb
    return kp


@dataclass
class _Hand:
    present: bool
    handedness: str
    world_kp: np.ndarray
    wrist_xyz: np.ndarray | None


class ScriptedPipeline:
    """Stands in for HandPipeline: a wrist approaching the object, fingers closing with D."""

    def __init__(self, obj: np.ndarray) -> None:
        self.k = 0
        self.obj = obj

    def process(self, bgr, depth=None, intrinsics=None):
        k, self.k = self.k, self.k + 1
        tau = np.clip((k - 8) / 30, 0, 1)
        s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
        d = 0.42 - 0.34 * s
        if k == 20:
            return _Hand(False, "", np.full((21, 3), np.nan), None)  # tracking lost in one frame
        wrist = self.obj + d * np.array([0.6, 0.48, -0.64])
        return _Hand(True, "right", _hand_keypoints(np.radians(10 + 60 * s)), wrist)


class ScriptedDetector:
    def detect(self, bgr):
        return [Detection(41, "cup", 0.9, OBJ_BOX), Detection(46, "banana", 0.8, (0.0, 0.0, 20.0, 20.0))]


def test_recording_to_demonstration_and_entry(tmp_path):
    rec = tmp_path / "grasp01"
    _write_recording(rec)
    depth = np.full((120, 160), 1200, np.uint16)
    depth[50:90, 60:100] = 500
    truth = estimate_object(depth, INTR, OBJ_BOX).position  # the real estimator on one frame
    assert abs(truth[2] - 0.5) < 0.02
    demo = demonstration_from_recording(rec, ScriptedPipeline(truth), ScriptedDetector())
    assert demo.class_name == "cup" and demo.hand == "right"
    assert demo.n_frames == N - 1  # the frame without a hand is dropped
    assert np.allclose(demo.obj, truth, atol=1e-6)  # static object: median of identical estimates
    assert demo.cloud_m is not None and demo.cloud_m.shape[0] >= 4
    assert len(demo.sha256) == 64 and demo.extra["recording"] is True
    # real alpha kernel: fingers flex from about 10 to 70 deg as the hand closes in
    assert np.degrees(demo.alpha_rad[0, :4]) == pytest.approx([10] * 4, abs=2)
    assert np.degrees(demo.alpha_rad[-1, :4]) == pytest.approx([70] * 4, abs=2)
    entry = build_entries([demo])[0]
    assert entry.class_name == "cup" and min(entry.fit["r2"][:4]) > 0.98


def test_recording_with_class_filter_and_errors(tmp_path):
    rec = tmp_path / "grasp02"
    _write_recording(rec)
    with pytest.raises(InputError, match="no 'bottle' object detected"):
        demonstration_from_recording(rec, ScriptedPipeline(np.zeros(3)), ScriptedDetector(), class_name="bottle")

    class NoHand:
        def process(self, *a, **k):
            return _Hand(False, "", np.zeros((21, 3)), None)

    with pytest.raises(InputError, match="hand was found .* in only 0 frames"):
        demonstration_from_recording(rec, NoHand(), ScriptedDetector())


def test_cli_recording_runs_the_real_models(tmp_path, capsys):
    from rt.cli import main
    from rt.perception.detector import Detector
    from rt.perception.hand_pipeline import HandPipeline

    # the models ship in models_onnx/ (hash-checked against the manifest): a missing file or
    # a hash mismatch is a ModelError here, a failure, never a skip
    Detector()
    HandPipeline()

    rec = tmp_path / "grasp03"
    _write_recording(rec, 12)
    code = main(["library", "build", "--recording", str(rec), "--out", str(tmp_path / "lib.json")])
    err = capsys.readouterr().err
    # the real palm detector finds no hand in a flat grey image: a clear one-line error
    assert code == 1 and "grasp03: the hand was found" in err and len(err.strip().splitlines()) == 1
