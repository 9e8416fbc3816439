"""Anticipation (rt.control.anticipation): the lead distance and the pre-commit pre-shape."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from calib.angle_map import AngleMap
from rt.control.anticipation import Lead, Preshape
from rt.control.limits import HandLimits
from rt.gesture.library import GestureLibrary
from rt.intent.base import SceneObject


def test_lead_extrapolates_an_approach_and_never_passes_d_min():
    lead = Lead(0.1)
    out = [lead.ahead(k / 30, 0.5 - 0.3 * k / 30, 0.05) for k in range(10)]  # 0.3 m/s toward the object
    assert out[0] == 0.5 and out[1] == pytest.approx(0.49)  # too little history: D itself
    assert out[-1] == pytest.approx(0.5 - 0.3 * 9 / 30 - 0.03, abs=1e-9)  # 0.1 s ahead at 0.3 m/s
    near = [lead.ahead(10 / 30 + k / 30, 0.06 - 0.3 * k / 30, 0.05) for k in range(3)]
    assert min(near) >= 0.05


def test_lead_is_off_when_the_wrist_moves_away_or_lead_is_zero():
    away, off = Lead(0.1), Lead(0.0)
    for k in range(6):
        d = 0.3 + 0.1 * k / 30
        assert away.ahead(k / 30, d, 0.05) == d
        assert off.ahead(k / 30, 0.5 - 0.3 * k / 30, 0.05) == 0.5 - 0.3 * k / 30


@dataclass
class Est:
    running: str | None
    confidence: float | None


def _preshape(enabled=True):
    lib = GestureLibrary.load(None)
    limits = HandLimits.from_angle_map(AngleMap.load(None))
    return lib, Preshape(lib, limits, "right", enabled, 0.5, 0.9, 0.0)


def test_preshape_blends_the_semi_fist_toward_the_leading_objects_f_by_confidence():
    lib, pre = _preshape()
    cup = SceneObject("cup", "cup", (0.0, 0.1, 0.7), (0.08, 0.1, 0.08))
    objects = {"cup": cup}
    wrist = np.array([0.2, 0.1, 0.5])
    semi = np.radians([30.0, 30.0, 30.0, 30.0, 10.0, 30.0])
    f = lib.lookup("cup", size_m=np.asarray(cup.size), hand="right").entry.function
    full = pre.limits.clip_into(np.asarray(f.evaluate(math.dist(wrist, cup.xyz))), np.empty(6))
    out = np.zeros(6)
    assert not pre.into(0.0, Est("cup", 0.4), objects, wrist, semi, out) and pre.weight == 0.0
    assert pre.into(0.0, Est("cup", 0.7), objects, wrist, semi, out)
    assert pre.weight == pytest.approx(0.5) and np.allclose(out, semi + 0.5 * (full - semi))
    assert pre.into(0.0, Est("cup", 0.95), objects, wrist, semi, out) and np.allclose(out, full)


def test_no_preshape_without_confidence_an_object_or_when_off():
    _, pre = _preshape()
    _, off = _preshape(enabled=False)
    objects = {"cup": SceneObject("cup", "cup", (0.0, 0.1, 0.7), (0.08, 0.1, 0.08))}
    semi, out, wrist = np.zeros(6), np.full(6, 7.0), np.array([0.2, 0.1, 0.5])
    assert not pre.into(0.0, Est("cup", None), objects, wrist, semi, out)  # MTR-GIE: no confidence
    assert not pre.into(0.0, Est("bowl", 0.99), objects, wrist, semi, out)  # not on the table
    assert not pre.into(0.0, None, objects, wrist, semi, out)
    assert not off.into(0.0, Est("cup", 0.99), objects, wrist, semi, out)
    assert np.all(out == 7.0)  # untouched


@dataclass
class ScoredEst:
    running: str | None
    confidence: float | None
    scores: np.ndarray
    score_ids: list[str]


def test_with_scores_the_preshape_is_the_posterior_weighted_mean_of_the_candidates():
    lib, pre = _preshape()
    cup = SceneObject("cup", "cup", (0.0, 0.1, 0.7), (0.08, 0.1, 0.08))
    fork = SceneObject("fork", "fork", (0.2, 0.1, 0.7), (0.02, 0.02, 0.18))
    objects = {"cup": cup, "fork": fork}
    wrist = np.array([0.1, 0.1, 0.45])
    semi = np.radians([30.0, 30.0, 30.0, 30.0, 10.0, 30.0])

    def f_of(obj):
        f = lib.lookup(obj.class_name, size_m=np.asarray(obj.size), hand="right").entry.function
        return pre.limits.clip_into(np.asarray(f.evaluate(math.dist(wrist, obj.xyz))), np.empty(6))

    mix = (0.9 * f_of(cup) + 0.1 * f_of(fork)) / 1.0
    out = np.zeros(6)
    assert pre.into(0.0, ScoredEst("cup", 0.9, np.array([0.9, 0.1]), ["cup", "fork"]), objects, wrist, semi, out)
    assert pre.weight == 1.0 and np.allclose(out, mix)
    assert not np.allclose(out, f_of(cup))  # the runner-up weighs in


def test_prior_preshape_takes_the_mean_gesture_of_the_table_before_a_leader():
    lib = GestureLibrary.load(None)
    limits = HandLimits.from_angle_map(AngleMap.load(None))
    cup = SceneObject("cup", "cup", (0.0, 0.1, 0.7), (0.08, 0.1, 0.08))
    fork = SceneObject("fork", "fork", (0.2, 0.1, 0.7), (0.19, 0.012, 0.025))
    objects = {"cup": cup, "fork": fork}
    wrist = np.array([0.1, 0.1, 0.4])
    semi = np.radians([30.0, 30.0, 30.0, 30.0, 10.0, 30.0])

    def f_of(o):
        f = lib.lookup(o.class_name, size_m=np.asarray(o.size), hand="right").entry.function
        return limits.clip_into(np.asarray(f.evaluate(math.dist(wrist, o.xyz))), np.empty(6))

    mean = (f_of(cup) + f_of(fork)) / 2
    out = np.zeros(6)
    full = Preshape(lib, limits, "right", True, 0.5, 0.9, 0.0, prior=1.0)
    assert full.into(0.0, None, objects, wrist, semi, out) and np.allclose(out, mean)
    assert full.into(0.0, Est(None, None), objects, wrist, semi, out) and np.allclose(out, mean)
    half = Preshape(lib, limits, "right", True, 0.5, 0.9, 0.0, prior=0.5)
    assert half.into(0.0, None, objects, wrist, semi, out) and np.allclose(out, semi + 0.5 * (mean - semi))
    # with a leader below preshape_from the prior is the least weight
    assert half.into(0.0, Est("cup", 0.3), objects, wrist, semi, out) and half.weight == 0.5
    assert np.allclose(out, semi + 0.5 * (f_of(cup) - semi))
    # prior 0 (and preshape off, or no objects): the semi-fist, as the paper
    assert not Preshape(lib, limits, "right", True, 0.5, 0.9, 0.0, prior=0.0).into(0.0, None, objects, wrist, semi, out)
    assert not Preshape(lib, limits, "right", False, 0.5, 0.9, 0.0, prior=1.0).into(0.0, None, objects, wrist, semi, out)
    assert not full.into(0.0, None, {}, wrist, semi, out)


def _line(a0_deg, a1_deg, d_min=0.05, d_max=0.35):
    """A gesture whose DOFs all go linearly from a0 (at d_max) to a1 (at d_min)."""
    from rt.gesture.sggm import GestureFunction

    a0, a1 = np.radians(np.asarray(a0_deg, float)), np.radians(np.asarray(a1_deg, float))
    c = np.zeros((6, 5))
    c[:, 1] = -(a1 - a0) / (d_max - d_min)
    c[:, 0] = a0 - c[:, 1] * d_max
    return GestureFunction(c, d_min, d_max)


def test_speed_envelope_starts_a_dof_early_only_where_f_outruns_its_speed():
    from rt.control.anticipation import SpeedEnvelope

    # 60 deg over 0.30 m at 0.3 m/s: F rises at 60 deg/s; DOF 0 may close at 30 deg/s, DOF 1 at 120
    f = _line([0.0] * 6, [60.0] * 6)
    v = np.radians([30.0, 120.0, 0.0, 0.0, 0.0, 0.0])
    env = SpeedEnvelope(v, np.ones(6), 1.0)
    d = 0.25
    out = f.evaluate(d).copy()
    env.apply(f, d, 0.3, out)
    # DOF 0: it must already be where it can still reach F(d_min) = 60 deg at 30 deg/s
    t_left = (d - 0.05) / 0.3
    assert math.degrees(out[0]) == pytest.approx(60.0 - 30.0 * t_left, abs=1e-6)
    assert out[0] > f.evaluate(d)[0]
    assert out[1] == pytest.approx(f.evaluate(d)[1])  # fast enough: F(D) itself
    assert np.allclose(out[2:], f.evaluate(d)[2:])  # speed 0: no envelope
    half = f.evaluate(d).copy()
    SpeedEnvelope(v, np.ones(6), 0.5).apply(f, d, 0.3, half)
    assert half[0] == pytest.approx(0.5 * (f.evaluate(d)[0] + out[0]))
    for k, speed in ((0.0, 0.3), (1.0, 0.0), (1.0, -0.2)):  # off, wrist still, moving away
        same = f.evaluate(d).copy()
        SpeedEnvelope(v, np.ones(6), k).apply(f, d, speed, same)
        assert np.array_equal(same, f.evaluate(d))


def test_lead_reports_the_wrists_approach_speed():
    lead = Lead(0.0)
    for k in range(6):
        lead.ahead(k / 30, 0.5 - 0.3 * k / 30, 0.05)
    assert lead.speed_m_s == pytest.approx(0.3)
    for k in range(6, 12):
        lead.ahead(k / 30, 0.5, 0.05)  # stopped
    assert lead.speed_m_s == 0.0
