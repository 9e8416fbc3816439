"""The SIL's reach statistics (rt/sim/path_stats.py): the paths ``bench paper`` drives lie in
the range docs/sim.md documents ("Reach model"), the "human" model reproduces the lateral
statistics it is drawn from, and (with ../shared/data) matches grab_dev's real approaches.

No number from the real data is written here: the data test compares with statistics it
computes from the data at test time; the others compare the model with its own stored
parameters (rt/sim/reach_stats.py) and with the documented design range.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rt.sim import reach_stats, scene
from rt.sim.path_stats import STRONG_BOW, lateral_basis, path_stats, summarise
from rt.sim.reach import HumanReachParams, HumanReachPlan, beta_profile, plan_reach, reach_params
from tests.conftest import shared_path

# multi-layout geometry of the SIL (rt.sim.scene): the rest point and pre-grasp points
# beside objects 0.45 m away, the row's three places at the bench's spacings
TARGETS = [np.array([scene.single_object_xz()[0] + dx + 0.05, -0.09, scene.single_object_xz()[1] - 0.08])
           for dx in (-0.30, -0.15, 0.0, 0.15, 0.30)]


def _paths(model: str, n: int = 300, seed: int = 0) -> list[dict]:
    rng = np.random.default_rng(seed)
    rows = []
    params = reach_params(model)
    for k in range(n):
        plan = plan_reach(scene.WRIST_START, TARGETS[k % len(TARGETS)], rng, params)
        ts = np.arange(plan.onset_s, plan.end_s + 1e-9, 1.0 / 30.0)
        goal = plan.target + np.array([-0.05, 0.05, 0.08])  # an object centre beside the stop point
        rows.append(path_stats(ts, np.array([plan.position(t) for t in ts]), goal))
    return rows


def test_path_stats_on_known_shapes() -> None:
    """A straight path has no bow and no heading error; an early and a late bow of known
    size are measured where and as large as they are, signed toward the hand's side."""
    t = np.linspace(0.0, 1.0, 61)
    s = np.array([beta_profile(x, 2, 7)[0] for x in t])
    start, stop = np.array([0.0, 0.0, 0.0]), np.array([0.0, 0.0, 0.4])
    straight = path_stats(t, start + np.outer(s, stop - start), stop + np.array([0.0, 0.0, 0.05]))
    assert abs(straight["bow"]) < 1e-9 and all(abs(v) < 1e-6 for v in straight["heading_err_deg"].values())
    assert straight["start_speed"] < 0.02 and straight["stop_along"] == pytest.approx(-0.05)
    for w, at in (((0.1, 0.0), 1 / 3), ((0.0, -0.1), 2 / 3)):
        lat = lateral_basis(s) @ np.array(w) * 0.4
        p = start + np.outer(s, stop - start) + np.outer(lat, [1.0, 0.0, 0.0])  # +x is right of +z travel
        st = path_stats(t, p, stop)
        assert st["bow"] == pytest.approx(sum(w), abs=2e-3) and st["bow_at"] == pytest.approx(at, abs=0.03)
        np.testing.assert_allclose(st["lateral_w"], w, atol=1e-9)
        left = path_stats(t, p, stop, hand_side="left")
        assert left["bow"] == pytest.approx(-st["bow"])
    with pytest.raises(ValueError, match="does not move"):
        path_stats(t, np.zeros((61, 3)), stop)


def test_human_model_paths_lie_in_the_documented_range() -> None:
    """docs/sim.md, "Reach model": the "human" paths are nearly straight (mean bow within
    +-0.03 of the chord, sd 0.02-0.08, fewer than 3 % bowed by >= 0.18), the heading
    settles within 12 deg rms of the stop point from DoC 0.1 on, and the speed peaks in
    the first half of the way; "human-kinesis" keeps the earlier, strongly bowed paths."""
    s = summarise(_paths("human"))
    assert abs(s["bow"]["mean"]) <= 0.03 and 0.02 <= s["bow"]["sd"] <= 0.08
    assert s["bow"]["strong_frac"] < 0.03
    assert all(v["rms"] <= 12.0 for v in s["heading_err_deg"].values())
    assert 0.2 <= s["peak_speed_doc"] <= 0.5 and s["start_speed"] < 0.05
    old = summarise(_paths("human-kinesis"))
    assert old["bow"]["mean"] > 0.12 and old["bow"]["strong_frac"] > 0.3 and old["bow"]["toward_hand_frac"] > 0.9
    assert old["heading_err_deg"]["0.1"]["rms"] > 25.0  # swings in from the side


def test_human_model_reproduces_its_lateral_statistics() -> None:
    """The lateral weights measured on the drawn paths are the ones the model draws from."""
    w = np.array([r["lateral_w"] for r in _paths("human", n=600, seed=3)])
    mean, cov = np.array(reach_stats.GRAB_LATERAL_W), np.array(reach_stats.GRAB_LATERAL_COV)
    sd = np.sqrt(np.diag(cov))
    for k in range(2):
        assert w[:, k].mean() == pytest.approx(mean[k], abs=3 * sd[k] / math.sqrt(len(w)) + 1e-3)
    np.testing.assert_allclose(w.std(axis=0), sd, rtol=0.15)


def test_human_kinesis_is_the_earlier_model_bit_for_bit() -> None:
    """"human-kinesis" draws and shapes its paths as the earlier default did: one bow
    w ~ N(kinesis) on (27/4) s (1 - s)^2, nothing late (re-implemented here from its formula)."""
    p = reach_params("human-kinesis")
    assert p.lateral == "kinesis" and p.bow_frac == reach_stats.KINESIS_BOW_FRAC
    for seed in range(5):
        plan = plan_reach(scene.WRIST_START, TARGETS[seed], np.random.default_rng(seed), p)
        assert isinstance(plan, HumanReachPlan) and not plan.bow_late.any()
        rng = np.random.default_rng(seed)
        start = scene.WRIST_START + np.array([rng.normal(0, p.start_sd_m[0]), 0.0, rng.normal(0, p.start_sd_m[1])])
        target = TARGETS[seed] + np.array([rng.normal(0, p.end_sigma_m), rng.normal(0, p.end_sigma_m * 0.5),
                                           rng.normal(0, p.end_sigma_m)])
        rng.normal(*p.duration_s), rng.uniform(*p.onset_range_s)
        d = target - start
        a = np.array([d[0], 0.0, d[2]]) / math.hypot(d[0], d[2])
        bow = np.array([a[2], 0.0, -a[0]]) * (math.hypot(d[0], d[2]) * rng.normal(*p.bow_frac))
        lift = np.array([0.0, -1.0, 0.0]) * (np.linalg.norm(d) * max(0.0, rng.normal(*p.lift_frac)))
        for frac in (0.2, 0.5, 0.9):
            t = plan.onset_s + frac * plan.duration_s
            s = beta_profile(plan.tau(t), 2, 7)[0]
            expect = start + d * s + bow * (6.75 * s * (1 - s) ** 2) + lift * (4 * s * (1 - s))
            np.testing.assert_array_equal(plan.position(t), expect)


def test_lateral_model_is_validated() -> None:
    with pytest.raises(ValueError, match="lateral must be"):
        HumanReachParams(lateral="sideways")
    with pytest.raises(ValueError, match="lateral_cov"):
        HumanReachParams(lateral_cov=((0.01, 0.0), (0.0, -0.01)))


def test_sil_paths_match_grab_dev_approaches() -> None:
    """REAL vs SIMULATED (needs ../shared/data): the paths bench paper drives (seed 0) and
    grab_dev's real approaches have alike bows, tails and heading errors (compared with
    what the data give at test time; the tolerances are the design range of docs/sim.md)."""
    from tools import reach_compare

    real = summarise(reach_compare.grab_rows(shared_path("grab_dev", "reach_trials.jsonl")))
    sim = summarise(reach_compare.sil_rows(0, "human", trials=5)[0])
    assert abs(sim["bow"]["mean"] - real["bow"]["mean"]) <= 0.03
    assert 0.6 <= sim["bow"]["sd"] / real["bow"]["sd"] <= 1.6
    assert sim["bow"]["strong_frac"] <= real["bow"]["strong_frac"] + 0.05
    for lv in ("0.3", "0.5", "0.7"):
        assert abs(sim["heading_err_deg"][lv]["rms"] - real["heading_err_deg"][lv]["rms"]) <= 5.0, lv
    assert abs(sim["stop_horizontal_m"] - real["stop_horizontal_m"]) <= 0.03
    old = summarise(reach_compare.sil_rows(0, "human-kinesis", trials=5)[0])
    assert old["bow"]["mean"] - real["bow"]["mean"] > 0.08  # the earlier model bowed far more than people do
    assert STRONG_BOW == 0.18
