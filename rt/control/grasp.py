"""The grasp controller: the paper's three control stages as a state machine (pure logic, no I/O).

States (``State``)::

    INTENT      hand held in the semi-closed fist (control.semi_fist) until the intent
                estimate commits a target -> GRASPING; with control.preshape, blended
                toward the leading object's F(D) by the estimator's confidence
                (``rt.control.anticipation``)
    GRASPING    alpha = F(D) of the committed target's gesture function (library lookup by
                class and size), D = |wrist - object| (F taken control.lead_s ahead along
                D's recent slope, never below d_min; 0 = the paper's); a DOF whose force reaches
                control.force_threshold_n is locked at its measured angle;
                D <= d_min(F) + control.grasp_end_margin_m, or the wrist has stopped
                (D shrank by less than 5 mm in control.grasp_stop_s) with F's DoC at D >=
                control.grasp_stop_doc -> TIGHTENING. With control.handover = no_reversal
                a DOF whose command at the commit is closed past F(D) holds it until F(D)
                gets there ("direct": the paper's F(D) at once); control.speed_envelope
                raises F toward what a DOF of control.dof_speed_deg_s can still follow
    TIGHTENING  per DOF, with the final angles a_f = F(d_min): (a) force >= threshold ->
                locked at the measured angle; (b) measured angle within
                control.angle_tolerance_deg of its command without the force -> the command
                contracts further (control.tighten_rate_deg_s), up to
                control.extra_contraction_deg past a_f, and the DOF is done once it has
                reached that. All DOFs locked/done, or control.tighten_timeout_s -> HOLD
                (+ control.approach_extra_s while a free DOF is in the slow approach).
                With control.grip_mode = "squeeze", before HOLD: the n fingers locked at
                their touch share are raised to the squeeze share (``rt.control.grip.GripPlan``;
                event ``squeeze``): FORCE_SET goes up and each is commanded
                control.squeeze_travel_deg past its lock angle, so the firmware's force stop
                takes it to the share; each locks there (its command staying past the
                object, where the force stop holds it), all of them or
                control.squeeze_timeout_s -> HOLD
    HOLD        the final pose; after control.hold_s the event ``grasp_done``
    RELEASE     after ``request_release()``: to control.open_pose; event ``released`` on arrival
    SAFE        after a hand bus error, or an error latched in the hand (feedback.hand_fault:
                over-current, over-temperature, stall): the open pose, latched until ``reset()``

Grip targets (``rt.control.grip.GripPlan``): "threshold" above is the DOF's force target of
the committed grasp: control.grip_force_by_class's entry for the object's class, else
control.force_threshold_n; with control.grip_mode = "per_dof" (the paper's) every DOF's,
with "squeeze" (default) the thumb bend's, the fingers closing at their touch share (a DOF
locks at 95 % of its target there: the firmware's stop and the register rounding sit at
it). ``Command.force_limits_raw`` carries the FORCE_SET of those targets (with
control.force_set_from_target), which the hand link writes when it changes.

Two-stage closing (control.two_stage_closing, on by default; ``rt.control.closing``): once a
target is committed, each DOF closes at the hand's speed up to control.approach_zone_deg
before the gesture's final angle, then at control.approach_speed into the object, so
the firmware's force stop (FORCE_SET = control.force_threshold_n through the calibration,
``force_limits_raw``) overshoots <= 5 % instead of ~3x. ``Command.speeds_raw`` carries the
SPEED_SET per DOF.

With control.max_force_n > 0 (off by default), a locked DOF pushed past it (the object
pressed into the finger as the wrist moves on) yields: its command opens (up to control.yield_rate_deg_s, in proportion to the
excess) until the force is below
(event ``dof_yield``), so the actuator does not run into its current limit.

Every step's command is rate-limited to control.max_rate_deg_s and clipped into the
hand's limits (from the angle map), so it always converts to register values.

Safety:

* ``frame_time`` older than control.stale_frame_ms (or None) -> no command at all
  (``angles_rad = None``) and no state change; event ``stale_frame`` once per stale run.
* wrist tracking lost (``wrist_xyz`` None / not finite): within control.tracking_lost_s
  the last wrist position is used; longer -> INTENT/GRASPING hold the last pose
  (``angles_rad = None``) with event ``tracking_lost``, until ``tracking_regained``.
  TIGHTENING/HOLD/RELEASE act on force feedback and go on.
* ``feedback.bus_ok`` False -> SAFE with event ``bus_error`` (also logged as a warning);
  ``feedback.hand_fault`` -> SAFE with event ``hand_fault``.
* TIGHTENING only advances on feedback younger than control.feedback_max_age_s.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from enum import StrEnum
from typing import Any

import numpy as np

from firmware_bridge.registers import FINGERS
from rt.control.anticipation import Lead, Preshape, SpeedEnvelope
from rt.control.closing import TwoStageClosing
from rt.control.feedback import Command, ControlEvent, Feedback, as_feedback
from rt.control.grip import GripPlan
from rt.control.limits import HandLimits, deg_vec, rate_limit_into
from rt.intent.base import SceneObject

log = logging.getLogger(__name__)

MAX_DT_S = 0.1  # a longer gap between steps is rate-limited as if it were this long
STOP_DELTA_M = 0.005  # the wrist counts as stopped while D shrinks by less than this


class State(StrEnum):
    INTENT = "INTENT"
    GRASPING = "GRASPING"
    TIGHTENING = "TIGHTENING"
    HOLD = "HOLD"
    RELEASE = "RELEASE"
    SAFE = "SAFE"


# per-DOF tightening outcome (SQUEEZING: locked at its touch share, being raised to the squeeze share)
FREE, LOCKED, CONTRACTED, SQUEEZING = 0, 1, 2, 3
SQUEEZE_LOCK_FRAC = 0.95  # squeeze mode: a DOF locks at this fraction of its force target


class GraspController:
    """``GraspController(cfg_control, library, angle_map, hand_speed=cfg.hand.speed)``; see
    the module docstring. ``force_limits_raw``: the FORCE_SET to write to the hand at start
    (int [6]; None with control.force_set_from_target false: keep hand.force_limit)."""

    def __init__(self, cfg_control, library, angle_map, hand_side: str = "right", events=None,  # noqa: ANN001
                 hand_speed: int = 1000) -> None:
        c = cfg_control
        self.library = library
        self.limits = HandLimits.from_angle_map(angle_map)
        self.hand_side = hand_side
        self.event_log = events  # optional rt.runtime.events.EventLog
        self.grip = GripPlan(c, angle_map)
        self._lock_frac = SQUEEZE_LOCK_FRAC if self.grip.mode == "squeeze" else 1.0
        self.squeeze_travel = math.radians(float(c.squeeze_travel_deg))
        self.squeeze_timeout_s = float(c.squeeze_timeout_s)
        self._force_set_dynamic = bool(c.force_set_from_target)
        self.max_force_n = float(c.max_force_n)
        self.yield_rate = math.radians(float(c.yield_rate_deg_s))
        self.extra_rad = math.radians(float(c.extra_contraction_deg))
        self.max_rate = math.radians(float(c.max_rate_deg_s))
        self.tighten_rate = math.radians(float(c.tighten_rate_deg_s))
        self.tol_rad = math.radians(float(c.angle_tolerance_deg))
        self.tracking_lost_s = float(c.tracking_lost_s)
        self.stale_s = float(c.stale_frame_ms) * 1e-3
        self.hold_s = float(c.hold_s)
        self.end_margin_m = float(c.grasp_end_margin_m)
        self.max_target_shift_m = float(c.max_target_shift_m)
        self.stop_s = float(c.grasp_stop_s)
        self.stop_doc = float(c.grasp_stop_doc)
        self.tighten_timeout_s = float(c.tighten_timeout_s)
        self.approach_extra_s = float(c.approach_extra_s)
        self.feedback_max_age_s = float(c.feedback_max_age_s)
        self.semi_fist = self._in_limits(deg_vec(c.semi_fist))
        self.open_pose = self._in_limits(deg_vec(c.open_pose))
        self.closing = TwoStageClosing(self.limits, int(hand_speed), int(c.approach_speed),
                                       deg_vec(c.approach_zone_deg), float(c.approach_settle_s),
                                       float(c.contact_force_n), enabled=bool(c.two_stage_closing))
        # a target whose class the library does not know (an entry by size, or the default
        # power grasp): its contact angles are a guess, so the slow stage starts earlier
        self.unknown_zone = deg_vec(c.unknown_approach_zone_deg)
        # the FORCE_SET to write at start (before any target: the default grip target's)
        self.force_limits_raw = self.grip.force_set_raw.copy() if self._force_set_dynamic else None
        # anticipation (rt.control.anticipation): pre-shaping before the commit, F(D) ahead by lead_s
        # the speed each DOF closes at (control.dof_speed_deg_s at SPEED_SET 1000, scaled to hand.speed)
        v = deg_vec(c.dof_speed_deg_s) * (min(max(int(hand_speed), 0), 1000) / 1000.0)
        self.envelope = SpeedEnvelope(v, self.limits.close_sign, float(c.speed_envelope))
        self.preshape = Preshape(library, self.limits, hand_side, bool(c.preshape), float(c.preshape_from),
                                 float(c.preshape_full), float(c.lead_s), float(c.preshape_prior), self.envelope)
        self.lead = Lead(float(c.lead_s))
        self.no_reversal = str(c.handover) == "no_reversal"
        self._hold = np.zeros(6)  # handover: per DOF, the angle held until F(D) reaches it
        self._holding = np.zeros(6, dtype=bool)
        self._f_now = np.zeros(6)  # handover: F(D) at the commit
        # preallocated buffers
        self._cmd = np.zeros(6)
        self._target = np.zeros(6)
        self._final = np.zeros(6)
        self._extra = np.zeros(6)
        self._lock_angle = np.zeros(6)
        self._yield_reported = np.zeros(6, dtype=bool)
        self._dof_state = np.zeros(6, dtype=np.int64)
        self._wrist = np.zeros(3)
        self._objects: dict[str, SceneObject] = {}
        self.reset([])

    def _in_limits(self, a: np.ndarray) -> np.ndarray:
        return self.limits.clip_into(a, np.empty(6))

    # ----------------------------------------------------------------- control
    def reset(self, objects: Sequence[SceneObject]) -> None:
        """A new reach: back to INTENT (also leaves SAFE)."""
        self.target_id: str | None = None
        self.target_obj: SceneObject | None = None
        self._target_ref_xyz: tuple[float, ...] | None = None
        self._shift_reported = False
        self.update_objects(objects)
        self.state = State.INTENT
        self.lookup: Any = None
        self.function: Any = None
        self._have_cmd = False
        self._last_now: float | None = None
        self._have_wrist = False
        self._lost_since: float | None = None
        self._lost_reported = False
        self._stale_reported = False
        self._state_since = 0.0
        self._done_reported = False
        self._release_requested = False
        self._dof_state[:] = FREE
        self._extra[:] = 0.0
        self._yield_reported[:] = False
        self._squeeze_since: float | None = None
        self.grip.start(None)
        self.d_m: float | None = None
        self.closing.reset()
        self.preshape.reset()
        self.lead.reset()
        self._holding[:] = False

    def update_objects(self, objects: Sequence[SceneObject], now: float | None = None) -> None:
        """New object positions from the detector (the committed target keeps its id).

        Objects are static while the wrist moves: a new estimate of the committed target
        that lies more than control.max_target_shift_m from the one grasping started with
        is not taken (event ``target_shift_rejected``, once per target). Such a jump comes
        from the hand itself entering the object's box and depth window as it closes in;
        taking it would make D jump and end the grasping stage early."""
        self._objects = {o.id: o for o in objects}
        tid = getattr(self, "target_id", None)
        if tid is None or tid not in self._objects:
            return
        new = self._objects[tid]
        ref = self._target_ref_xyz
        shift = math.dist(new.xyz, ref) if ref is not None else 0.0
        if shift <= self.max_target_shift_m:
            self.target_obj = new
        else:
            self._objects[tid] = self.target_obj
            if not self._shift_reported and self.event_log is not None:
                self.event_log.log(int((now if now is not None else 0.0) * 1e9), "control.target_shift_rejected",
                                   id=tid, shift_m=round(shift, 4))
            self._shift_reported = True

    def request_release(self) -> None:
        """Open the hand (from GRASPING, TIGHTENING or HOLD)."""
        self._release_requested = True

    @property
    def locked(self) -> np.ndarray:
        return self._dof_state == LOCKED

    def locked_into(self, out: np.ndarray) -> np.ndarray:
        """``locked`` written into ``out`` (bool [6]; no allocation, for per-frame telemetry)."""
        np.equal(self._dof_state, LOCKED, out=out)
        return out

    @property
    def force_threshold_n(self) -> float:
        """control.force_threshold_n: the grip target of a class without its own."""
        return self.grip.default_n

    @property
    def grip_target_n(self) -> float:
        """The grip force the committed grasp aims at (N; ``GripPlan.effective_n``; before a
        commit: the default one)."""
        return self.grip.effective_n

    @property
    def extra_rad_per_dof(self) -> np.ndarray:
        return self._extra.copy()

    # ------------------------------------------------------------------ events
    def _event(self, events: list[ControlEvent], now: float, kind: str, **detail: Any) -> None:
        events.append(ControlEvent(now, kind, detail))
        if self.event_log is not None:
            self.event_log.log(int(now * 1e9), f"control.{kind}", **detail)

    def _enter(self, events: list[ControlEvent], now: float, state: State, **detail: Any) -> None:
        self._event(events, now, "state", old=self.state.value, new=state.value, **detail)
        self.state = state
        self._state_since = now

    # -------------------------------------------------------------------- step
    def step(self, now: float, wrist_xyz, frame_time: float | None, estimate, feedback) -> Command:  # noqa: ANN001
        """One control step; see the module docstring for the rules."""
        events: list[ControlEvent] = []
        dt = 0.0 if self._last_now is None else min(max(now - self._last_now, 0.0), MAX_DT_S)
        self._last_now = now
        fb = as_feedback(feedback, now)

        if self.state is not State.SAFE and fb is not None and not fb.bus_ok:
            msg = "hand bus error: safe state (open pose)"
            log.warning(msg)
            self._event(events, now, "bus_error", state=self.state.value)
            self._enter(events, now, State.SAFE)
        if self.state is not State.SAFE and fb is not None and fb.hand_fault:
            log.warning("hand fault (an error latched in the hand): safe state (open pose)")
            self._event(events, now, "hand_fault", state=self.state.value)
            self._enter(events, now, State.SAFE, reason="hand_fault")
        if self.state is State.SAFE:
            self._cmd[:] = self.open_pose
            self._have_cmd = True
            self.closing.reset()
            return Command(self._cmd, self.state.value, events, self.closing.speeds_raw, self._force_set())

        if frame_time is None or now - frame_time > self.stale_s:
            if not self._stale_reported:
                age = None if frame_time is None else round(now - frame_time, 6)
                self._event(events, now, "stale_frame", age_s=age)
                self._stale_reported = True
            return Command(None, self.state.value, events)
        self._stale_reported = False

        tracking = wrist_xyz is not None and all(math.isfinite(float(v)) for v in wrist_xyz)
        if tracking:
            self._wrist[0], self._wrist[1], self._wrist[2] = (float(v) for v in wrist_xyz)
            self._have_wrist = True
            if self._lost_reported:
                self._event(events, now, "tracking_regained", lost_s=round(now - self._lost_since, 6))
            self._lost_since = None
            self._lost_reported = False
        else:
            if self._lost_since is None:
                self._lost_since = now
            if now - self._lost_since > self.tracking_lost_s and not self._lost_reported:
                self._event(events, now, "tracking_lost", state=self.state.value)
                self._lost_reported = True

        if not tracking and self.state in (State.INTENT, State.GRASPING):
            if self._lost_reported or (self.state is State.GRASPING and not self._have_wrist):
                return Command(None, self.state.value, events)  # hold the last safe pose

        if self._release_requested and self.state in (State.GRASPING, State.TIGHTENING, State.HOLD):
            self._enter(events, now, State.RELEASE)
            self._done_reported = False
            self.closing.reset()  # open at the hand's speed
            if fb is not None and np.all(np.isfinite(fb.angles_rad)) and self._have_cmd:
                # a DOF commanded past the object (held there by its force stop) opens from
                # where it is, not from its command: every DOF lets go at once, instead of the
                # thumb leaving while a finger still pushes, now at the fast speed
                sign = self.limits.close_sign
                past = sign * (self._cmd - fb.angles_rad) > 0.0
                self._cmd[past] = fb.angles_rad[past]
        self._release_requested = False

        fresh = fb is not None and fb.age_s <= self.feedback_max_age_s and np.all(np.isfinite(fb.angles_rad))
        if self.state is State.INTENT:
            if not (self._have_wrist and self.preshape.into(now, estimate, self._objects, self._wrist, self.semi_fist,
                                                            self._target)):
                self._target[:] = self.semi_fist
            committed = None if estimate is None else getattr(estimate, "committed", None)
            if committed is not None:
                self._commit(events, now, committed)
        if self.state is State.GRASPING:
            self._grasping(events, now, fb if fresh else None)
        elif self.state is State.TIGHTENING:
            self._tightening(events, now, dt, fb if fresh else None)
        elif self.state is State.HOLD:
            if not self._done_reported and now - self._state_since >= self.hold_s:
                self._event(events, now, "grasp_done", locked=self.locked.tolist(),
                            extra_deg=np.round(np.degrees(self._extra), 3).tolist(),
                            grip_target_n=round(self.grip.effective_n, 3), grip_mode=self.grip.mode)
                self._done_reported = True
        elif self.state is State.RELEASE:
            self._target[:] = self.open_pose
            if not self._done_reported and fresh and np.all(np.abs(fb.angles_rad - self.open_pose) <= self.tol_rad):
                self._event(events, now, "released")
                self._done_reported = True

        if self.state in (State.GRASPING, State.TIGHTENING, State.HOLD):
            self._yield_overload(events, now, dt, fb if fresh else None)
            self.closing.apply(now, self._target, fb.angles_rad if fresh else None, fb.forces_n if fresh else None)

        # rate limit from the last command (or the measured pose on the first command)
        if not self._have_cmd:
            if fresh:
                self.limits.clip_into(fb.angles_rad, self._cmd)
            else:
                self._cmd[:] = self._target
            self._have_cmd = True
        rate_limit_into(self._cmd, self._target, self.max_rate * dt, self._cmd)
        self.limits.clip_into(self._cmd, self._cmd)
        return Command(self._cmd, self.state.value, events, self.closing.speeds_raw, self._force_set())

    def _force_set(self) -> np.ndarray | None:
        return self.grip.force_set_raw if self._force_set_dynamic else None

    def _reached(self, j: int, fb: Feedback) -> bool:
        """DOF j's force has reached its target (the lock rule)."""
        return bool(fb.forces_n[j] >= self._lock_frac * self.grip.thresholds_n[j])

    # -------------------------------------------------------------- the stages
    def _commit(self, events: list[ControlEvent], now: float, committed: str) -> None:
        obj = self._objects.get(committed)
        if obj is None:
            self._event(events, now, "unknown_target", id=committed)
            return
        size = None if obj.size is None else np.asarray(obj.size)
        res = self.library.lookup(obj.class_name, size_m=size, hand=self.hand_side)
        self.lookup = res
        self.function = res.entry.function
        self.target_id, self.target_obj = committed, obj
        self._target_ref_xyz = tuple(float(v) for v in obj.xyz)
        self._shift_reported = False
        if res.warning:
            self._event(events, now, "library_warning", message=res.warning)
        self._dof_state[:] = FREE
        self._extra[:] = 0.0
        self._yield_reported[:] = False
        self._squeeze_since = None
        self.grip.start(obj.class_name)
        self._d_ref = math.inf
        self._d_ref_t = now
        borrowed = res.candidates == 0  # no entry of this class: a size match or the default
        self.closing.arm(self.limits.clip_into(self.function.evaluate(self.function.d_min), self._final),
                         np.maximum(self.closing.zone, self.unknown_zone) if borrowed else None)
        self._arm_handover()
        self._enter(events, now, State.GRASPING, target=committed, class_name=obj.class_name,
                    entry=res.entry.class_name, grip_target_n=round(self.grip.target_n, 3))

    def _arm_handover(self) -> None:
        """control.handover = no_reversal: each DOF whose command is already closed past
        F(D) at the commit holds it (at most up to the two-stage boundary, or F's final
        angle) until F(D) gets there; the others, and the paper's "direct", follow F(D)."""
        self._holding[:] = False
        if not (self.no_reversal and self._have_cmd and self._have_wrist):
            return
        obj, f = self.target_obj, self.function
        d = math.dist((float(self._wrist[0]), float(self._wrist[1]), float(self._wrist[2])), obj.xyz)
        now_f = self.limits.clip_into(f.evaluate_into(d, self._f_now), self._f_now)
        sign = self.limits.close_sign
        stop = self.closing.boundary if self.closing.armed else self._final
        for j in range(6):
            if sign[j] * (self._cmd[j] - now_f[j]) > 0.0:
                self._hold[j] = self._cmd[j] if sign[j] * (self._cmd[j] - stop[j]) <= 0.0 else stop[j]
                self._holding[j] = sign[j] * (self._hold[j] - now_f[j]) > 0.0

    def _lock(self, events: list[ControlEvent], now: float, j: int, fb: Feedback) -> None:
        """DOF j has reached its force target. per_dof (the paper's): the command goes to the
        measured angle. squeeze: the command stays where it is when that is past the measured
        angle, and the firmware's force stop (FORCE_SET = the target) holds the DOF there:
        going back to a read-back angle that is a cycle old would give up part of the grip."""
        self._dof_state[j] = LOCKED
        a = fb.angles_rad[j]
        if self.grip.mode == "squeeze" and self.limits.close_sign[j] * (self._cmd[j] - a) > 0.0:
            a = self._cmd[j]
        self._lock_angle[j] = a
        self._event(events, now, "dof_locked", dof=j, force_n=round(float(fb.forces_n[j]), 3),
                    angle_deg=round(math.degrees(float(fb.angles_rad[j])), 3), state=self.state.value)

    def _yield_overload(self, events: list[ControlEvent], now: float, dt: float, fb: Feedback | None) -> None:
        """A locked DOF pushed past ``max_force_n`` opens at up to ``yield_rate`` (its lock
        angle with it) until the force is below again: the grip yields instead of the actuator
        running into its current limit (the hand latches OVER_CURRENT and stops)."""
        if fb is None or self.max_force_n <= 0.0:
            return
        lim = self.limits
        for j in range(6):
            if self._dof_state[j] == LOCKED and fb.forces_n[j] > self.max_force_n:
                # in proportion to the excess (full rate at twice the ceiling): a stiff object
                # is not let go of in one step
                excess = min((fb.forces_n[j] - self.max_force_n) / self.max_force_n, 1.0)
                a = self._lock_angle[j] - lim.close_sign[j] * self.yield_rate * excess * dt
                self._lock_angle[j] = min(max(a, lim.lo_rad[j]), lim.hi_rad[j])
                self._target[j] = self._lock_angle[j]
                if not self._yield_reported[j]:
                    self._yield_reported[j] = True
                    self._event(events, now, "dof_yield", dof=j, force_n=round(float(fb.forces_n[j]), 3),
                                state=self.state.value)

    def _grasping(self, events: list[ControlEvent], now: float, fb: Feedback | None) -> None:
        obj = self.target_obj
        f = self.function
        w = self._wrist
        d = math.sqrt((w[0] - obj.xyz[0]) ** 2 + (w[1] - obj.xyz[1]) ** 2 + (w[2] - obj.xyz[2]) ** 2)
        self.d_m = d
        d_cmd = self.lead.ahead(now, d, f.d_min)  # where the wrist will be when the fingers get there
        f.evaluate_into(d_cmd, self._target)
        self.envelope.apply(f, d_cmd, self.lead.speed_m_s, self._target)
        self.limits.clip_into(self._target, self._target)
        if self._holding.any():
            sign = self.limits.close_sign
            for j in range(6):
                if self._holding[j]:
                    if sign[j] * (self._target[j] - self._hold[j]) >= 0.0:
                        self._holding[j] = False  # F(D) got there: it leads from now on
                    else:
                        self._target[j] = self._hold[j]
        if fb is not None:
            for j in range(6):
                if self._dof_state[j] == FREE and self._reached(j, fb):
                    self._lock(events, now, j, fb)
        for j in range(6):
            if self._dof_state[j] == LOCKED:
                self._target[j] = self._lock_angle[j]
        if d < self._d_ref - STOP_DELTA_M:
            self._d_ref, self._d_ref_t = d, now
        reason = None
        if d <= f.d_min + self.end_margin_m:
            reason = "d_min"
        elif now - self._d_ref_t >= self.stop_s and (f.d_max - d) >= self.stop_doc * (f.d_max - f.d_min):
            reason = "wrist_stopped"
        if reason is not None:
            final = f.evaluate(f.d_min)
            self.limits.clip_into(final, self._final)
            self._enter(events, now, State.TIGHTENING, d_m=round(d, 5), reason=reason)
            for j in range(6):
                if self._dof_state[j] != LOCKED:
                    self._target[j] = self._final[j]

    def _tightening(self, events: list[ControlEvent], now: float, dt: float, fb: Feedback | None) -> None:
        lim = self.limits
        if self._squeeze_since is not None:
            self._squeezing(events, now, fb)
            return
        if fb is not None:
            for j in range(6):
                st = self._dof_state[j]
                if st == LOCKED:
                    continue
                if self._reached(j, fb):
                    self._lock(events, now, j, fb)
                    continue
                if st == CONTRACTED:
                    continue
                cmd_j = self._final[j] + lim.close_sign[j] * self._extra[j]
                at_limit = not (lim.lo_rad[j] < cmd_j < lim.hi_rad[j])
                if abs(fb.angles_rad[j] - min(max(cmd_j, lim.lo_rad[j]), lim.hi_rad[j])) <= self.tol_rad:
                    if self._extra[j] >= self.extra_rad - 1e-12 or at_limit:
                        self._dof_state[j] = CONTRACTED
                        self._event(events, now, "dof_contracted", dof=j,
                                    extra_deg=round(math.degrees(float(self._extra[j])), 3))
                    else:
                        self._extra[j] = min(self._extra[j] + self.tighten_rate * dt, self.extra_rad)
        self._tightening_targets()
        reason: str | None = None
        detail: dict[str, Any] = {}
        if np.all(self._dof_state != FREE):
            reason = "all_dofs_done"
        elif now - self._state_since >= self.tighten_timeout_s + (
                self.approach_extra_s if np.any(self.closing.slow_mask & (self._dof_state == FREE)) else 0.0):
            reason = "timeout"
            detail["free"] = [int(j) for j in np.flatnonzero(self._dof_state == FREE)]
        if reason is None:
            return
        if self._start_squeeze(events, now, reason):
            self._squeezing(events, now, None)  # this step's targets
            return
        self._enter(events, now, State.HOLD, reason=reason, **detail)

    def _start_squeeze(self, events: list[ControlEvent], now: float, reason: str) -> bool:
        """Squeeze mode: the fingers locked on the object go to their squeeze share, commanded
        past it (False: per_dof mode, or no finger in contact)."""
        fingers = [j for j in FINGERS if self._dof_state[j] == LOCKED]
        if not self.grip.squeeze(fingers):
            return False
        for j in fingers:
            self._dof_state[j] = SQUEEZING
        self._squeeze_since = now
        self._event(events, now, "squeeze", fingers=fingers, share_n=round(self.grip.share_n(len(fingers)), 3),
                    grip_target_n=round(self.grip.effective_n, 3), after=reason)
        return True

    def _tightening_targets(self) -> None:
        """The TIGHTENING targets by DOF state: locked -> its lock angle; squeezing ->
        control.squeeze_travel_deg past it; free or contracted -> F's final angle plus its
        extra contraction."""
        lim = self.limits
        for j in range(6):
            st = self._dof_state[j]
            if st == LOCKED:
                self._target[j] = self._lock_angle[j]
            elif st == SQUEEZING:
                self._target[j] = self._lock_angle[j] + lim.close_sign[j] * self.squeeze_travel
            else:
                self._target[j] = self._final[j] + lim.close_sign[j] * self._extra[j]
        lim.clip_into(self._target, self._target)

    def _squeezing(self, events: list[ControlEvent], now: float, fb: Feedback | None) -> None:
        if fb is not None:
            for j in range(6):
                if self._dof_state[j] == SQUEEZING and self._reached(j, fb):
                    self._lock(events, now, j, fb)  # the command stays past the object (_lock)
        self._tightening_targets()
        squeezing = self._dof_state == SQUEEZING
        if not np.any(squeezing):
            self._enter(events, now, State.HOLD, reason="squeezed")
        elif now - self._squeeze_since >= self.squeeze_timeout_s:
            # still on the object below their share: locked, and the deeper command stays (the
            # firmware's force stop holds them at FORCE_SET)
            short = [int(j) for j in np.flatnonzero(squeezing)]
            self._dof_state[squeezing] = LOCKED
            self._enter(events, now, State.HOLD, reason="squeeze_timeout", short=short)
