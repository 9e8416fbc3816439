"""Two-stage closing (rt.control.closing), the grip force figures (rt.control.grip) and the
controller gripping at 4 N on the realistic emulated RH56DFX over a real pty."""

from __future__ import annotations

import math

import numpy as np
import pytest

from calib.angle_map import AngleMap
from firmware_bridge import open_hand
from firmware_bridge.emulator import EmulatorServer, HandModel, HandModelParams
from rt.config import load_config
from rt.control import Feedback, GraspController, State
from rt.control.closing import TwoStageClosing
from rt.control.grip import force_limits_raw, grip_force_stats
from rt.control.limits import HandLimits
from rt.errors import ConfigError
from rt.gesture.library import GestureLibrary
from rt.intent import SceneObject

DEG = math.pi / 180


def closing(**kw) -> TwoStageClosing:
    lim = HandLimits.from_angle_map(AngleMap.load())
    args = dict(fast_speed=1000, slow_speed=25, zone_rad=np.array([10, 10, 10, 10, 4, 0]) * DEG, settle_s=0.1,
                contact_force_n=0.3)
    args.update(kw)
    return TwoStageClosing(lim, **args)


def test_fast_to_the_boundary_then_slow_after_the_settle_time():
    c = closing()
    final = np.array([60, 60, 60, 60, 30, 40]) * DEG
    c.arm(final)
    np.testing.assert_allclose(c.boundary, np.array([50, 50, 50, 50, 26, 40]) * DEG)
    target = final.copy()
    angles = np.array([20, 20, 20, 20, 10, 20]) * DEG
    c.apply(0.0, target, angles, np.zeros(6))
    np.testing.assert_allclose(target[:5], c.boundary[:5])  # clamped at the boundary
    assert target[5] == final[5]  # zone 0: never clamped, never slow
    assert list(c.speeds_raw) == [1000] * 6
    # the index reaches its boundary: slow, still clamped during the settle time
    angles[3] = 49.5 * DEG
    target = final.copy()
    c.apply(0.05, target, angles, np.zeros(6))
    assert c.speeds_raw[3] == 25 and target[3] == pytest.approx(c.boundary[3])
    assert list(c.speeds_raw[[0, 1, 2, 4, 5]]) == [1000] * 5
    target = final.copy()
    c.apply(0.16, target, angles, np.zeros(6))
    assert c.speeds_raw[3] == 25 and target[3] == final[3]  # released: closes on, slowly


def test_a_dof_that_meets_the_object_early_slows_at_once():
    c = closing()
    c.arm(np.full(6, 60 * DEG))
    forces = np.zeros(6)
    forces[2] = 0.5
    target = np.full(6, 60 * DEG)
    c.apply(0.0, target, np.full(6, 20 * DEG), forces)
    assert c.speeds_raw[2] == 25 and c.speeds_raw[3] == 1000


def test_no_stale_feedback_no_switch_and_reset_is_fast():
    c = closing()
    c.arm(np.full(6, 60 * DEG))
    target = np.full(6, 60 * DEG)
    c.apply(0.0, target, None, None)  # no fresh read-back: keep waiting at the boundary
    assert np.all(target[:4] == pytest.approx(50 * DEG)) and list(c.speeds_raw) == [1000] * 6
    c.reset()
    target = np.full(6, 60 * DEG)
    c.apply(1.0, target, np.full(6, 55 * DEG), np.zeros(6))
    assert np.all(target == 60 * DEG) and list(c.speeds_raw) == [1000] * 6  # not armed
    off = closing(enabled=False)
    off.arm(np.full(6, 60 * DEG))
    target = np.full(6, 60 * DEG)
    off.apply(0.0, target, np.full(6, 20 * DEG), np.zeros(6))
    assert np.all(target == 60 * DEG) and list(off.speeds_raw) == [1000] * 6


def test_grip_force_stats_and_force_limits():
    f = np.zeros((5, 6))
    f[:, 2] = [0, 1, 4.1, 4.2, 4.0]
    f[:, 4] = [0, 0, 3.0, 9.0, 9.0]  # not locked: ignored
    s = grip_force_stats(f, np.array([0, 0, 1, 1, 0, 0], bool), 4.0)
    assert s == {"peak_force_n": 4.2, "force_overshoot_pct": 5.0, "peak_force_n_per_dof": [None, None, 4.2, 0.0, None, None]}
    assert grip_force_stats(f, np.zeros(6, bool), 4.0) == {"peak_force_n": None, "force_overshoot_pct": None,
                                                         "peak_force_n_per_dof": [None] * 6}
    assert grip_force_stats(np.zeros((0, 6)), np.ones(6, bool), 4.0)["peak_force_n"] is None
    with pytest.raises(ValueError):
        grip_force_stats(f[:, :5], np.ones(6, bool), 4.0)
    with pytest.raises(ValueError):
        grip_force_stats(f, np.ones(6, bool), 0.0)
    amap = AngleMap.load()
    raw = force_limits_raw(amap, 4.0)
    np.testing.assert_allclose(amap.forces_n(raw), 4.0, atol=0.01)  # the published fits, offsets included
    assert list(force_limits_raw(amap, 100.0)) == [1000] * 6
    with pytest.raises(ValueError):
        force_limits_raw(amap, -1.0)


def test_config_keys_are_validated(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text("[control]\napproach_speed = 0\napproach_zone_deg = [1, 2]\n[sim]\nhand_model = \"perfect\"\n")
    with pytest.raises(ConfigError) as e:
        load_config(p)
    msg = str(e.value)
    assert "approach_speed" in msg and "approach_zone_deg" in msg and "hand_model" in msg


# --------------------------------------------------------------------------- on the emulator

class ManualClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def grip(tmp_path, two_stage: bool, mode: str = "per_dof") -> tuple[np.ndarray, GraspController, np.ndarray]:
    """A cup between middle/index and the thumb, 3 deg before the gesture's final angles,
    rigid-ish (0.5 N per register unit; each DOF its own spring: no squeeze between them);
    the wrist is at the cup (D = d_min) from the start. Returns the peak force per DOF over
    the grip (sampled every 2 ms in the model)."""
    (tmp_path / "c.toml").write_text(f"[control]\ntwo_stage_closing = {'true' if two_stage else 'false'}\n"
                                     f'grip_mode = "{mode}"\n')
    cfg = load_config(tmp_path / "c.toml")
    clock = ManualClock()
    model = HandModel(HandModelParams(), clock=clock)  # the realistic RH56DFX
    server = EmulatorServer(model, tmp_path / "hand", clock=clock, realtime_bytes=False).start()
    hand = open_hand(str(tmp_path / "hand"), timeout_s=0.5, retries=0)
    try:
        amap = hand.calibration
        library = GestureLibrary.load(None)
        f = library.lookup("cup").entry.function
        final = np.clip(f.evaluate(f.d_min), amap.alpha_min_rad, amap.alpha_max_rad)
        contact = amap.to_raw_float(final - 3 * DEG)
        contact[[0, 1, 5]] = np.nan
        model.set_contact(contact, stiffness_n_per_unit=0.5)
        ctrl = GraspController(cfg.control, library, amap, hand_speed=1000)
        hand.set_force_limits_raw(ctrl.force_limits_raw)
        obj = SceneObject("o1", "cup", (0.0, 0.4, 0.6), (0.08, 0.08, 0.1))
        ctrl.reset([obj])
        wrist = np.array(obj.xyz) - np.array([0.0, 0.0, f.d_min + 0.004])

        class Committed:
            committed = "o1"

        peak = np.zeros(6)
        for _ in range(int(6.0 * 30)):
            fb = Feedback(hand.read_angles_rad(), hand.read_forces_n(), None, True, 0.0)
            cmd = ctrl.step(clock.t, wrist, clock.t - 0.004, Committed(), fb)
            if cmd.force_limits_raw is not None:
                hand.set_force_limits_raw(cmd.force_limits_raw)
            if cmd.speeds_raw is not None:
                hand.set_speeds_raw(cmd.speeds_raw)
            if cmd.angles_rad is not None:
                hand.set_angles_rad(cmd.angles_rad)
            for _ in range(16):  # 1/30 s in 2 ms steps: the force between read-backs
                clock.t += 1 / 480
                model.update()
                peak = np.maximum(peak, amap.forces_n(model.force))
            if ctrl.state is State.HOLD and clock.t > 5.0:
                break
        return peak, ctrl, hand.read_forces_n()
    finally:
        hand.close()
        server.stop()


def test_two_stage_closing_grips_at_4_n_without_the_overshoot(tmp_path):
    peak, ctrl, forces = grip(tmp_path, two_stage=True)
    target = 4.0
    assert list(ctrl.locked) == [False, False, True, True, True, False]
    assert np.all(forces[2:5] >= 0.9 * target)  # held at the lock angle (read one cycle late)
    assert np.all(peak[2:5] <= 1.1 * target), peak  # the firmware stop at speed 25: ~5 %


def test_one_speed_closing_overshoots_on_the_realistic_hand(tmp_path):
    peak, _, _ = grip(tmp_path, two_stage=False)
    assert np.max(peak[2:5]) >= 1.8 * 4.0, peak  # the published 3x at full speed


def test_squeeze_mode_shares_the_target_between_the_fingers(tmp_path):
    """Squeeze mode on the realistic RH56: the two fingers close at their touch share, then
    go to half the 4 N target each (FORCE_SET written by the controller), the thumb to 4 N;
    no DOF overshoots its own target by more than the firmware's ~5 % at speed 25."""
    peak, ctrl, forces = grip(tmp_path, two_stage=True, mode="squeeze")
    assert list(ctrl.locked) == [False, False, True, True, True, False]
    np.testing.assert_allclose(ctrl.grip.thresholds_n[2:5], [2.0, 2.0, 4.0])
    assert ctrl.grip_target_n == 4.0
    assert np.all(forces[2:4] >= 0.9 * 2.0), forces
    assert forces[4] >= 0.9 * 4.0, forces
    assert np.all(peak[2:4] <= 1.1 * 2.0), peak
    assert peak[4] <= 1.1 * 4.0, peak
