"""Gesture library: file format and validation, lookup by class / size / registration, default."""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rt.errors import InputError
from rt.gesture.build import build_entries
from rt.gesture.library import (
    DEFAULT_CLASS,
    DEFAULT_CLOSED_DEG,
    DEFAULT_OPEN_DEG,
    GestureLibrary,
    LibraryEntry,
    default_library_path,
    default_power_grasp,
)
from rt.gesture.sggm import GestureFunction
from rt.gesture.shapes import REAL_SIZES_M, object_cloud
from tools.synth_demos import OBJECTS, synth_demonstration


def _entry(name: str, size, value_deg: float, cloud=None) -> LibraryEntry:
    c = np.zeros((6, 5))
    c[:, 0] = np.radians(value_deg)
    return LibraryEntry(name, np.array(size, dtype=float), GestureFunction(c, 0.05, 0.45), cloud_m=cloud)


@pytest.fixture(scope="module")
def small_lib() -> GestureLibrary:
    return GestureLibrary(build_entries([synth_demonstration("cup", 1), synth_demonstration("fork", 2)]))


def test_save_load_round_trip(tmp_path, small_lib):
    p = tmp_path / "lib.json"
    small_lib.save(p)
    doc = json.loads(p.read_text())
    assert doc["format"] == "prosthand-gesture-library" and doc["version"] == 2
    e0 = doc["entries"][0]
    assert len(e0["coefficients_deg"]) == 6 and all(len(r) == 5 for r in e0["coefficients_deg"])
    assert e0["provenance"]["synthetic"] is True and len(e0["provenance"]["demos"][0]["sha256"]) == 0
    back = GestureLibrary.load(p)
    assert [e.class_name for e in back.entries] == ["cup", "fork"]
    for a, b in zip(small_lib.entries, back.entries, strict=True):
        assert np.allclose(a.function.coeffs, b.function.coeffs, rtol=1e-12)
        assert a.function.d_min == b.function.d_min
        for d in (0.0, 0.1, 0.2, 0.3, 1.0):
            assert np.allclose(a.function.evaluate(d), b.function.evaluate(d))
    assert back.entries[0].cloud_m is not None


@pytest.mark.parametrize(
    "mutate, expected",
    [
        (lambda d: d.__setitem__("format", "something-else"), "format: expected 'prosthand-gesture-library'"),
        (lambda d: d.__setitem__("version", 7), "version: expected one of [1, 2], got 7"),
        (lambda d: d.__setitem__("entries", {}), "entries: expected a list"),
        (lambda d: d["entries"][1].__setitem__("coefficients_deg", [[1, 2, 3, 4]] * 6), "entries[1].coefficients_deg: expected 6 lists of 5 numbers"),
        (lambda d: d["entries"][0].__setitem__("size_m", [0.1, 0.1]), "entries[0].size_m: expected 3 positive numbers"),
        (lambda d: d["entries"][0].__setitem__("d_range_m", [0.4, 0.1]), "entries[0].d_range_m"),
        (lambda d: d["entries"][1].__setitem__("hand", "middle"), "entries[1].hand"),
        (lambda d: d["entries"][0].pop("class"), "entries[0].class"),
        (lambda d: d["entries"][0].__setitem__("cloud_m", [[0, 0]]), "entries[0].cloud_m"),
        (lambda d: d["entries"][0].__setitem__("provenance", "me"), "entries[0].provenance"),
    ],
)
def test_malformed_library_names_the_field(tmp_path, small_lib, mutate, expected):
    doc = small_lib.to_json()
    mutate(doc)
    p = tmp_path / "lib.json"
    p.write_text(json.dumps(doc))
    with pytest.raises(InputError) as exc:
        GestureLibrary.load(p)
    assert f"{p}: " in str(exc.value) and expected in str(exc.value)


def test_foreign_and_broken_files(tmp_path):
    (tmp_path / "a.json").write_text("[1, 2]")
    with pytest.raises(InputError, match="not a gesture library"):
        GestureLibrary.load(tmp_path / "a.json")
    (tmp_path / "b.json").write_text('{"format": ')
    with pytest.raises(InputError, match="invalid JSON"):
        GestureLibrary.load(tmp_path / "b.json")
    with pytest.raises(InputError, match="not found"):
        GestureLibrary.load(tmp_path / "none.json")


def test_lookup_by_class_and_default_power_grasp(small_lib, caplog):
    r = small_lib.lookup("Cup")
    assert r.entry.class_name == "cup" and r.warning is None and not r.is_default
    with caplog.at_level(logging.WARNING, logger="rt.gesture.library"):
        r = small_lib.lookup("banana", size_m=np.array([0.2, 0.04, 0.04]))
    assert r.is_default and r.entry.class_name == DEFAULT_CLASS
    assert "banana" in r.warning and "default power grasp" in r.warning
    assert any("default power grasp" in m for m in caplog.messages)


def test_default_power_grasp_is_the_documented_smoothstep():
    f = default_power_grasp().function
    assert np.allclose(np.degrees(f.evaluate(0.35)), DEFAULT_OPEN_DEG)
    assert np.allclose(np.degrees(f.evaluate(1.0)), DEFAULT_OPEN_DEG)  # clamped
    assert np.allclose(np.degrees(f.evaluate(0.05)), DEFAULT_CLOSED_DEG)
    assert np.allclose(np.degrees(f.evaluate(0.20)), (np.array(DEFAULT_OPEN_DEG) + DEFAULT_CLOSED_DEG) / 2)


def test_lookup_by_size_among_competing_entries():
    lib = GestureLibrary([_entry("cup", [0.07, 0.08, 0.07], 10), _entry("cup", [0.12, 0.14, 0.12], 20)])
    assert np.degrees(lib.lookup("cup", size_m=np.array([0.13, 0.115, 0.12])).entry.function.evaluate(0.2))[0] == pytest.approx(20)
    small = lib.lookup("cup", size_m=np.array([0.075, 0.07, 0.08]))  # extents in any order
    assert np.degrees(small.entry.function.evaluate(0.2))[0] == pytest.approx(10)
    assert small.size_mismatch < 0.1 and small.candidates == 2
    assert np.degrees(lib.lookup("cup").entry.function.evaluate(0.2))[0] == pytest.approx(10)  # file order


def test_lookup_by_registration_recovers_the_stored_object():
    # two entries of the same class and the same size: only the clouds tell them apart
    size = REAL_SIZES_M["cup"]
    mug = object_cloud("cup", size, 300, seed=1)
    bowlish = object_cloud("bowl", size, 300, seed=1)
    lib = GestureLibrary([_entry("cup", size, 10, cloud=bowlish), _entry("cup", size, 20, cloud=mug)])
    r = Rotation.from_euler("xyz", [25, 60, -40], degrees=True).as_matrix()
    observed = object_cloud("cup", size, 250, seed=7) @ r.T + [0.05, 0.15, 0.6]
    res = lib.lookup("cup", size_m=np.array(size), cloud=observed)
    assert np.degrees(res.entry.function.evaluate(0.2))[0] == pytest.approx(20)
    assert res.fitness > 0.6
    observed_b = object_cloud("bowl", size, 250, seed=7) @ r.T + [0.05, 0.15, 0.6]
    res_b = lib.lookup("cup", size_m=np.array(size), cloud=observed_b)
    assert np.degrees(res_b.entry.function.evaluate(0.2))[0] == pytest.approx(10)


def test_other_hand_entries_are_used_mirrored():
    lib = GestureLibrary([_entry("cup", [0.1, 0.1, 0.1], 10, cloud=np.array([[0.01, 0, 0]] * 4) + np.eye(4, 3))])
    r = lib.lookup("cup", hand="left")
    assert r.entry.hand == "left" and r.entry.provenance["mirrored_from"] == "right"
    assert np.allclose(r.entry.cloud_m[:, 0], -lib.entries[0].cloud_m[:, 0])


def test_shipped_default_library():
    p = default_library_path()
    assert p.is_file()
    lib = GestureLibrary.load(None)
    assert lib.classes() == sorted(OBJECTS)
    for e in lib.entries:
        assert e.hand == "right" and e.provenance["synthetic"] is True
        assert "SYNTHETIC" in e.provenance["note"]
        assert e.cloud_m is not None and len(e.provenance["demos"]) == 3
        alpha = np.degrees(e.function.evaluate(e.d_end))
        assert np.all(alpha > 20) and np.all(alpha < 100), (e.class_name, alpha)


def test_an_unknown_class_takes_the_entry_nearest_in_size_when_asked(small_lib, caplog):
    """[library] unknown_class = "nearest_size" (a session's default): a class with no entry
    takes the entry whose object is nearest in size within the tolerance (a bowl the
    detector calls "orange" gets the bowl's gesture), else the default power grasp."""
    cup = next(e for e in small_lib.entries if e.class_name == "cup")
    assert small_lib.unknown_class == "power_grasp"  # the library's own default: eval and build unchanged
    assert small_lib.lookup("orange", size_m=cup.size_m * 1.05).is_default
    small_lib.unknown_class = "nearest_size"
    with caplog.at_level(logging.WARNING, logger="rt.gesture.library"):
        r = small_lib.lookup("orange", size_m=cup.size_m[::-1] * 1.05)  # orientation does not matter
    assert r.entry.class_name == "cup" and not r.is_default and r.size_mismatch == pytest.approx(0.05, abs=1e-6)
    assert "'cup' entry, the object nearest in size" in r.warning and any("nearest in size" in m for m in caplog.messages)
    assert small_lib.lookup("crate", size_m=np.array([0.5, 0.4, 0.3])).is_default  # nothing near enough
    assert small_lib.lookup("orange").is_default  # no size observed
    small_lib.unknown_size_tolerance = 0.01
    assert small_lib.lookup("orange", size_m=cup.size_m * 1.05).is_default
    assert small_lib.lookup("cup", size_m=cup.size_m * 3).entry.class_name == "cup"  # a known class is unaffected
