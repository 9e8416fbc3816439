"""HandModel physics on an injected clock (deterministic): the idealised hand
(``HandModelParams.ideal``); the realistic firmware is tests/test_emulator_firmware.py."""

from __future__ import annotations

import numpy as np
import pytest

from firmware_bridge import registers as R
from firmware_bridge.emulator import HandModel, HandModelParams
from firmware_bridge.registers import ErrorBit, StatusCode


class ManualClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t

    def advance(self, dt: float) -> None:
        self.t += dt


def _i16(values) -> bytes:
    return np.asarray(values, dtype="<i2").tobytes()


def _read6(model: HandModel, reg: R.Register) -> np.ndarray:
    data = model.read_memory(reg.addr, reg.nbytes)
    if reg.width == 2:
        return np.frombuffer(data, dtype="<i2").astype(int)
    return np.frombuffer(data, dtype=np.uint8).astype(int)


@pytest.fixture
def hand():
    clock = ManualClock()
    return HandModel(HandModelParams.ideal(stroke_time_s=1.0), clock=clock), clock


def test_full_stroke_takes_the_stroke_time_at_full_speed(hand):
    model, clock = hand
    assert model.write_memory(R.ANGLE_SET.addr, _i16([0] * 6))
    clock.advance(0.5)
    assert np.allclose(_read6(model, R.ANGLE_ACT), 500, atol=1)
    assert list(_read6(model, R.STATUS)) == [StatusCode.GRASPING] * 6
    clock.advance(0.51)
    assert list(_read6(model, R.ANGLE_ACT)) == [0] * 6
    assert list(_read6(model, R.STATUS)) == [StatusCode.POSITION_REACHED] * 6
    assert model.write_memory(R.ANGLE_SET.addr, _i16([1000] * 6))
    clock.advance(0.25)
    assert list(_read6(model, R.STATUS)) == [StatusCode.RELEASING] * 6


def test_speed_set_scales_the_rate(hand):
    model, clock = hand
    assert model.write_memory(R.SPEED_SET.addr, _i16([1000, 500, 250, 1000, 1000, 0]))
    assert model.write_memory(R.ANGLE_SET.addr, _i16([0] * 6))
    clock.advance(0.4)
    a = _read6(model, R.ANGLE_ACT)
    assert np.allclose(a, [600, 800, 900, 600, 600, 1000], atol=1)


def test_minus_one_leaves_a_dof(hand):
    model, clock = hand
    assert model.write_memory(R.ANGLE_SET.addr, _i16([0, -1, 0, -1, 0, -1]))
    clock.advance(2.0)
    assert list(_read6(model, R.ANGLE_ACT)) == [0, 1000, 0, 1000, 0, 1000]


def test_out_of_range_writes_are_rejected_and_counted(hand):
    model, clock = hand
    assert not model.write_memory(R.ANGLE_SET.addr, _i16([0, 0, 0, 0, 0, 1001]))
    assert not model.write_memory(R.SPEED_SET.addr, _i16([-1] * 6))
    assert not model.write_memory(R.ANGLE_ACT.addr, _i16([0] * 6))  # read-only
    assert model.out_of_range_writes == 2
    clock.advance(1.0)
    assert list(_read6(model, R.ANGLE_ACT)) == [1000] * 6


def test_object_in_the_hand_force_stops_at_force_set(hand):
    model, clock = hand
    k_raw = 2.0  # raw force units per register unit
    model.set_contact([600] * 6, [k_raw] * 6)
    assert model.write_memory(R.FORCE_SET.addr, _i16([300] * 6))
    assert model.write_memory(R.ANGLE_SET.addr, _i16([0] * 6))
    clock.advance(0.3)  # reaches 700: no contact yet
    assert list(_read6(model, R.FORCE_ACT)) == [0] * 6
    clock.advance(1.0)
    a, f, s = _read6(model, R.ANGLE_ACT), _read6(model, R.FORCE_ACT), _read6(model, R.STATUS)
    assert np.allclose(a, 600 - 300 / k_raw, atol=1)  # stopped where the force equals FORCE_SET
    assert np.allclose(f, 300, atol=2)
    assert list(s) == [StatusCode.FORCE_REACHED] * 6
    assert list(_read6(model, R.ERROR)) == [0] * 6
    clock.advance(1.0)  # stays stopped
    assert np.allclose(_read6(model, R.ANGLE_ACT), a, atol=0)
    # a higher force limit lets it close further
    assert model.write_memory(R.FORCE_SET.addr, _i16([500] * 6))
    clock.advance(1.0)
    assert np.allclose(_read6(model, R.FORCE_ACT), 500, atol=2)
    # opening releases the object
    assert model.write_memory(R.ANGLE_SET.addr, _i16([1000] * 6))
    clock.advance(1.0)
    assert list(_read6(model, R.FORCE_ACT)) == [0] * 6
    assert list(_read6(model, R.STATUS)) == [StatusCode.POSITION_REACHED] * 6


def test_rigid_object_at_full_force_limit_stalls_and_latches(hand):
    model, clock = hand
    model.set_contact([np.nan, np.nan, np.nan, 500, np.nan, np.nan], stiffness_n_per_unit=0.5)
    assert model.write_memory(R.FORCE_SET.addr, _i16([1000] * 6))
    assert model.write_memory(R.ANGLE_SET.addr, _i16([0] * 6))
    clock.advance(2.0)
    s, e = _read6(model, R.STATUS), _read6(model, R.ERROR)
    assert s[3] == StatusCode.STALL_STOP and e[3] & ErrorBit.STALL
    assert s[0] == StatusCode.POSITION_REACHED and e[0] == 0
    assert model.write_memory(R.CLEAR_ERROR.addr, b"\x01")
    assert _read6(model, R.ERROR)[3] == 0


def test_over_current_latches_with_a_low_current_limit(hand):
    model, clock = hand
    assert model.write_memory(R.CURRENT_LIMIT.addr, _i16([100] * 6))
    assert model.write_memory(R.ANGLE_SET.addr, _i16([0] * 6))
    clock.advance(0.1)
    assert all(e & ErrorBit.OVER_CURRENT for e in _read6(model, R.ERROR))
    assert list(_read6(model, R.STATUS)) == [StatusCode.OVER_CURRENT_STOP] * 6
    a = _read6(model, R.ANGLE_ACT)
    clock.advance(0.5)
    assert list(_read6(model, R.ANGLE_ACT)) == list(a)  # latched: does not move


def test_thermal_model_heats_under_load_and_trips_over_temperature():
    clock = ManualClock()
    model = HandModel(HandModelParams(heat_c_per_a2s=20.0, over_temp_c=60.0, step_s=0.02), clock=clock)
    model.set_contact([800] * 6, 1.0)
    assert model.write_memory(R.FORCE_SET.addr, _i16([900] * 6))
    assert model.write_memory(R.ANGLE_SET.addr, _i16([0] * 6))
    t0 = _read6(model, R.TEMP)
    clock.advance(5.0)
    assert np.all(_read6(model, R.TEMP) > t0)
    clock.advance(60.0)
    assert all(e & ErrorBit.OVER_TEMPERATURE for e in _read6(model, R.ERROR))
    assert list(_read6(model, R.STATUS)) == [StatusCode.ACTUATOR_FAULT] * 6
    model.clear_errors()  # still hot: re-latched
    assert all(e & ErrorBit.OVER_TEMPERATURE for e in _read6(model, R.ERROR))


def test_contact_stiffness_in_newtons_uses_the_sensor_scale(hand):
    model, clock = hand
    model.set_contact([500] * 6, stiffness_n_per_unit=0.01)
    assert model.write_memory(R.FORCE_SET.addr, _i16([1000] * 6))
    assert model.write_memory(R.ANGLE_SET.addr, _i16([400] * 6))
    clock.advance(2.0)
    f = _read6(model, R.FORCE_ACT)
    assert np.allclose(f, 100 * 0.01 / np.asarray(model.params.sensor_n_per_raw), atol=1)


def test_contact_validation():
    model = HandModel(clock=ManualClock())
    with pytest.raises(ValueError):
        model.set_contact([1, 2, 3], 1.0)
    with pytest.raises(ValueError):
        model.set_contact([500] * 6, -1.0)
    with pytest.raises(ValueError):
        model.set_contact([500] * 6, 1.0, stiffness_n_per_unit=0.1)


def test_long_idle_intervals_match_small_steps():
    """The at-rest shortcut (exact thermal solution) agrees with stepping through."""
    a, b = ManualClock(), ManualClock()
    ma, mb = HandModel(clock=a), HandModel(clock=b)
    for m in (ma, mb):
        m.set_contact([700] * 6, 2.0)
        assert m.write_memory(R.FORCE_SET.addr, _i16([400] * 6))
        assert m.write_memory(R.ANGLE_SET.addr, _i16([0] * 6))
    a.advance(30.0)
    ma.update()
    for _ in range(300):
        b.advance(0.1)
        mb.update()
    assert np.allclose(ma.angle, mb.angle, atol=1e-6) and np.allclose(ma.force, mb.force, atol=1e-6)
    assert np.allclose(ma.temp_c, mb.temp_c, atol=0.05)
    assert list(ma.status) == list(mb.status) == [StatusCode.FORCE_REACHED] * 6


def test_zero_speed_does_not_move_and_is_not_reached(hand):
    model, clock = hand
    assert model.write_memory(R.SPEED_SET.addr, _i16([0] * 6))
    assert model.write_memory(R.ANGLE_SET.addr, _i16([0] * 6))
    clock.advance(5.0)
    assert list(_read6(model, R.ANGLE_ACT)) == [1000] * 6
    assert StatusCode.POSITION_REACHED not in list(_read6(model, R.STATUS))


def test_an_object_pressed_into_a_held_finger_loads_the_linkage_not_the_motor(hand):
    """Force-stopped at FORCE_SET, then the object is pushed 200 units further in: the force
    sensor reads it, the current stays at the FORCE_SET share (no over-current); the same
    load while the finger drives into it does trip the current limit."""
    model, clock = hand
    model.set_contact([np.nan, np.nan, np.nan, 500, np.nan, np.nan], stiffness_raw_per_unit=5.0)
    assert model.write_memory(R.FORCE_SET.addr, _i16([300] * 6))
    assert model.write_memory(R.ANGLE_SET.addr, _i16([0] * 6))
    clock.advance(2.0)
    assert _read6(model, R.STATUS)[3] == StatusCode.FORCE_REACHED
    model.set_contact([np.nan, np.nan, np.nan, 700, np.nan, np.nan], stiffness_raw_per_unit=5.0)
    clock.advance(0.5)
    assert _read6(model, R.FORCE_ACT)[3] > 1000  # 1.2 A worth of load, were the motor to hold it
    assert _read6(model, R.ERROR)[3] == 0
    assert _read6(model, R.CURRENT)[3] <= 1000 * (model.params.i_idle_a + model.params.k_force_a_per_raw * 300) + 1
    # driving into it: FORCE_SET above the load, the motor pushes and trips
    assert model.write_memory(R.FORCE_SET.addr, _i16([1000] * 6))
    assert model.write_memory(R.CURRENT_LIMIT.addr, _i16([1000] * 6))
    assert model.write_memory(R.ANGLE_SET.addr, _i16([1] * 6))
    clock.advance(0.5)
    assert _read6(model, R.ERROR)[3] & ErrorBit.OVER_CURRENT
