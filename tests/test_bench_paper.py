"""`prosthand bench paper`: the protocol's plan, its aggregation, determinism, and the files it writes."""

from __future__ import annotations

import json
import random

import pytest

from rt.bench.paper import SPACINGS, Unit, aggregate, grasp_summary, plan, run_unit
from rt.cli import main


def test_the_plan_covers_every_condition_in_fixed_units_whatever_the_jobs():
    units = plan(12, seed=4, default_method="mtr-gie")
    assert plan(12, seed=4, default_method="mtr-gie") == units  # a pure function of its inputs
    by = {}
    for u in units:
        by.setdefault(u.condition, []).append(u.trials)
    assert set(by) == {f"intent {s}" for s in SPACINGS} | {"grasp sggm single", "grasp static-mc single",
                                                            "grasp static-mc multi"}
    assert all(sum(v) == 12 and max(v) <= 5 for v in by.values())
    assert len({u.seed for u in units}) == len(units)  # every unit draws its own trials
    intent = [u for u in units if u.condition.startswith("intent")]
    assert all(u.shadows == ["head-vmc", "hand-vmc"] for u in intent)  # mtr-gie is the default here
    assert all(u.overrides["sim"]["spacing_m"] == float(u.condition.split()[1]) for u in intent)
    assert plan(12, seed=5, default_method="mtr-gie")[0].seed != units[0].seed


def _trial(intended, decided, success=True, r2=0.9, shadow=None, outcome="grasp_done"):
    return {"intended": intended, "decided": decided, "intent_correct": decided == intended, "success": success,
            "outcome": outcome, "r2": r2,
            "rmse_deg": 3.0, "duration_s": 3.0, "decision_doc": 0.5, "grasp_after_reach_s": 0.2,
            "shadows": shadow or {}}


def test_aggregation_does_not_depend_on_the_order_results_come_back():
    results = []
    for i, s in enumerate(SPACINGS):
        sh = {"head-vmc": {"decided": "cup", "correct": True, "decision_doc": 0.9},
              "hand-vmc": {"decided": None, "correct": False, "decision_doc": None}}
        results.append({"index": i, "condition": f"intent {s}",
                        "trials": [_trial("cup", "cup", shadow=sh), _trial("cup", "bowl", success=False, shadow=sh)]})
    results.append({"index": 9, "condition": "grasp sggm single", "trials": [_trial("fork", "fork")]})
    a = aggregate(results, "mtr-gie")
    shuffled = results[:]
    random.Random(1).shuffle(shuffled)
    assert aggregate(shuffled, "mtr-gie") == a
    assert a["intent"]["mtr-gie"]["0.30"] == {"trials": 2, "accuracy": 0.5, "decision_doc_mean": 0.5, "decided": 2}
    assert a["intent"]["head-vmc"]["mean"]["accuracy"] == 1.0
    assert a["intent"]["hand-vmc"]["mean"]["accuracy"] == 0.0  # no decision counts as wrong
    assert a["grasp"]["sggm"]["multi"]["trials"] == 8 and a["grasp"]["sggm"]["multi"]["success_rate"] == 0.5
    assert a["grasp"]["sggm"]["single"]["trials"] == 1


def test_grasp_summary_takes_durations_of_finished_grasps_only():
    g = grasp_summary([_trial("cup", "cup"), _trial("cup", "cup", success=False, r2=None, outcome="timeout")])
    assert g["trials"] == 2 and g["success_rate"] == 0.5 and g["r2_median"] == 0.9
    assert g["duration_s_mean"] == 3.0 and g["duration_s_std"] is None


def test_a_unit_is_reproducible():
    unit = Unit(0, "intent 0.20", 1, 123, {"sim": {"layout": "multi", "spacing_m": 0.20}}, ["head-vmc"])
    a, b = run_unit((unit, None, {})), run_unit((unit, None, {}))
    assert a["trials"] == b["trials"] and a["sim_s"] == b["sim_s"]
    t = a["trials"][0]
    assert t["spacing_m"] == 0.20 and set(t["shadows"]) == {"head-vmc"}


@pytest.mark.slow
def test_bench_paper_writes_its_files(tmp_path, capsys):
    out = tmp_path / "bench"
    assert main(["bench", "paper", "--out", str(out), "--trials", "1", "--jobs", "2", "--no-progress"]) == 0
    doc = json.loads((out / "bench.json").read_text())
    assert set(doc["intent"]) == {"mtr-gie", "head-vmc", "hand-vmc", doc["default_method"]}
    assert all(set(v) == {*SPACINGS, "mean"} for v in doc["intent"].values())
    assert set(doc["grasp"]) == {"sggm", "static-mc"}
    assert all(set(v) == {"single", "multi"} for v in doc["grasp"].values())
    assert doc["grasp"]["sggm"]["multi"]["trials"] == 4 and doc["grasp"]["static-mc"]["single"]["trials"] == 1
    assert doc["realtime_factor"] > 0 and doc["sim_s"] > 0 and doc["paper"]["intent"]["mtr-gie"]["0.15"]
    for name in ("bench.md", "intent_accuracy.png", "grasp.png", "angles_per_object.png"):
        assert (out / name).stat().st_size > 0
    md = (out / "bench.md").read_text()
    assert "SIMULATED" in md and "(n=1)" in md
    assert "intent (" in capsys.readouterr().out


def test_bench_needs_a_suite_and_good_arguments(tmp_path, capsys):
    assert main(["bench"]) == 2
    assert main(["bench", "paper", "--out", str(tmp_path / "b"), "--trials", "0"]) == 1
    assert "--trials 0" in capsys.readouterr().err
