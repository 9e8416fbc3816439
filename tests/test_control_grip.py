"""Grip targets (rt.control.grip.GripPlan), the squeeze stage of the grasp controller, the
hand link's FORCE_SET writes and the SIL's squeeze balance (pure logic; the emulated RH56
over a pty is in test_control_closing.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from calib.angle_map import AngleMap
from rt.config import load_config
from rt.control import GraspController, State
from rt.control.grip import GripPlan
from rt.errors import ConfigError
from rt.runtime.clock import SimClock
from rt.runtime.hand_io import HandCommand, HandIO
from rt.sim.world import squeeze_shift
from tests.test_control_grasp import OBJ, SpringHand, committed, library
from tests.test_runtime_hand_io import FakeHand


def control(**over):
    return load_config(overrides={"control": over}).control


def test_grip_plan_targets_per_mode_and_class():
    amap = AngleMap.load()
    sq = GripPlan(control(), amap)
    sq.start("cup")  # default 4 N: fingers close at max(4/4, floor 1.3), the thumb at 4
    np.testing.assert_allclose(sq.thresholds_n, [1.3, 1.3, 1.3, 1.3, 4.0, 4.0])
    assert sq.squeeze([2, 3])  # two fingers in contact: 2 N each, the thumb their sum
    np.testing.assert_allclose(sq.thresholds_n[[2, 3, 4]], [2.0, 2.0, 4.0])
    assert sq.effective_n == 4.0
    np.testing.assert_array_equal(sq.force_set_raw, np.rint(amap.force_raw(sq.thresholds_n)).astype(int).clip(0, 1000))
    sq.start("apple")
    assert sq.squeeze([0, 1, 2, 3])  # four fingers: the floor wins, the thumb carries 4 x 1.3
    np.testing.assert_allclose(sq.thresholds_n[[0, 4]], [1.3, 5.2])
    assert sq.effective_n == pytest.approx(5.2)
    sq.start("pitcher")  # control.grip_force_by_class
    assert sq.target_n == 11.0 and sq.thresholds_n[4] == 11.0 and sq.thresholds_n[0] == pytest.approx(2.75)
    assert not sq.squeeze([])  # no finger in contact: nothing to squeeze
    paper = GripPlan(control(grip_mode="per_dof", grip_force_by_class={}), amap)
    paper.start("pitcher")
    np.testing.assert_allclose(paper.thresholds_n, 4.0)
    assert not paper.squeeze([2, 3]) and paper.effective_n == 4.0


def test_grip_config_is_validated(tmp_path):
    bad = tmp_path / "g.toml"
    for body, needle in (('grip_mode = "soft"', "control.grip_mode"),
                         ("grip_force_by_class = { cup = -1.0 }", "cup: must be a finite force"),
                         ('grip_force_by_class = { cup = "4" }', "cup: must be a number"),
                         ("grip_force_by_class = [4.0]", "control.grip_force_by_class")):
        bad.write_text(f"[control]\n{body}\n")
        with pytest.raises(ConfigError, match=needle) as exc:
            load_config(bad)
        assert str(bad) in str(exc.value)
    ok = tmp_path / "ok.toml"
    ok.write_text("[control.grip_force_by_class]\nmug = 5.5\n")
    assert load_config(ok).control.grip_force_by_class == {"mug": 5.5}  # replaces the default table


def run(ctrl, hand, n_steps=400, dt=1 / 30):
    kinds, states, fl = [], [], []
    d0, d1 = 0.35, 0.04
    for i in range(n_steps):
        t = i * dt
        d = max(d1, d0 - 0.25 * t)
        wrist = (OBJ.xyz[0], OBJ.xyz[1], OBJ.xyz[2] - d)
        cmd = ctrl.step(t, wrist, t, committed() if i >= 3 else None, hand.feedback())
        hand.apply(cmd.angles_rad, dt)
        kinds += [ev.kind for ev in cmd.events]
        states.append(cmd.state)
        fl.append(None if cmd.force_limits_raw is None else cmd.force_limits_raw.copy())
        if "grasp_done" in kinds:
            break
    return kinds, states, fl


def test_squeeze_stage_raises_the_fingers_in_contact_then_holds():
    # middle and index meet the cup at 40 deg, the thumb at 20 deg; pinky and ring never do
    hand = SpringHand(contact_deg=(None, None, 40.0, 40.0, 20.0, None), k_n_per_deg=0.5)
    ctrl = GraspController(control(), library(), AngleMap.load())
    ctrl.reset([OBJ])
    kinds, states, fl = run(ctrl, hand)
    assert "squeeze" in kinds and "grasp_done" in kinds
    assert kinds.index("squeeze") < kinds.index("grasp_done")
    assert states[-1] == State.HOLD.value
    assert list(ctrl.locked) == [False, False, True, True, True, False]
    np.testing.assert_allclose(ctrl.grip.thresholds_n[2:5], [2.0, 2.0, 4.0])
    # the commanded FORCE_SET follows the plan: the touch share first, the squeeze share after
    amap = AngleMap.load()
    first = next(f for f in fl if f is not None)
    assert first[2] == int(np.rint(amap.force_raw(np.full(6, 1.3))[2]))
    assert fl[-1][2] == int(np.rint(amap.force_raw(np.full(6, 2.0))[2]))
    f = hand.forces()
    assert np.all(f[2:4] >= 0.95 * 2.0) and f[4] >= 0.95 * 4.0
    # a locked DOF keeps a command past the object (the force stop holds it), not the read-back angle
    assert ctrl._cmd[2] >= hand.angles[2] - 1e-9


def test_release_opens_every_dof_from_where_it_is_not_from_its_command_past_the_object():
    """After the squeeze a locked finger's command lies past the object (its force stop holds
    it there). The release starts each DOF from its read-back angle, so all let go in the
    same step; starting from the command, the finger went on pushing for several steps
    while the thumb had already left (at 90 Hz, 6.6-11.6 N spikes at every release)."""
    hand = SpringHand(contact_deg=(None, None, 40.0, 40.0, 20.0, None), k_n_per_deg=0.5)
    ctrl = GraspController(control(), library(), AngleMap.load())
    ctrl.reset([OBJ])
    run(ctrl, hand)
    sign = ctrl.limits.close_sign
    # a real finger stops at the object while its command stays past it (the spring hand
    # follows its command): the read-back 15 deg short of the command on the locked DOFs
    fb = hand.feedback()
    fb.angles_rad[2:5] = ctrl._cmd[2:5] - sign[2:5] * math.radians(15.0)
    ctrl.request_release()
    t = ctrl._last_now + 1 / 30
    cmd = ctrl.step(t, (OBJ.xyz[0], OBJ.xyz[1], OBJ.xyz[2] - 0.04), t, committed(), fb)
    assert cmd.state == State.RELEASE.value
    step = ctrl.max_rate / 30  # one step's rate limit (10 deg at 300 deg/s)
    for j in (2, 3, 4):  # every locked DOF opens from its read-back angle, at most one step
        assert sign[j] * (fb.angles_rad[j] - cmd.angles_rad[j]) >= -1e-9
        assert abs(cmd.angles_rad[j] - fb.angles_rad[j]) <= step + 1e-9


def test_per_dof_mode_has_no_squeeze_stage():
    hand = SpringHand(contact_deg=(None, None, 40.0, 40.0, 20.0, None), k_n_per_deg=0.5)
    ctrl = GraspController(control(grip_mode="per_dof"), library(), AngleMap.load())
    ctrl.reset([OBJ])
    kinds, _, _ = run(ctrl, hand)
    assert "squeeze" not in kinds and "grasp_done" in kinds
    np.testing.assert_allclose(ctrl.grip.thresholds_n, 4.0)


def test_hand_link_writes_force_set_only_when_it_changes():
    clock = SimClock()
    hand = FakeHand(clock)
    writes = []
    hand.set_force_limits_raw = lambda r6: writes.append(np.array(r6).tolist())
    io = HandIO(hand, clock, max_age_ns=10**9, lockstep=True)
    io.written_at_start(np.full(6, 300))
    for seq, fl in enumerate((np.full(6, 300), np.full(6, 300), np.array([300, 300, 400, 400, 600, 600]),
                              np.array([300, 300, 400, 400, 600, 600]), None), start=1):
        io.post(HandCommand(np.zeros(6), clock.now_ns(), clock.now_ns(), seq, frame=seq, force_limits_raw=fl))
        io.cycle()
        clock.advance_ns(10_000_000)
    assert writes == [[300, 300, 400, 400, 600, 600]]
    assert io.stats()["force_limit_writes"] == 1


def test_sil_squeeze_balances_the_thumb_against_the_fingers():
    touching = np.array([False, False, True, True, True, False])
    c = np.array([np.nan, np.nan, 4.0, 2.0, 3.0, np.nan])
    s = squeeze_shift(c, touching)
    thumb, fingers = c[4] - s, c[2:4] + s
    assert thumb == pytest.approx(fingers.sum()) and np.all(fingers > 0)
    # a finger the shift frees drops out and the rest balance alone
    c2 = np.array([np.nan, np.nan, 6.0, 0.1, 0.5, np.nan])
    s2 = squeeze_shift(c2, touching)
    assert c2[3] + s2 <= 0 and c2[4] - s2 == pytest.approx(c2[2] + s2)
    # no thumb on the object, or fingers that do not reach it through the object: no balance
    assert squeeze_shift(c, np.array([False, False, True, True, False, False])) == 0.0
    assert squeeze_shift(np.array([np.nan, np.nan, 0.5, 0.5, -5.0, np.nan]), touching) == 0.0
    assert math.isfinite(s)


def test_hand_link_writes_a_falling_speed_before_the_angles_and_a_rising_one_after():
    """Slow down first, speed up last: the slow approach acts before the new target; at a
    release the opening target acts before the fast speed (a DOF held past the object is
    not driven into it at speed 1000 for the write's latency)."""
    clock = SimClock()
    hand = FakeHand(clock)
    order: list[str] = []
    hand.set_speeds_raw = lambda r6: order.append(f"speed {int(r6[0])}")
    base = hand.set_angles_rad

    def angles(a6):  # noqa: ANN001, ANN202
        order.append("angles")
        base(a6)

    hand.set_angles_rad = angles
    io = HandIO(hand, clock, max_age_ns=10**9, lockstep=True)
    for seq, sp in enumerate((1000, 25, 25, 1000, 1000), start=1):
        io.post(HandCommand(np.zeros(6), clock.now_ns(), clock.now_ns(), seq, frame=seq, speeds_raw=np.full(6, sp)))
        io.cycle()
        clock.advance_ns(10_000_000)
    # the first (speed unknown): before; 25 falls: before; 1000 rises: after the angles
    assert order == ["speed 1000", "angles", "speed 25", "angles", "angles", "angles", "speed 1000", "angles"]
    assert io.stats()["speed_writes"] == 3
