"""calib.angle_map: the RH56 default map, per-hand overrides and range checks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from calib.angle_map import AngleMap
from firmware_bridge.errors import CalibrationError, HandValueError


def test_default_map_open_is_1000_and_round_trips():
    m = AngleMap.load()
    assert list(m.to_raw(np.zeros(6))) == [1000] * 6
    closed = m.alpha_max_rad
    assert list(m.to_raw(closed)) == [0] * 6
    assert math.isclose(m.alpha_max_rad[3], math.radians(92.82))
    raw = np.array([0, 250, 500, 750, 1000, 333])
    assert np.allclose(m.to_raw(m.to_rad(raw)), raw)
    assert np.allclose(m.to_deg(m.to_raw_deg([10, 20, 30, 40, 10, 20])), [10, 20, 30, 40, 10, 20], atol=0.1)


def test_out_of_range_raises_unless_clip():
    m = AngleMap.load()
    with pytest.raises(HandValueError, match="index"):
        m.to_raw(np.radians([0, 0, 0, 100, 0, 0]))
    with pytest.raises(HandValueError):
        m.to_raw(np.radians([0, 0, 0, -5, 0, 0]))
    with pytest.raises(HandValueError):
        m.to_raw([0, 0, 0, float("nan"), 0, 0], clip=True)
    assert m.to_raw(np.radians([0, 0, 0, 100, 0, 0]), clip=True)[3] == 0


def test_forces_use_the_published_per_dof_fits():
    m = AngleMap.load()
    # correlllab/rh56_controller: "maximal forces at r=1000: index ~7.06 N, middle ~6.47 N,
    # thumb_bend ~12.93 N" (F = a r + b); ring/pinky reuse middle, thumb rotation thumb bend
    assert np.allclose(m.forces_n([1000] * 6), [6.47, 6.47, 6.47, 7.064, 12.931, 12.931])
    assert np.allclose(m.force_raw(m.forces_n([123] * 6)), 123)
    # an unloaded sensor reads 0 N (not the fit's offset); a small raw reading never goes negative
    assert np.all(m.forces_n([0] * 6) == 0.0)
    assert np.all(m.forces_n([10] * 6) >= 0.0) and m.forces_n([10] * 6)[3] == 0.0
    assert np.allclose(m.forces_n([-100] * 6), -100 * m.force_n_per_unit)
    # newtons -> raw inverts the fit: 4 N on the index is (4 + 0.414) / 0.007478 raw
    assert np.isclose(m.force_raw([4.0] * 6)[3], (4.0 + 0.414) / 0.007478)


def test_force_offset_is_validated(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[dof.index]\nforce_offset_n = 9.0\n")
    with pytest.raises(CalibrationError, match="force_offset_n"):
        AngleMap.load(p)


def test_per_hand_override(tmp_path):
    p = tmp_path / "hand7.toml"
    p.write_text("[dof.index]\nraw_closed = 100\nangle_closed_deg = 80.0\n")
    m = AngleMap.load(p)
    assert m.to_raw(np.radians([0, 0, 0, 80, 0, 0]))[3] == 100
    assert m.to_raw(np.radians([0, 0, 0, 0, 0, 0]))[3] == 1000
    assert math.isclose(m.alpha_max_rad[0], math.radians(92.82))  # others from the default
    assert m.source == str(p)


@pytest.mark.parametrize("text, words", [
    ("[dof.thumb]\nraw_open = 1\n", ["dof.thumb"]),
    ("[dof.index]\nraw_opn = 1\n", ["dof.index.raw_opn"]),
    ("[dof.index]\nraw_open = 'x'\n", ["dof.index.raw_open"]),
    ("[dof.index]\nraw_open = 1200\n", ["dof.index.raw_open", "1200"]),
    ("[dof.index]\nraw_open = 0\n", ["raw_open equals raw_closed"]),
    ("colour = 1\n", ["colour"]),
    ("[dof.index\n", ["invalid TOML"]),
])
def test_bad_files_name_file_and_key(tmp_path, text, words):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(CalibrationError) as err:
        AngleMap.load(p)
    assert str(p) in str(err.value)
    for w in words:
        assert w in str(err.value)


def test_missing_file():
    with pytest.raises(CalibrationError, match="not found"):
        AngleMap.load("/nonexistent/hand.toml")
