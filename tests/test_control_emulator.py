"""The grasp controller driving the emulated RH56 hand over a real pty (EmulatorServer +
InspireHand client): an object put in the emulator (HandModel.set_contact), the tightening
rules checked on the forces and angles the hand reports."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_bridge import open_hand
from firmware_bridge.emulator import EmulatorServer, HandModel, HandModelParams
from firmware_bridge.errors import BridgeError
from rt.config import load_config
from rt.control import Feedback, GraspController, State
from rt.gesture.library import GestureLibrary
from rt.intent import MtrGie, SceneObject

DT = 1 / 30


class ManualClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture
def rig(tmp_path):
    clock = ManualClock()
    model = HandModel(HandModelParams.ideal(), clock=clock)  # the tightening rules, not the firmware
    server = EmulatorServer(model, tmp_path / "hand", protocol="native", clock=clock, realtime_bytes=False).start()
    hand = open_hand(str(tmp_path / "hand"), protocol="native", timeout_s=0.5, retries=0)
    yield hand, server, model, clock
    hand.close()
    server.stop()


def read_feedback(hand) -> Feedback:
    try:
        return Feedback(hand.read_angles_rad(), hand.read_forces_n(), None, True, 0.0)
    except BridgeError:
        return Feedback(np.full(6, np.nan), np.zeros(6), None, False, math.inf)


def test_controller_tightens_on_emulated_hand_forces(rig, tmp_path):
    """The paper's tightening rules (one closing speed) on the idealised hand."""
    hand, server, model, clock = rig
    (tmp_path / "c.toml").write_text('[control]\ntwo_stage_closing = false\ngrip_mode = "per_dof"\npreshape_prior = 0.0\n')
    cfg = load_config(tmp_path / "c.toml")
    c = cfg.control
    amap = hand.calibration
    library = GestureLibrary.load(None)  # the shipped library
    entry = library.lookup("cup").entry
    final = np.clip(entry.function.evaluate(entry.function.d_min), amap.alpha_min_rad, amap.alpha_max_rad)

    # the object: pinky and ring touch it 12 deg before F's final angle (force builds up during
    # GRASPING), middle and index 1.5 deg past it (F's final angle is reached without force, the
    # extra contraction of 5 deg finds it and presses 3.5 deg, ~4.7 N, into it: a clear margin over
    # the 4 N threshold); the thumb does not touch it
    contact_rad = final.copy()
    contact_rad[:2] -= math.radians(12.0)
    contact_rad[2:4] += math.radians(1.5)
    contact_raw = amap.to_raw_float(contact_rad)
    contact_raw[4:] = np.nan
    # newtons per register unit (~0.093 deg): 4 N is ~6.8 deg (pinky, ring) / ~3 deg (middle, index) past contact
    model.set_contact(contact_raw, stiffness_n_per_unit=[0.055, 0.055, 0.125, 0.125, 0.0, 0.0])
    hand.set_speeds_raw([1000] * 6)
    # the hand's own force stop (FORCE_SET) above the 4 N threshold and below its stall limit
    hand.set_force_limits_raw([900] * 6)

    obj = SceneObject("o1", "cup", (0.05, 0.42, 0.65), (0.08, 0.08, 0.1))
    objects = [SceneObject("o0", "bowl", (-0.15, 0.42, 0.65)), obj, SceneObject("o2", "apple", (0.25, 0.42, 0.65))]
    est = MtrGie.from_config(cfg.intent)
    est.reset(objects)
    ctrl = GraspController(c, library, amap)
    ctrl.reset(objects)

    # a straight reach from 0.45 m to a pre-grasp point 6 cm right of and 11 cm in front of the
    # cup (D = 12.5 cm, a wrist's hold distance for a cup: the shipped library's d_end), then still
    start = np.array([0.25, 0.40, 0.65 - 0.40])
    end = np.array(obj.xyz) + np.array([0.06, 0.0, -0.11])
    states, kinds, locks = [], [], {}
    for i in range(240):
        clock.t = i * DT
        s = min(i * DT / 1.2, 1.0)
        s = s**3 * (10 - 15 * s + 6 * s * s)
        wrist = start + s * (end - start)
        e = est.update(clock.t, wrist)
        cmd = ctrl.step(clock.t, wrist, clock.t - 0.004, e, read_feedback(hand))
        if cmd.angles_rad is not None:
            hand.set_angles_rad(cmd.angles_rad)
        states.append(cmd.state)
        kinds += [ev.kind for ev in cmd.events]
        locks.update({ev.detail["dof"]: ev.detail["state"] for ev in cmd.events if ev.kind == "dof_locked"})
        if ctrl.state is State.HOLD and "grasp_done" in kinds:
            break
    assert est.estimate.committed == "o1" and ctrl.target_id == "o1"
    assert states.index("GRASPING") < states.index("TIGHTENING") < states.index("HOLD")
    assert "grasp_done" in kinds

    clock.t += 0.5  # let the hand settle on the last command
    forces = hand.read_forces_n()
    angles = hand.read_angles_rad()
    locked = ctrl.locked
    np.testing.assert_array_equal(locked, [True, True, True, True, False, False])
    # pinky/ring meet the force while F(D) still closes them (GRASPING, or the first
    # TIGHTENING frame); middle/index only during the extra contraction
    assert set(locks) == {0, 1, 2, 3} and "GRASPING" in (locks[0], locks[1])
    assert locks[2] == locks[3] == "TIGHTENING"
    # locked DOFs: the hand reports >= 4 N, held there by the lock (below the hand's own
    # force stop at FORCE_SET 900, 5.8 N on the fingers)
    assert np.all(forces[:4] >= c.force_threshold_n), forces
    assert np.all(forces[:4] < 900 * amap.force_n_per_unit[:4] - 0.05), forces
    assert np.all(angles[:2] < final[:2])  # case (a): locked before F's final angle
    assert np.all(angles[2:4] > final[2:4])  # case (b): past it, within the 5 deg extra
    assert np.all(angles[2:4] <= final[2:4] + math.radians(c.extra_contraction_deg) + math.radians(0.2))
    # DOFs without contact: no force, contracted up to 5 deg past the final angle (within the hand's range)
    assert np.all(forces[4:] < 0.5)
    extra = math.radians(c.extra_contraction_deg)
    want = np.minimum(final[4:] + extra, amap.alpha_max_rad[4:])
    tol = math.radians(0.2)  # one register unit is ~0.1 deg
    np.testing.assert_allclose(angles[4:], want, atol=tol)
    assert want[1] == pytest.approx(final[5] + extra)  # thumb rotation: the full +5 deg

    # a bus fault (the hand stops answering) -> SAFE with an event, not a crash
    server.stop()
    fb = read_feedback(hand)
    assert not fb.bus_ok
    cmd = ctrl.step(clock.t + DT, end, clock.t + DT, est.estimate, fb)
    assert cmd.state == "SAFE" and "bus_error" in [ev.kind for ev in cmd.events]
