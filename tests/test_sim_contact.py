"""Contact geometry, the emulator hand-off and the grasp success rule."""

from __future__ import annotations

import math

import numpy as np
import pytest

from calib.angle_map import AngleMap
from firmware_bridge import registers as R
from firmware_bridge.emulator.model import HandModel
from rt.sim import SimWorld, arm, contact
from rt.sim.objects import CLASSES, OBJECT_CLASSES


def _alpha(r: float, gap: float, c: float = 0.0) -> float:
    return contact.first_contact_angle(c, gap + r, r, arm.FINGER_L1, arm.FINGER_L2, arm.FINGER_COUPLING,
                                       contact.FINGER_THETA_MAX)


def test_fingers_meet_a_big_object_earlier_than_a_small_one() -> None:
    for gap in (0.005, 0.01, 0.02):
        for c in (0.0, 0.01, 0.02):
            a = [_alpha(r, gap, c) for r in (0.008, 0.015, 0.03, 0.045)]
            assert all(np.isfinite(a)), (gap, c, a)
            assert a[0] > a[1] > a[2] > a[3], (gap, c, a)


def test_contact_kernel_equals_its_numpy_reference() -> None:
    rng = np.random.default_rng(0)
    n_hit = 0
    for _ in range(400):
        r = rng.uniform(0.005, 0.06)
        args = (rng.uniform(-0.03, 0.08), rng.uniform(0.0, 0.05) + r, r, arm.FINGER_L1 * rng.uniform(0.8, 1.0),
                arm.FINGER_L2, rng.choice([0.6, 1.0]), rng.choice([contact.FINGER_THETA_MAX, contact.THUMB_THETA_MAX]))
        a, b = contact.first_contact_angle(*args), contact.first_contact_angle_np(*args)
        assert math.isnan(a) == math.isnan(b), args
        if not math.isnan(a):
            n_hit += 1
            assert a == pytest.approx(b, abs=1e-12), args  # the grid's last bit aside (linspace vs j / steps)
    assert 50 < n_hit < 400  # both outcomes sampled
    assert math.isnan(contact.first_contact_angle(0.02, 0.04, 0.0, arm.FINGER_L1, arm.FINGER_L2, 1.0, 1.6))


def test_farther_palm_means_later_contact_and_far_means_none() -> None:
    a = [_alpha(0.03, g, 0.02) for g in (0.0, 0.01, 0.02, 0.03)]
    assert a[0] < a[1] < a[2] < a[3]
    assert math.isnan(contact.first_contact_angle(0.02, 0.5, 0.03, arm.FINGER_L1, arm.FINGER_L2, 1.0, 1.6))
    # in the world: the hand far away has no contact; at the grasp point it has
    w = SimWorld(seed=3, layout="single")
    spec = w.new_trial(0)
    assert w.contact_for_hand(0.0) is None
    c = w.contact_for_hand(spec.end_s)
    assert c is not None and c.object_id == spec.intended_id


@pytest.mark.parametrize("name", OBJECT_CLASSES)
def test_nominal_contacts_are_within_the_hand_range(name: str) -> None:
    a = contact.nominal_contact_alpha(name)
    amap = AngleMap.load()
    for i in contact.required_dofs(name):
        assert np.isfinite(a[i]) and 0.1 < a[i] < amap.alpha_max_rad[i] - math.radians(5), (name, i, a)
    assert math.isnan(a[contact.THUMB_ROT])


def test_to_emulator_units() -> None:
    amap = AngleMap.load()
    c = contact.make_contact("obj0", "bottle", contact.nominal_contact_alpha("bottle"))
    raw, k = c.to_emulator(amap)
    assert math.isnan(raw[contact.THUMB_ROT]) and k[contact.THUMB_ROT] == 0.0
    fin = np.isfinite(raw)
    np.testing.assert_allclose(raw[fin], amap.to_raw_float(np.where(fin, c.alpha_rad, 0.0))[fin])
    np.testing.assert_allclose(k[fin], CLASSES["bottle"].stiffness_n_per_unit / amap.force_n_per_unit[fin])


def _command(model: HandModel, raw: np.ndarray) -> None:
    data = b"".join(int(v).to_bytes(2, "little") for v in raw)
    assert model.write_memory(R.ANGLE_SET.addr, data)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_real_emulator_grasp_succeeds_only_when_closing_on_the_intended_object(seed: int) -> None:
    amap = AngleMap.load()
    now = [0.0]
    model = HandModel(clock=lambda: now[0])
    w = SimWorld(seed=seed)
    spec = w.new_trial(0)
    t_end = spec.end_s
    c = w.apply_contact(model, t_end, amap)
    assert c is not None and c.object_id == spec.intended_id
    # semi-fist only: no grasp. Its thumb bend (10 deg) is short of every class's thumb
    # contact, so that digit pushes nothing; fingers already past their contact may press
    req = list(contact.required_dofs(c.class_name))
    semi_rad = np.radians([30, 30, 30, 30, 10, 30])
    short = [i for i in req if semi_rad[i] < c.alpha_rad[i] - math.radians(1)]
    assert contact.THUMB_BEND in short, (c.class_name, np.degrees(c.alpha_rad))
    _command(model, amap.to_raw(semi_rad))
    now[0] += 2.0
    model.update()
    forces = amap.forces_n(model.force)
    assert np.all(forces[short] < 0.5), forces  # no contact, no force
    ok, reason = w.grasp_success(forces, amap.to_rad(model.angle))
    assert not ok
    assert any(f"{R.DOF_NAMES[i]} pushes" in reason or f"{R.DOF_NAMES[i]} at" in reason for i in short), reason
    # close 15 deg past the contact on the touching DOFs: force stop at FORCE_SET -> held
    goal = np.where(np.isfinite(c.alpha_rad), c.alpha_rad + math.radians(15), math.radians(30))
    _command(model, amap.to_raw(np.minimum(goal, amap.alpha_max_rad), clip=True))
    now[0] += 2.0
    model.update()
    forces = amap.forces_n(model.force)
    ok, reason = w.grasp_success(forces, amap.to_rad(model.angle))
    assert ok, reason
    req = list(contact.required_dofs(c.class_name))
    assert np.all(forces[req] > 1.0)
    # opening releases the force
    _command(model, np.full(6, 1000))
    now[0] += 2.0
    model.update()
    assert not w.grasp_success(amap.forces_n(model.force), amap.to_rad(model.angle))[0]


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_a_firm_grasp_of_the_wrong_object_is_no_success(seed: int) -> None:
    """The wrist goes to another object than the intended one and the hand closes on it
    exactly as it would on the right one: the contact is that object and the rule says no."""
    amap = AngleMap.load()
    now = [0.0]
    model = HandModel(clock=lambda: now[0])
    w = SimWorld(seed=seed, spacing_m=0.30)
    spec = w.new_trial(0)
    other = next(o for o in spec.objects if o.id != spec.intended_id)
    spec = w.new_trial(0, hand_model=model, reach_to=other.id)
    assert spec.intended_id != other.id
    c = w.apply_contact(model, spec.end_s, amap)
    assert c is not None and c.object_id == other.id
    goal = np.where(np.isfinite(c.alpha_rad), c.alpha_rad + math.radians(15), math.radians(30))
    _command(model, amap.to_raw(np.minimum(goal, amap.alpha_max_rad), clip=True))
    now[0] += 2.0
    model.update()
    forces = amap.forces_n(model.force)
    req = list(contact.required_dofs(c.class_name))
    assert np.all(forces[req] > 1.0)  # held firmly ...
    held, _ = contact.grasp_success(c, other.id, forces, amap.to_rad(model.angle))
    assert held  # ... it would count, had that object been the intended one
    ok, reason = w.grasp_success(forces, amap.to_rad(model.angle), t=spec.end_s)
    assert not ok and f"hand is at {other.id}" in reason and f"not the intended {spec.intended_id}" in reason


def test_success_rule_reasons() -> None:
    alpha = contact.nominal_contact_alpha("pitcher")
    c = contact.make_contact("obj1", "pitcher", alpha)
    strong = np.array([4.0, 4.0, 4.0, 4.0, 4.0, 0.0])
    assert contact.grasp_success(c, "obj1", strong)[0]
    assert not contact.grasp_success(None, "obj1", strong)[0]
    ok, why = contact.grasp_success(c, "obj0", strong)
    assert not ok and "intended" in why
    weak = np.array([1.2, 1.2, 1.2, 1.2, 1.2, 0.0])  # 0.5 * 6 N < 0.9 kg * g
    ok, why = contact.grasp_success(c, "obj1", weak)
    assert not ok and "weight" in why
    no_thumb = strong.copy()
    no_thumb[contact.THUMB_BEND] = 0.0
    ok, why = contact.grasp_success(c, "obj1", no_thumb)
    assert not ok and "thumb_bend" in why
    two = np.array([0.0, 0.0, 5.0, 5.0, 5.0, 0.0])
    ok, why = contact.grasp_success(c, "obj1", two)
    assert not ok  # power grasp needs >= 3 fingers
    # a pinch object needs thumb + index only
    f = contact.make_contact("obj2", "fork", contact.nominal_contact_alpha("fork"))
    assert contact.grasp_success(f, "obj2", np.array([0, 0, 0, 2.0, 2.0, 0]))[0]
    assert not contact.grasp_success(f, "obj2", np.array([0, 0, 2.0, 0, 2.0, 0]))[0]
    # angles that have not reached the object contradict the force
    opened = np.zeros(6)
    assert not contact.grasp_success(c, "obj1", strong, opened)[0]
    with pytest.raises(ValueError, match="6 values"):
        contact.grasp_success(c, "obj1", np.zeros(5))


def test_digit_closed_before_arrival_is_squeezed_by_the_other_side() -> None:
    """The thumb reaches its joint limit before the hand gets to the object: the object
    rests against it (no force of its own) and, once the fingers close on it, the
    thumb carries their reaction."""
    amap = AngleMap.load()
    now = [0.0]
    model = HandModel(clock=lambda: now[0])
    w = SimWorld(seed=1, layout="single")
    spec = w.new_trial(0)
    early = np.radians([30, 30, 30, 30, 38.9, 30])  # thumb bend at its limit
    _command(model, amap.to_raw(early, clip=True))
    now[0] += 1.5
    model.update()
    w.set_hand_angles(amap.to_rad(model.angle))
    c = w.apply_contact(model, spec.end_s, amap)
    assert c is not None and w.pushed[contact.THUMB_BEND]
    geo = contact.contact_alpha(c.class_name, contact.placement(
        w._t().grips[0], *(lambda p: (p.position, p.h, p.n))(w.wrist_pose_at(spec.end_s))))
    goal = np.where(np.isfinite(geo), geo + math.radians(15), early)
    goal[contact.THUMB_BEND] = early[contact.THUMB_BEND]
    _command(model, amap.to_raw(np.minimum(goal, amap.alpha_max_rad), clip=True))
    for _ in range(60):  # frames: the world re-applies the contact with the reaction
        now[0] += 1 / 30
        model.update()
        w.set_hand_angles(amap.to_rad(model.angle))
        w.apply_contact(model, spec.end_s, amap)
    now[0] += 1 / 30
    model.update()
    forces = amap.forces_n(model.force)
    fingers = [i for i in contact.FINGERS if np.isfinite(c.alpha_rad[i])]
    # the balance is in the force each digit pushes with (the spring's, slope x raw); the
    # readings add each DOF's published calibration offset (thumb +0.38 N, index -0.41 N)
    push = np.asarray(amap.force_n_per_unit, dtype=float) * model.force
    assert push[contact.THUMB_BEND] > 1.0
    assert push[contact.THUMB_BEND] == pytest.approx(push[fingers].sum(), rel=0.02)
    ok, why = w.grasp_success(forces, amap.to_rad(model.angle))
    assert ok, why


def test_contact_follows_the_approach_until_a_digit_touches_then_stays() -> None:
    w = SimWorld(seed=1, layout="single")
    spec = w.new_trial(0)
    w.set_hand_angles(np.zeros(6))
    ts = np.linspace(spec.onset_s, spec.end_s, 80)
    seen = [(t, w.contact_for_hand(t)) for t in ts]
    live = [(t, c) for t, c in seen if c is not None]
    assert len(live) > 10
    (t_a, c_a), (t_b, c_b) = live[1], live[-1]
    fingers = [i for i in contact.FINGERS if np.isfinite(c_b.alpha_rad[i])]
    assert not np.allclose(c_a.alpha_rad[fingers], c_b.alpha_rad[fingers])  # open hand: follows the geometry
    # now the fingers touch early in the approach: the object stays where they met it
    w.new_trial(0)
    w.set_hand_angles(np.zeros(6))
    c1 = w.contact_for_hand(t_a)
    touch = np.where(np.isfinite(c1.alpha_rad), c1.alpha_rad, 0.0)
    touch[contact.THUMB_BEND] = 0.0  # the thumb has not touched
    w.set_hand_angles(touch)
    w.contact_for_hand(t_a)
    c2 = w.contact_for_hand(t_b)
    np.testing.assert_allclose(c2.alpha_rad[fingers], c1.alpha_rad[fingers])
    assert c2.alpha_rad[contact.THUMB_BEND] != pytest.approx(c1.alpha_rad[contact.THUMB_BEND])
    assert w.touched[fingers].all() and not w.touched[contact.THUMB_BEND]


def test_stale_contact_of_the_last_trial_is_cleared() -> None:
    amap = AngleMap.load()
    model = HandModel(clock=lambda: 0.0)
    w = SimWorld(seed=2)
    spec = w.new_trial(0)
    assert w.apply_contact(model, spec.end_s, amap) is not None and model.contact_raw is not None
    w.new_trial(1)
    assert w.apply_contact(model, 0.0, amap) is None and model.contact_raw is None
    w.new_trial(2, hand_model=None)
    spec = w.new_trial(3)
    w.apply_contact(model, spec.end_s, amap)
    w.new_trial(4, hand_model=model)
    assert model.contact_raw is None


def test_stale_read_back_at_onset_does_not_overload_a_pushed_digit() -> None:
    """The world's hand angles come from the bus read-back, up to a cycle behind the
    emulator. A digit already past the object at onset must rest against it where it
    really is: the contact never presses it past the stall force, so no error latches."""
    amap = AngleMap.load()
    now = [0.0]
    model = HandModel(clock=lambda: now[0])
    w = SimWorld(seed=1, layout="single")
    spec = w.new_trial(0)
    early = np.radians([30, 30, 30, 30, 38.9, 30])  # thumb bend at its limit: pushed at onset
    _command(model, amap.to_raw(early, clip=True))
    now[0] += 1.5
    model.update()
    stale = amap.to_rad(model.angle) - math.radians(4.0)  # the read-back: 4 deg less closed
    w.set_hand_angles(stale)
    c = w.apply_contact(model, spec.end_s, amap)
    assert c is not None and w.pushed[contact.THUMB_BEND]
    for _ in range(30):
        now[0] += 1 / 30
        w.set_hand_angles(stale)
        w.apply_contact(model, spec.end_s, amap)
    model.update()
    assert np.all(model.errors == 0), model.errors
    assert np.all(model.force <= model.params.stall_force_raw + 1e-6), model.force


def test_force_only_success_rule_for_a_real_hand():
    from rt.sim.contact import grasp_success_forces

    f = np.zeros(6)
    ok, why = grasp_success_forces("cup", f)
    assert not ok and "thumb" in why
    f[4] = 5.0  # thumb bend
    f[0:4] = 5.0  # all four fingers
    ok, why = grasp_success_forces("cup", f)
    assert ok and why.startswith("held a cup")
    f[0:4] = [0.0, 0.0, 0.0, 5.0]  # one finger only: a power grasp needs more
    assert not grasp_success_forces("cup", f)[0]
    f[0:4] = 0.2
    f[4] = 0.2  # everyone touching lightly: pushes below the threshold
    assert not grasp_success_forces("cup", f, min_force_n=1.0)[0]
    assert grasp_success_forces("teapot", np.full(6, 5.0)) == (False, "no hold rule for class 'teapot'")
    assert not grasp_success_forces("cup", np.full(6, np.nan))[0]
    with pytest.raises(ValueError, match="6 values"):
        grasp_success_forces("cup", np.zeros(5))
