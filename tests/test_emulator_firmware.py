"""The realistic RH56DFX firmware of the emulator (``HandModelParams()``, the default), on an
injected clock: command-to-motion latency, rate-limited motion with the published rise
times, speed-dependent force-stop overshoot against an obstacle, determinism; the reply
latency through the pty; ``hand emulate --obstacle``."""

from __future__ import annotations

import time

import numpy as np
import pytest

from firmware_bridge import open_hand
from firmware_bridge import registers as R
from firmware_bridge.emulator import EmulatorServer, HandModel, HandModelParams, rh56dfx
from firmware_bridge.errors import HandValueError
from firmware_bridge.registers import StatusCode


class ManualClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _i16(values) -> bytes:
    return np.asarray(values, dtype="<i2").tobytes()


def _run(model: HandModel, clock: ManualClock, seconds: float, dt: float = 0.001) -> list[np.ndarray]:
    """Advance in small steps; the angle after each."""
    out = []
    for _ in range(int(round(seconds / dt))):
        clock.t += dt
        model.update()
        out.append(model.angle.copy())
    return out


def test_a_command_acts_after_the_firmware_latency_and_shows_in_the_register_at_once():
    clock = ManualClock()
    model = HandModel(clock=clock)
    lo, hi = rh56dfx.COMMAND_LATENCY_S
    assert model.write_memory(R.ANGLE_SET.addr, _i16([500] * 6))
    # the register holds the command at once; the actuators have not moved
    angle_set = np.frombuffer(model.read_memory(R.ANGLE_SET.addr, 12), dtype="<i2")
    assert list(angle_set) == [500] * 6 and model.pending_commands == 1
    clock.t = lo - 0.001
    model.update()
    assert np.all(model.angle == 1000) and model.pending_commands == 1
    clock.t = hi + 0.010
    model.update()
    assert np.all(model.angle < 1000) and model.pending_commands == 0


def test_commands_act_in_the_order_they_came_so_a_speed_change_precedes_its_motion():
    clock = ManualClock()
    model = HandModel(clock=clock, seed=3)
    assert model.write_memory(R.SPEED_SET.addr, _i16([100] * 6))
    assert model.write_memory(R.ANGLE_SET.addr, _i16([0] * 6))
    clock.t = 0.5
    model.update()
    # at SPEED_SET 100 the fingers move 200 units/s: after ~0.44 s of motion, not ~880 units
    moved = 1000 - model.angle
    assert np.all(moved[:4] < 0.45 * 200 + 1) and np.all(moved[:4] > 0.40 * 200)


def test_step_rise_times_match_the_published_range():
    clock = ManualClock()
    model = HandModel(clock=clock)
    assert model.write_memory(R.ANGLE_SET.addr, _i16([500] * 6))
    a = np.array(_run(model, clock, 0.8))
    t = np.arange(1, len(a) + 1) * 0.001
    frac = (1000 - a) / 500
    lo, hi = rh56dfx.PUBLISHED_RISE_S
    for j in range(6):
        rise = t[np.argmax(frac[:, j] >= 0.9)] - t[np.argmax(frac[:, j] >= 0.1)]
        assert lo <= rise <= hi, (j, rise)
        settle = t[np.flatnonzero(np.abs(a[:, j] - 500) > 10)[-1] + 1]
        assert rh56dfx.PUBLISHED_SETTLE_S[0] <= settle <= rh56dfx.PUBLISHED_SETTLE_S[1], (j, settle)


@pytest.mark.parametrize("speed, peak_raw", list(zip(rh56dfx.PUBLISHED_OVERSHOOT_SPEED,
                                                     rh56dfx.PUBLISHED_OVERSHOOT_PEAK_RAW, strict=True)))
def test_force_stop_overshoots_as_published_at_each_speed(speed, peak_raw):
    """FORCE_SET 500, middle finger against a rigid obstacle: the peak of the table."""
    clock = ManualClock()
    model = HandModel(clock=clock)
    model.set_obstacle({2: 500})
    assert model.write_memory(R.FORCE_SET.addr, _i16([500] * 6))
    assert model.write_memory(R.ANGLE_SET.addr, _i16([1000, 1000, 540, 1000, 1000, 1000]))
    _run(model, clock, 0.5, 0.005)
    assert model.write_memory(R.SPEED_SET.addr, _i16([int(speed)] * 6))
    assert model.write_memory(R.ANGLE_SET.addr, _i16([1000, 1000, 0, 1000, 1000, 1000]))
    peak = 0.0
    for _ in range(int(12.0 / 0.005)):
        clock.t += 0.005
        model.update()
        peak = max(peak, model.force[2])
    assert peak == pytest.approx(peak_raw, abs=2)
    assert model.status[2] == StatusCode.FORCE_REACHED  # held there (self-locking)
    assert model.force[2] == pytest.approx(peak, abs=1e-6)


def test_the_ideal_hand_has_no_latency_and_no_overshoot():
    clock = ManualClock()
    model = HandModel(HandModelParams.ideal(), clock=clock)
    model.set_obstacle({2: 500})
    assert model.write_memory(R.FORCE_SET.addr, _i16([500] * 6))
    assert model.write_memory(R.ANGLE_SET.addr, _i16([0] * 6))
    assert model.pending_commands == 0
    clock.t = 0.002
    model.update()
    assert np.all(model.angle < 1000)  # moving already
    clock.t = 2.0
    model.update()
    assert model.force[2] == pytest.approx(500, abs=1)
    assert HandModelParams.ideal().is_ideal and not HandModelParams().is_ideal


def test_same_seed_same_clock_same_hand_and_the_seed_changes_the_latency():
    def trace(seed: int) -> list[float]:
        clock = ManualClock()
        model = HandModel(clock=clock, seed=seed)
        out = []
        for k in range(20):
            model.write_memory(R.ANGLE_SET.addr, _i16([1000 - 40 * k] * 6))
            for _ in range(33):
                clock.t += 0.001
                model.update()
            out.append(float(model.angle[0]))
        return out

    assert trace(5) == trace(5)
    assert trace(5) != trace(6)


def test_params_and_obstacles_are_validated():
    with pytest.raises(HandValueError):
        HandModelParams(command_latency_s=(0.05, 0.01))
    with pytest.raises(HandValueError):
        HandModelParams(full_speed_units_s=(1.0, 2.0))
    with pytest.raises(HandValueError):
        HandModelParams(overshoot_speed=(10.0, 5.0), overshoot_ratio=(1.0, 2.0))
    with pytest.raises(HandValueError, match="unknown hand model"):
        HandModelParams.named("kind")
    model = HandModel(clock=ManualClock())
    with pytest.raises(HandValueError, match="outside 0..5"):
        model.set_obstacle({7: 500})
    with pytest.raises(HandValueError, match="middle"):
        model.set_obstacle({2: 1200})


def test_replies_come_after_wire_time_plus_the_firmware_reply_latency(tmp_path):
    """A lower bound only (sleeps never return early): a 12-byte read at 115200 baud is
    29 bytes = 2.5 ms of wire time plus >= 3 ms of firmware time on the realistic hand."""
    floor = 29 * 10 / 115200 + rh56dfx.REPLY_LATENCY_S[0]
    with EmulatorServer(None, tmp_path / "hand") as server:
        with open_hand(server.device, timeout_s=0.5) as hand:
            hand.read_angles_raw()
            t0 = time.perf_counter()
            for _ in range(5):
                hand.read_angles_raw()
            assert (time.perf_counter() - t0) / 5 >= floor
    draws = [HandModel(seed=1).reply_latency() for _ in range(3)]
    assert all(rh56dfx.REPLY_LATENCY_S[0] <= d <= rh56dfx.REPLY_LATENCY_S[1] for d in draws)
    assert HandModel(HandModelParams.ideal()).reply_latency() == 0.0


def test_parse_obstacle():
    from rt.commands.hand import parse_obstacle
    from rt.errors import ProsthandError

    assert parse_obstacle("middle=500, 3=450,thumb-bend=300") == {2: 500.0, 3: 450.0, 4: 300.0}
    for bad, what in (("middle", "DOF=RAW"), ("thumb=5", "unknown DOF"), ("index=x", "not a number"),
                      ("index=1001", "outside 0..1000"), ("index=1,3=2", "given twice")):
        with pytest.raises(ProsthandError, match=what):
            parse_obstacle(bad)
