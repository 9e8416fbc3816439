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
  until a cycle succeeds again (``hand.bus_recovered``);
- bus watchdog (``bus_lost_ms`` > 0): when no bus operation has been answered for
  ``bus_lost_ms`` since the first request after the last answered one, or when a bus fault
  is confirmed first, the hand is *lost* (event ``hand.bus_lost`` with ``by`` = watchdog |
  bus_fault, ``HandFeedback.lost``): the safe state is declared at once and
  no ``track`` command is written until the hand answers again (``hand.bus_back``); the
  safe poses (safe_stop, safe_open) are still tried. Real time: a watchdog thread declares
  it while the hand thread waits in its timeouts; lockstep: checked at each cycle. The
  episodes (first unanswered request, declared, back) are kept for report.json ``safety``;
- late commands (``supersede``, real time): a ``track`` command that the thread takes so late
  (it was posted while the thread read back) that its write would still be on the bus when
  the loop's next command comes (``period_ns`` after it was posted, less the write's own
  duration, a running mean) is *superseded* by that next command (``superseded``): the bus
  carries a write and two reads, ~6 ms each on an RH56, so at 90 Hz not every command can
  be written, and writing the fresher one keeps the hand's data age near one write
  transaction instead of a read plus a write (docs/runtime.md, "The real detector beside a
  90 Hz loop"). When no newer command comes in that time the waiting one is written;
- every command that reaches the write is checked against the hand's limits (the angle
  map's range, ``commands_out_of_range``) and, for ``track`` commands, against the frame
  age budget (``stale_written``); both must stay 0 (report.json ``safety``).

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
    def set_force_limits_raw(self, r6: np.ndarray) -> Any: ...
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
    # SPEED_SET per DOF (int [6]) to write when it differs from what the hand runs at
    # (two-stage closing): before the angles when a speed falls, after them when speeds only
    # rise; None: leave the hand's speeds as they are
    speeds_raw: np.ndarray | None = None
    # FORCE_SET per DOF (int [6]) to write first when it differs from what the hand has (the
    # grasp's force targets, rt.control.grip); None: leave it
    force_limits_raw: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.kind not in KIND_CODE:
            raise ValueError(f"unknown command kind {self.kind!r} (known: {', '.join(KINDS)})")


def _write_changed(values: np.ndarray | None, sent: np.ndarray, hand: Any, setter: str) -> bool:
    """``hand.<setter>(values)`` for a per-DOF register block (SPEED_SET, FORCE_SET) when it
    differs from what was last written (``sent``, updated; -1 = unknown); True when written."""
    if values is None or not np.any(values != sent):
        return False
    getattr(hand, setter)(values)
    sent[:] = values
    return True


class CommandMailbox:
    """One-slot, newest-wins mailbox between the loop and the hand thread."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._pending: HandCommand | None = None
        self.posted = 0
        self.overwritten = 0
        self._last_track_ns = -1
        self.track_gap_ns = 0.0  # running mean of the interval between posted track commands

    def post(self, cmd: HandCommand) -> None:
        with self._cond:
            if cmd.kind == "track":
                if 0 <= self._last_track_ns < cmd.created_ns:
                    gap = float(cmd.created_ns - self._last_track_ns)
                    self.track_gap_ns = gap if self.track_gap_ns <= 0 else 0.9 * self.track_gap_ns + 0.1 * gap
                self._last_track_ns = cmd.created_ns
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
    lost: bool = False  # the bus watchdog declared the hand lost (no answer for bus_lost_ms)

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
        out.lost = self.lost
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
        bus_lost_ms: float = 0.0,
        limits: tuple[np.ndarray, np.ndarray] | None = None,
        stale_ns: int | None = None,
        supersede: bool = False,
        period_ns: int = 0,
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
        self._forces_sent = np.full(6, -1, dtype=np.int64)  # FORCE_SET last written (-1: unknown)
        self.force_limit_writes = 0
        self.first_write_boottime_s: float | None = None  # CLOCK_BOOTTIME of the first write
        # bus watchdog (module docstring): -1 = no request waiting for an answer
        self.bus_lost_ns = int(round(float(bus_lost_ms) * 1e6))
        self._busy_since_ns = -1
        self.lost = False
        self.bus_losses = 0
        self.held_while_lost = 0  # track commands not written while the hand was lost
        self.loss_episodes: list[dict[str, int | None]] = []  # the first 50 and the latest
        self.losses_recovered = 0  # every episode, held or not (loss_episodes is bounded)
        self.loss_recovered_max_ns = -1  # the longest recovered episode: first unanswered -> answered
        self._watch_lock = threading.Lock()
        self._watch_stop = threading.Event()
        self._watch_thread: threading.Thread | None = None
        # the checks at the write (report.json safety)
        if limits is None:
            cal = getattr(hand, "calibration", None)
            if cal is not None and hasattr(cal, "alpha_min_rad"):
                limits = (np.asarray(cal.alpha_min_rad, dtype=float), np.asarray(cal.alpha_max_rad, dtype=float))
        self._limits = None if limits is None else (np.asarray(limits[0], dtype=float) - 1e-9,
                                                    np.asarray(limits[1], dtype=float) + 1e-9)
        self.stale_ns = int(max_age_ns if stale_ns is None else stale_ns)
        # supersede a track command taken too late to write before the next (module docstring)
        self.supersede = bool(supersede)
        self.period_ns = max(0, int(period_ns))
        self.superseded = 0
        self._write_est_ns = 0.0  # running mean of a write's duration (first: the first write's)
        self.out_of_range = 0
        self.stale_written = 0
        # preallocated logs
        cap = int(log_capacity)
        self.log_capacity = cap
        self.w_seq = committed(cap, dtype=np.int64)
        self.w_frame_ns = committed(cap, dtype=np.int64)
        self.w_write_ns = committed(cap, dtype=np.int64)
        self.w_post_ns = committed(cap, dtype=np.int64)  # HandCommand.created_ns (posted)
        self.w_start_ns = committed(cap, dtype=np.int64)  # the write began (the bus was free)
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
        if self.bus_lost_ns > 0:
            self._watch_stop.clear()
            self._watch_thread = threading.Thread(target=self._watch, name="hand-watchdog", daemon=True)
            self._watch_thread.start()

    def stop(self, timeout_s: float = 2.0) -> None:
        self._running = False
        self.mailbox.wake()
        self._watch_stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
            self._thread = None
        if self._watch_thread is not None:
            self._watch_thread.join(timeout_s)
            self._watch_thread = None

    def __enter__(self) -> HandIO:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- loop side -------------------------------------------------------------------------
    def post(self, cmd: HandCommand) -> None:
        self.mailbox.post(cmd)

    def written_at_start(self, force_limits_raw: np.ndarray | None = None) -> None:
        """FORCE_SET the session wrote to the hand itself before the loop (so the first
        command does not write the same again)."""
        if force_limits_raw is not None:
            self._forces_sent[:] = np.asarray(force_limits_raw, dtype=np.int64)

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
            self._cycle(self._freshest(cmd))

    def _freshest(self, cmd: HandCommand | None) -> HandCommand | None:
        """``cmd``, or the loop's next command when writing ``cmd`` now would still take the
        bus when that next one is expected (``supersede``; module docstring). The next one is
        expected one post interval (the mailbox's running mean, at least ``period_ns``: a loop
        without a new camera frame every tick posts less often) after ``cmd``; a write that
        cannot fit between two posts anyway is never held back. When the next one does not
        come, ``cmd`` goes to the write (where the frame-age rule may still drop it)."""
        if cmd is None or cmd.kind != "track":
            return cmd
        interval = max(float(self.period_ns), self.mailbox.track_gap_ns)
        if not self.supersede or self.period_ns <= 0 or self._write_est_ns <= 0 or self._write_est_ns >= interval:
            return cmd
        now = self.clock.now_ns()
        next_post = cmd.created_ns + interval
        if next_post - now >= self._write_est_ns:
            return cmd  # the write ends before the next command comes
        newer = self.mailbox.take((next_post - now + 1e6) * 1e-9)  # None: write cmd (or drop it, stale)
        if newer is None:
            return cmd
        if newer.kind == "track":
            self.superseded += 1
        return newer

    def cycle(self) -> None:
        """One bus cycle with the newest pending command (lockstep mode)."""
        self._cycle(self.mailbox.take(0.0))

    def request_clear_errors(self) -> None:
        """Write CLEAR_ERROR on the next bus cycle (the hand re-latches what still holds)."""
        self._clear_requested = True
        self.mailbox.wake()

    # -- bus watchdog ------------------------------------------------------------------------
    def _begin_op(self) -> None:
        if self._busy_since_ns < 0:
            self._busy_since_ns = self.clock.now_ns()

    def _op_ok(self) -> None:
        self._busy_since_ns = -1
        if self.lost:
            with self._watch_lock:
                if not self.lost:
                    return
                self.lost = False
                now = self.clock.now_ns()
                ep = self.loss_episodes[-1]
                ep["back_ns"] = now
                self.losses_recovered += 1
                self.loss_recovered_max_ns = max(self.loss_recovered_max_ns, now - int(ep["unanswered_ns"] or 0))
            with self._lock:
                self._fb.lost = False
            self.events.log(now, "hand.bus_back", lost_ms=round((now - int(ep["unanswered_ns"] or 0)) * 1e-6, 3))

    def _check_lost(self, by: str = "watchdog") -> None:
        """Declare the hand lost when a request has waited ``bus_lost_ms`` for an answer
        (``by="bus_fault"``: at once, the failed cycles already said so)."""
        since = self._busy_since_ns
        if since < 0 or self.lost:
            return
        now = self.clock.now_ns()
        if by == "watchdog" and (self.bus_lost_ns <= 0 or now - since < self.bus_lost_ns):
            return
        with self._watch_lock:
            if self.lost or self._busy_since_ns != since:
                return
            self.lost = True
            self.bus_losses += 1
            ep: dict[str, int | None] = {"unanswered_ns": since, "declared_ns": now, "back_ns": None}
            if len(self.loss_episodes) >= 100:  # bounded: the first 50 and the latest 50
                del self.loss_episodes[50]
            self.loss_episodes.append(ep)
        with self._lock:
            self._fb.lost = True
        self.events.log(now, "hand.bus_lost", unanswered_ms=round((now - since) * 1e-6, 3),
                        bus_lost_ms=round(self.bus_lost_ns * 1e-6, 3), by=by)

    def _watch(self) -> None:
        """Real time: declare a lost hand while the hand thread waits in its timeouts."""
        period = self.bus_lost_ns
        while not self._watch_stop.is_set():
            since = self._busy_since_ns
            wait = period // 2
            if since >= 0 and not self.lost:
                due = since + period - self.clock.now_ns()
                if due <= 0:
                    self._check_lost()
                else:
                    wait = due
            self._watch_stop.wait(max(wait, 100_000) * 1e-9)

    def _cycle(self, cmd: HandCommand | None) -> None:
        self._check_lost()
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
            self._check_lost()
            if not self.faulted and self.consecutive_errors >= self.fault_after:
                self.faulted = True
                self.faults += 1
                self._speeds_sent[:] = -1  # unknown after a fault: written again with the next command
                self._forces_sent[:] = -1
                self.events.log(self.clock.now_ns(), "hand.bus_fault", consecutive_errors=self.consecutive_errors)
                self._check_lost(by="bus_fault")  # a confirmed fault is a loss too, if the watchdog was slower
        with self._lock:
            self._fb.faulted = self.faulted

    def _write(self, cmd: HandCommand) -> bool:
        now = self.clock.now_ns()
        if cmd.kind == "track" and now - cmd.frame_time_ns > self.max_age_ns:
            self.stale_dropped += 1
            if self.stale_dropped <= 100:
                self.events.log(now, "hand.stale_dropped", cmd.frame, age_ms=round((now - cmd.frame_time_ns) * 1e-6, 3))
            return True
        if cmd.kind == "track" and self.lost:
            self.held_while_lost += 1  # the safe state is declared: no motion until the hand answers
            return True
        lim = self._limits
        if lim is not None:
            a = cmd.angles_rad
            if not (np.all(np.isfinite(a)) and np.all(a >= lim[0]) and np.all(a <= lim[1])):
                self.out_of_range += 1
                if self.out_of_range <= 100:
                    self.events.log(now, "hand.command_out_of_range", cmd.frame, command=cmd.kind,
                                    angles_deg=[round(float(np.degrees(x)), 3) for x in a])
        waiting = self._busy_since_ns
        self._begin_op()
        try:
            if _write_changed(cmd.force_limits_raw, self._forces_sent, self.hand, "set_force_limits_raw"):
                self.force_limit_writes += 1
            # a speed that only rises goes after the angles, so the new target acts first: a
            # DOF held past the object by its force stop (squeeze, tightening) is not driven
            # into it at the new speed before the release's opening command arrives (at 90 Hz
            # the read-back showed 6.6-11.6 N spikes at every release against a 4 N grip); a
            # speed that falls goes before, so the slow approach acts before the new target
            rising = cmd.speeds_raw is not None and bool(np.all(self._speeds_sent >= 0)) and \
                bool(np.all(cmd.speeds_raw >= self._speeds_sent))
            if not rising and _write_changed(cmd.speeds_raw, self._speeds_sent, self.hand, "set_speeds_raw"):
                self.speed_writes += 1
            self.hand.set_angles_rad(cmd.angles_rad)
            if rising and _write_changed(cmd.speeds_raw, self._speeds_sent, self.hand, "set_speeds_raw"):
                self.speed_writes += 1
        except HandValueError as exc:
            self._busy_since_ns = waiting  # refused (before the write, or by the hand): no evidence either way
            self.rejected += 1
            self.events.log(now, "hand.command_rejected", cmd.frame, reason=str(exc))
            return True
        except (BridgeError, OSError) as exc:
            self._bus_error("write", exc)
            return False
        self._op_ok()
        dur = self.clock.now_ns() - now
        self._write_est_ns = float(dur) if self._write_est_ns <= 0 else 0.9 * self._write_est_ns + 0.1 * dur
        if cmd.kind == "track" and now - cmd.frame_time_ns > self.stale_ns:
            self.stale_written += 1
            if self.stale_written <= 100:
                self.events.log(now, "hand.stale_written", cmd.frame, age_ms=round((now - cmd.frame_time_ns) * 1e-6, 3))
        written = self.clock.now_ns()
        if self.first_write_boottime_s is None:
            self.first_write_boottime_s = boottime_s()
        i = self.w_count % self.log_capacity
        self.w_seq[i] = cmd.seq
        self.w_frame_ns[i] = cmd.frame_time_ns
        self.w_write_ns[i] = written
        self.w_post_ns[i] = cmd.created_ns
        self.w_start_ns[i] = now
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
        self._begin_op()
        try:
            clear()
        except (BridgeError, OSError) as exc:
            self._bus_error("clear_errors", exc)
            return False
        self._op_ok()
        self.clears += 1
        self.events.log(self.clock.now_ns(), "hand.clear_errors", clears=self.clears)
        self._fb_status_due = True
        return True

    def _read(self) -> bool:
        errors = temp = None
        try:
            self._begin_op()
            angles = self.hand.read_angles_rad()
            self._op_ok()
            forces = None
            if self.read_forces:
                self._begin_op()
                forces = self.hand.read_forces_n()
                self._op_ok()
            status = None
            if self.cycles % self.status_every == 0 or self._fb_status_due:
                self._fb_status_due = False
                self._begin_op()
                if self._read_health is not None:
                    errors, status, temp = self._read_health()
                else:
                    status = self.hand.read_status()
                self._op_ok()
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
            "post_ns": self.w_post_ns[idx],
            "start_ns": self.w_start_ns[idx],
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

    def command_path_ms(self) -> dict[str, np.ndarray]:
        """Frame-to-command of every written ``track`` command in its three parts (ms):
        ``to_post`` (frame capture -> the loop posted the command), ``bus_wait`` (posted -> the
        hand thread began the write: the bus was busy reading back) and ``write`` (the write
        transaction, SPEED_SET included when it went first)."""
        w = self.written()
        sel = w["kind"] == KIND_CODE["track"]
        f, p, b, e = (w[k][sel] for k in ("frame_ns", "post_ns", "start_ns", "write_ns"))
        return {"to_post": (p - f) * 1e-6, "bus_wait": (b - p) * 1e-6, "write": (e - b) * 1e-6}

    def command_data_age_ms(self, step_ms: float = 1.0) -> np.ndarray:
        """How old the frame behind the hand's newest written ``track`` command is, sampled
        every ``step_ms`` from the first such write to the last (ms): what the hand acts on,
        so writing fewer, fresher commands cannot flatter it the way frame-to-command alone can."""
        w = self.written()
        sel = w["kind"] == KIND_CODE["track"]
        wn, fn = w["write_ns"][sel], w["frame_ns"][sel]
        if len(wn) < 2:
            return np.zeros(0)
        order = np.argsort(wn, kind="stable")
        wn, fn = wn[order], fn[order]
        t = np.arange(wn[0], wn[-1], int(step_ms * 1e6), dtype=np.int64)
        i = np.searchsorted(wn, t, side="right") - 1
        return (t - fn[i]) * 1e-6

    def stats(self) -> dict:
        out: dict[str, Any] = {
            "cycles": self.cycles,
            "writes": self.writes,
            "speed_writes": self.speed_writes,
            "force_limit_writes": self.force_limit_writes,
            "reads": self.r_count,
            "posted": self.mailbox.posted,
            "overwritten": self.mailbox.overwritten,
            "stale_dropped": self.stale_dropped,
            "superseded": self.superseded,
            "rejected": self.rejected,
            "errors": self.errors,
            "faults": self.faults,
            "faulted": self.faulted,
            "hand_faults": self.hand_faults,
            "clear_errors": self.clears,
            "max_temp_c": self.max_temp_c,
            "bus_losses": self.bus_losses,
            "lost": self.lost,
            "held_while_lost": self.held_while_lost,
            "commands_out_of_range": self.out_of_range,
            "stale_written": self.stale_written,
        }
        hand_stats = getattr(self.hand, "stats", None)
        if callable(hand_stats):
            hand_stats = hand_stats()
        if isinstance(hand_stats, dict):
            out["bridge"] = dict(hand_stats)
        return out
