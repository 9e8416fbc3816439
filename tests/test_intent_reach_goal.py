"""Reach-goal intent estimator: geometry, evidence, commit rule, invariances, config."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rt.config import load_config
from rt.errors import ConfigError
from rt.intent import METHODS, MtrGie, ReachGoal, SceneObject, make_estimator
from rt.intent.base import NO_OBJECTS, NOT_MOVING, OK, TOO_FEW_POINTS
from rt.intent.reach_goal import PosteriorCommit
from rt.intent.trials import evaluate, parse_trial, run_trial
from tools.synth_trials import SPACINGS, generate_trials, min_jerk

ROW_Z, ROW_Y = 0.7, 0.45
OBJ = [SceneObject("a", "cup", (-0.15, ROW_Y, ROW_Z)), SceneObject("b", "bottle", (0.0, ROW_Y, ROW_Z)),
       SceneObject("c", "apple", (0.15, ROW_Y, ROW_Z))]


def reach(goal: tuple[float, float], start=(0.25, 0.4, 0.25), n: int = 45, rest: int = 5, lateral: float = 0.0,
          rate: float = 30.0) -> np.ndarray:
    """(n + 2 rest, 4) [t, x, y, z]: rest, a minimum-jerk reach to (x, z) = goal, rest; ``lateral`` bows
    it to the right of its chord (27/4 s (1 - s)^2, largest a third of the way)."""
    s0 = np.asarray(start, dtype=float)
    g = np.array([goal[0], ROW_Y - 0.05, goal[1]])
    d = np.array([g[0] - s0[0], 0.0, g[2] - s0[2]])
    d /= np.linalg.norm(d)
    right = np.array([d[2], 0.0, -d[0]])
    rows = []
    for i in range(n + 2 * rest):
        tau = min(max((i - rest) / n, 0.0), 1.0)
        s = min_jerk(tau)
        p = s0 + (g - s0) * s + right * lateral * 6.75 * s * (1 - s) ** 2
        rows.append([i / rate, *p])
    return np.array(rows)


def feed(est, w: np.ndarray):  # noqa: ANN001
    out = []
    for row in w:
        out.append(est.update(float(row[0]), row[1:4]).copy())
    return out


def test_goal_points_are_beside_and_short_of_each_object_on_the_hand_side():
    est = ReachGoal(goal_lateral_m=0.05, goal_short_m=0.10)
    est.reset(OBJ)
    est.update(0.0, (0.0, 0.4, 0.0))  # straight in front of b: approach +z, right = +x
    g = est.goal_points()
    np.testing.assert_allclose(g[1], [0.05, ROW_Z - 0.10], atol=1e-12)
    a = np.array([-0.15, ROW_Z]) / math.hypot(-0.15, ROW_Z)  # approach of a from the first sample
    right = np.array([a[1], -a[0]])
    np.testing.assert_allclose(g[0], np.array([-0.15, ROW_Z]) + 0.05 * right - 0.10 * a, atol=1e-12)
    left = ReachGoal(hand_side="left", goal_lateral_m=0.05, goal_short_m=0.10)
    left.reset(OBJ)
    left.update(0.0, (0.0, 0.4, 0.0))
    np.testing.assert_allclose(left.goal_points()[1], [-0.05, ROW_Z - 0.10], atol=1e-12)


@pytest.mark.parametrize("target", [0, 1, 2])
def test_a_reach_to_a_pre_grasp_point_is_decided_for_its_object(target):
    est = ReachGoal()
    est.reset(OBJ)
    est.update(0.0, (0.25, 0.4, 0.25))
    g = est.goal_points()[target]
    est.reset(OBJ)
    out = feed(est, reach(tuple(g)))
    assert out[-1].committed == OBJ[target].id and out[-1].running == OBJ[target].id
    first = next(i for i, e in enumerate(out) if e.committed is not None)
    assert all(e.committed == OBJ[target].id for e in out[first:])  # set once, then stays
    assert out[first].committed_t == pytest.approx(first / 30.0)
    assert out[first].travel_m >= est.commit.min_travel_m
    assert out[-1].n_points == len(out) and out[-1].reason == OK and out[-1].line_method == "heading"


def test_stopping_beside_an_object_is_not_the_neighbour_the_line_points_at():
    """A hand that comes in from the right side of the row, level with it, and stops at b's
    pre-grasp point (beside b): the extended line runs on past b to a, and MTR-GIE decides for
    that neighbour beyond; the goal the path stops at is b's."""
    start = (0.554, 0.4, 0.79)
    est = ReachGoal()
    est.reset(OBJ)
    est.update(0.0, start)
    g_b = est.goal_points()[1]
    est.reset(OBJ)
    w = reach(tuple(g_b), start=start, n=40)
    assert feed(est, w)[-1].committed == "b"
    line = MtrGie(forget_s=0.0)
    line.reset(OBJ)
    feed(line, w)
    d = line.line_distances()
    assert d[0] < d[1] and line.estimate.committed == "a"


def test_rotation_about_the_vertical_and_translation_change_nothing():
    w = reach((0.08, 0.58), lateral=0.04)
    base = ReachGoal()
    base.reset(OBJ)
    ref = [(e.running, e.committed) for e in feed(base, w)]
    post_ref = base.posterior()
    for ang in (0.3, -0.7, 2.0):
        c, s = math.cos(ang), math.sin(ang)
        rot = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
        shift = np.array([0.2, -0.1, 0.3])
        objs = [SceneObject(o.id, o.class_name, tuple(rot @ np.array(o.xyz) + shift)) for o in OBJ]
        w2 = w.copy()
        w2[:, 1:4] = w[:, 1:4] @ rot.T + shift
        est = ReachGoal()
        est.reset(objs)
        assert [(e.running, e.committed) for e in feed(est, w2)] == ref
        np.testing.assert_allclose(est.posterior(), post_ref, atol=1e-9)


def test_left_hand_on_the_mirrored_scene_decides_the_same():
    w = reach((0.05, 0.6), lateral=0.03)
    right = ReachGoal()
    right.reset(OBJ)
    a = [(e.running, e.committed) for e in feed(right, w)]
    mirrored = [SceneObject(o.id, o.class_name, (-o.xyz[0], o.xyz[1], o.xyz[2])) for o in OBJ]
    wm = w.copy()
    wm[:, 1] *= -1
    left = ReachGoal(hand_side="left")
    left.reset(mirrored)
    assert [(e.running, e.committed) for e in feed(left, wm)] == a


def test_a_bowed_start_does_not_decide_for_the_neighbour_it_first_heads_at():
    """A reach that swings in from the side (0.13 of its chord) first heads at a neighbour. Until
    the heading has settled (past the peak speed or goal_settle_frac of the way) that is weak
    evidence (goal_sigma_early_deg) and cannot commit; it is decided for the goal it stops at.
    (Bulges of 0.18 of the chord and more, kinesis' mean, can still mislead it: docs/intent.md.)"""
    est = ReachGoal()
    est.reset(OBJ)
    est.update(0.0, (0.25, 0.4, 0.25))
    g_b = est.goal_points()[1]
    for lateral in (-0.04, -0.06):  # bulges left (0.09, 0.13 of the chord): starts heading toward a
        est.reset(OBJ)
        unsettled_running, commit = [], None
        for row in reach(tuple(g_b), lateral=lateral):
            e = est.update(float(row[0]), row[1:4])
            if not est.settled:
                unsettled_running.append(e.running)
            if e.committed is not None and commit is None:
                commit = (e.committed, est.settled)
        assert "a" in unsettled_running  # the swing led toward the neighbour ...
        assert commit == ("b", True)  # ... the decision waited for the settled heading


def test_update_objects_undoes_a_head_turn():
    """The camera turns (about its centre) during the reach: objects and wrist move in its frame.
    Fed the re-detected objects, the estimator decides as if the head had stayed still."""
    w = reach((0.06, 0.6), lateral=0.03)
    still = ReachGoal()
    still.reset(OBJ)
    ref = [(e.running, e.committed) for e in feed(still, w)]
    for every in (1, 3):  # objects re-detected every frame: the same frames; at a detector rate: the same decision
        est = ReachGoal()
        est.reset(OBJ)
        got = []
        for i, row in enumerate(w):
            ang = math.radians(12.0) * min(i / 30.0, 1.0)  # 12 deg of yaw over the first second
            c, s = math.cos(ang), math.sin(ang)
            rot = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]).T  # the world seen from the turned camera
            if i % every == 0:
                assert est.update_objects([SceneObject(o.id, o.class_name, tuple(rot @ np.array(o.xyz))) for o in OBJ])
            e = est.update(float(row[0]), rot @ row[1:4])
            got.append((e.running, e.committed))
        if every == 1:
            assert got == ref
        assert got[-1] == ref[-1]
    naive = ReachGoal()  # without update_objects the turned path runs against goals that stayed put
    naive.reset(OBJ)
    assert [(e.running, e.committed) for e in feed(naive, np.c_[w[:, :1], w[:, 1:4] @ rot.T])] != ref
    # fewer than two known objects, or objects that moved (not a head turn): no rotation taken
    assert not est.update_objects([OBJ[0]]) and not est.update_objects([SceneObject("zz", "cup", (0, 0, 1))] * 2)
    moved = [SceneObject(o.id, o.class_name, (o.xyz[0] + 0.2 * k, o.xyz[1], o.xyz[2])) for k, o in enumerate(OBJ)]
    assert not est.update_objects(moved)


def test_reasons_before_and_without_motion_and_without_objects():
    est = ReachGoal()
    est.reset(OBJ)
    e = est.update(0.0, (0.2, 0.4, 0.2))
    assert e.running is None and e.reason == TOO_FEW_POINTS
    for k in range(1, 60):  # 2 s at rest with 1 mm jitter
        e = est.update(k / 30, (0.2 + 0.001 * (k % 2), 0.4, 0.2))
    assert e.running is None and e.reason == NOT_MOVING and e.committed is None
    est.reset([])
    est.update(0.0, (0.0, 0.4, 0.2))
    assert est.update(0.1, (0.0, 0.4, 0.3)).reason == NO_OBJECTS


def test_non_finite_sample_is_skipped_and_changes_nothing():
    w = reach((0.05, 0.6))
    est = ReachGoal()
    est.reset(OBJ)
    for row in w[:20]:
        est.update(float(row[0]), row[1:4])
    before = (est.posterior(), est.estimate.copy())
    e = est.update(0.7, (math.nan, 0.4, 0.5))
    assert e.n_points == before[1].n_points and e.running == before[1].running
    np.testing.assert_array_equal(est.posterior(), before[0])


def test_posterior_commit_rule():
    rule = PosteriorCommit(0.9, 3, 0.05, 0.8)
    assert not rule.observe(0.99, 5, 0.04, 0.9)  # not travelled far enough: nothing
    assert not rule.observe(0.95, 2, 0.2, 0.5)  # confident, but not for 3 frames
    assert rule.observe(0.95, 3, 0.2, 0.5)
    assert not rule.observe(0.7, 9, 0.2, 0.79)
    assert rule.observe(0.4, 1, 0.2, 0.8)  # the fallback: most of the way to the running goal


def test_fallback_commits_a_reach_that_never_gets_confident():
    est = ReachGoal(goal_commit_frames=1000, goal_fallback_frac=0.6)
    est.reset(OBJ)
    est.update(0.0, (0.25, 0.4, 0.25))
    g_b = est.goal_points()[1]
    est.reset(OBJ)
    covered = []
    for row in reach(tuple(g_b)):
        e = est.update(float(row[0]), row[1:4])
        covered.append(est.covered_frac)
        if e.committed is not None:
            break
    assert e.committed == "b" and covered[-1] >= 0.6 and covered[-2] < 0.6


def test_single_confirmed_object_commits_once_the_reach_has_started():
    one = [OBJ[1]]
    w = reach((0.05, 0.6))
    est = ReachGoal(single_object_travel_m=0.05)
    est.reset(one)
    out = feed(est, w)
    first = next(e for e in out if e.committed is not None)
    assert first.committed == "b" and first.travel_m < 0.1
    est.objects_confirmed = False  # the session withholds it until the detector agrees
    est.reset(one)
    est.objects_confirmed = False
    late = next(e for e in feed(est, w) if e.committed is not None)
    assert late.committed == "b" and late.n_points >= first.n_points


def test_deterministic_and_allocation_free_state():
    w = reach((0.1, 0.6), lateral=0.05)
    a, b = ReachGoal(), ReachGoal()
    a.reset(OBJ)
    b.reset(OBJ)
    assert [(e.running, e.committed, e.committed_t) for e in feed(a, w)] == \
        [(e.running, e.committed, e.committed_t) for e in feed(b, w)]
    e = a.estimate
    assert a.update(9.0, (0.1, 0.4, 0.6)) is e  # the estimator's own estimate, updated in place


def test_plane_cue_is_the_papers_mtr_gie():
    w = reach((0.05, 0.6))
    est = ReachGoal(goal_plane_weight=50.0)  # the planes outweigh everything else
    assert isinstance(est.plane, MtrGie) and ReachGoal().plane is None
    est.reset(OBJ)
    for row in w:
        e = est.update(float(row[0]), row[1:4])
        if est.plane.estimate.running is not None and e.running is not None:
            assert e.running == est.plane.estimate.running


def test_registered_as_the_default_method_with_validated_config_keys(tmp_path):
    cfg = load_config()
    assert cfg.intent.method == "reach-goal" and METHODS[0] == "reach-goal"
    est = make_estimator("reach-goal", cfg.intent)
    assert isinstance(est, ReachGoal) and est.commit.commit_posterior == cfg.intent.goal_commit_posterior
    assert isinstance(make_estimator("mtr-gie", cfg.intent), MtrGie)
    p = tmp_path / "c.toml"
    p.write_text("[intent]\ngoal_sigma_deg = 12.5\ngoal_commit_frames = 2\n")
    est = make_estimator("reach-goal", load_config(p).intent)
    assert est.sigma_ang == pytest.approx(math.radians(12.5)) and est.commit.commit_frames == 2
    for bad in ("goal_commit_frames = 0", "goal_commit_posterior = 1.5", "goal_step_m = -1.0", "goal_sigma_deg = 'x'"):
        p.write_text(f"[intent]\n{bad}\n")
        with pytest.raises(ConfigError, match=bad.split(" ")[0]):
            load_config(p)
    with pytest.raises(ValueError, match="goal_sigma_m"):
        ReachGoal(goal_sigma_m=0.0)


@pytest.mark.parametrize("style", ["paper", "diagonal"])
def test_synthetic_reaches_at_least_as_accurate_as_mtr_gie(style):
    """Synthetic (our generator; a unit test, not evidence): decided at least as accurately as MTR-GIE."""
    trials = [parse_trial(t, f"s:{i}") for i, t in enumerate(generate_trials(12, SPACINGS, 5, style=style))]
    rg = evaluate(ReachGoal(), trials, "reach-goal")
    mtr = evaluate(MtrGie(), trials, "mtr-gie")
    assert rg["decided"] == 1.0 and rg["accuracy"] >= mtr["accuracy"] and rg["accuracy"] >= 0.9
    assert run_trial(ReachGoal(), trials[0])["decision_doc"] is not None


def test_peak_speed_needs_consecutive_frames_only_for_a_reach_seen_from_rest():
    """Tracking noise can fake the speed peak of a hand accelerating from rest: there the speed must
    stay below goal_peak_ratio x peak for goal_peak_frames frames; a path picked up mid-reach
    (already fast at its first heading, as grab_dev's) is past its peak after one frame."""
    def settled_at(est, w):
        est.reset(OBJ)
        for i, row in enumerate(w):
            est.update(float(row[0]), row[1:4])
            if est.settled:
                return i
        return None

    full = reach((0.05, 0.6), n=20, rest=5)  # 0.67 s: a healthy hand's speed (peak ~1.3 m/s)
    tail = full[5 + 10:]  # the second half: fast from its first sample, decelerating
    mid = [settled_at(ReachGoal(goal_peak_frames=k, goal_settle_frac=1.0), tail) for k in (1, 4)]  # settle by the peak
    assert mid[0] is not None and mid[0] == mid[1]  # mid-reach: one frame below the peak is enough
    one = settled_at(ReachGoal(goal_peak_frames=1, goal_settle_frac=1.0), full)
    four = settled_at(ReachGoal(goal_peak_frames=4, goal_settle_frac=1.0), full)
    assert one is not None and four == one + 3  # from rest: the frames are counted


def test_a_late_object_replayed_gives_the_estimate_of_knowing_it_from_the_start():
    """intent.replay_late_objects: the pipeline restarts the estimator on the grown table and
    replays the wrist path so far (rt.session.pipeline.replay). The result equals an
    estimator that knew every object from the first sample; without the replay the intended
    object, found mid-reach, was never a candidate and the reach committed to a neighbour."""
    from rt.session.wrist_path import replay

    w = reach((0.15 + 0.05, ROW_Z - 0.10))  # toward c's pre-grasp point
    half = len(w) // 2
    known_from_start = ReachGoal()
    known_from_start.reset(OBJ)
    ref = feed(known_from_start, w[:half])[-1]
    late = ReachGoal()
    late.reset(OBJ[:2])  # c not detected yet
    before = feed(late, w[:half])[-1]
    assert before.running in ("a", "b")  # c is no candidate
    got = replay(late, OBJ, w[:half])
    assert got.running == ref.running == "c"
    np.testing.assert_allclose(late.posterior(), known_from_start.posterior())
    assert got.committed == ref.committed
    # the rest of the reach goes on from there as if nothing had been missed
    a, b = feed(late, w[half:])[-1], feed(known_from_start, w[half:])[-1]
    assert a.committed == b.committed == "c"
    assert replay(ReachGoal(), OBJ, w[:0]) is None  # no samples yet: nothing to estimate


def test_the_wrist_path_replays_in_chunks_and_catches_up_to_the_full_replay():
    """rt.session.wrist_path.WristPath: one sample a frame in steady state (the plain feed);
    after ``restart`` on a grown table the path again, ``chunk`` samples a frame, no estimate
    while it catches up, and then exactly what ``replay`` gives."""
    from rt.session.wrist_path import WristPath, replay

    w = reach((0.15 + 0.05, ROW_Z - 0.10))
    half = len(w) // 2
    plain = ReachGoal()
    plain.reset(OBJ[:2])
    est = ReachGoal()
    est.reset(OBJ[:2])
    path = WristPath(est, capacity=500, chunk=8)
    for row in w[:half]:  # steady state: the same estimates as feeding the estimator directly
        a, b = path.step(float(row[0]), row[1:4]), plain.update(float(row[0]), row[1:4])
        assert a is not None and a.running == b.running and a.committed == b.committed
    assert path.restart(OBJ) and path.catching_up
    ref = ReachGoal()
    frames_behind = 0
    for i, row in enumerate(w[half:], start=half):
        got = path.step(float(row[0]), row[1:4])
        want = replay(ref, OBJ, w[: i + 1])
        if got is None:
            frames_behind += 1
            continue
        assert got.running == want.running and got.committed == want.committed
        np.testing.assert_allclose(est.posterior(), ref.posterior())
    assert 1 <= frames_behind <= math.ceil(half / 7)  # 8 fed, 1 new a frame: a few frames, not one stall
    assert not path.catching_up and path.replays == 1
    # a full array feeds new samples directly and refuses to replay
    small = WristPath(ReachGoal(), capacity=3)
    small.estimator.reset(OBJ)
    for row in w[:5]:
        assert small.step(float(row[0]), row[1:4]) is not None
    assert small.full and not small.restart(OBJ)
    small.clear()
    assert small.n == 0 and not small.full and not small.restart(OBJ)
