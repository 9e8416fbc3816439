"""Demonstration JSONL: round trip and errors naming file, line and field."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rt.errors import InputError
from rt.gesture.demo_io import load_demonstration, save_demonstration
from tools.synth_demos import synth_demonstration


def _write(path: Path, lines: list) -> Path:
    path.write_text("\n".join(x if isinstance(x, str) else json.dumps(x) for x in lines) + "\n")
    return path


HEADER = {"class": "cup", "size_m": [0.08, 0.1, 0.08], "hand": "right"}


def _frames(n: int = 12) -> list[dict]:
    return [
        {"t": k / 30, "wrist": [0.3 - 0.01 * k, 0.2, 0.4], "object": [0.0, 0.1, 0.5], "alpha_deg": [k, k, k, k, 5, 10]}
        for k in range(n)
    ]


def test_round_trip_radians_inside(tmp_path):
    demo = synth_demonstration("cup", seed=3)
    p = tmp_path / "cup.jsonl"
    save_demonstration(demo, p)
    back = load_demonstration(p)
    assert back.class_name == "cup" and back.hand == "right"
    assert back.n_frames == demo.n_frames
    assert np.allclose(back.alpha_rad, demo.alpha_rad, atol=np.radians(0.001))
    assert np.allclose(back.wrist, demo.wrist, atol=1e-5)
    assert back.cloud_m is not None and back.cloud_m.shape == demo.cloud_m.shape
    assert back.extra["synthetic"] is True
    assert len(back.sha256) == 64
    first = json.loads(p.read_text().splitlines()[1])
    assert first["alpha_deg"] == pytest.approx(np.degrees(demo.alpha_rad[0]), abs=1e-3)


def test_null_frames_are_dropped_and_counted(tmp_path):
    frames = _frames(14)
    frames[3]["wrist"] = None
    frames[5]["alpha_deg"] = None
    demo = load_demonstration(_write(tmp_path / "d.jsonl", [HEADER, *frames, ""]))
    assert demo.n_frames == 12 and demo.frames_dropped == 2
    assert demo.alpha_rad[1, 0] == pytest.approx(np.radians(1.0))


@pytest.mark.parametrize(
    "mutate, expected",
    [
        (lambda h, f: f.__setitem__(2, {**f[2], "wrist": [0.1, 0.2]}), ":4: field 'wrist': expected a list of 3"),
        (lambda h, f: f.__setitem__(0, {**f[0], "alpha_deg": [1, 2, 3, 4, 5, "x"]}), ":2: field 'alpha_deg'"),
        (lambda h, f: f.__setitem__(4, {**f[4], "t": 0.0}), ":6: field 't': times must increase"),
        (lambda h, f: f[1].pop("object"), ":3: field 'object': missing"),
        (lambda h, f: h.pop("size_m"), ":1: field 'size_m': missing"),
        (lambda h, f: h.__setitem__("hand", "both"), ":1: field 'hand'"),
        (lambda h, f: h.__setitem__("size_m", [0.1, -0.1, 0.1]), ":1: field 'size_m': sizes must be > 0"),
        (lambda h, f: h.__setitem__("class", ""), ":1: field 'class'"),
    ],
)
def test_malformed_fields_are_named(tmp_path, mutate, expected):
    header, frames = dict(HEADER), _frames()
    mutate(header, frames)
    p = _write(tmp_path / "bad.jsonl", [header, *frames])
    with pytest.raises(InputError) as exc:
        load_demonstration(p)
    assert str(p) in str(exc.value)
    assert expected in str(exc.value)


def test_bad_json_line_and_missing_header(tmp_path):
    p = _write(tmp_path / "j.jsonl", [HEADER, *_frames()[:5], "{not json", *_frames()[5:]])
    with pytest.raises(InputError, match=r"j.jsonl:7: invalid JSON"):
        load_demonstration(p)
    p2 = _write(tmp_path / "h.jsonl", _frames())
    with pytest.raises(InputError, match="header line"):
        load_demonstration(p2)
    with pytest.raises(InputError, match="only 3 usable frames"):
        load_demonstration(_write(tmp_path / "s.jsonl", [HEADER, *_frames(3)]))
    with pytest.raises(InputError, match="not found"):
        load_demonstration(tmp_path / "none.jsonl")
    (tmp_path / "e.jsonl").write_text("")
    with pytest.raises(InputError, match="empty"):
        load_demonstration(tmp_path / "e.jsonl")


# --------------------------------------------------------------------------- bad input (issue 17)


@pytest.mark.parametrize(
    "lines, expected",
    [
        # too few samples: the last line, the field and the count
        (lambda h, f: [h, *f[:7]], r"bad.jsonl:8: field 't': only 7 usable frames \(lines 2-8\)"),
        (lambda h, f: [h, *f[:8], {**f[8], "wrist": None}, f[9]],
         r"bad.jsonl:11: field 't': only 9 usable frames \(lines 2-11, 1 dropped for null fields\)"),
        # NaN / Infinity (JSON tokens Python accepts) are not finite numbers
        (lambda h, f: [h, *f[:3], '{"t": 0.1, "wrist": [NaN, 0.2, 0.4], "object": [0, 0.1, 0.5], '
                       '"alpha_deg": [1, 1, 1, 1, 5, 10]}', *f[4:]],
         r"bad.jsonl:5: field 'wrist': expected a list of 3 finite numbers, got \[NaN"),
        (lambda h, f: [h, *f[:2], '{"t": NaN, "wrist": [0.3, 0.2, 0.4], "object": [0, 0.1, 0.5], '
                       '"alpha_deg": [1, 1, 1, 1, 5, 10]}', *f[3:]],
         r"bad.jsonl:4: field 't': expected a finite number \(s\), got nan"),
        (lambda h, f: [h, *f[:5], {**f[5], "alpha_deg": [1, 2, 3, 4, 5, float("inf")]}, *f[6:]],
         r"bad.jsonl:7: field 'alpha_deg': expected a list of 6 finite numbers"),
        # non-increasing time: equal and decreasing
        (lambda h, f: [h, *f[:4], {**f[4], "t": f[3]["t"]}, *f[5:]],
         r"bad.jsonl:6: field 't': times must increase strictly"),
        (lambda h, f: [h, *f[:8], {**f[8], "t": 0.01}, *f[9:]], r"bad.jsonl:10: field 't': times must increase strictly"),
    ],
)
def test_bad_demonstrations_name_file_line_and_field(tmp_path, lines, expected):
    p = _write(tmp_path / "bad.jsonl", lines(dict(HEADER), _frames(12)))
    with pytest.raises(InputError, match=expected) as exc:
        load_demonstration(p)
    assert len(str(exc.value).splitlines()) == 1


def test_unknown_class_is_named_with_a_suggestion(tmp_path):
    from rt.gesture.demo_io import load_class_list

    classes = tmp_path / "classes.txt"
    classes.write_text("# detector classes\ncup\nbottle\n\nfork  # pinch\n")
    assert load_class_list(classes) == ["cup", "bottle", "fork"]
    p = _write(tmp_path / "d.jsonl", [{**HEADER, "class": "cupp"}, *_frames()])
    with pytest.raises(InputError, match=r"d.jsonl:1: field 'class': unknown class 'cupp' .*did you mean 'cup'\?"):
        load_demonstration(p, load_class_list(classes))
    assert load_demonstration(_write(tmp_path / "ok.jsonl", [{**HEADER, "class": "CUP"}, *_frames()]), ["cup"]).class_name == "CUP"
    assert load_demonstration(p).class_name == "cupp"  # no class list: any class
    (tmp_path / "empty.txt").write_text("# nothing\n")
    with pytest.raises(InputError, match="empty.txt: class list is empty"):
        load_class_list(tmp_path / "empty.txt")


def test_non_finite_values_of_an_in_memory_demonstration_are_named():
    from dataclasses import replace

    from rt.gesture.sggm import segment_demonstration

    demo = synth_demonstration("cup", seed=3)
    alpha = demo.alpha_rad.copy()
    alpha[7, 2] = np.nan
    with pytest.raises(InputError, match=r"mem.jsonl: frame 7: field alpha 'middle' is not finite"):
        segment_demonstration(replace(demo, alpha_rad=alpha, source="mem.jsonl"))


def test_joints_loader_errors_name_the_file_and_frame(tmp_path):
    from rt.gesture.grab import demonstration_from_joints, load_grab_folder, load_joints

    (tmp_path / "demos").mkdir()
    demo_p = _write(tmp_path / "demos" / "x.jsonl", [HEADER, *_frames(12)])
    joints = np.zeros((12, 21, 3), np.float32)
    joints[:, :, 0] = np.linspace(0, 0.1, 21)[None, :]
    joints[:, :, 1] = np.linspace(0, 0.05, 21)[None, :] ** 2
    j = tmp_path / "joints"
    j.mkdir()
    np.save(j / "bad_shape.npy", np.zeros((12, 20, 3), np.float32))
    with pytest.raises(InputError, match=r"bad_shape.npy: expected joints of shape \[N, 21, 3\], got \[12, 20, 3\]"):
        load_joints(j / "bad_shape.npy")
    nan = joints.copy()
    nan[4, 8, 2] = np.nan
    np.save(j / "nan.npy", nan)
    with pytest.raises(InputError, match=r"nan.npy: frame 4: joint 8 coordinate z is not finite"):
        load_joints(j / "nan.npy")
    np.save(j / "short.npy", joints[:11])
    with pytest.raises(InputError, match=r"short.npy: 11 frames, but .*x.jsonl has 12"):
        demonstration_from_joints(j / "short.npy", demo_p)
    with pytest.raises(InputError, match=r"x.npy: joints file not found"):
        load_grab_folder(tmp_path)
    (j / "text.npy").write_text("not an array")
    with pytest.raises(InputError, match=r"text.npy: not a readable .npy array"):
        load_joints(j / "text.npy")


def test_joints_loader_computes_the_projects_angles(tmp_path):
    """A GRAB-format folder from synthetic joints: wrist = joint 0, alpha = alpha_from_keypoints."""
    from rt.gesture.grab import load_grab_folder
    from tests.test_hand_angles import hand

    (tmp_path / "demos").mkdir()
    (tmp_path / "joints").mkdir()
    frames = _frames(12)
    _write(tmp_path / "demos" / "cup_lift.jsonl", [HEADER, *frames])
    joints = np.stack([hand((5 * k, 4 * k, 3 * k, 2 * k), thumb_tilt_deg=k) + frames[k]["wrist"] for k in range(12)])
    np.save(tmp_path / "joints" / "cup_lift.npy", joints.astype(np.float32))
    (demo,) = load_grab_folder(tmp_path)
    assert demo.source.endswith("cup_lift.npy") and demo.extra["angles_from"] == "joints"
    assert np.allclose(demo.wrist, joints[:, 0], atol=1e-6)
    assert np.degrees(demo.alpha_rad[11, :4]) == pytest.approx([55, 44, 33, 22], abs=0.01)
    (as_file,) = load_grab_folder(tmp_path, angles="demos")
    assert as_file.alpha_rad[11, 0] == pytest.approx(np.radians(11))
