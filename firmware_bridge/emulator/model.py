"""Physical model of an Inspire RH56 hand for software-in-the-loop tests.

Everything is in the hand's register units (angle 0..1000 with 1000 = open, force raw
units) plus SI for time (s), temperature (deg C) and current (A internally, mA in the
registers). Time comes from an injectable ``clock`` (seconds), so a simulated clock can
drive the physics deterministically; :meth:`HandModel.update` integrates up to "now".

Two hands: ``HandModelParams()`` is the *realistic* RH56DFX (the default), calibrated to
published bench figures of a real hand (``firmware_bridge.emulator.rh56dfx``);
``HandModelParams.ideal()`` is the idealised hand (commands act at once, no force-stop
overshoot, a 0.9 s full stroke), kept for throughput tests.

Firmware (realistic hand; all on the model clock, so lockstep runs see it):

* command-to-motion latency: a written ANGLE_SET, POS_SET, SPEED_SET or FORCE_SET shows
  in the register memory at once but acts on the actuators ``command_latency_s`` later
  (drawn per write from a seeded generator; writes act in the order they came);
* reply latency (``reply_latency_s``): the time the firmware takes before it answers;
  the servers (pty, CAN) add it to the wire time on the wall clock.

Per DOF, each update step:

* motion: the actuator moves toward ANGLE_SET at ``v = SPEED_SET/1000 * full_speed_units_s``
  register units per second (``stroke_time_s`` given: ``1000/stroke_time_s`` for every DOF);
* contact: with an object set by :meth:`set_contact`, closing past ``contact_raw`` (smaller
  raw = more closed) produces ``FORCE_ACT = stiffness * (contact_raw - angle)``;
* force stop: while closing, reaching ``FORCE_SET * r(v)`` stops the DOF (STATUS
  FORCE_REACHED), where ``r`` is the published peak/limit ratio at the DOF's speed (in
  SPEED_SET units; 1 for the ideal hand), at most ``max_force_raw``; the stopped actuator
  holds its position (self-locking), so the force stays at the peak. With FORCE_SET >=
  ``stall_force_raw`` the stop is a STALL_STOP and latches ERROR.STALL;
* current: ``i = i_idle + i_move (moving) + k_force * |force|`` while the DOF closes into the
  object; otherwise (opening: the contact pushes its way; force-stopped, latched, at rest)
  the force term is ``k_force * min(|force|, FORCE_SET)``: a larger external load is carried
  by the self-locking linear actuator; above
  CURRENT_LIMIT the DOF stops (OVER_CURRENT_STOP) and latches ERROR.OVER_CURRENT;
* thermal: ``dT/dt = heat_c_per_a2s * i^2 - (T - ambient_c) / thermal_tau_s``; above
  ``over_temp_c`` the DOF stops (ACTUATOR_FAULT) and latches ERROR.OVER_TEMPERATURE;
* latched errors hold the DOF still until CLEAR_ERROR (over-temperature re-latches while
  the actuator is still above ``over_temp_c - temp_hysteresis_c``).
"""

from __future__ import annotations

import random
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, fields, replace

import numpy as np

from firmware_bridge import registers as R
from firmware_bridge.emulator import rh56dfx
from firmware_bridge.errors import HandValueError
from firmware_bridge.registers import ErrorBit, StatusCode

N = R.N_DOF


@dataclass(frozen=True)
class HandModelParams:
    """Model parameters. The defaults are the realistic RH56DFX (figures and sources:
    ``rh56dfx`` and docs/protocol.md); :meth:`ideal` is the idealised hand."""

    full_speed_units_s: tuple[float, ...] = rh56dfx.FULL_SPEED_UNITS_S  # per DOF at SPEED_SET 1000
    stroke_time_s: float | None = None  # given: every DOF 1000 units in this long at SPEED_SET 1000
    command_latency_s: tuple[float, float] = rh56dfx.COMMAND_LATENCY_S  # (lo, hi) uniform; (0, 0) = at once
    reply_latency_s: tuple[float, float] = rh56dfx.REPLY_LATENCY_S  # (lo, hi) uniform, wall clock (servers)
    overshoot_speed: tuple[float, ...] = rh56dfx.OVERSHOOT_SPEED  # SPEED_SET points of the table
    overshoot_ratio: tuple[float, ...] = rh56dfx.OVERSHOOT_RATIO  # peak / FORCE_SET there; () = none
    max_force_raw: float = rh56dfx.MAX_FORCE_RAW  # the actuator cannot push harder
    step_s: float = 0.002  # integration sub-step
    reach_tolerance: float = 1.0  # |angle - target| below this = reached
    stall_force_raw: float = 1000.0  # FORCE_SET at or above this: the stop is a stall
    ambient_c: float = 30.0
    thermal_tau_s: float = 120.0
    heat_c_per_a2s: float = 0.35  # deg C per second per A^2 of actuator current
    over_temp_c: float = 70.0
    temp_hysteresis_c: float = 5.0
    i_idle_a: float = 0.02
    i_move_a: float = 0.25
    k_force_a_per_raw: float = rh56dfx.K_FORCE_A_PER_RAW
    current_limit_ma: int = 1500
    # force sensor scale: newtons per FORCE_ACT unit (same defaults as calib/rh56_default.toml)
    sensor_n_per_raw: tuple[float, ...] = (0.006452, 0.006452, 0.006452, 0.007478, 0.012547, 0.012547)
    initial_angle: int = 1000
    initial_speed: int = 1000
    initial_force_set: int = 500

    def __post_init__(self) -> None:
        if len(self.full_speed_units_s) != N or any(not v > 0 for v in self.full_speed_units_s):
            raise HandValueError(f"full_speed_units_s must hold {N} positive rates, got {self.full_speed_units_s}")
        if self.stroke_time_s is not None and not self.stroke_time_s > 0:
            raise HandValueError(f"stroke_time_s={self.stroke_time_s} must be positive (or None)")
        for name in ("command_latency_s", "reply_latency_s"):
            lo, hi = getattr(self, name)
            if not 0.0 <= lo <= hi:
                raise HandValueError(f"{name}={getattr(self, name)} must be (lo, hi) with 0 <= lo <= hi")
        if self.overshoot_ratio:
            sp, r = self.overshoot_speed, self.overshoot_ratio
            if len(sp) != len(r) or any(b <= a for a, b in zip(sp, sp[1:], strict=False)) or any(x <= 0 for x in r):
                raise HandValueError("overshoot_speed must increase and match overshoot_ratio (> 0) in length")
        if not self.max_force_raw > 0 or not self.step_s > 0:
            raise HandValueError("max_force_raw and step_s must be positive")

    @classmethod
    def ideal(cls, **overrides: object) -> HandModelParams:
        """The idealised hand: commands act at once, replies come after the wire time only,
        the force stop holds FORCE_SET exactly, 0.9 s full stroke (an assumption of the
        first emulator; kept for throughput tests)."""
        base = cls(stroke_time_s=0.9, command_latency_s=(0.0, 0.0), reply_latency_s=(0.0, 0.0),
                   overshoot_ratio=(), max_force_raw=1000.0, k_force_a_per_raw=0.0012)
        return replace(base, **overrides)  # type: ignore[arg-type]

    @classmethod
    def realistic(cls, **overrides: object) -> HandModelParams:
        """The RH56DFX as published (the default)."""
        return replace(cls(), **overrides)  # type: ignore[arg-type]

    @classmethod
    def named(cls, name: str, **overrides: object) -> HandModelParams:
        """``"realistic"`` | ``"ideal"`` (e.g. from a config key or a CLI flag)."""
        if name == "realistic":
            return cls.realistic(**overrides)
        if name == "ideal":
            return cls.ideal(**overrides)
        raise HandValueError(f"unknown hand model {name!r} (realistic | ideal)")

    @property
    def is_ideal(self) -> bool:
        return self.command_latency_s[1] == 0.0 and not self.overshoot_ratio

    def rates_units_s(self) -> np.ndarray:
        """Register units per second at SPEED_SET 1000, per DOF."""
        if self.stroke_time_s is not None:
            return np.full(N, 1000.0 / self.stroke_time_s)
        return np.asarray(self.full_speed_units_s, dtype=float)

    def overshoot(self, speed: np.ndarray) -> np.ndarray:
        """Peak / FORCE_SET of a force stop at this speed (SPEED_SET units, per DOF)."""
        if not self.overshoot_ratio:
            return np.ones_like(speed, dtype=float)
        return np.interp(speed, self.overshoot_speed, self.overshoot_ratio)


# motion commands go through the firmware's command latency (in the order they came)
_DELAYED = ("ANGLE_SET", "POS_SET", "SPEED_SET", "FORCE_SET")


class HandModel:
    """The RH56 register memory plus the physics behind it. Thread-safe."""

    MEM_SIZE = 4096

    def __init__(self, params: HandModelParams | None = None, clock: Callable[[], float] | None = None,
                 hand_id: int = 1, seed: int | None = 0) -> None:
        self.params = params or HandModelParams()
        self.clock: Callable[[], float] = clock or time.monotonic
        self.lock = threading.RLock()
        p = self.params
        self._rates = p.rates_units_s()
        # firmware delays, reproducible from ``seed`` (two streams: command effects in the
        # model, reply latencies drawn by the servers)
        self._cmd_rng = random.Random(seed)
        self._reply_rng = random.Random(None if seed is None else seed + 1)
        self._pending: deque[tuple[float, str, np.ndarray, np.ndarray]] = deque()
        self._last_effect_t = -np.inf
        self.commands_delayed = 0
        self.angle = np.full(N, float(p.initial_angle))
        self.target = self.angle.copy()
        self.speed_set = np.full(N, float(p.initial_speed))
        self.force_set = np.full(N, float(p.initial_force_set))
        self.force = np.zeros(N)
        self.current_a = np.full(N, p.i_idle_a)
        self.temp_c = np.full(N, p.ambient_c)
        self.status = np.full(N, int(StatusCode.POSITION_REACHED), dtype=np.int64)
        self.errors = np.zeros(N, dtype=np.int64)
        self.current_limit_ma = np.full(N, float(p.current_limit_ma))
        self.contact_raw: np.ndarray | None = None
        self.stiffness = np.zeros(N)
        self.hand_id = hand_id
        self.baud_code = 0
        self._held = np.zeros(N, dtype=bool)  # stopped by force/stall until the target changes
        self._t: float | None = None
        self.out_of_range_writes = 0  # writes the real hand would reject (counted, not applied)
        self.writes: list[tuple[str, tuple[int, ...]]] = []  # last writes, for tests (bounded)
        self._mem = bytearray(self.MEM_SIZE)
        self._put16(R.ANGLE_SET.addr, self.target)
        self._put16(R.SPEED_SET.addr, self.speed_set)
        self._put16(R.FORCE_SET.addr, self.force_set)
        self._put16(R.DEFAULT_SPEED_SET.addr, self.speed_set)
        self._put16(R.DEFAULT_FORCE_SET.addr, self.force_set)
        self._put16(R.POS_SET.addr, 2000.0 - 2.0 * self.target)
        self._sync_mem()

    # ------------------------------------------------------------------ Python API

    def set_contact(self, contact_raw: np.ndarray | list[float] | None,
                    stiffness_raw_per_unit: np.ndarray | list[float] | float | None = None, *,
                    stiffness_n_per_unit: np.ndarray | list[float] | float | None = None) -> None:
        """Put an object in the hand: DOF i touches it at angle ``contact_raw[i]`` (register
        units; NaN = no contact for that DOF). Closing further pushes FORCE_ACT up by
        ``stiffness_raw_per_unit[i]`` raw force units per register unit (second positional
        argument), or give ``stiffness_n_per_unit=`` in newtons per register unit (converted
        with ``params.sensor_n_per_raw``). Default: 2 raw units per unit. ``None`` as
        ``contact_raw`` removes the object."""
        with self.lock:
            self.update()
            if contact_raw is None:
                self.contact_raw = None
                self.stiffness = np.zeros(N)
                self._held[:] = False
                return
            c = np.asarray(contact_raw, dtype=float).reshape(-1)
            if c.shape != (N,):
                raise HandValueError(f"contact_raw must have {N} values, got {c.shape}")
            if stiffness_n_per_unit is not None:
                if stiffness_raw_per_unit is not None:
                    raise HandValueError("give stiffness_raw_per_unit or stiffness_n_per_unit, not both")
                k_n = np.broadcast_to(np.asarray(stiffness_n_per_unit, dtype=float), (N,))
                k = k_n / np.asarray(self.params.sensor_n_per_raw, dtype=float)
            else:
                k = np.broadcast_to(np.asarray(2.0 if stiffness_raw_per_unit is None else stiffness_raw_per_unit,
                                               dtype=float), (N,)).copy()
            if np.any(k < 0) or not np.all(np.isfinite(k)):
                raise HandValueError(f"stiffness must be finite and >= 0, got {k.tolist()}")
            self.contact_raw = c
            self.stiffness = k  # raw force units per register unit

    def set_obstacle(self, obstacles: dict[int, float],
                     stiffness_raw_per_unit: float = rh56dfx.OBSTACLE_STIFFNESS_RAW_PER_UNIT) -> None:
        """A rigid object in the way of some DOFs: ``{dof index: register value where it
        touches}``; the other DOFs move freely. Replaces any contact set before."""
        c = np.full(N, np.nan)
        for j, raw in obstacles.items():
            if not 0 <= int(j) < N:
                raise HandValueError(f"obstacle DOF {j} is outside 0..{N - 1}")
            if not R.RAW_MIN <= float(raw) <= R.RAW_MAX:
                raise HandValueError(f"obstacle at {raw} for {R.DOF_NAMES[int(j)]} is outside {R.RAW_MIN}..{R.RAW_MAX}")
            c[int(j)] = float(raw)
        self.set_contact(c, float(stiffness_raw_per_unit))

    def reply_latency(self) -> float:
        """One draw of the firmware's reply latency (s; the servers add it to the wire time)."""
        lo, hi = self.params.reply_latency_s
        if hi <= 0.0:
            return 0.0
        with self.lock:
            return self._reply_rng.uniform(lo, hi)

    @property
    def pending_commands(self) -> int:
        """Motion commands written but not yet acting (command latency)."""
        return len(self._pending)

    def update(self, now: float | None = None) -> None:
        """Integrate the physics up to ``now`` (default: the model clock), applying delayed
        commands at their effect times on the way."""
        with self.lock:
            t = self.clock() if now is None else float(now)
            if self._t is None:
                self._t = t
            pending = self._pending
            while pending and pending[0][0] <= t:
                t_eff, name, idx, v = pending.popleft()
                self._integrate_to(t_eff)
                self._act(name, idx, v)
            self._integrate_to(t)
            self._sync_mem()

    def _integrate_to(self, t: float) -> None:
        assert self._t is not None
        remaining = t - self._t
        step = self.params.step_s
        while remaining > 1e-12:
            if self._at_rest():
                self._rest(remaining)  # nothing moves: exact thermal solution in one go
                break
            dt = min(step, remaining)
            self._step(dt)
            remaining -= dt
        self._t = max(self._t, t)

    # ------------------------------------------------------------------ physics

    def _contact_force(self, angle: np.ndarray) -> np.ndarray:
        if self.contact_raw is None:
            return np.zeros(N)
        pen = np.where(np.isnan(self.contact_raw), 0.0, self.contact_raw - angle)
        return self.stiffness * np.maximum(pen, 0.0)

    def _motor_load(self, force: np.ndarray, closing: np.ndarray | bool) -> np.ndarray:
        """The force the motor works against: all of it while it closes into the object; a
        DOF that opens has the contact pushing its way; one that does not move (force-stopped,
        latched, at rest) holds at most its FORCE_SET, and a larger external load (the object
        pressed into the finger) is carried by the self-locking linear actuator."""
        f = np.abs(force)
        return np.where(closing, f, np.minimum(f, self.force_set))

    def _at_rest(self) -> bool:
        """No DOF can move: each is at its target, force-stopped/held, or latched."""
        free = (self.errors == 0) & ~self._held & (self.speed_set > 0)
        return not np.any(free & (np.abs(self.target - self.angle) > 1e-9))

    def _rest(self, dt: float) -> None:
        p = self.params
        self.force = self._contact_force(self.angle)
        self.current_a = p.i_idle_a + p.k_force_a_per_raw * self._motor_load(self.force, False)
        oc = (self.current_a * 1000.0 > self.current_limit_ma) & (self.errors & int(ErrorBit.OVER_CURRENT) == 0)
        self.errors[oc] |= int(ErrorBit.OVER_CURRENT)
        self.status[oc] = int(StatusCode.OVER_CURRENT_STOP)
        t_inf = p.ambient_c + p.heat_c_per_a2s * self.current_a**2 * p.thermal_tau_s
        self.temp_c = t_inf + (self.temp_c - t_inf) * np.exp(-dt / p.thermal_tau_s)
        ot = self.temp_c > p.over_temp_c
        new = ot & (self.errors & int(ErrorBit.OVER_TEMPERATURE) == 0)
        self.errors[ot] |= int(ErrorBit.OVER_TEMPERATURE)
        self.status[new] = int(StatusCode.ACTUATOR_FAULT)
        free = (self.errors == 0) & ~self._held
        reached = np.abs(self.target - self.angle) <= p.reach_tolerance
        st = np.where(reached, int(StatusCode.POSITION_REACHED),
                      np.where(self.target < self.angle, int(StatusCode.GRASPING), int(StatusCode.RELEASING)))
        self.status[free] = st[free]

    def _step(self, dt: float) -> None:
        p = self.params
        blocked = self.errors != 0
        active = ~blocked & ~self._held
        delta = self.target - self.angle
        rate = np.clip(self.speed_set, 0, 1000) / 1000.0 * self._rates
        move = np.clip(delta, -rate * dt, rate * dt)
        move[~active] = 0.0
        new_angle = self.angle + move
        force = self._contact_force(new_angle)
        closing = move < 0
        # force stop while closing into an object: FORCE_SET times the overshoot at the speed
        # the DOF moves with (SPEED_SET units), at most what the actuator can push
        speed = np.abs(move) / dt / self._rates * 1000.0
        limit = np.minimum(self.force_set * p.overshoot(speed), p.max_force_raw)
        over = closing & (force >= limit) & (self.stiffness > 0)
        if np.any(over):
            # stop exactly where the force equals the limit
            k = np.where(self.stiffness > 0, self.stiffness, 1.0)
            stop_angle = self.contact_raw - limit / k  # type: ignore[operator]
            new_angle = np.where(over, np.maximum(stop_angle, new_angle), new_angle)
            force = self._contact_force(new_angle)
            stall = over & (self.force_set >= p.stall_force_raw)
            self._held |= over
            self.errors[stall] |= int(ErrorBit.STALL)
            self.status[over & ~stall] = int(StatusCode.FORCE_REACHED)
            self.status[stall] = int(StatusCode.STALL_STOP)
        self.angle = np.clip(new_angle, R.RAW_MIN, R.RAW_MAX)
        self.force = force
        moving = np.abs(move) > 1e-9
        self.current_a = (p.i_idle_a + np.where(moving, p.i_move_a, 0.0)
                          + p.k_force_a_per_raw * self._motor_load(force, active & ~self._held & closing))
        oc = (self.current_a * 1000.0 > self.current_limit_ma) & (self.errors & int(ErrorBit.OVER_CURRENT) == 0)
        if np.any(oc):
            self.errors[oc] |= int(ErrorBit.OVER_CURRENT)
            self.status[oc] = int(StatusCode.OVER_CURRENT_STOP)
        self.temp_c += dt * (p.heat_c_per_a2s * self.current_a**2 - (self.temp_c - p.ambient_c) / p.thermal_tau_s)
        ot = self.temp_c > p.over_temp_c
        if np.any(ot):
            new = ot & (self.errors & int(ErrorBit.OVER_TEMPERATURE) == 0)
            self.errors[ot] |= int(ErrorBit.OVER_TEMPERATURE)
            self.status[new] = int(StatusCode.ACTUATOR_FAULT)
        # status of free DOFs
        free = (self.errors == 0) & ~self._held
        reached = np.abs(self.target - self.angle) <= p.reach_tolerance
        st = np.where(reached, int(StatusCode.POSITION_REACHED),
                      np.where(self.target < self.angle, int(StatusCode.GRASPING), int(StatusCode.RELEASING)))
        self.status[free] = st[free]

    # ------------------------------------------------------------------ register memory

    def _sync_mem(self) -> None:
        """Write the state into the readable register memory."""
        m = self._mem
        m[R.HAND_ID.addr] = self.hand_id & 0xFF
        m[R.BAUD_RATE.addr] = self.baud_code
        self._put16(R.ANGLE_ACT.addr, np.rint(self.angle))
        self._put16(R.POS_ACT.addr, np.rint(2000.0 - 2.0 * self.angle))
        self._put16(R.FORCE_ACT.addr, np.rint(self.force))
        self._put16(R.CURRENT.addr, np.rint(self.current_a * 1000.0))
        self._put16(R.CURRENT_LIMIT.addr, np.rint(self.current_limit_ma))
        m[R.ERROR.addr : R.ERROR.end] = (self.errors & 0xFF).astype(np.uint8).tobytes()
        m[R.STATUS.addr : R.STATUS.end] = (self.status & 0xFF).astype(np.uint8).tobytes()
        m[R.TEMP.addr : R.TEMP.end] = np.clip(np.rint(self.temp_c), 0, 255).astype(np.uint8).tobytes()

    def _put16(self, addr: int, values: np.ndarray) -> None:
        v = np.clip(values, -32768, 32767).astype("<i2")
        self._mem[addr : addr + 2 * len(v)] = v.tobytes()

    def read_memory(self, addr: int, nbytes: int) -> bytes | None:
        """Bytes ``addr .. addr+nbytes-1`` after bringing the physics up to date;
        None if the range is outside the memory."""
        if addr < 0 or nbytes <= 0 or addr + nbytes > self.MEM_SIZE:
            return None
        with self.lock:
            self.update()
            return bytes(self._mem[addr : addr + nbytes])

    def write_memory(self, addr: int, data: bytes) -> bool:
        """Apply a host write. Returns False (nothing applied) when it touches read-only
        registers or carries values the hand does not accept."""
        end = addr + len(data)
        with self.lock:
            self.update()
            touched = [r for r in R.REGISTERS if r.addr < end and addr < r.end]
            if not touched or any(not r.writable for r in touched):
                return False
            for r in touched:  # 16-bit items must be written whole
                if r.width == 2 and ((addr > r.addr and (addr - r.addr) % 2) or (end < r.end and (end - r.addr) % 2)):
                    return False
            staged = bytearray(self._mem)
            staged[addr:end] = data
            for r in touched:
                if not self._validate(r, staged):
                    self.out_of_range_writes += 1
                    return False
            for r in touched:
                self._apply(r, staged, addr, end)
            self._sync_mem()
            return True

    @staticmethod
    def _block(reg: R.Register, mem: bytearray) -> np.ndarray:
        raw = bytes(mem[reg.addr : reg.end])
        if reg.width == 2:
            return np.frombuffer(raw, dtype="<i2" if reg.signed else "<u2").astype(np.int64)
        return np.frombuffer(raw, dtype=np.uint8).astype(np.int64)

    def _validate(self, reg: R.Register, mem: bytearray) -> bool:
        v = self._block(reg, mem)
        if reg is R.ANGLE_SET:
            return bool(np.all(((v >= 0) & (v <= 1000)) | (v == R.ANGLE_KEEP)))
        if reg in (R.FORCE_SET, R.SPEED_SET, R.DEFAULT_SPEED_SET, R.DEFAULT_FORCE_SET):
            return bool(np.all((v >= 0) & (v <= 1000)))
        if reg is R.POS_SET:
            return bool(np.all(((v >= 0) & (v <= 2000)) | (v == -1)))
        if reg is R.HAND_ID:
            return 1 <= int(v[0]) <= 254
        if reg is R.BAUD_RATE:
            return int(v[0]) in R.BAUD_CODES
        return True

    def _apply(self, reg: R.Register, mem: bytearray, addr: int, end: int) -> None:
        v = self._block(reg, mem)
        if len(self.writes) > 1000:
            del self.writes[:500]
        self.writes.append((reg.name, tuple(int(x) for x in v)))
        self._mem[reg.addr : reg.end] = mem[reg.addr : reg.end]
        # which items of the block the host actually wrote
        first = max(0, (addr - reg.addr) // reg.width)
        last = min(reg.count, -(-(end - reg.addr) // reg.width))
        idx = np.arange(first, last)
        if reg.name in _DELAYED:
            lo, hi = self.params.command_latency_s
            if hi <= 0.0:
                self._act(reg.name, idx, v)
                return
            assert self._t is not None
            t_eff = max(self._t + self._cmd_rng.uniform(lo, hi), self._last_effect_t)
            self._last_effect_t = t_eff
            self._pending.append((t_eff, reg.name, idx, v.copy()))
            self.commands_delayed += 1
            if len(self._pending) > 1000:  # a host flooding the bus: the firmware drops the oldest
                self._pending.popleft()
        elif reg is R.CURRENT_LIMIT:
            self.current_limit_ma[idx] = v[idx]
        elif reg is R.CLEAR_ERROR and v[0] == 1:
            self.clear_errors()
        elif reg is R.HAND_ID:
            self.hand_id = int(v[0])
        elif reg is R.BAUD_RATE:
            self.baud_code = int(v[0])
        elif reg is R.GESTURE_FORCE_CLB and v[0] == 1:
            pass  # zeroing the force sensors is a no-op for the ideal model sensor

    def _act(self, name: str, idx: np.ndarray, v: np.ndarray) -> None:
        """A motion command takes effect on the actuators."""
        if name == "ANGLE_SET":
            for i in idx:
                if v[i] != R.ANGLE_KEEP and float(v[i]) != self.target[i]:
                    self.target[i] = float(v[i])
                    self._held[i] = False
        elif name == "POS_SET":
            for i in idx:
                if v[i] != -1:
                    self.target[i] = 1000.0 - float(v[i]) / 2.0
                    self._held[i] = False
        elif name == "SPEED_SET":
            self.speed_set[idx] = v[idx]
        elif name == "FORCE_SET":
            self.force_set[idx] = v[idx]
            self._held[idx] = False  # re-evaluated on the next step

    def clear_errors(self) -> None:
        with self.lock:
            p = self.params
            still_hot = self.temp_c > p.over_temp_c - p.temp_hysteresis_c
            self.errors = np.where(still_hot, self.errors & int(ErrorBit.OVER_TEMPERATURE), 0).astype(np.int64)
            self._held[:] = False
            self._sync_mem()

    def snapshot(self) -> dict[str, list]:
        """Current state as plain lists (for tests and logs)."""
        with self.lock:
            self.update()
            return {
                "angle": self.angle.tolist(), "target": self.target.tolist(), "force": self.force.tolist(),
                "status": self.status.tolist(), "errors": self.errors.tolist(), "temp_c": self.temp_c.tolist(),
                "speed_set": self.speed_set.tolist(), "force_set": self.force_set.tolist(),
                "pending_commands": len(self._pending),
            }


def param_names() -> list[str]:
    return [f.name for f in fields(HandModelParams)]
