"""Cold start in real time: the loop commands the hand, and the detector detects (objects
estimated by the numpy reference), while the detector path still compiles in the warm-up
children; the compiled kernels take over once they are ready."""

from __future__ import annotations

import json
import multiprocessing
import time

import pytest

from rt.cli import main
from rt.perception.detector_path import DetectorPath
from rt.runtime import warmup


def test_hand_is_commanded_and_objects_detected_before_the_detector_path_is_compiled(monkeypatch: pytest.MonkeyPatch, tmp_path) -> None:
    # a stand-in for the detector path's compile (the real children only compile what an
    # empty cache lacks, and this test's cache is warm): a child that runs until the detector
    # has given its first objects, plus 1 s
    detected = multiprocessing.Event()

    def compile_stand_in() -> None:
        detected.wait(60.0)
        time.sleep(1.0)

    monkeypatch.setattr(warmup, "start_background_warmup",
                        lambda sil_camera_width=None: [warmup.ForkedChild("estimator", compile_stand_in)])
    call = DetectorPath.__call__

    def call_and_tell(self, frame):  # noqa: ANN001, ANN202
        out = call(self, frame)
        if out:
            detected.set()
        return out

    monkeypatch.setattr(DetectorPath, "__call__", call_and_tell)
    # start-up is this test's business, not how often a detector misses a small object: the
    # geometric SIL detector stage (true classes), so the one trial is judged on the grasp
    cfg = tmp_path / "geometric.toml"
    cfg.write_text('[sim]\ndetector_model = "geometric"\n')
    code = main(["run", "--sim", "--trials", "1", "--seed", "7", "--config", str(cfg), "--report", str(tmp_path),
                 "--no-progress", "--no-plots"])
    assert code == 0
    r = json.loads((tmp_path / "report.json").read_text())
    st = r["startup"]
    assert st["detector_deferred"] is True and st["warm_up_children"] == ["estimator"]
    # the hand is commanded, and the detector already detects (its objects estimated by the
    # numpy reference), while the compiled kernels are not ready
    assert st["process_to_first_command_s"] < st["process_to_detector_ready_s"]
    assert st["process_to_first_detection_s"] < st["process_to_detector_ready_s"]
    assert st["process_to_detector_ready_s"] - st["process_to_first_command_s"] > 0.5  # commanded while it compiled
    assert st["detector_numpy_frames"] > 0
    kinds = [e["kind"] for e in r["events"]["log"]]
    assert "startup.warming" not in kinds  # the first trial does not wait for the compile
    (t,) = r["trials"]
    assert t["outcome"] == "grasp_done" and t["decided"] == t["intended"], t
    # the child does not starve the loop into the degrade policy (how many deadlines a busy
    # machine misses is a benchmark figure, tools/bench_runtime.py, not a timed assertion)
    assert r["degrade"]["safe_stops"] == 0 and r["degrade"]["max_consecutive_misses"] < 3
