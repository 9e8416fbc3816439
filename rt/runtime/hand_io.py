"""Hand I/O on its own thread behind a newest-command mailbox.

The loop's command stage only *posts* a ``HandCommand`` (a lock and a copy, never the bus).
The hand thread takes the newest pending command (older pending ones are overwritten and
counted), writes it, then reads back angles, forces and (every ``status_every`` cycles)
status, and publishes a ``HandFeedback`` snapshot. When no command arrives it still polls
every ``poll_s`` so feedback stays fresh.

Safety rules enforced here, at the moment of writing:

- a ``track`` command whose frame is older than ``max_age_ns`` is *dropped*, not written
  (``stale_dropped``), so the hand never receives a command computed from a stale frame
  even if the bus thread itself was delayed;
- bus errors (``firmware_bridge`` errors, ``OSError``) are events, never crashes; after
  ``fault_after`` consecutive failed cycles the link is ``faulted`` (event ``hand.bus_fault``)
  until a cycle succeeds again (``hand.bus_recovered``).

``lockstep=True`` runs no thread: the owner calls ``cycle()`` at a fixed point of each frame,
so a ``SimClock`` run is reproducible bit for bit.

Every written command is logged in preallocated arrays (seq, frame time, write time, kind)
for frame-to-command latency; every read-back is logged (time, angles, forces) for the
report's R²/RMSE of the actual angles against F(D).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from rt.runtime.clock import Clock
from rt.runtime.events import EventLog
from rt.runtime.host import boottime_s
from rt.runtime.prealloc import committed

try:  # the bridge is part of the distribution; keep hand_io importable on its own
    from firmware_bridge.errors import BridgeError, HandValueError
except ImportError:  # pragma: no cover
    class BridgeError(Exception):  # type: ignore[no-redef]
        pass

    class HandValueError(BridgeError, ValueError):  # type: ignore[no-redef]
        pass


KINDS = ("track", "safe_stop", "safe_open", "pose")
KIND_CODE = {k: i for i, k in enumerate(KINDS)}


class HandLike(Protocol):
    def set_angles_rad(self, a6: np.ndarray) -> Any: ...
    def set_speeds_raw(self, r6: np.ndarray) -> Any: ...
    def read_angles_rad(self) -> np.ndarray: ...
    def read_forces_n(self) -> np.ndarray: ...
    def read_status(self) -> Any: ...


@dataclass
class HandCommand:
    """A target pose for the hand. ``frame_time_ns``: capture time (loop clock) of the camera
    frame it was computed from; ``kind``: track (from a frame, age-checked) | safe_stop |
    safe_open | pose (not from a frame: not age-checked)."""

    angles_rad: np.ndarray
    frame_time_ns: int
    created_ns: int
    seq: int = 0
    kind: str = "track"
    frame: int = -1
    # SPEED_SET per DOF (int [6]) to write before the angles when it differs from what the
    # hand runs at (two-stage closing); None: leave the hand's speeds as they are
    speeds_raw: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.kind not in KIND_CODE:
            raise ValueError(f"unknown command kind {self.kind!r} (known: {', '.join(KINDS)})")


class CommandMailbox:
    """One-slot, newest-wins mailbox between the loop and the hand thread."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._pending: HandCommand | None = None
        self.posted = 0
        self.overwritten = 0

    def post(self, cmd: HandCommand) -> None:
        with self._cond:
            if self._pending is not None:
                self.overwritten += 1
            self._pending = cmd
            self.posted += 1
            self._cond.notify()

    def take(self, timeout_s: float | None = 0.0) -> HandCommand | None:
        """The newest pending command (and clear it); wait up to ``timeout_s`` (None = forever)."""
        with self._cond:
            if self._pending is None and timeout_s != 0.0:
                self._cond.wait(timeout_s)
            cmd, self._pending = self._pending, None
            return cmd

    def wake(self) -> None:
        with self._cond:
            self._cond.notify_all()


@dataclass
class HandFeedback:
    """Latest read-back from the hand (radians, newtons; loop-clock time)."""

    angles_rad: np.ndarray = field(default_factory=lambda: np.full(6, np.nan))
    forces_n: np.ndarray = field(default_factory=lambda: np.zeros(6))
    status: Any = None
    t_ns: int = -1
    cycles: int = 0
    faulted: bool = False
    # the hand's own health (ERROR bits, TEMP), read with the status; zeros / NaN until read
    errors: np.ndarray = field(default_factory=lambda: np.zeros(6, dtype=np.int64))
    temp_c: np.ndarray = field(default_factory=lambda: np.full(6, np.nan))

    @property
    def hand_fault(self) -> bool:
        """An error latched in the hand (over-temperature, over-current, stall, ...)."""
        return bool(np.any(self.errors))

    @property
    def valid(self) -> bool:
        return self.t_ns >= 0

    def copy_into(self, out: HandFeedback) -> HandFeedback:
        out.angles_rad[:] = self.angles_rad
        out.forces_n[:] = self.forces_n
        out.status = self.status
        out.errors[:] = self.errors
        out.temp_c[:] = self.temp_c
        out.t_ns = self.t_ns
        out.cycles = self.cycles
        out.faulted = self.faulted
        return out


class HandIO:
    def __init__(
        self,
        hand: HandLike,
        clock: Clock,
        max_age_ns: int,
        events: EventLog | None = None,
        lockstep: bool = False,
        poll_s: float = 0.02,
        status_every: int = 10,
        read_forces: bool = True,
        fault_after: int = 3,
        log_capacity: int = 1 << 16,
        thread_init: Callable[[], Any] | None = None,
    ) -> None:
        self.hand = hand
        self.thread_init = thread_init  # run first in the hand thread (e.g. SCHED_FIFO)
        self.thread_init_result: Any = None
        self.clock = clock
        self.max_age_ns = int(max_age_ns)
        self.events = events if events is not None else EventLog()
        self.lockstep = bool(lockstep)
        self.poll_s = float(poll_s)
        self.status_every = max(1, int(status_every))
        self.read_forces = read_forces
        self.fault_after = max(1, int(fault_after))
        self.mailbox = CommandMailbox()
        self._lock = threading.Lock()
        self._fb = HandFeedback()
        self._thread: threading.Thread | None = None
        self._running = False
        self._written_cond = threading.Condition()
        # counters
        self.cycles = 0
        self.writes = 0
        self.stale_dropped = 0
        self.rejected = 0
        self.errors = 0
        self.consecutive_errors = 0
        self.faults = 0
        self.faulted = False
        # the hand's health: read with the status when the hand offers it (one bus read)
        self._read_health = getattr(hand, "read_health", None)
        self.hand_faults = 0  # times an error latched in the hand
        self.clears = 0  # CLEAR_ERROR writes
        self.max_temp_c: float | None = None  # hottest actuator read
        self._errors = np.zeros(6, dtype=np.int64)
        self._clear_requested = False
        self._fb_status_due = False
        self.last_written_seq = -1
        self.last_written: HandCommand | None = None
        self._speeds_sent = np.full(6, -1, dtype=np.int64)  # SPEED_SET last written (-1: unknown)
        self.speed_writes = 0
        self.first_write_boottime_s: float | None = None  # CLOCK_BOOTTIME of the first write
        # preallocated logs
        cap = int(log_capacity)
        self.log_capacity = cap
        self.w_seq = committed(cap, dtype=np.int64)
        self.w_frame_ns = committed(cap, dtype=np.int64)
        self.w_write_ns = committed(cap, dtype=np.int64)
        self.w_kind = committed(cap, dtype=np.int8)
        self.w_count = 0
        self.r_t_ns = committed(cap, dtype=np.int64)
        self.r_angles = committed((cap, 6), dtype=np.float64)
        self.r_forces = committed((cap, 6), dtype=np.float64)
        self.r_count = 0

    # -- lifecycle -------------------------------------------------------------------------
    def start(self) -> None:
        if self.lockstep or self._thread is not None:
            return
        self._running = True
        self._thread = threading.Thread(target=self._run, name="hand-io", daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 2.0) -> None:
        self._running = False
        self.mailbox.wake()
        if self._thread is not None:
            self._thread.join(timeout_s)
            self._thread = None

    def __enter__(self) -> HandIO:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- loop side -------------------------------------------------------------------------
    def post(self, cmd: HandCommand) -> None:
        self.mailbox.post(cmd)

    def feedback(self, out: HandFeedback | None = None) -> HandFeedback:
        """A copy of the latest feedback (into ``out`` when given: no allocation)."""
        with self._lock:
            return self._fb.copy_into(out if out is not None else HandFeedback())

    def send_and_wait(self, cmd: HandCommand, timeout_s: float = 1.0) -> bool:
        """Post ``cmd`` and wait until it (or a newer command) was written. Used for the
        safe poses at shutdown; in lockstep mode runs the cycle itself."""
        if self.lockstep or self._thread is None:
            self.mailbox.post(cmd)
            self.cycle()
            return self.last_written_seq >= cmd.seq
        self.mailbox.post(cmd)
        deadline = time.monotonic() + timeout_s
        with self._written_cond:
            while self.last_written_seq < cmd.seq:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._written_cond.wait(left)
        return True

    # -- hand side -------------------------------------------------------------------------
    def _run(self) -> None:
        if self.thread_init is not None:
            self.thread_init_result = self.thread_init()
        while self._running:
            cmd = self.mailbox.take(self.poll_s)
            if not self._running and cmd is None:
                break
            self._cycle(cmd)

    def cycle(self) -> None:
        """One bus cycle with the newest pending command (lockstep mode)."""
        self._cycle(self.mailbox.take(0.0))

    def request_clear_errors(self) -> None:
        """Write CLEAR_ERROR on the next bus cycle (the hand re-latches what still holds)."""
        self._clear_requested = True
        self.mailbox.wake()

    def _cycle(self, cmd: HandCommand | None) -> None:
        ok = True
        if self._clear_requested:
            self._clear_requested = False
            ok = self._clear_errors()
        if cmd is not None and ok:
            ok = self._write(cmd)
        if ok:
            ok = self._read()
        self.cycles += 1
        if ok:
            if self.faulted:
                self.faulted = False
                self.events.log(self.clock.now_ns(), "hand.bus_recovered", cycles=self.cycles)
            self.consecutive_errors = 0
        else:
            self.consecutive_errors += 1
            if not self.faulted and self.consecutive_errors >= self.fault_after:
                self.faulted = True
                self.faults += 1
                self._speeds_sent[:] = -1  # unknown after a fault: written again with the next command
                self.events.log(self.clock.now_ns(), "hand.bus_fault", consecutive_errors=self.consecutive_errors)
        with self._lock:
            self._fb.faulted = self.faulted

    def _write(self, cmd: HandCommand) -> bool:
        now = self.clock.now_ns()
        if cmd.kind == "track" and now - cmd.frame_time_ns > self.max_age_ns:
            self.stale_dropped += 1
            if self.stale_dropped <= 100:
                self.events.log(now, "hand.stale_dropped", cmd.frame, age_ms=round((now - cmd.frame_time_ns) * 1e-6, 3))
            return True
        try:
            sp = cmd.speeds_raw
            if sp is not None and np.any(sp != self._speeds_sent):
                self.hand.set_speeds_raw(sp)
                self._speeds_sent[:] = sp
                self.speed_writes += 1
            self.hand.set_angles_rad(cmd.angles_rad)
        except HandValueError as exc:
            self.rejected += 1
            self.events.log(now, "hand.command_rejected", cmd.frame, reason=str(exc))
            return True
        except (BridgeError, OSError) as exc:
            self._bus_error("write", exc)
            return False
        written = self.clock.now_ns()
        if self.first_write_boottime_s is None:
            self.first_write_boottime_s = boottime_s()
        i = self.w_count % self.log_capacity
        self.w_seq[i] = cmd.seq
        self.w_frame_ns[i] = cmd.frame_time_ns
        self.w_write_ns[i] = written
        self.w_kind[i] = KIND_CODE[cmd.kind]
        self.w_count += 1
        self.writes += 1
        self.last_written = cmd
        with self._written_cond:
            self.last_written_seq = max(self.last_written_seq, cmd.seq)
            self._written_cond.notify_all()
        return True

    def _clear_errors(self) -> bool:
        clear = getattr(self.hand, "clear_errors", None)
        if clear is None:
            return True
        try:
            clear()
        except (BridgeError, OSError) as exc:
            self._bus_error("clear_errors", exc)
            return False
        self.clears += 1
        self.events.log(self.clock.now_ns(), "hand.clear_errors", clears=self.clears)
        self._fb_status_due = True
        return True

    def _read(self) -> bool:
        errors = temp = None
        try:
            angles = self.hand.read_angles_rad()
            forces = self.hand.read_forces_n() if self.read_forces else None
            status = None
            if self.cycles % self.status_every == 0 or self._fb_status_due:
                self._fb_status_due = False
                if self._read_health is not None:
                    errors, status, temp = self._read_health()
                else:
                    status = self.hand.read_status()
        except (BridgeError, OSError) as exc:
            self._bus_error("read", exc)
            return False
        if errors is not None:
            self._check_health(errors, temp)
        t = self.clock.now_ns()
        i = self.r_count % self.log_capacity
        self.r_t_ns[i] = t
        self.r_angles[i] = angles
        if forces is not None:
            self.r_forces[i] = forces
        self.r_count += 1
        with self._lock:
            self._fb.angles_rad[:] = angles
            if forces is not None:
                self._fb.forces_n[:] = forces
            if status is not None:
                self._fb.status = status
            if errors is not None:
                self._fb.errors[:] = errors
                self._fb.temp_c[:] = temp
            self._fb.t_ns = t
            self._fb.cycles += 1
        return True

    def _check_health(self, errors: np.ndarray, temp_c: np.ndarray) -> None:
        """Events when errors latch in the hand (``hand.fault``) and when none is left."""
        t_max = float(np.max(temp_c))
        if self.max_temp_c is None or t_max > self.max_temp_c:
            self.max_temp_c = t_max
        new = errors & ~self._errors
        if np.any(new):
            from firmware_bridge.registers import error_names

            self.hand_faults += 1
            dofs = [int(j) for j in np.flatnonzero(new)]
            self.events.log(self.clock.now_ns(), "hand.fault", dofs=dofs,
                            errors={str(j): error_names(int(errors[j])) for j in dofs},
                            temp_c=[float(x) for x in temp_c])
        elif np.any(self._errors) and not np.any(errors):
            self.events.log(self.clock.now_ns(), "hand.fault_cleared", temp_c=[float(x) for x in temp_c])
        self._errors[:] = errors

    def _bus_error(self, op: str, exc: BaseException) -> None:
        self.errors += 1
        if self.errors <= 100 or self.errors % 1000 == 0:
            self.events.log(self.clock.now_ns(), "hand.bus_error", op=op, error=f"{type(exc).__name__}: {exc}", errors=self.errors)

    # -- logs ------------------------------------------------------------------------------
    def _ring(self, count: int) -> np.ndarray:
        if count <= self.log_capacity:
            return np.arange(count)
        start = count % self.log_capacity
        return np.concatenate([np.arange(start, self.log_capacity), np.arange(0, start)])

    def written(self) -> dict[str, np.ndarray]:
        """Written-command log, oldest first: seq, frame_ns, write_ns, kind (codes of KINDS)."""
        idx = self._ring(self.w_count)
        return {
            "seq": self.w_seq[idx],
            "frame_ns": self.w_frame_ns[idx],
            "write_ns": self.w_write_ns[idx],
            "kind": self.w_kind[idx],
        }

    def readbacks(self, since_ns: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t_ns[N], angles_rad[N,6], forces_n[N,6]) read back, oldest first."""
        idx = self._ring(self.r_count)
        t = self.r_t_ns[idx]
        if since_ns is not None:
            idx = idx[t >= since_ns]
            t = self.r_t_ns[idx]
        return t, self.r_angles[idx], self.r_forces[idx]

    def frame_to_command_ms(self) -> np.ndarray:
        """Write time minus frame capture time (ms) of every written ``track`` command."""
        w = self.written()
        sel = w["kind"] == KIND_CODE["track"]
        return (w["write_ns"][sel] - w["frame_ns"][sel]) * 1e-6

    def stats(self) -> dict:
        out: dict[str, Any] = {
            "cycles": self.cycles,
            "writes": self.writes,
            "speed_writes": self.speed_writes,
            "reads": self.r_count,
            "posted": self.mailbox.posted,
            "overwritten": self.mailbox.overwritten,
            "stale_dropped": self.stale_dropped,
            "rejected": self.rejected,
            "errors": self.errors,
            "faults": self.faults,
            "faulted": self.faulted,
            "hand_faults": self.hand_faults,
            "clear_errors": self.clears,
            "max_temp_c": self.max_temp_c,
        }
        hand_stats = getattr(self.hand, "stats", None)
        if callable(hand_stats):
            hand_stats = hand_stats()
        if isinstance(hand_stats, dict):
            out["bridge"] = dict(hand_stats)
        return out
