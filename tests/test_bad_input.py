"""Bad input corpus: every file type prosthand reads, truncated, of wrong types, with NaN /
infinity, huge values, wrong shapes, empty. Each case must end in one line that names the
file, the key or line, and the value (docs/file-formats.md, "Bad input"), through the command
a user runs (exit 1) or, where no command takes the file, the loader's own error; and
nothing already written is lost."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from rt.cli import main

ROOT = Path(__file__).resolve().parents[1]


def _one_line_error(capsys, argv: list[str], *must: str) -> str:
    code = main(argv)
    err = capsys.readouterr().err.strip()
    assert code == 1, (code, err)
    lines = err.splitlines()
    assert len(lines) == 1, err
    line = lines[0]
    assert "Traceback" not in line
    for m in must:
        assert m in line, (m, line)
    return line


# ----------------------------------------------------------------------------- config TOML

CONFIG_CASES = [
    ("truncated", "[loop]\nrate_hz = 3", None),  # a valid prefix of a number: checked below by value
    ("truncated-table", "[loop\nrate_hz = 30\n", "line 1"),
    ("wrong type", '[loop]\nrate_hz = "fast"\n', "loop.rate_hz = 'fast'"),
    ("nan", "[loop]\nmargin_ms = nan\n", "loop.margin_ms = nan: expected a finite number"),
    ("inf", "[control]\nmax_rate_deg_s = inf\n", "control.max_rate_deg_s = inf"),
    ("huge", "[loop]\nrate_hz = 1000000000000000000000\n", "loop.rate_hz"),
    ("wrong shape", "[control]\nsemi_fist = [1.0, 2.0]\n", "control.semi_fist = [1.0, 2.0]: must have 6 values"),
    ("nan in a list", "[control]\nsemi_fist = [1.0, 2.0, nan, 4.0, 5.0, 6.0]\n", "control.semi_fist = [1.0, 2.0, nan, 4.0, 5.0, 6.0]: values must be finite"),
    ("not UTF-8", b"[loop]\nrate_hz = 30 # \xff\xfe\n", "not UTF-8"),
    ("binary", b"\x00\x01\x02\x89PNG", "not"),
]


@pytest.mark.parametrize(("case", "text", "must"), CONFIG_CASES, ids=[c[0] for c in CONFIG_CASES])
def test_config_toml(tmp_path, capsys, case, text, must):
    p = tmp_path / "bad.toml"
    if isinstance(text, bytes):
        p.write_bytes(text)
    else:
        p.write_text(text)
    line = _one_line_error(capsys, ["config", "check", str(p)], str(p))
    if must:
        assert must in line, line
    else:  # a truncated number parses as another one: the value is named
        assert "loop.rate_hz = 3" in line


def test_config_empty_file_is_the_defaults(tmp_path):
    p = tmp_path / "empty.toml"
    p.write_text("")
    assert main(["config", "check", str(p)]) == 0


def test_config_folder_instead_of_a_file(tmp_path, capsys):
    _one_line_error(capsys, ["config", "check", str(tmp_path)], str(tmp_path))


# ----------------------------------------------------------------------------- gesture library JSON


def _library() -> dict:
    return json.loads((ROOT / "rt/gesture/data/default_library.json").read_text())


def _lib_case(mutate):
    doc = _library()
    mutate(doc)
    return json.dumps(doc)


def _set(path, value):
    def f(doc):
        obj = doc
        for k in path[:-1]:
            obj = obj[k]
        obj[path[-1]] = value
    return f


LIBRARY_CASES = [
    ("truncated", lambda: json.dumps(_library())[:500], "invalid JSON"),
    ("empty", lambda: "", "invalid JSON"),
    ("wrong type", lambda: _lib_case(_set(["entries", 0, "coefficients_deg"], "fast")),
     "entries[0].coefficients_deg", '"fast"'),
    ("nan", lambda: _lib_case(_set(["entries", 1, "size_m"], [0.1, float("nan"), 0.1])), "entries[1].size_m", "NaN"),
    ("inf", lambda: _lib_case(_set(["entries", 0, "d_range_m"], [0.1, float("inf")])), "entries[0].d_range_m", "Infinity"),
    ("huge", lambda: _lib_case(_set(["entries", 0, "coefficients_deg"], [[1e300] * 5] * 6)),
     "entries[0].coefficients_deg", "1e+300"),
    ("huge distances", lambda: _lib_case(_set(["entries", 0, "d_range_m"], [0.1, 1e300])), "entries[0].d_range_m", "1e+300"),
    ("wrong shape", lambda: _lib_case(_set(["entries", 2, "coefficients_deg"], [[1, 2, 3, 4]] * 6)),
     "entries[2].coefficients_deg", "[[1, 2, 3, 4]"),
    ("not a library", lambda: json.dumps([1, 2, 3]), "not a gesture library"),
]


@pytest.mark.parametrize(("case", "make", *["m1"]), [(c[0], c[1], c[2:]) for c in LIBRARY_CASES],
                         ids=[c[0] for c in LIBRARY_CASES])
def test_gesture_library_json(tmp_path, capsys, case, make, m1):
    p = tmp_path / "lib.json"
    p.write_text(make())
    _one_line_error(capsys, ["library", "show", str(p)], str(p), *m1)


def test_a_bad_library_in_the_config_stops_run_before_the_report_folder_is_touched(tmp_path, capsys):
    lib = tmp_path / "lib.json"
    lib.write_text(_lib_case(_set(["entries", 0, "size_m"], [0.1, -1.0, 0.1])))
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'[library]\npath = "{lib}"\n')
    rep = tmp_path / "rep"
    rep.mkdir()
    old = {"report.json": '{"earlier": true}\n', "trials.jsonl": '{"index": 0}\n', "events.jsonl": '{"kind": "x"}\n'}
    for name, text in old.items():
        (rep / name).write_text(text)
    _one_line_error(capsys, ["run", "--sim", "--fast", "--trials", "1", "--config", str(cfg), "--report", str(rep),
                             "--no-progress"], str(lib), "entries[0].size_m", "-1.0")
    for name, text in old.items():  # an earlier session's report is still there, whole
        assert (rep / name).read_text() == text


# ----------------------------------------------------------------------------- demonstration JSONL


def _demo_lines(n: int = 15) -> list[str]:
    lines = [json.dumps({"class": "cup", "size_m": [0.08, 0.1, 0.08], "hand": "right"})]
    for k in range(n):
        d = 0.4 - 0.02 * k
        lines.append(json.dumps({"t": 0.05 * k, "wrist": [0.0, 0.0, 0.7 - d], "object": [0.0, 0.0, 0.7],
                                 "alpha_deg": [10 + 3 * k] * 4 + [5 + k, 10 + 2 * k]}))
    return lines


def _demo(edit=None) -> str:
    lines = _demo_lines()
    if edit is not None:
        edit(lines)
    return "\n".join(lines) + "\n"


def _frame(i: int, key: str, value):
    def f(lines):
        obj = json.loads(lines[i])
        obj[key] = value
        lines[i] = json.dumps(obj)
    return f


DEMO_CASES = [
    ("truncated", lambda: _demo()[:-40], ":16:", "invalid JSON"),
    ("empty", lambda: "", "empty demonstration file"),
    ("wrong type", lambda: _demo(_frame(5, "alpha_deg", "open")), ":6:", "alpha_deg", '"open"'),
    ("nan", lambda: _demo(_frame(3, "wrist", [0.0, float("nan"), 0.5])), ":4:", "wrist", "NaN"),
    ("inf", lambda: _demo(_frame(3, "t", float("inf"))), ":4:", "'t'", "inf"),
    ("huge", lambda: _demo(_frame(7, "alpha_deg", [1e300] * 6)), ":8:", "alpha_deg", "1e+300"),
    ("huge position", lambda: _demo(_frame(7, "object", [0.0, 0.0, 1e12])), ":8:", "object", "1000000000000"),
    ("wrong shape", lambda: _demo(_frame(2, "alpha_deg", [1, 2, 3])), ":3:", "alpha_deg", "[1, 2, 3]"),
    ("header only", lambda: _demo_lines()[0] + "\n", "only 0 usable frames"),
]


@pytest.mark.parametrize(("case", "make", "must"), [(c[0], c[1], c[2:]) for c in DEMO_CASES],
                         ids=[c[0] for c in DEMO_CASES])
def test_demonstration_jsonl(tmp_path, capsys, case, make, must):
    p = tmp_path / "demo.jsonl"
    p.write_text(make())
    out = tmp_path / "lib.json"
    out.write_text('{"earlier": "library"}\n')
    _one_line_error(capsys, ["library", "build", "--demo", str(p), "--out", str(out), "--force"], str(p), *must)
    assert out.read_text() == '{"earlier": "library"}\n'  # the file that was there is not lost


# ----------------------------------------------------------------------------- reach-trial JSONL


def _trial(**over) -> dict:
    t = {"objects": [{"id": "o0", "class": "cup", "xyz": [0.0, 0.1, 0.6], "size": [0.08, 0.1, 0.08]},
                     {"id": "o1", "class": "apple", "xyz": [0.2, 0.1, 0.6]}],
         "intended": "o0", "spacing_m": 0.2,
         "wrist": [[0.05 * k, 0.0, 0.3, 0.3 + 0.02 * k] for k in range(15)]}
    t.update(over)
    return t


def _trials(*rows) -> str:
    return "\n".join(json.dumps(r) for r in rows) + "\n"


TRIAL_CASES = [
    ("truncated", lambda: _trials(_trial(), _trial())[:-30], ":2:", "not valid JSON"),
    ("empty", lambda: "", "no trials"),
    ("wrong type", lambda: _trials(_trial(), _trial(spacing_m="wide")), ":2:", "spacing_m", "'wide'"),
    ("nan", lambda: _trials(_trial(objects=[{"id": "o0", "class": "cup", "xyz": [0.0, float("nan"), 0.6]}])),
     ":1:", "objects[0].xyz", "nan"),
    ("inf", lambda: _trials(_trial(), _trial(wrist=[[float("inf"), 0.0, 0.0, 0.5]])), ":2:", "wrist[0]", "inf"),
    ("huge", lambda: _trials(_trial(wrist=[[0.0, 1e300, 0.0, 0.5], [0.1, 1e300, 0.0, 0.5]])), ":1:", "wrist[0]",
     "1e+300"),
    ("huge object", lambda: _trials(_trial(objects=[{"id": "o0", "class": "cup", "xyz": [1e200, 0.0, 0.6]}])),
     ":1:", "objects[0].xyz", "1e+200"),
    ("wrong shape", lambda: _trials(_trial(wrist=[[0.0, 0.1, 0.2]])), ":1:", "wrist[0]", "[0.0, 0.1, 0.2]"),
]


@pytest.mark.parametrize(("case", "make", "must"), [(c[0], c[1], c[2:]) for c in TRIAL_CASES],
                         ids=[c[0] for c in TRIAL_CASES])
def test_reach_trial_jsonl(tmp_path, capsys, case, make, must):
    p = tmp_path / "trials.jsonl"
    p.write_text(make())
    _one_line_error(capsys, ["intent", "eval", "--trials", str(p)], str(p), *must)


# ----------------------------------------------------------------------------- model manifest


def _manifest_copy(tmp_path: Path, edit) -> Path:
    src = ROOT / "models_onnx" / "manifest.toml"
    text = src.read_text()
    dst = tmp_path / "manifest.toml"
    dst.write_text(edit(text))
    return dst


MANIFEST_CASES = [
    ("truncated", lambda t: t[: t.index("[models.detector]") + 12], "not valid TOML"),
    ("empty", lambda t: "", "no model named 'detector'"),
    ("wrong type", lambda t: t.replace('[models.detector]\nfile = "', '[models.detector]\nfile = 3\nx = "', 1),
     "[models.detector]", "'file'", "3"),
    ("nan", lambda t: "[models.detector]\nfile = nan\nsha256 = \"00\"\n", "[models.detector]", "'file'", "nan"),
    ("huge", lambda t: '[models.detector]\nfile = "detector.onnx"\nsha256 = "' + "a" * 100000 + '"\n',
     "[models.detector]", "sha256"),
    ("wrong shape", lambda t: "models = [1, 2]\n", "[models] must be a table", "[1, 2]"),
    ("not UTF-8", lambda t: "\udcff", "not UTF-8"),
]


@pytest.mark.parametrize(("case", "edit", "must"), [(c[0], c[1], c[2:]) for c in MANIFEST_CASES],
                         ids=[c[0] for c in MANIFEST_CASES])
def test_model_manifest(tmp_path, case, edit, must):
    from rt.errors import ModelError
    from rt.perception.models import model_path

    if case == "not UTF-8":
        p = tmp_path / "manifest.toml"
        p.write_bytes(b'[models.detector]\nfile = "d\xff.onnx"\n')
    else:
        p = _manifest_copy(tmp_path, edit)
    with pytest.raises(ModelError) as exc:
        model_path("detector", manifest=p)
    msg = str(exc.value)
    assert "\n" not in msg and str(p) in msg, msg
    for m in must:
        assert m in msg, (m, msg)
    assert len(msg) < 400, msg


# ----------------------------------------------------------------------------- calibration TOML

CALIB_CASES = [
    ("truncated", "schema = 1\n[dof.pinky]\nraw_open = ", "invalid TOML"),
    ("empty", "", None),
    ("wrong type", '[dof.index]\nraw_open = "open"\n', "dof.index.raw_open", "'open'"),
    ("nan", "[dof.index]\nangle_closed_deg = nan\n", "dof.index.angle_closed_deg", "nan"),
    ("inf", "[dof.ring]\nforce_n_per_unit = inf\n", "dof.ring.force_n_per_unit", "inf"),
    ("huge", "[dof.middle]\nangle_closed_deg = 1e300\n", "dof.middle.angle_closed_deg", "1e+300"),
    ("huge force", "[dof.middle]\nforce_n_per_unit = 1e30\n", "dof.middle.force_n_per_unit", "1e+30"),
    ("wrong shape", "[dof.middle]\nraw_open = [1000, 0]\n", "dof.middle.raw_open", "[1000, 0]"),
    ("not UTF-8", b"[dof.middle]\nraw_open = 1000 # \xff\n", "not UTF-8"),
]


@pytest.mark.parametrize(("case", "text", "must"), [(c[0], c[1], c[2:]) for c in CALIB_CASES],
                         ids=[c[0] for c in CALIB_CASES])
def test_calibration_toml(tmp_path, capsys, case, text, must):
    p = tmp_path / "cal.toml"
    if isinstance(text, bytes):
        p.write_bytes(text)
    else:
        p.write_text(text)
    argv = ["hand", "ping", "--port", str(tmp_path / "no-such-port"), "--calibration", str(p)]
    if must == (None,):  # an empty per-hand file overrides nothing: the port is what fails
        _one_line_error(capsys, argv, "no-such-port")
        return
    _one_line_error(capsys, argv, str(p), *must)


# ----------------------------------------------------------------------------- folder recording


def _recording(tmp_path: Path, n: int = 12) -> Path:
    from rt.camera.base import Intrinsics
    from rt.camera.recorder import FolderRecorder

    rec = tmp_path / "rec"
    intr = Intrinsics(64, 48, 50.0, 50.0, 32.0, 24.0)
    from rt.camera.base import Frame

    with FolderRecorder(rec, intr) as r:
        for k in range(n):
            color = np.full((48, 64, 3), 40 + k, np.uint8)
            depth = np.full((48, 64), 700, np.uint16)
            r.write(Frame(k, k / 30, color, depth, intr, k / 30))
    return rec


def _edit_json(path: Path, **over):
    d = json.loads(path.read_text())
    d.update(over)
    path.write_text(json.dumps(d))


def _read_all(rec: Path) -> None:
    from rt.camera.folder import FolderSource
    from rt.errors import CameraEndOfStream

    src = FolderSource(rec)
    src.open()
    try:
        while True:
            src.read()
    except CameraEndOfStream:
        pass
    finally:
        src.close()


FOLDER_CASES = [
    ("truncated intrinsics", lambda r: (r / "intrinsics.json").write_text((r / "intrinsics.json").read_text()[:30]),
     "intrinsics.json", "not valid JSON"),
    ("empty frame list", lambda r: (r / "frames.jsonl").write_text(""), "frames.jsonl", "no frames"),
    ("wrong type", lambda r: _edit_json(r / "intrinsics.json", fx="fifty"), "intrinsics.json", "fx", "'fifty'"),
    ("nan", lambda r: _edit_json(r / "intrinsics.json", fy=float("nan")), "intrinsics.json", "fy", "nan"),
    ("inf", lambda r: _edit_json(r / "intrinsics.json", ppx=float("inf")), "intrinsics.json", "ppx", "inf"),
    ("huge", lambda r: _edit_json(r / "intrinsics.json", width=10**9, height=10**9), "intrinsics.json", "width",
     "1000000000"),
    ("wrong shape", lambda r: _edit_json(r / "intrinsics.json", width=65), "depth", "64x48", "65x48"),
    ("truncated frame list", lambda r: (r / "frames.jsonl").write_text((r / "frames.jsonl").read_text()[:-20]),
     "frames.jsonl:12", "not valid JSON"),
]


@pytest.mark.parametrize(("case", "edit", "must"), [(c[0], c[1], c[2:]) for c in FOLDER_CASES],
                         ids=[c[0] for c in FOLDER_CASES])
def test_folder_recording(tmp_path, capsys, case, edit, must):
    from rt.errors import ProsthandError

    rec = _recording(tmp_path)
    edit(rec)
    with pytest.raises(ProsthandError) as exc:
        _read_all(rec)
    msg = str(exc.value)
    assert "\n" not in msg and str(rec) in msg, msg
    for m in must:
        assert m in msg, (m, msg)


def test_a_bad_frame_in_the_middle_of_a_recording_is_an_event_and_the_session_report_is_whole(tmp_path):
    """A truncated PNG in the middle of a recording: the session goes on (camera.error), the
    report folder gets every file."""
    rec = _recording(tmp_path, n=40)
    bad = sorted((rec / "color").iterdir())[20]
    bad.write_bytes(bad.read_bytes()[:30])
    (sorted((rec / "depth").iterdir())[25]).write_bytes(b"")
    rep = tmp_path / "rep"
    code = main(["profile", "--recording", str(rec), "--frames", "60", "--report", str(rep), "--json"])
    assert code == 0
    doc = json.loads((rep / "profile.json").read_text())
    assert doc["safety"]["faults_seen"]["camera_errors"] == 2
    assert (rep / "latency.png").exists()


def test_a_bad_frame_names_its_file(tmp_path):
    from rt.camera.folder import FolderSource
    from rt.errors import CameraError

    rec = _recording(tmp_path)
    bad = sorted((rec / "color").iterdir())[3]
    bad.write_bytes(bad.read_bytes()[:40])
    src = FolderSource(rec)
    src.open()
    for _ in range(3):
        src.read()
    with pytest.raises(CameraError, match=str(bad)):
        src.read()
    assert src.read().index == 4  # the next frame reads


# ----------------------------------------------------------------------------- model file (.onnx)


def _onnx_cases(tmp_path: Path) -> dict[str, Path]:
    from rt.perception.models import model_path

    good = model_path("detector")
    data = good.read_bytes()
    out = {}
    out["truncated"] = tmp_path / "truncated.onnx"
    out["truncated"].write_bytes(data[: len(data) // 3])
    out["empty"] = tmp_path / "empty.onnx"
    out["empty"].write_bytes(b"")
    out["garbage"] = tmp_path / "garbage.onnx"
    out["garbage"].write_bytes(np.random.default_rng(0).integers(0, 256, 5000, dtype=np.uint8).tobytes())
    out["wrong model"] = tmp_path / "wrong.onnx"  # a valid ONNX file that is not a detector (hand landmarks)
    shutil.copy(model_path("hand_landmark"), out["wrong model"])
    return out


@pytest.mark.parametrize("case", ["truncated", "empty", "garbage", "wrong model"])
def test_model_file(tmp_path, capsys, case):
    img = tmp_path / "img.png"
    cv2.imwrite(str(img), np.zeros((48, 64, 3), np.uint8))
    path = _onnx_cases(tmp_path)[case]
    line = _one_line_error(capsys, ["detect", "--model", str(path), "--format", "yolox", str(img)], str(path))
    assert len(line) < 600, line


def test_a_modified_shipped_model_is_refused_naming_both_hashes(tmp_path):
    from rt.errors import ModelError
    from rt.perception.models import MODELS_DIR, model_path

    man = tmp_path / "manifest.toml"
    shutil.copy(MODELS_DIR / "manifest.toml", man)
    good = model_path("detector")
    bad = tmp_path / good.name
    bad.write_bytes(good.read_bytes()[:-1] + b"\x00")
    with pytest.raises(ModelError, match="does not match its manifest: expected sha256 .*, actual "):
        model_path("detector", manifest=man)
