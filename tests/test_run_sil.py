"""End to end: `prosthand run --sim --fast` (SIL world, emulated hand on a real pty, the real
bridge, perception, MTR-GIE, library, grasp controller, loop, monitor, hand mailbox)."""

from __future__ import annotations

import json

import pytest

from rt.cli import main
from rt.config import load_config
from rt.session import RunOptions, Session

TRIAL_KEYS = {"object", "intended", "decided", "success", "duration_s", "r2", "rmse_deg", "decision_doc"}
CLASSES = {"apple", "bottle", "bowl", "carrot", "cup", "fork", "mouse", "pitcher"}


@pytest.fixture(scope="module")
def sil_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("sil")
    # the pipeline end to end on the geometric SIL detector stage (true classes, boxes of the
    # rendered objects): the calibrated stage's misses of small objects are its own test's subject
    cfg = out / "geometric.toml"
    cfg.write_text('[sim]\ndetector_model = "geometric"\n')
    code = main(["run", "--sim", "--fast", "--trials", "3", "--seed", "3", "--config", str(cfg), "--report", str(out),
                 "--no-progress"])
    assert code == 0
    return out, json.loads((out / "report.json").read_text())


def test_report_has_the_documented_keys_and_plots(sil_report):
    out, r = sil_report
    assert r["mode"] == "sim" and r["fast"] is True and r["seed"] == 3 and r["rate_hz"] == 30
    lat = r["latency"]
    assert {"frames", "deadline_misses", "p50_ms", "p99_ms", "max_ms", "per_stage"} <= set(lat)
    assert set(lat["per_stage"]) >= {"acquire", "objects", "marker", "intent", "control", "command"}
    assert {"frames", "retries", "errors"} <= set(r["hand_bus"])
    assert any("SIMULATED" in n for n in r["notes"])  # which stages are simulated is said
    assert sorted(r["plots"]) == ["angles.png", "intent.png", "latency.png"]
    for name in r["plots"]:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(r["trials"]) == 3
    for t in r["trials"]:
        assert TRIAL_KEYS <= set(t)


def test_the_session_streams_its_trials_and_events_to_the_report_folder(sil_report):
    out, r = sil_report
    assert r["logs"] == {"trials": "trials.jsonl", "events": "events.jsonl", "write_errors": 0, "events_not_written": 0}
    lines = (out / "trials.jsonl").read_text().splitlines()
    assert [json.loads(x) for x in lines] == r["trials"]  # the report's trials are read back from the file
    assert r["trials_not_held"] == 0
    events = [json.loads(x) for x in (out / "events.jsonl").read_text().splitlines()]
    assert len(events) == sum(r["events"]["counts"].values())  # every event, held in memory or not
    assert [e["kind"] for e in events].count("trial.reach") == r["events"]["counts"]["trial.reach"] == 3


def test_intent_and_grasps(sil_report):
    _, r = sil_report
    trials = r["trials"]
    for t in trials:
        assert t["intended"] in CLASSES and t["object"] == t["intended"]
        assert t["decided"] in CLASSES  # MTR-GIE committed to an object
        assert 0.0 <= t["decision_doc"] <= 1.0
        assert isinstance(t["success"], bool)
    correct = sum(t["decided"] == t["intended"] for t in trials)
    assert correct >= 2
    assert r["summary"]["intent_accuracy"] == pytest.approx(correct / 3)
    done = [t for t in trials if t["outcome"] == "grasp_done"]
    assert done, "no trial reached grasp_done"
    for t in done:
        assert 0.5 < t["duration_s"] < 10.0
        assert t["grasp_samples"] >= 3
        # the paper's anthropomorphism of the read-back angles against F(D): a standard R²
        # (at most 1, per DOF too), an RMSE in degrees of the order of the hand's lag
        assert t["r2"] <= 1.0 and all(x <= 1.0 for x in t["r2_per_dof"]) and len(t["r2_per_dof"]) == 6
        assert 0.0 <= t["rmse_deg"] < 20.0 and len(t["rmse_deg_per_dof"]) == 6
        # the trial's figures are the means over the six DOFs (rt.metrics.anthropomorphism)
        assert t["rmse_deg"] == pytest.approx(sum(t["rmse_deg_per_dof"]) / 6, abs=2e-3)
        assert t["r2"] == pytest.approx(sum(t["r2_per_dof"]) / 6, abs=2e-3)
    # the fingers follow F(D): the median grasp explains part of the angles' variance (a target
    # that is not the F(D) the hand was driven along gives R² far below 0)
    r2s = sorted(t["r2"] for t in done)
    assert r2s[len(r2s) // 2] > 0.1, r2s
    assert any(t["success"] for t in trials), [t["success_reason"] for t in trials]
    # the hand was really driven over the bus: commands written and angles read back
    hb = r["hand_bus"]
    assert hb["commands_written"] > 50 and hb["readbacks"] > 50 and hb["errors"] == 0
    # a simulated clock reports the host's compute time, never a latency it cannot measure
    lat = r["latency"]
    assert lat["simulated_clock"] is True and lat["frame_to_command_ms"] is None
    assert lat["command_data_age_ms"] is None and hb["command_path_ms"] is None
    assert lat["host_frame_ms"]["n"] == lat["frames"] and 0 < lat["host_frame_ms"]["p50_ms"] < lat["host_frame_ms"]["max_ms"]


def test_same_seed_same_result():
    cfg = load_config(None)

    def once():
        s = Session(cfg, RunOptions(sim=True, fast=True, trials=1, seed=5, progress=False))
        rep = s.run()
        keep = ("intended", "decided", "success", "outcome", "duration_s", "r2", "rmse_deg", "decision_doc", "frames")
        return [{k: t[k] for k in keep} for t in rep["trials"]], s.pipe.hand_io.written()["frame_ns"].tolist()

    a, b = once(), once()
    assert a == b


def test_without_camera_the_first_line_says_so_and_sil_runs(capsys, tmp_path):
    code = main(["run", "--fast", "--trials", "1", "--max-trial-s", "1", "--no-progress", "--json"])
    assert code == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("prosthand run: no RealSense camera found") and "SIL world" in out[0]
    r = json.loads(out[-1])
    assert r["mode"] == "sim" and "no camera/hand for a real session" in r["notes"][0]


def test_bad_arguments_are_one_line_errors(capsys):
    assert main(["run", "--sim", "--fast", "--trials", "0"]) == 1
    assert "--trials 0" in capsys.readouterr().err
    assert main(["run", "--sim", "--fast", "--inject-stall-ms", "5", "--inject-stage", "nope", "--trials", "1"]) == 1
    assert "nope" in capsys.readouterr().err


def test_require_hardware_refuses_the_sil_fallback(capsys):
    assert main(["run", "--require-hardware", "--trials", "1"]) == 1
    err = capsys.readouterr().err
    assert "--require-hardware" in err and "no RealSense camera found" in err
