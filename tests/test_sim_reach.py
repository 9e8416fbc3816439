"""Reach models of the SIL user: minimum jerk ("minjerk") and the one from real reaches ("human")."""

from __future__ import annotations

import numpy as np
import pytest

from rt.sim.reach import (
    HumanReachParams,
    HumanReachPlan,
    ReachParams,
    beta_profile,
    min_jerk,
    plan_reach,
    reach_params,
)

START = np.array([0.18, -0.045, 0.12])
TARGET = np.array([0.05, -0.09, 0.48])


def _plan(seed: int = 0):
    return plan_reach(START, TARGET, np.random.default_rng(seed))


def test_min_jerk_profile_boundary_conditions() -> None:
    for tau in (0.0, 1.0):
        s, ds, dds = min_jerk(tau)
        assert ds == pytest.approx(0.0, abs=1e-12) and dds == pytest.approx(0.0, abs=1e-12)
    assert min_jerk(0.0)[0] == 0.0 and min_jerk(1.0)[0] == 1.0 and min_jerk(0.5)[0] == pytest.approx(0.5)
    # s' integrates to s
    taus = np.linspace(0, 1, 2001)
    ds = np.array([min_jerk(t)[1] for t in taus])
    assert np.trapezoid(ds, taus) == pytest.approx(1.0, abs=1e-6)


def test_path_starts_still_ends_still_and_reaches_the_target() -> None:
    plan = _plan(3)
    t0, t1 = plan.onset_s, plan.end_s
    np.testing.assert_allclose(plan.position(t0), plan.start, atol=1e-12)
    np.testing.assert_allclose(plan.position(t1), plan.target, atol=1e-12)
    np.testing.assert_allclose(plan.position(t1 + 2.0), plan.target, atol=1e-12)  # the hold
    for t in (t0, t1, t0 - 0.2, t1 + 0.5):
        assert np.linalg.norm(plan.velocity(t)) < 1e-9
        assert np.linalg.norm(plan.acceleration(t)) < 1e-9
    # also numerically at the ends (one-sided, from inside the movement)
    h = 1e-4
    assert np.linalg.norm(plan.position(t0 + h) - plan.position(t0)) / h < 1e-3
    assert np.linalg.norm(plan.position(t1) - plan.position(t1 - h)) / h < 1e-3


def test_analytic_derivatives_match_finite_differences() -> None:
    plan = _plan(1)
    h = 1e-5
    for frac in (0.2, 0.5, 0.8):
        t = plan.onset_s + frac * plan.duration_s
        v_num = (plan.position(t + h) - plan.position(t - h)) / (2 * h)
        a_num = (plan.velocity(t + h) - plan.velocity(t - h)) / (2 * h)
        np.testing.assert_allclose(plan.velocity(t), v_num, atol=1e-6)
        np.testing.assert_allclose(plan.acceleration(t), a_num, atol=1e-4)


def test_variation_within_documented_ranges_and_curved() -> None:
    p = ReachParams()
    durations, onsets, devs = [], [], []
    for seed in range(40):
        plan = _plan(seed)
        durations.append(plan.duration_s)
        onsets.append(plan.onset_s)
        mid = plan.position(plan.onset_s + 0.5 * plan.duration_s)
        chord_mid = 0.5 * (plan.start + plan.target)
        devs.append(np.linalg.norm(mid - chord_mid))
    assert p.duration_range_s[0] <= min(durations) and max(durations) <= p.duration_range_s[1]
    assert p.onset_range_s[0] <= min(onsets) and max(onsets) <= p.onset_range_s[1]
    assert np.std(durations) > 0.05
    assert min(devs) >= p.lift_range_m[0] - 1e-9  # the lift always bows the path
    # the peak speed of a min-jerk move is 1.875 * distance / duration (without the bump)
    plan = plan_reach(START, TARGET, np.random.default_rng(0), ReachParams(lateral_range_m=(0, 0), lift_range_m=(0, 0)))
    t = np.linspace(plan.onset_s, plan.end_s, 4001)
    vmax = max(np.linalg.norm(plan.velocity(x)) for x in t)
    assert vmax == pytest.approx(1.875 * np.linalg.norm(plan.target - plan.start) / plan.duration_s, rel=1e-4)


def test_same_seed_same_reach() -> None:
    a, b, c = _plan(7), _plan(7), _plan(8)
    np.testing.assert_array_equal(a.start, b.start)
    assert a.duration_s == b.duration_s and a.onset_s == b.onset_s
    assert a.duration_s != c.duration_s


# ---------------------------------------------------------------- the "human" model

def _human(seed: int = 0, **kw):
    return plan_reach(START, TARGET, np.random.default_rng(seed), HumanReachParams(**kw))


@pytest.mark.parametrize("ab", [(2, 2), (2, 7), (3, 5)])
def test_beta_profile_is_normalised_and_consistent(ab) -> None:
    a, b = ab
    assert beta_profile(0.0, a, b) == (0.0, 0.0, 0.0)
    s1, ds1, dds1 = beta_profile(1.0, a, b)
    assert s1 == pytest.approx(1.0) and ds1 == pytest.approx(0.0) and dds1 == pytest.approx(0.0, abs=1e-9)
    taus = np.linspace(0, 1, 4001)
    ds = np.array([beta_profile(t, a, b)[1] for t in taus])
    assert np.trapezoid(ds, taus) == pytest.approx(1.0, abs=1e-6)
    assert taus[int(np.argmax(ds))] == pytest.approx(a / (a + b), abs=1e-3)  # the peak of tau^a (1 - tau)^b
    h = 1e-6
    for t in (0.1, 0.3, 0.7):
        assert (beta_profile(t + h, a, b)[0] - beta_profile(t - h, a, b)[0]) / (2 * h) == pytest.approx(beta_profile(t, a, b)[1], rel=1e-6)
        assert (beta_profile(t + h, a, b)[1] - beta_profile(t - h, a, b)[1]) / (2 * h) == pytest.approx(beta_profile(t, a, b)[2], rel=1e-5, abs=1e-6)
    if (a, b) == (2, 2):  # minimum jerk
        for t in (0.2, 0.5, 0.9):
            assert beta_profile(t, 2, 2)[0] == pytest.approx(min_jerk(t)[0])


def test_human_path_starts_and_ends_still_at_its_points() -> None:
    plan = _human(3)
    assert isinstance(plan, HumanReachPlan)
    np.testing.assert_allclose(plan.position(plan.onset_s), plan.start, atol=1e-12)
    np.testing.assert_allclose(plan.position(plan.end_s), plan.target, atol=1e-12)
    np.testing.assert_allclose(plan.position(plan.end_s + 1.0), plan.target, atol=1e-12)
    for t in (plan.onset_s, plan.end_s, plan.onset_s - 0.3, plan.end_s + 0.3):
        assert np.linalg.norm(plan.velocity(t)) < 1e-9 and np.linalg.norm(plan.acceleration(t)) < 1e-9
    h = 1e-4
    assert np.linalg.norm(plan.position(plan.onset_s + h) - plan.start) / h < 1e-2
    assert np.linalg.norm(plan.target - plan.position(plan.end_s - h)) / h < 1e-2


def test_human_analytic_derivatives_match_finite_differences() -> None:
    plan = _human(1)
    h = 1e-5
    for frac in (0.1, 0.25, 0.5, 0.8):
        t = plan.onset_s + frac * plan.duration_s
        v_num = (plan.position(t + h) - plan.position(t - h)) / (2 * h)
        a_num = (plan.velocity(t + h) - plan.velocity(t - h)) / (2 * h)
        np.testing.assert_allclose(plan.velocity(t), v_num, atol=1e-6)
        np.testing.assert_allclose(plan.acceleration(t), a_num, atol=1e-4)


def test_human_kinesis_reach_swings_in_from_the_hand_side_and_arcs_above() -> None:
    """"human-kinesis" (the earlier default, ``lateral = "kinesis"``): a right hand's path
    bows to the right of its chord, most in the first half, arrives along the chord, and
    lies above it (world y is down); the speed peaks early. (The "human" default's nearly
    straight paths: tests/test_sim_reach_stats.py.)"""
    right, left = [], []
    for seed in range(30):
        for side, out in (("right", right), ("left", left)):
            plan = _human(seed, hand_side=side, lateral="kinesis")
            d = plan.target - plan.start
            a = np.array([d[0], 0.0, d[2]]) / np.hypot(d[0], d[2])
            r = np.array([a[2], 0.0, -a[0]])
            ts = np.linspace(plan.onset_s, plan.end_s, 401)
            pts = np.array([plan.position(t) for t in ts])
            prog = np.array([plan.progress(t) for t in ts])
            lat = (pts - plan.start) @ r
            out.append(lat[np.argmax(np.abs(lat))])
            if side == "right":
                i = int(np.argmax(np.abs(lat)))
                assert prog[i] == pytest.approx(1 / 3, abs=0.02)  # (27/4) s (1 - s)^2 peaks at s = 1/3
                chord_y = plan.start[1] + prog * d[1]
                assert np.all(pts[:, 1] <= chord_y + 1e-12)  # above the chord or on it
                speed = np.array([np.linalg.norm(plan.velocity(t)) for t in ts])
                assert (ts[int(np.argmax(speed))] - plan.onset_s) / plan.duration_s < 0.4
    assert np.mean(right) > 0.03 and np.mean(left) < -0.03  # kinesis: 0.18 of the chord, toward the hand's side
    assert np.mean(np.array(right) > 0) > 0.9


def test_human_same_seed_same_reach_and_model_selection() -> None:
    a, b, c = _human(7), _human(7), _human(8)
    np.testing.assert_array_equal(a.start, b.start)
    assert a.duration_s == b.duration_s and a.onset_s == b.onset_s and a.duration_s != c.duration_s
    assert isinstance(reach_params("human"), HumanReachParams) and isinstance(reach_params("minjerk"), ReachParams)
    assert reach_params("human", 2.0).slowdown == 2.0 and reach_params("human").lateral == "grab"
    assert reach_params("human-kinesis", 2.0).slowdown == 2.0 and reach_params("human-kinesis").lateral == "kinesis"
    with pytest.raises(ValueError, match="unknown reach model"):
        reach_params("straight")
    with pytest.raises(ValueError, match="profile_ab"):
        HumanReachParams(profile_ab=(1, 4))
