"""MTR-GIE: hand-computed geometry, the normal equations, degenerate cases, the commit rule."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rt.intent import CommitRule, MtrGie, SceneObject, make_estimator
from rt.intent.base import NO_OBJECT_ON_SIDE, NOT_MOVING, OK, TOO_FEW_POINTS, VERTICAL_LINE


def feed(est, pts, t0=0.0, dt=1 / 30):
    e = None
    for i, p in enumerate(pts):
        e = est.update(t0 + i * dt, p)
    return e


def diag_track(n=20):
    # x = z - 0.2, y = 0.4: direction (1, 0, 1)/sqrt(2), through (0, 0.4, 0.2)
    s = np.linspace(0.0, 0.2, n)
    return np.stack([s, np.full(n, 0.4), 0.2 + s], axis=1)


def test_hand_computed_diagonal_line_side_and_distance():
    est = MtrGie(commit_frames=1, min_travel_m=0.0, forget_s=0.0)
    left = SceneObject("L", "cup", (0.0, 0.4, 0.6))  # q = (0, 0, 0.4) from (0, .4, .2): left
    right = SceneObject("R", "cup", (0.4, 0.4, 0.2))  # q = (0.4, 0, 0): right, same distance
    est.reset([right, left])
    e = feed(est, diag_track())
    assert e.reason == OK and e.line_method == "two-plane"
    r2 = 1 / math.sqrt(2)
    np.testing.assert_allclose(e.line_dir, [r2, 0.0, r2], atol=1e-9)
    # separation plane n_s = d x y = (-dz, 0, dx) normalised: w_x < 0 as in the paper
    np.testing.assert_allclose(est.w_s[:3], [-r2, 0.0, r2], atol=1e-9)
    # w_s . [p, 1]: left +0.4/sqrt2, right -0.4/sqrt2 (eq. 9)
    np.testing.assert_allclose(est.sides(), [-0.4 * r2, 0.4 * r2], atol=1e-9)
    # distance^2 = |q|^2 - (q.d)^2 = 0.16 - 0.08 for both
    np.testing.assert_allclose(est.line_distances(), [math.sqrt(0.08)] * 2, atol=1e-9)
    assert e.running == "L"


def test_left_hand_mirrors_the_side():
    est = MtrGie(hand_side="left", commit_frames=1, min_travel_m=0.0)
    est.reset([SceneObject("R", "cup", (0.4, 0.4, 0.2)), SceneObject("L", "cup", (0.0, 0.4, 0.6))])
    assert feed(est, diag_track()).running == "R"


def test_nearest_to_line_among_left_objects_and_right_excluded():
    # forward reach along +z at x = 0.1: left is x < 0.1
    est = MtrGie(commit_frames=1, min_travel_m=0.0)
    objs = [
        SceneObject("far_left", "cup", (-0.2, 0.4, 0.7)),  # left, 0.3 from the line
        SceneObject("near_left", "cup", (0.0, 0.4, 0.7)),  # left, 0.1
        SceneObject("right", "cup", (0.15, 0.4, 0.7)),  # right, 0.05 (nearest, but excluded)
    ]
    est.reset(objs)
    pts = np.stack([np.full(12, 0.1), np.full(12, 0.4), np.linspace(0.2, 0.5, 12)], axis=1)
    e = feed(est, pts)
    assert e.running == "near_left"
    # y and x constant: both planes have a rank-deficient AᵀA, handled by the minimum-norm solve
    assert est.plane_rank == [1, 1]
    np.testing.assert_allclose(e.line_dir, [0, 0, 1], atol=1e-9)
    np.testing.assert_allclose(est.w, [0.0, 0.0, 0.1], atol=1e-9)  # x = 0.1
    np.testing.assert_allclose(est.w_prime, [0.0, 0.0, 0.4], atol=1e-9)  # y = 0.4


def test_incremental_solution_equals_batch_normal_equations():
    rng = np.random.default_rng(3)
    n = 40
    s = np.linspace(0, 0.35, n)
    pts = np.stack([0.2 - 0.3 * s, 0.45 - 0.1 * s, 0.25 + 0.9 * s], axis=1) + rng.normal(0, 0.004, (n, 3))
    est = MtrGie(forget_s=0.0)
    est.reset([SceneObject("a", "cup", (0.0, 0.4, 0.7))])
    for i in range(n):
        est.update(i / 30, pts[i])
        if i < 3:
            continue
        p = pts[: i + 1]
        a1 = np.column_stack([p[:, 1], p[:, 2], np.ones(i + 1)])
        w_batch = np.linalg.solve(a1.T @ a1, a1.T @ p[:, 0])  # eq. 8
        a2 = np.column_stack([p[:, 0], p[:, 2], np.ones(i + 1)])
        wp_batch = np.linalg.solve(a2.T @ a2, a2.T @ p[:, 1])
        np.testing.assert_allclose(est.w, w_batch, rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(est.w_prime, wp_batch, rtol=1e-6, atol=1e-8)
    e = est.estimate
    # the line lies in both planes and runs along n1 x n2
    x0, y0, z0 = e.line_point
    assert x0 == pytest.approx(est.w[0] * y0 + est.w[1] * z0 + est.w[2], abs=1e-9)
    assert y0 == pytest.approx(est.w_prime[0] * x0 + est.w_prime[1] * z0 + est.w_prime[2], abs=1e-9)
    n1 = np.array([1.0, -est.w[0], -est.w[1]])
    n2 = np.array([-est.w_prime[0], 1.0, -est.w_prime[1]])
    d = np.cross(n1, n2)
    d /= np.linalg.norm(d)
    np.testing.assert_allclose(e.line_dir, d if d[2] > 0 else -d, atol=1e-9)
    # normal equations exposed for inspection match A relative to the first sample
    ata, atb = est.normal_equations(1)
    rel = pts - pts[0]
    a1 = np.column_stack([rel[:, 1], rel[:, 2], np.ones(n)])
    np.testing.assert_allclose(ata, a1.T @ a1, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(atb, a1.T @ rel[:, 0], rtol=1e-9, atol=1e-12)


def test_forgetting_equals_weighted_least_squares():
    rng = np.random.default_rng(5)
    n, dt, tau = 30, 1 / 30, 0.2
    s = np.linspace(0, 0.3, n) ** 1.5
    pts = np.stack([0.1 + 0.2 * s, 0.4 - 0.2 * s * s, 0.2 + s], axis=1) + rng.normal(0, 0.003, (n, 3))
    est = MtrGie(forget_s=tau)
    est.reset([SceneObject("a", "cup", (0.0, 0.4, 0.7))])
    feed(est, pts, dt=dt)
    t = np.arange(n) * dt
    wts = np.exp(-(t[-1] - t) / tau)
    a1 = np.column_stack([pts[:, 1], pts[:, 2], np.ones(n)])
    w = np.linalg.solve(a1.T @ (wts[:, None] * a1), a1.T @ (wts * pts[:, 0]))
    np.testing.assert_allclose(est.w, w, rtol=1e-6, atol=1e-8)


def test_fewer_than_three_points_no_estimate():
    est = MtrGie(commit_frames=1, min_travel_m=0.0, forget_s=0.0)
    est.reset([SceneObject("a", "cup", (0.0, 0.4, 0.7))])
    for i, p in enumerate([(0.1, 0.4, 0.2), (0.1, 0.4, 0.3)]):
        e = est.update(i, p)
        assert e.running is None and e.reason == TOO_FEW_POINTS and not e.valid_line
    assert est.update(2, (0.1, 0.4, 0.4)).running == "a"


def test_min_points_below_three_is_rejected():
    with pytest.raises(ValueError, match="min_points"):
        MtrGie(min_points=2)


def test_wrist_not_moving_no_estimate():
    rng = np.random.default_rng(0)
    est = MtrGie(commit_frames=1, min_travel_m=0.0, still_m=0.01)
    est.reset([SceneObject("a", "cup", (0.0, 0.4, 0.7))])
    e = feed(est, np.array([0.1, 0.4, 0.2]) + rng.normal(0, 0.001, (30, 3)))
    assert e.running is None and e.reason == NOT_MOVING and e.committed is None


def test_sideways_motion_falls_back_to_principal_axis():
    # pure +x motion: plane 1 (x as a function of y, z) cannot describe it
    est = MtrGie(commit_frames=1, min_travel_m=0.0)
    est.reset([SceneObject("behind", "cup", (0.3, 0.4, 0.4)), SceneObject("ahead", "cup", (0.3, 0.4, 0.6))])
    pts = np.stack([np.linspace(0.0, 0.2, 10), np.full(10, 0.4), np.full(10, 0.5)], axis=1)
    e = feed(est, pts)
    assert e.line_method == "pca"
    np.testing.assert_allclose(e.line_dir, [1, 0, 0], atol=1e-9)
    # moving +x, left (seen from above, -y) is +z
    assert e.running == "ahead"


def test_vertical_motion_has_no_side():
    est = MtrGie(commit_frames=1, min_travel_m=0.0)
    est.reset([SceneObject("a", "cup", (0.0, 0.4, 0.7))])
    pts = np.stack([np.full(10, 0.1), np.linspace(0.5, 0.3, 10), np.full(10, 0.5)], axis=1)
    e = feed(est, pts)
    assert e.running is None and e.reason == VERTICAL_LINE


def test_no_object_on_the_users_side():
    est = MtrGie(commit_frames=1, min_travel_m=0.0)
    est.reset([SceneObject("r", "cup", (0.3, 0.4, 0.7)), SceneObject("s", "fork", (0.35, 0.4, 0.8))])
    pts = np.stack([np.full(10, 0.1), np.full(10, 0.4), np.linspace(0.2, 0.5, 10)], axis=1)
    e = feed(est, pts)
    assert e.running is None and e.reason == NO_OBJECT_ON_SIDE


def test_a_lone_object_is_the_estimate_on_either_side_once_the_table_is_confirmed():
    pts = np.stack([np.full(10, 0.1), np.full(10, 0.4), np.linspace(0.2, 0.5, 10)], axis=1)
    est = MtrGie(commit_frames=1, min_travel_m=0.0)
    est.reset([SceneObject("r", "cup", (0.3, 0.4, 0.7))])
    e = feed(est, pts)
    assert e.running == "r" and e.reason == OK
    est.reset([SceneObject("r", "cup", (0.3, 0.4, 0.7))])
    est.objects_confirmed = False  # a second object may yet appear: the side rule holds
    e = feed(est, pts)
    assert e.running is None and e.reason == NO_OBJECT_ON_SIDE


def test_non_finite_sample_is_skipped():
    est = MtrGie(commit_frames=1, min_travel_m=0.0)
    est.reset([SceneObject("a", "cup", (0.0, 0.4, 0.7))])
    feed(est, diag_track(5))
    n = est.estimate.n_points
    est.update(1.0, (math.nan, 0.4, 0.3))
    assert est.estimate.n_points == n


def test_commit_rule_counts_consecutive_frames_and_travel():
    rule = CommitRule(k=3, min_travel_m=0.1)
    assert not rule.observe("a", 0.2)
    assert not rule.observe("a", 0.2)
    assert not rule.observe(None, 0.2)  # breaks the run
    assert not rule.observe("a", 0.2)
    assert not rule.observe("b", 0.2)  # a change restarts it
    assert not rule.observe("b", 0.2)
    assert rule.run_length == 2
    assert not rule.observe("b", 0.05)  # 3 frames but too little travel
    assert rule.observe("b", 0.1)
    with pytest.raises(ValueError):
        CommitRule(0, 0.0)


def test_commit_happens_once_and_stays():
    est = MtrGie(commit_frames=4, min_travel_m=0.05, forget_s=0.0)
    objs = [SceneObject("a", "cup", (0.0, 0.4, 0.7)), SceneObject("b", "cup", (-0.3, 0.4, 0.3))]
    est.reset(objs)
    pts = np.stack([np.full(20, 0.1), np.full(20, 0.4), np.linspace(0.2, 0.6, 20)], axis=1)
    commits = []
    for i, p in enumerate(pts):
        e = est.update(10.0 + i / 30, p)
        commits.append(e.committed)
    first = next(i for i, c in enumerate(commits) if c is not None)
    # 4 frames with a running estimate (frames 2..5) and travel >= 0.05 m (frame >= 3)
    assert first == 5 and commits[first] == "a"
    assert est.estimate.committed_t == pytest.approx(10.0 + 5 / 30)
    # now turn sharply toward "b": running changes, the commit does not
    for i, p in enumerate(np.linspace(pts[-1], [-0.6, 0.4, 0.0], 60)):
        e = est.update(11.0 + i / 30, p)
    assert e.running != "a" and e.committed == "a"
    est.reset(objs)
    assert est.estimate.committed is None and est.estimate.n_points == 0


def test_make_estimator_from_config():
    from rt.config import load_config

    cfg = load_config(overrides={"intent": {"commit_frames": 3, "min_travel_m": 0.1}}).intent
    est = make_estimator("mtr-gie", cfg)
    assert isinstance(est, MtrGie) and est.commit.k == 3 and est.commit.min_travel_m == 0.1
    with pytest.raises(ValueError, match="static-mc"):
        make_estimator("static-mc", cfg)
    with pytest.raises(ValueError, match="unknown"):
        make_estimator("nope", cfg)


def test_duplicate_object_ids_rejected():
    from rt.errors import InputError

    est = MtrGie()
    with pytest.raises(InputError, match="unique"):
        est.reset([SceneObject("a", "cup", (0, 0, 1)), SceneObject("a", "cup", (0, 0, 2))])


def test_travel_requirement_scales_with_a_short_reach():
    # object 0.2 m ahead of the first sample: need = min(0.2, 0.45 * 0.2) = 0.09 m
    objs = [SceneObject("a", "cup", (0.0, 0.4, 0.4))]
    pts = np.stack([np.full(20, 0.05), np.full(20, 0.4), np.linspace(0.2, 0.39, 20)], axis=1)  # 1 cm/frame
    # (one object: the single-object rule is switched off here to test the fraction rule)
    est = MtrGie(commit_frames=3, min_travel_m=0.2, min_travel_frac=0.45, forget_s=0.0, single_object_travel_m=0.2)
    est.reset(objs)
    d0 = math.dist((0.05, 0.4, 0.2), (0.0, 0.4, 0.4))
    first = next(i for i, p in enumerate(pts) if est.update(i / 30, p).committed is not None)
    assert first == math.ceil(0.45 * d0 / 0.01 - 1e-9)
    est = MtrGie(commit_frames=3, min_travel_m=0.2, min_travel_frac=0.0, forget_s=0.0, single_object_travel_m=0.2)
    est.reset(objs)
    assert all(est.update(i / 30, p).committed is None for i, p in enumerate(pts))  # 0.19 m < 0.2 m
    with pytest.raises(ValueError):
        MtrGie(min_travel_frac=1.5)


def _first_commit(est: MtrGie, pts: np.ndarray) -> int | None:
    return next((i for i, p in enumerate(pts) if est.update(i / 30, p).committed is not None), None)


def test_single_confirmed_object_commits_once_the_reach_has_started():
    cup = SceneObject("a", "cup", (0.0, 0.4, 0.6))
    pts = np.stack([np.full(40, 0.05), np.full(40, 0.4), np.linspace(0.2, 0.59, 40)], axis=1)  # 1 cm/frame
    est = MtrGie(commit_frames=3, min_travel_m=0.2, min_travel_frac=0.45, forget_s=0.0, single_object_travel_m=0.05)
    est.reset([cup])
    five_cm = next(i for i, p in enumerate(pts) if np.linalg.norm(p - pts[0]) >= 0.05)
    assert _first_commit(est, pts) == max(five_cm, 3)  # 5 cm travelled, 3 frames with the same estimate
    # not confirmed yet (a detector may have missed an object): the usual rule, 0.45 x D0
    est.reset([cup])
    est.objects_confirmed = False
    d0 = math.dist((0.05, 0.4, 0.2), (0.0, 0.4, 0.6))
    assert _first_commit(est, pts) == math.ceil(0.45 * d0 / 0.01 - 1e-9)
    # two objects: the single-object rule does not apply
    est.objects_confirmed = True
    est.reset([cup, SceneObject("b", "apple", (0.3, 0.4, 0.6))])
    first = _first_commit(est, pts)
    assert first is not None and first > five_cm
    with pytest.raises(ValueError):
        MtrGie(single_object_travel_m=-0.1)
