"""``prosthand library build | show | eval`` end to end on synthetic demonstration files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rt.cli import main
from rt.gesture.demo_io import save_demonstration
from rt.gesture.library import GestureLibrary, default_library_path
from rt.gesture.sggm import mirror_demonstration
from tools.synth_demos import OBJECTS, synth_demonstration


@pytest.fixture(scope="module")
def demos(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("demos")
    out = {}
    for name, seed in (("cup", 11), ("cup2", 12), ("fork", 13), ("cupeval", 99)):
        p = d / f"{name}.jsonl"
        save_demonstration(synth_demonstration(name.rstrip("2").replace("eval", ""), seed), p)
        out[name] = p
    left = d / "fork_left.jsonl"
    save_demonstration(mirror_demonstration(synth_demonstration("fork", 14)), left)
    out["fork_left"] = left
    return out


def _run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def test_build_show_eval(tmp_path, demos, capsys):
    lib = tmp_path / "lib.json"
    code, out, _ = _run(capsys, "library", "build", "--demo", str(demos["cup"]), "--demo", str(demos["cup2"]),
                        "--demo", str(demos["fork_left"]), "--out", str(lib), "--json")
    assert code == 0
    summary = json.loads(out)
    assert [e["class"] for e in summary["entries"]] == ["cup", "fork"]
    assert summary["entries"][0]["demos"] == 2  # the two cups are pooled
    loaded = GestureLibrary.load(lib)
    assert loaded.entries[1].hand == "right" and loaded.entries[1].provenance["demos"][0]["mirrored"] is True

    code, out, _ = _run(capsys, "library", "show", str(lib), "--json", "--plot", str(tmp_path / "f.png"))
    shown = json.loads(out)
    assert code == 0 and len(shown["entries"]) == 2 and shown["entries"][0]["cloud_points"] > 0
    assert (tmp_path / "f.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    code, out, _ = _run(capsys, "library", "eval", str(lib), "--demo", str(demos["cupeval"]), "--json")
    res = json.loads(out)
    assert code == 0 and res["class"] == "cup" and not res["default_used"]
    assert [d["dof"] for d in res["per_dof"]] == ["pinky", "ring", "middle", "index", "thumb_bend", "thumb_rotation"]
    assert res["r2"] == pytest.approx(np.mean([d["r2"] for d in res["per_dof"]]))
    assert res["rmse_deg"] == pytest.approx(np.mean([d["rmse_deg"] for d in res["per_dof"]]))
    assert res["r2"] > 0.97 and res["rmse_deg"] < 2.0


def test_overwrite_refused_append_keeps_force_replaces(tmp_path, demos, capsys):
    lib = tmp_path / "lib.json"
    assert _run(capsys, "library", "build", "--demo", str(demos["cup"]), "--out", str(lib))[0] == 0
    before = lib.read_text()
    code, _, err = _run(capsys, "library", "build", "--demo", str(demos["fork"]), "--out", str(lib))
    assert code == 1 and "exists; use --append" in err and lib.read_text() == before
    assert _run(capsys, "library", "build", "--demo", str(demos["fork"]), "--out", str(lib), "--append")[0] == 0
    assert [e.class_name for e in GestureLibrary.load(lib).entries] == ["cup", "fork"]
    assert _run(capsys, "library", "build", "--demo", str(demos["fork"]), "--out", str(lib), "--force")[0] == 0
    assert [e.class_name for e in GestureLibrary.load(lib).entries] == ["fork"]
    assert not list(tmp_path.glob(".lib.json.*"))  # no temporary file left behind


def test_errors_are_one_line(tmp_path, demos, capsys):
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"class": "cup", "size_m": [0.1, 0.1]}\n')
    code, _, err = _run(capsys, "library", "build", "--demo", str(bad), "--out", str(tmp_path / "x.json"))
    assert code == 1 and "bad.jsonl:1: field 'size_m'" in err and len(err.strip().splitlines()) == 1
    foreign = tmp_path / "foreign.json"
    foreign.write_text('{"format": "other", "entries": []}')
    code, _, err = _run(capsys, "library", "eval", str(foreign), "--demo", str(demos["cup"]), "--json")
    assert code == 1 and "format: expected" in err


def test_eval_unknown_class_uses_default_grasp_with_warning(tmp_path, capsys):
    p = tmp_path / "mouse.jsonl"
    save_demonstration(synth_demonstration("mouse", 3), p)
    lib = tmp_path / "cuponly.json"
    _run(capsys, "library", "build", "--demo", str(p), "--out", str(lib))
    doc = json.loads(lib.read_text())
    doc["entries"][0]["class"] = "cup"
    lib.write_text(json.dumps(doc))
    code, out, _ = _run(capsys, "library", "eval", str(lib), "--demo", str(p), "--json")
    res = json.loads(out)
    assert code == 0 and res["default_used"] and "default power grasp" in res["warning"]


def test_default_library_commands(capsys):
    code, out, _ = _run(capsys, "library", "show")
    assert code == 0 and str(default_library_path()) in out and "SYNTHETIC" in out
    assert all(name in out for name in OBJECTS)


def test_build_methods_demo_dir_and_spread_in_show(tmp_path, capsys):
    folder = tmp_path / "demos"
    for name in ("cup", "fork", "apple", "bowl"):
        for seed in (1, 2, 3):
            save_demonstration(synth_demonstration(name, seed), folder / f"{name}_{seed}.jsonl")
    lib = tmp_path / "lib.json"
    code, out, _ = _run(capsys, "library", "build", "--demo-dir", str(folder), "--out", str(lib), "--json")
    assert code == 0
    entries = json.loads(out)["entries"]
    assert [e["class"] for e in entries] == ["apple", "bowl", "cup", "fork"]
    for e in entries:
        assert e["method"] == "pooled" and e["demos"] == 3 and e["demos_used"] >= 2
        assert len(e["spread_rms_deg"]) == 6 and all(v > 0 for v in e["spread_rms_deg"])
    code, out, _ = _run(capsys, "library", "show", str(lib))
    assert code == 0 and "format version 2" in out and out.count("spread (deg, RMS over D; ") == 4
    code, out, _ = _run(capsys, "library", "show", str(lib), "--json")
    shown = json.loads(out)
    assert shown["version"] == 2 and shown["entries"][0]["spread"]["takes"] >= 2
    assert len(shown["entries"][0]["spread_rms_deg"]) == 6
    paper = tmp_path / "paper.json"
    code, out, _ = _run(capsys, "library", "build", "--demo-dir", str(folder), "--method", "paper", "--out", str(paper),
                        "--json")
    assert code == 0 and all(e["method"] == "paper" and e["spread_rms_deg"] is None for e in json.loads(out)["entries"])
    code, out, _ = _run(capsys, "library", "show", str(paper))
    assert "spread (deg): -" in out
    code, out, _ = _run(capsys, "library", "build", "--demo-dir", str(folder), "--out", str(tmp_path / "r.json"),
                        "--reject-factor", "0", "--prior-k", "0", "0", "--align", "distance", "--json")
    assert code == 0 and all(e["demos_used"] == 3 for e in json.loads(out)["entries"])
    assert GestureLibrary.load(tmp_path / "r.json").entries[0].fit["prior"] is None


def test_eval_loso_json(tmp_path, capsys):
    folder = tmp_path / "demos"
    for name in ("cup", "fork", "apple"):
        for seed in (1, 2):
            save_demonstration(synth_demonstration(name, seed), folder / f"{name}_{seed}.jsonl")
    save_demonstration(synth_demonstration("mouse", 1), folder / "mouse_1.jsonl")
    code, out, err = _run(capsys, "library", "eval", "--loso", "--demo-dir", str(folder), "--json")
    assert code == 0 and "loso 1/3: apple" in err
    res = json.loads(out)
    assert res["methods"] == ["mean_pose", "single_paper", "pooled_paper", "single", "pooled"]
    assert [o["class"] for o in res["objects"]] == ["apple", "cup", "fork"] and res["skipped"] == ["mouse"]
    assert all(b["failed"] == 0 for b in res["builds"].values())
    for o in res["objects"]:
        assert o["rmse_deg"]["pooled"] < o["rmse_deg"]["mean_pose"]
    code, out, err = _run(capsys, "library", "eval", "--loso", "--demo-dir", str(folder), "--quiet")
    assert code == 0 and err == "" and "median" in out
    code, _, err = _run(capsys, "library", "eval", "lib.json", "--loso", "--demo-dir", str(folder))
    assert code == 1 and "give demonstrations, not LIB" in err
    code, _, err = _run(capsys, "library", "eval", "--demo-dir", str(folder))
    assert code == 1 and "need --loso" in err
    code, _, err = _run(capsys, "library", "eval", "--loso", "--demo", str(folder / "mouse_1.jsonl"))
    assert code == 1 and "no class has two or more demonstrations" in err


@pytest.mark.parametrize(
    "text, expected",
    [
        ('{"class": "cup", "size_m": [0.1, 0.1, 0.1]}\n{"t": 0, "wrist": [0, 0, 0], "object": [0, 0, 1], '
         '"alpha_deg": [1, 1, 1, 1, 1, 1]}\n', "bad.jsonl:2: field 't': only 1 usable frames"),
        ('{"class": "cup", "size_m": [0.1, 0.1, 0.1]}\n{"t": 0, "wrist": [0, NaN, 0], "object": [0, 0, 1], '
         '"alpha_deg": [1, 1, 1, 1, 1, 1]}\n', "bad.jsonl:2: field 'wrist': expected a list of 3 finite numbers"),
        ('{"class": "cup", "size_m": [0.1, 0.1, 0.1]}\n{"t": 0.5, "wrist": [0, 0, 0], "object": [0, 0, 1], '
         '"alpha_deg": [1, 1, 1, 1, 1, 1]}\n{"t": 0.2, "wrist": [0, 0, 0], "object": [0, 0, 1], '
         '"alpha_deg": [1, 1, 1, 1, 1, 1]}\n', "bad.jsonl:3: field 't': times must increase strictly"),
        ('{"class": "cupp", "size_m": [0.1, 0.1, 0.1]}\n', "bad.jsonl:1: field 'class': unknown class 'cupp'"),
    ],
)
def test_bad_demonstration_is_a_one_line_error(tmp_path, capsys, text, expected):
    bad = tmp_path / "bad.jsonl"
    bad.write_text(text)
    classes = tmp_path / "classes.txt"
    classes.write_text("cup\nfork\n")
    for argv in (("library", "build", "--demo", str(bad), "--classes", str(classes), "--out", str(tmp_path / "x.json")),
                 ("library", "eval", "--demo", str(bad), "--classes", str(classes))):
        code, _, err = _run(capsys, *argv)
        assert code == 1 and expected in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "x.json").exists()
