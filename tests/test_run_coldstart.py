"""Cold start in real time: the loop commands the hand while the detector path still
compiles in the warm-up children; the first trial starts once the detector runs."""

from __future__ import annotations

import json
import time

import pytest

from rt.cli import main
from rt.runtime import warmup


def test_hand_is_commanded_before_the_detector_path_is_ready(monkeypatch: pytest.MonkeyPatch, tmp_path) -> None:
    # a stand-in for the detector path's compile: a child that takes 3 s (the real ones
    # only compile what an empty cache lacks, and this test's cache is warm)
    monkeypatch.setattr(warmup, "start_background_warmup",
                        lambda sil_camera_width=None: [warmup.ForkedChild("estimator", lambda: time.sleep(3.0))])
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
    assert st["process_to_first_command_s"] < st["process_to_detector_ready_s"] <= st["process_to_first_detection_s"]
    assert st["process_to_detector_ready_s"] - st["process_to_first_command_s"] > 0.5  # commanded while it compiled
    kinds = [e["kind"] for e in r["events"]["log"]]
    assert kinds.index("startup.warming") < kinds.index("startup.detector_ready") < kinds.index("trial.reach")
    assert "trial.objects_added" not in kinds[: kinds.index("trial.reach")]  # nothing detected while warming
    (t,) = r["trials"]
    assert t["outcome"] == "grasp_done" and t["decided"] == t["intended"], t
    # the child does not starve the loop into the degrade policy (how many deadlines a busy
    # machine misses is a benchmark figure, tools/bench_runtime.py, not a timed assertion)
    assert r["degrade"]["safe_stops"] == 0 and r["degrade"]["max_consecutive_misses"] < 3
