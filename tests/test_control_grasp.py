"""Grasp state machine, safety rules, limits and the Static-MC baseline (pure logic).

The hand here is a small kinematic stand-in inside the test (angles follow the command
at a finite speed, a contact spring per DOF); the emulated Inspire hand over a pty is
exercised in test_control_emulator.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from calib.angle_map import AngleMap
from rt.config import load_config
from rt.control import (
    Feedback,
    GraspController,
    HandLimits,
    State,
    StaticMcController,
    rate_limit_into,
)
from rt.gesture.library import GestureLibrary, LibraryEntry
from rt.gesture.sggm import GestureFunction
from rt.intent import IntentEstimate, SceneObject

DT = 1 / 30
D_MIN, D_MAX = 0.05, 0.35
OPEN_DEG = np.array([5.0, 5.0, 5.0, 5.0, 5.0, 10.0])
CLOSE_DEG = np.array([70.0, 70.0, 70.0, 70.0, 30.0, 60.0])


def linear_function(open_deg=OPEN_DEG, close_deg=CLOSE_DEG) -> GestureFunction:
    a0, a1 = np.radians(open_deg), np.radians(close_deg)
    c = np.zeros((6, 5))
    c[:, 0] = a0 + (a1 - a0) * D_MAX / (D_MAX - D_MIN)
    c[:, 1] = -(a1 - a0) / (D_MAX - D_MIN)
    return GestureFunction(c, D_MIN, D_MAX)


def library(fn=None) -> GestureLibrary:
    return GestureLibrary([LibraryEntry("cup", np.array([0.08, 0.08, 0.1]), fn or linear_function())])


class SpringHand:
    """Angles follow the command at speed_deg_s; force = k * (angle - contact) past contact."""

    def __init__(self, contact_deg=(None,) * 6, k_n_per_deg=1.0, speed_deg_s=200.0):
        self.angles = np.zeros(6)
        self.contact = [None if c is None else math.radians(c) for c in contact_deg]
        self.k = k_n_per_deg * 180 / math.pi
        self.speed = math.radians(speed_deg_s)
        self.bus_ok = True

    def forces(self):
        return np.array([0.0 if c is None else max(0.0, self.k * (a - c)) for a, c in zip(self.angles, self.contact, strict=True)])

    def apply(self, cmd, dt):
        if cmd is not None:
            rate_limit_into(self.angles, cmd, self.speed * dt, self.angles)

    def feedback(self):
        return Feedback(self.angles.copy(), self.forces(), None, self.bus_ok, 0.0)


def cfg(**over):
    """[control] with ``over``; grip_mode per_dof (the paper's: every DOF locks at
    force_threshold_n) unless given: the squeeze mode has its own tests below."""
    over.setdefault("grip_mode", "per_dof")
    return load_config(overrides={"control": over}).control


def committed(target="o0"):
    e = IntentEstimate()
    e.committed = target
    return e


OBJ = SceneObject("o0", "cup", (0.0, 0.4, 0.7), (0.08, 0.08, 0.1))


def run_reach(ctrl, hand, n_steps=150, speed_m_s=0.3, commit_at=5, t0=0.0):
    """Wrist moves along -z toward the object from D = 0.40 m; returns per-step records."""
    out = []
    for i in range(n_steps):
        now = t0 + i * DT
        d = max(0.40 - speed_m_s * i * DT, 0.04)
        wrist = (0.0, 0.4, 0.7 - d)
        est = committed() if i >= commit_at else IntentEstimate()
        cmd = ctrl.step(now, wrist, now - 0.005, est, hand.feedback())
        a = None if cmd.angles_rad is None else cmd.angles_rad.copy()
        hand.apply(a, DT)
        out.append((now, cmd.state, a, [e.kind for e in cmd.events], d))
    return out


def test_intent_stage_holds_semi_fist_then_grasping_follows_f_of_d():
    c = cfg(lead_s=0.0, preshape_prior=0.0)  # the paper's: semi-fist until the commit, F(D) of the current D
    amap = AngleMap.load()
    ctrl = GraspController(c, library(), amap)
    ctrl.reset([OBJ])
    hand = SpringHand()
    rec = run_reach(ctrl, hand, n_steps=40, commit_at=20)
    semi = np.radians(c.semi_fist)
    assert all(r[1] == "INTENT" for r in rec[:20])
    np.testing.assert_allclose(rec[19][2], np.clip(semi, amap.alpha_min_rad, amap.alpha_max_rad), atol=1e-9)
    assert rec[20][1] == "GRASPING" and "state" in rec[20][3]
    f = linear_function()
    # well after the commit the command equals F(D) of the wrist's distance
    assert rec[25][4] > D_MIN
    np.testing.assert_allclose(rec[25][2], f.evaluate(rec[25][4]), atol=1e-9)
    assert ctrl.lookup.entry.class_name == "cup"


def test_with_lead_grasping_commands_f_where_the_wrist_will_be():
    lead = 0.12
    ctrl = GraspController(cfg(lead_s=lead), library(), AngleMap.load())
    ctrl.reset([OBJ])
    rec = run_reach(ctrl, SpringHand(), n_steps=40, commit_at=20)
    f = linear_function()
    d = np.array([r[4] for r in rec[20:26]])
    slope = np.polyfit(np.arange(len(d)) * DT, d, 1)[0]  # the wrist approaches: D shrinks
    assert slope < 0 and rec[25][4] > D_MIN
    ahead = max(rec[25][4] + slope * lead, D_MIN)
    np.testing.assert_allclose(rec[25][2], f.evaluate(ahead), atol=2e-3)
    assert np.all(rec[25][2] > f.evaluate(rec[25][4]))  # more closed than F of the current D


def test_commands_are_rate_limited_and_within_limits():
    c = cfg(max_rate_deg_s=120.0)
    amap = AngleMap.load()
    # a gesture far outside the hand's range: commands must still be clipped
    fn = linear_function(open_deg=[-40.0] * 6, close_deg=[200.0] * 6)
    ctrl = GraspController(c, library(fn), amap)
    ctrl.reset([OBJ])
    rec = run_reach(ctrl, SpringHand(), n_steps=100, commit_at=3)
    lim = HandLimits.from_angle_map(amap)
    prev = None
    for _, _, a, _, _ in rec:
        assert a is not None and lim.contains(a)
        amap.to_raw(a)  # converts without HandValueError
        if prev is not None:
            assert np.max(np.abs(a - prev)) <= math.radians(120.0) * DT + 1e-12
        prev = a


def test_tightening_locks_contact_dofs_and_contracts_free_dofs():
    c = cfg()
    # fingers meet the object at 50 deg (before F's final 70 deg); thumbs never touch
    hand = SpringHand(contact_deg=(50.0, 50.0, 50.0, 50.0, None, None), k_n_per_deg=1.0)
    ctrl = GraspController(c, library(), AngleMap.load())
    ctrl.reset([OBJ])
    rec = run_reach(ctrl, hand, n_steps=200, commit_at=3)
    states = [r[1] for r in rec]
    for s in ("GRASPING", "TIGHTENING", "HOLD"):
        assert s in states
    assert states.index("GRASPING") < states.index("TIGHTENING") < states.index("HOLD")
    kinds = [k for r in rec for k in r[3]]
    assert kinds.count("dof_locked") == 4 and kinds.count("dof_contracted") == 2
    assert "grasp_done" in kinds
    np.testing.assert_array_equal(ctrl.locked, [True] * 4 + [False] * 2)
    f = hand.forces()
    assert np.all(f[:4] >= c.force_threshold_n)  # locked at >= 4 N
    final = np.radians(CLOSE_DEG)
    extra = math.radians(c.extra_contraction_deg)
    last = rec[-1][2]
    np.testing.assert_allclose(last[4:], final[4:] + extra, atol=1e-9)  # +5 deg, no contact
    np.testing.assert_allclose(ctrl.extra_rad_per_dof[4:], extra)
    assert np.all(last[:4] < final[:4])  # locked before F's final angle


def test_tightening_locks_when_force_comes_during_extra_contraction():
    c = cfg()
    # contact at 72 deg: F's final 70 deg is reached without force, the extra closing finds it
    hand = SpringHand(contact_deg=(72.0,) * 4 + (None, None), k_n_per_deg=3.0)
    ctrl = GraspController(c, library(), AngleMap.load())
    ctrl.reset([OBJ])
    run_reach(ctrl, hand, n_steps=200, commit_at=3)
    assert ctrl.state is State.HOLD
    np.testing.assert_array_equal(ctrl.locked, [True] * 4 + [False] * 2)
    assert np.all(hand.forces()[:4] >= c.force_threshold_n)
    assert np.all(ctrl.extra_rad_per_dof[:4] > 0) and np.all(ctrl.extra_rad_per_dof[:4] < math.radians(5.0))


def test_stale_frame_gives_no_command_and_no_state_change():
    c = cfg(stale_frame_ms=30.0)
    ctrl = GraspController(c, library(), AngleMap.load())
    ctrl.reset([OBJ])
    hand = SpringHand()
    cmd = ctrl.step(1.0, (0, 0.4, 0.3), 1.0 - 0.031, committed(), hand.feedback())
    assert cmd.angles_rad is None and cmd.state == "INTENT" and [e.kind for e in cmd.events] == ["stale_frame"]
    cmd = ctrl.step(1.03, (0, 0.4, 0.3), 0.9, committed(), hand.feedback())
    assert cmd.angles_rad is None and cmd.events == []  # reported once per stale run
    cmd = ctrl.step(1.06, (0, 0.4, 0.3), None, committed(), hand.feedback())
    assert cmd.angles_rad is None
    cmd = ctrl.step(1.09, (0, 0.4, 0.3), 1.08, committed(), hand.feedback())
    assert cmd.angles_rad is not None and cmd.state == "GRASPING"


def test_tracking_lost_holds_last_pose_then_resumes():
    c = cfg(tracking_lost_s=0.3)
    ctrl = GraspController(c, library(), AngleMap.load())
    ctrl.reset([OBJ])
    hand = SpringHand()
    t = 0.0
    for _ in range(10):
        cmd = ctrl.step(t, (0, 0.4, 0.5), t, committed(), hand.feedback())
        t += DT
    assert cmd.state == "GRASPING"
    last = cmd.angles_rad.copy()
    kinds, held = [], []
    for _ in range(15):  # 0.5 s without a wrist
        cmd = ctrl.step(t, None, t, committed(), hand.feedback())
        kinds += [e.kind for e in cmd.events]
        held.append(cmd.angles_rad is None)
        if cmd.angles_rad is not None:  # within the grace time: the last wrist position
            np.testing.assert_allclose(cmd.angles_rad, last, atol=math.radians(c.max_rate_deg_s) * DT)
        t += DT
    assert kinds == ["tracking_lost"]
    assert not held[0] and all(held[-5:])
    cmd = ctrl.step(t, (0, 0.4, 0.5), t, committed(), hand.feedback())
    assert cmd.angles_rad is not None and [e.kind for e in cmd.events] == ["tracking_regained"]


def test_bus_error_goes_safe_open_and_latches():
    c = cfg()
    amap = AngleMap.load()
    log_events = []

    class Log:
        def log(self, t_ns, kind, frame=-1, **detail):
            log_events.append(kind)

    ctrl = GraspController(c, library(), amap, events=Log())
    ctrl.reset([OBJ])
    hand = SpringHand()
    ctrl.step(0.0, (0, 0.4, 0.5), 0.0, committed(), hand.feedback())
    hand.bus_ok = False
    cmd = ctrl.step(DT, (0, 0.4, 0.5), DT, committed(), hand.feedback())
    assert cmd.state == "SAFE" and "bus_error" in [e.kind for e in cmd.events]
    np.testing.assert_allclose(cmd.angles_rad, np.clip(np.radians(c.open_pose), amap.alpha_min_rad, amap.alpha_max_rad))
    assert "control.bus_error" in log_events
    hand.bus_ok = True
    assert ctrl.step(2 * DT, (0, 0.4, 0.5), 2 * DT, committed(), hand.feedback()).state == "SAFE"
    ctrl.reset([OBJ])
    assert ctrl.state is State.INTENT


def test_release_opens_the_hand():
    c = cfg()
    hand = SpringHand(contact_deg=(50.0,) * 4 + (None, None))
    ctrl = GraspController(c, library(), AngleMap.load())
    ctrl.reset([OBJ])
    run_reach(ctrl, hand, n_steps=120, commit_at=3)
    ctrl.request_release()
    rec = run_reach(ctrl, hand, n_steps=60, commit_at=0, t0=10.0)
    assert rec[0][1] == "RELEASE"
    assert "released" in [k for r in rec for k in r[3]]
    np.testing.assert_allclose(hand.angles, np.radians(c.open_pose), atol=math.radians(c.angle_tolerance_deg))


def test_unknown_target_and_library_default_warning():
    ctrl = GraspController(cfg(), library(), AngleMap.load())
    ctrl.reset([OBJ, SceneObject("o1", "teapot", (0.2, 0.4, 0.7))])
    cmd = ctrl.step(0.0, (0, 0.4, 0.3), 0.0, committed("zz"), None)
    assert cmd.state == "INTENT" and [e.kind for e in cmd.events] == ["unknown_target"]
    cmd = ctrl.step(DT, (0, 0.4, 0.3), DT, committed("o1"), None)
    assert cmd.state == "GRASPING" and "library_warning" in [e.kind for e in cmd.events]
    assert ctrl.lookup.warning


def test_hand_io_feedback_is_accepted():
    from rt.runtime.hand_io import HandFeedback

    ctrl = GraspController(cfg(), library(), AngleMap.load())
    ctrl.reset([OBJ])
    fb = HandFeedback()
    fb.angles_rad[:] = 0.0
    fb.t_ns = int(0.99e9)
    fb.faulted = True
    assert ctrl.step(1.0, (0, 0.4, 0.3), 1.0, None, fb).state == "SAFE"


def test_static_mc_closes_and_opens_at_constant_speed():
    c = cfg(static_speed_deg_s=60.0)
    amap = AngleMap.load()
    ctrl = StaticMcController(c, amap)
    hand = SpringHand(contact_deg=(40.0, None, None, None, None, None), k_n_per_deg=2.0, speed_deg_s=1000.0)
    t = 0.0
    cmd = ctrl.step(t, None, t, None, hand.feedback())
    assert cmd.state == "IDLE"
    ctrl.trigger_close()
    prev = cmd.angles_rad.copy()
    states = []
    for _ in range(90):
        t += DT
        cmd = ctrl.step(t, None, t, None, hand.feedback())
        hand.apply(cmd.angles_rad, DT)
        step = np.abs(cmd.angles_rad - prev)
        assert np.all(step <= math.radians(60.0) * DT + 1e-12)
        if cmd.state == "CLOSING":
            assert np.isclose(step[1], math.radians(60.0) * DT)  # constant speed on a free DOF
        prev = cmd.angles_rad.copy()
        states.append(cmd.state)
    assert states[-1] == "HOLD" and ctrl.locked[0] and not ctrl.locked[1:].any()
    assert hand.forces()[0] >= c.force_threshold_n
    grasp = np.clip(np.radians(c.static_grasp), amap.alpha_min_rad, amap.alpha_max_rad)
    np.testing.assert_allclose(cmd.angles_rad[1:], grasp[1:])
    ctrl.trigger_open()
    for _ in range(90):
        t += DT
        cmd = ctrl.step(t, None, t, None, hand.feedback())
        hand.apply(cmd.angles_rad, DT)
    assert cmd.state == "IDLE"
    # stale frame and bus error rules
    assert ctrl.step(t + 1, None, t, None, hand.feedback()).angles_rad is None
    hand.bus_ok = False
    assert ctrl.step(t + 1.1, None, t + 1.1, None, hand.feedback()).state == "SAFE"


def test_rate_limit_reference():
    out = np.zeros(3)
    rate_limit_into(np.array([0.0, 1.0, 2.0]), np.array([1.0, 1.05, 0.0]), 0.1, out)
    np.testing.assert_allclose(out, [0.1, 1.05, 1.9])


def test_limits_from_angle_map():
    amap = AngleMap.load()
    lim = HandLimits.from_angle_map(amap)
    np.testing.assert_allclose(lim.lo_rad, amap.alpha_min_rad)
    assert np.all(lim.close_sign == 1.0)  # RH56 default: closing raises alpha on every DOF
    with pytest.raises(ValueError):
        HandLimits.from_angle_map(type("M", (), {"alpha_min_rad": np.zeros(6), "alpha_max_rad": np.ones(6),
                                                "angle_closed_rad": np.ones(6), "angle_open_rad": np.ones(6)})())


def test_wrist_stopping_short_of_d_min_ends_grasping():
    c = cfg(grasp_stop_s=0.5, grasp_stop_doc=0.8)
    hand = SpringHand()
    ctrl = GraspController(c, library(), AngleMap.load())
    ctrl.reset([OBJ])
    t = 0.0
    # approach to D = 0.09 (DoC of F = (0.35 - 0.09) / 0.30 = 0.87) and stop there
    for i in range(120):
        d = max(0.40 - 0.3 * i * DT, 0.09)
        cmd = ctrl.step(t, (0.0, 0.4, 0.7 - d), t, committed(), hand.feedback())
        hand.apply(cmd.angles_rad, DT)
        ev = [e for e in cmd.events if e.kind == "state" and e.detail["new"] == "TIGHTENING"]
        if ev:
            assert ev[0].detail["reason"] == "wrist_stopped"
            # D reached 0.09 at t = 1.03 s; 0.5 s later (within one frame)
            assert t == pytest.approx(1.03 + 0.5, abs=2 * DT)
            break
        t += DT
    else:
        pytest.fail("no TIGHTENING")
    # stopped at DoC 0.5 only: stays in GRASPING
    ctrl.reset([OBJ])
    for i in range(90):
        d = max(0.40 - 0.3 * i * DT, 0.2)
        cmd = ctrl.step(10 + i * DT, (0.0, 0.4, 0.7 - d), 10 + i * DT, committed(), hand.feedback())
    assert cmd.state == "GRASPING"


def test_a_jump_of_the_committed_target_is_not_taken():
    """Objects are static: after the commit a far-off new estimate of the target (the hand
    itself in the object's box) must not make D jump; a small refinement is taken."""
    from rt.runtime.events import EventLog

    log = EventLog()
    c = cfg(max_target_shift_m=0.03)
    ctrl = GraspController(c, library(), AngleMap.load(), events=log)
    ctrl.reset([OBJ])
    hand = SpringHand()
    run_reach(ctrl, hand, n_steps=10, commit_at=3)
    assert ctrl.state is State.GRASPING
    near = SceneObject("o0", "cup", (0.01, 0.4, 0.69), (0.08, 0.08, 0.1))  # 1.4 cm: taken
    ctrl.update_objects([near], now=1.0)
    assert ctrl.target_obj.xyz == near.xyz
    jump = SceneObject("o0", "cup", (0.0, 0.4, 0.58), (0.08, 0.08, 0.1))  # 12 cm toward the wrist
    ctrl.update_objects([jump], now=1.1)
    assert ctrl.target_obj.xyz == near.xyz
    ctrl.update_objects([jump], now=1.2)
    assert log.count("control.target_shift_rejected") == 1
    # a new reach starts from the new estimates again
    ctrl.reset([jump])
    assert ctrl.target_obj is None and ctrl._objects["o0"].xyz == jump.xyz


def test_a_locked_dof_pushed_past_max_force_yields_and_keeps_its_grip():
    """The object is pressed further into the locked fingers (the wrist moves on): the
    command opens them until the force is back under control.max_force_n, not below the
    lock threshold, and says so once per DOF (dof_yield)."""
    c = cfg(max_force_n=6.0)
    hand = SpringHand(contact_deg=(50.0,) * 4 + (None, None), k_n_per_deg=2.0)
    ctrl = GraspController(c, library(), AngleMap.load())
    ctrl.reset([OBJ])
    rec = run_reach(ctrl, hand, n_steps=120, commit_at=3)
    assert ctrl.locked[:4].all()
    before = ctrl.step(4.0, (0.0, 0.4, 0.66), 4.0, committed(), hand.feedback()).angles_rad[:4].copy()
    kinds = [k for r in rec for k in r[3]]
    assert "dof_yield" not in kinds or np.all(hand.forces()[:4] <= c.max_force_n + 1e-9)
    for i in range(60):  # the object moves 0.2 deg/frame into the fingers for 2 s
        hand.contact[:4] = [x - math.radians(0.2) for x in hand.contact[:4]]
        now = 4.0 + (i + 1) * DT
        cmd = ctrl.step(now, (0.0, 0.4, 0.66), now - 0.005, committed(), hand.feedback())
        hand.apply(cmd.angles_rad, DT)
        kinds += [e.kind for e in cmd.events]
    f = hand.forces()[:4]
    # proportional yield: the push of 0.2 deg/frame is matched at ~1.2 x max_force_n
    assert np.all(f <= c.max_force_n * 1.25) and np.all(f >= c.force_threshold_n), f
    assert np.all(cmd.angles_rad[:4] < before - math.radians(5.0))  # opened with the object
    assert kinds.count("dof_yield") == 4


def test_with_the_prior_preshape_the_intent_stage_already_follows_the_tables_gesture():
    """control.preshape_prior = 1 (default): before the estimator leads, the INTENT target is
    the mean F(D) of the objects on the table (here one), so the commit finds the hand on F."""
    c = cfg(lead_s=0.0)
    amap = AngleMap.load()
    ctrl = GraspController(c, library(), amap)
    ctrl.reset([OBJ])
    rec = run_reach(ctrl, SpringHand(speed_deg_s=2000.0), n_steps=40, commit_at=20)
    assert all(r[1] == "INTENT" for r in rec[:20])
    f = linear_function()
    want = np.clip(f.evaluate(rec[19][4]), amap.alpha_min_rad, amap.alpha_max_rad)
    np.testing.assert_allclose(rec[19][2], want, atol=1e-9)


def _after_commit(handover):
    """A reach whose semi-fist is closed past F(D) at the commit (no pre-shape, no lead)."""
    c = cfg(lead_s=0.0, preshape=False, speed_envelope=0.0, handover=handover, two_stage_closing=False,
            semi_fist=[40.0, 40.0, 40.0, 40.0, 20.0, 30.0])
    ctrl = GraspController(c, library(), AngleMap.load())
    ctrl.reset([OBJ])
    rec = run_reach(ctrl, SpringHand(), n_steps=60, commit_at=10, speed_m_s=0.25)
    return [r for r in rec[10:] if r[1] == "GRASPING"]


def test_no_reversal_handover_holds_a_dof_closed_past_f_until_f_gets_there():
    f = linear_function()
    held, direct = _after_commit("no_reversal"), _after_commit("direct")
    semi = np.radians([40.0, 40.0, 40.0, 40.0, 20.0])
    assert f.evaluate(held[0][4])[0] < semi[0]  # at the commit F(D) is more open than the pose
    a_held = np.array([r[2][:5] for r in held])
    a_direct = np.array([r[2][:5] for r in direct])
    assert np.all(np.diff(a_held, axis=0) >= -1e-12)  # never opens
    np.testing.assert_allclose(a_held[0], semi, atol=1e-9)
    assert np.any(np.diff(a_direct, axis=0) < -1e-3)  # the paper's: opens to F(D) first
    # once F(D) has passed the held angle the command is F(D) again
    late = held[-1]
    np.testing.assert_allclose(late[2], f.evaluate(late[4]), atol=1e-9)


def test_a_target_the_library_does_not_know_gets_the_unknown_zone():
    """``unknown_approach_zone_deg``: a class with no entry (a depth proposal "object")
    slows that much before the borrowed gesture's end; a known class keeps approach_zone_deg."""
    zones = {}
    for cls in ("cup", "object"):
        ctrl = GraspController(cfg(unknown_approach_zone_deg=[10, 10, 10, 10, 10, 0]), library(), AngleMap.load())
        ctrl.reset([SceneObject("o0", cls, (0.0, 0.4, 0.7), (0.08, 0.08, 0.1))])
        cmd = ctrl.step(0.0, (0, 0.4, 0.3), 0.0, committed("o0"), None)
        assert cmd.state == "GRASPING"
        zones[cls] = np.degrees(ctrl.closing.zone_now)
    assert np.allclose(zones["cup"], [4, 4, 4, 4, 4, 0]) and np.allclose(zones["object"], [10, 10, 10, 10, 10, 0])
    ctrl = GraspController(cfg(), library(), AngleMap.load())  # the default: the unknown zone adds nothing
    ctrl.reset([SceneObject("o0", "object", (0.0, 0.4, 0.7), (0.08, 0.08, 0.1))])
    ctrl.step(0.0, (0, 0.4, 0.3), 0.0, committed("o0"), None)
    assert np.allclose(np.degrees(ctrl.closing.zone_now), [4, 4, 4, 4, 4, 0])
