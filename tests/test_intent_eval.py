"""Trial files, synthetic trials, and ``prosthand intent eval``."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from rt.cli import main
from rt.errors import InputError
from rt.intent import MtrGie
from rt.intent.trials import degree_of_completion, evaluate, load_trials, parse_trial, run_trial
from tools.synth_trials import SPACINGS, START_DISTANCE_M, generate_trials, min_jerk


def good_trial():
    return {
        "objects": [{"id": "o0", "class": "cup", "xyz": [0.0, 0.4, 0.7]}, {"id": "o1", "class": "fork", "xyz": [0.3, 0.4, 0.7]}],
        "intended": "o0",
        "spacing_m": 0.3,
        "wrist": [[i / 30, 0.1, 0.4, 0.2 + 0.02 * i] for i in range(21)],
    }


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda d: d.pop("wrist"), "missing field 'wrist'"),
        (lambda d: d.update(intended="o9"), "field 'intended'"),
        (lambda d: d["objects"][1].update(xyz=[0, 1]), r"'objects\[1\].xyz'"),
        (lambda d: d["objects"][1].pop("class"), r"'objects\[1\].class'"),
        (lambda d: d["objects"][1].update(id="o0"), "duplicate id"),
        (lambda d: d["wrist"].__setitem__(3, [0.1, 0.2, 0.3]), r"'wrist\[3\]'"),
        (lambda d: d["wrist"].__setitem__(5, [0.0, 0.1, 0.4, 0.3]), r"'wrist\[5\]'.*not after"),
        (lambda d: d["wrist"].__setitem__(5, [d["wrist"][4][0], 0.1, 0.4, 0.3]), r"'wrist\[5\]'.*not after.*increase"),
        (lambda d: d["wrist"].__setitem__(6, [0.2, float("nan"), 0.4, 0.3]), r"'wrist\[6\]' holds NaN"),
        (lambda d: d["wrist"].__setitem__(6, [0.2, float("nan"), float("nan"), float("nan")]), r"'wrist\[6\]' holds NaN"),
        (lambda d: d["wrist"].__setitem__(6, [float("inf"), 0.1, 0.4, 0.3]), r"'wrist\[6\]' holds NaN or Infinity"),
        (lambda d: d.update(wrist=d["wrist"][:2]), "field 'wrist' has 2 samples.*at least 3"),
        (lambda d: d.update(wrist=[[0.0, 0.1, 0.4, 0.3], [0.1, None, None, None], [0.2, None, None, None],
                                   [0.3, 0.1, 0.4, 0.35]]), "field 'wrist' has 2 samples"),
        (lambda d: d["objects"][1].update({"class": "cupp"}), r"'objects\[1\].class' = 'cupp' is not a known class"),
        (lambda d: d["objects"][0].update(xyz=[float("nan"), 0.4, 0.7]), r"'objects\[0\].xyz'"),
        (lambda d: d.update(spacing_m="wide"), "'spacing_m'"),
        (lambda d: d["wrist"].__setitem__(2, [0.1, None, 0.4, 0.3]), r"'wrist\[2\]'"),
        (lambda d: d["wrist"].__setitem__(2, [None, 0.1, 0.4, 0.3]), r"'wrist\[2\]'.*finite t"),
    ],
)
def test_malformed_trial_names_line_and_field(tmp_path, mutate, message):
    bad = good_trial()
    mutate(bad)
    path = tmp_path / "t.jsonl"
    path.write_text(json.dumps(good_trial()) + "\n\n" + json.dumps(bad) + "\n")
    with pytest.raises(InputError, match=f"t.jsonl:3: .*{message}"):
        load_trials(path)


def test_not_json_and_empty_file(tmp_path):
    p = tmp_path / "x.jsonl"
    p.write_text('{"objects": \n')
    with pytest.raises(InputError, match="x.jsonl:1: not valid JSON"):
        load_trials(p)
    p.write_text("\n\n")
    with pytest.raises(InputError, match="no trials"):
        load_trials(p)
    with pytest.raises(InputError, match="not found"):
        load_trials(tmp_path / "missing.jsonl")


def test_degree_of_completion_endpoints():
    d = np.array([0.5, 0.4, 0.2, 0.1])
    np.testing.assert_allclose(degree_of_completion(d), [0.0, 0.25, 0.75, 1.0])
    assert np.isnan(degree_of_completion(np.array([0.3, 0.3]))).all()
    gaps = degree_of_completion(np.array([np.nan, 0.5, 0.3, 0.1, np.nan]))
    np.testing.assert_allclose(gaps, [np.nan, 0.0, 0.5, 1.0, np.nan])


def test_tracking_gaps_extra_keys_and_size_alias_are_accepted():
    d = good_trial()
    d["subject"] = "s3"  # unknown keys are ignored
    d["objects"][0]["size_m"] = [0.08, 0.08, 0.1]
    d["wrist"][4] = [d["wrist"][4][0], None, None, None]
    d["wrist"][6] = [d["wrist"][6][0], None, None, None]
    d["objects"][1]["class"] = "decoy"  # GRAB-style evaluation files; GRAB object names are known too
    d["objects"][0]["class"] = "airplane"
    tr = parse_trial(json.loads(json.dumps(d)), "mem:1")
    assert tr.objects[0].size == (0.08, 0.08, 0.1)
    assert np.isnan(tr.wrist[4, 1:]).all() and np.isnan(tr.wrist[6, 1:]).all()
    assert tr.to_json()["wrist"][4][1:] == [None, None, None]  # gaps are written back as null, never NaN
    assert parse_trial(tr.to_json(), "mem:2").wrist.shape == tr.wrist.shape
    r = run_trial(MtrGie(commit_frames=3, min_travel_m=0.1, forget_s=0.0), tr)
    # a gap leaves the estimator's state as it was (it neither counts nor breaks the run):
    # running at rows 2, 3, 5 and 0.1 m of travel at row 5 -> commit at row 5
    assert r["decided"] == "o0" and r["decision_time_s"] == pytest.approx(5 / 30)


def test_run_trial_decision_time_and_doc():
    tr = parse_trial(good_trial(), "mem:1")
    est = MtrGie(commit_frames=3, min_travel_m=0.1, forget_s=0.0)
    r = run_trial(est, tr)
    # travel 0.02 m per frame: >= 0.1 m at frame 5; running from frame 2 (3 points) -> commit at 5
    assert r["decided"] == "o0" and r["correct"]
    assert r["decision_time_s"] == pytest.approx(5 / 30)
    w = np.array(good_trial()["wrist"])[:, 1:]
    d = np.linalg.norm(w - [0.0, 0.4, 0.7], axis=1)
    assert r["decision_doc"] == pytest.approx((d[0] - d[5]) / (d[0] - d[-1]))


def test_intent_eval_cli_json(tmp_path, capsys):
    path = tmp_path / "trials.jsonl"
    trials = generate_trials(per_spacing=3, seed=11)
    path.write_text("".join(json.dumps(t) + "\n" for t in trials))
    for method in ("mtr-gie", "head-vmc", "hand-vmc"):
        assert main(["intent", "eval", "--trials", str(path), "--method", method, "--json"]) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["method"] == method and out["trials"] == 12
        assert {"method", "trials", "accuracy", "per_trial", "by_spacing"} <= set(out)
        assert set(out["by_spacing"]) == {"0.3", "0.25", "0.2", "0.15"}
        for s in out["by_spacing"].values():
            assert {"trials", "accuracy", "mean_decision_doc"} <= set(s) and s["trials"] == 3
        assert len(out["per_trial"]) == 12
        for row in out["per_trial"]:
            assert set(row) == {"decided", "correct", "decision_time_s", "decision_doc"}
            if row["decided"] is None:
                assert row["decision_doc"] is None and not row["correct"]
            else:
                assert 0.0 <= row["decision_time_s"] and -0.5 < row["decision_doc"] <= 1.1  # noise can pass the last sample
        assert out["accuracy"] == pytest.approx(sum(r["correct"] for r in out["per_trial"]) / 12)


def test_intent_eval_cli_error_is_one_line(tmp_path, capsys):
    path = tmp_path / "bad.jsonl"
    path.write_text('{"objects": [], "intended": "a", "wrist": []}\n')
    assert main(["intent", "eval", "--trials", str(path), "--json"]) == 1
    err = capsys.readouterr().err.strip()
    assert "bad.jsonl:1" in err and "'objects'" in err and "\n" not in err


def test_synthetic_trials_geometry_and_determinism():
    a = generate_trials(per_spacing=5, seed=3)
    assert a == generate_trials(per_spacing=5, seed=3)
    assert a != generate_trials(per_spacing=5, seed=4)
    assert [t["spacing_m"] for t in a] == [s for s in SPACINGS for _ in range(5)]
    for t in a:
        tr = parse_trial(t, "synth")
        xyz = np.array([o.xyz for o in tr.objects])
        gaps = np.linalg.norm(np.diff(xyz[:, [0, 2]], axis=0), axis=1)
        np.testing.assert_allclose(gaps, t["spacing_m"], atol=2e-6)
        obj = np.array(tr.intended_object().xyz)
        w = tr.wrist
        # the noise-free start is 0.45 m horizontal from the intended object (noise <= ~2 cm)
        assert math.hypot(w[0, 1] - obj[0], w[0, 3] - obj[2]) == pytest.approx(START_DISTANCE_M, abs=0.02)
        # ends near the object, on its right side (x larger for a forward reach)
        assert np.linalg.norm(w[-1, 1:] - obj) < 0.15
        assert np.all(np.diff(w[:, 0]) > 0)


def test_min_jerk_profile():
    tau = np.array([0.0, 0.5, 1.0, 1.5])
    np.testing.assert_allclose(min_jerk(tau), [0.0, 0.5, 1.0, 1.0])


def test_mtr_gie_beats_chance_on_synthetic_trials():
    trials = [parse_trial(t, "s") for t in generate_trials(per_spacing=10, seed=21)]
    r = evaluate(MtrGie(), trials, "mtr-gie")
    assert r["accuracy"] > 0.8  # chance is 1/3
    assert r["by_spacing"]["0.3"]["accuracy"] >= r["by_spacing"]["0.15"]["accuracy"] - 0.1


def test_intent_eval_static_mc_method_from_config_is_an_error(tmp_path, capsys):
    trials = tmp_path / "t.jsonl"
    trials.write_text(json.dumps(good_trial()) + "\n")
    cfg = tmp_path / "c.toml"
    cfg.write_text('[intent]\nmethod = "static-mc"\n')
    assert main(["intent", "eval", "--trials", str(trials), "--config", str(cfg)]) == 1
    assert "intent.method = 'static-mc'" in capsys.readouterr().err
    assert main(["intent", "eval", "--trials", str(trials), "--config", str(cfg), "--method", "head-vmc"]) == 0


def test_bench_intent_runs_and_reports_every_method_and_spacing(capsys, tmp_path):
    from tools import bench_intent

    res = bench_intent.run(per_spacing=2, seed=5, grab_path=tmp_path / "absent.jsonl")  # synthetic sets only
    assert set(res["sets"]) == {"synthetic", "synthetic_diagonal"}
    for s in res["sets"].values():
        assert set(s["methods"]) == {"reach-goal", "mtr-gie", "head-vmc", "hand-vmc"}
        for r in s["methods"].values():
            assert set(r["by_spacing"]) == {"0.3", "0.25", "0.2", "0.15"}
        for m, w in s["wrong"].items():
            wrong = round((1 - s["methods"][m]["accuracy"]) * s["trials"])
            assert w["beyond"] + w["other"] + w["undecided"] == wrong
    assert len(res["tradeoff"]) == len(bench_intent.TRADEOFF) and len(res["short_reach"]) == 2
    assert set(res["us_per_update"]) == {"reach-goal", "mtr-gie", "head-vmc", "hand-vmc"}
    bench_intent.print_tables(res)
    out = capsys.readouterr().out
    assert "commit rule trade-off" in out and "| 0.15 |" in out and "SYNTHETIC" in out and "not found" in out


@pytest.mark.parametrize(
    ("row", "field"),
    [
        ('[0.1, NaN, 0.4, 0.3]', r"wrist\[3\]' holds NaN"),  # Python's json writes NaN literals
        ('[0.0, 0.1, 0.4, 0.3]', r"wrist\[3\]'.*not after"),
    ],
)
def test_intent_eval_cli_bad_sample_is_one_line_naming_file_line_and_field(tmp_path, capsys, row, field):
    good = json.dumps(good_trial())
    bad = good.replace(json.dumps(good_trial()["wrist"][3]), row, 1)
    path = tmp_path / "t.jsonl"
    path.write_text(good + "\n" + bad + "\n")
    assert main(["intent", "eval", "--trials", str(path)]) != 0
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and re.search(f"t.jsonl:2: field '{field}", err), err


def test_known_classes_cover_the_projects_objects():
    from rt.intent.classes import GRAB_OBJECTS, PAPER_OBJECTS, known_classes
    from rt.sim.objects import OBJECT_CLASSES

    assert tuple(OBJECT_CLASSES) == PAPER_OBJECTS and len(set(GRAB_OBJECTS)) == 51
    assert {"cup", "bottle", "person", "decoy", "airplane", "wineglass"} <= known_classes()
    assert "cupp" not in known_classes()
    with pytest.raises(InputError, match="is not a known class"):
        parse_trial({**good_trial(), "objects": [{"id": "o0", "class": "mug2", "xyz": [0, 0.4, 0.7]}],
                     "intended": "o0"}, "mem:1")
    assert parse_trial(good_trial(), "mem:1", classes=frozenset({"cup", "fork"})).objects[1].class_name == "fork"
