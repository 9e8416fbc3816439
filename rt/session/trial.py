"""One trial: its record, its telemetry, its phases, and its metrics.

A trial (``TrialFlow``): ``begin`` (the rig sets up the table, where it knows it) ->
``wait_objects`` (the first detector result of the new scene) -> ``reach`` (intent + grasp
control) -> ``grasped`` (the controller's ``grasp_done``, judged by the rig: the SIL
world's contact rule, or the hand's forces) -> ``release`` -> ``released``. A timeout,
the deadline monitor's safe stop, a hand or bus fault, or a stop request end it early;
``TrialFlow.step`` (the pipeline's ``trial`` stage, once per frame) is where a trial ends.
``finish`` scores it: R² / RMSE of the angles read back over the bus against F(D) over
the GRASPING frames (``rt.metrics``, the paper's metric), the same per DOF up to contact,
DoC at the decision and the grasp duration.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from rt.intent.base import SceneObject
from rt.session.plots import TrialTrace

if TYPE_CHECKING:
    from rt.session.pipeline import Pipeline

STATE_CODES = {"INTENT": 0, "GRASPING": 1, "TIGHTENING": 2, "HOLD": 3, "RELEASE": 4, "SAFE": 5}


@dataclass
class TrialRecord:
    index: int
    object: str | None = None  # intended object's class (SIL) / committed class (real)
    intended: str | None = None
    decided: str | None = None
    # the committed object is the one the user reaches for, by identity (SIL ground truth;
    # null without it): a detector may give the right object a wrong class name
    intent_correct: bool | None = None
    success: bool | None = None
    success_reason: str = ""
    outcome: str = "running"  # grasp_done | timeout | safe_stop | hand_fault | bus_fault | stopped | no_objects
    duration_s: float | None = None
    r2: float | None = None
    rmse_deg: float | None = None
    r2_per_dof: list[float] | None = None
    rmse_deg_per_dof: list[float] | None = None
    # each DOF only up to where contact stopped it (its own grasping stage; see score_trial)
    r2_to_contact: float | None = None
    rmse_deg_to_contact: float | None = None
    r2_per_dof_to_contact: list[float | None] | None = None
    # R² with the paper's eq. 10 denominator (the spread of F, not of the observed angles)
    r2_eq10: float | None = None
    decision_doc: float | None = None
    decision_time_s: float | None = None
    # how long the grasp went on after the (simulated) wrist had stopped: HOLD - reach end (SIL)
    grasp_after_reach_s: float | None = None
    spacing_m: float | None = None
    layout: str | None = None
    objects: list[dict[str, Any]] = field(default_factory=list)
    frames: int = 0
    grasp_samples: int = 0
    locked_dofs: list[int] = field(default_factory=list)
    # grip force read back over the trial, over the DOFs locked on the object (null: none locked)
    peak_force_n: float | None = None
    force_overshoot_pct: float | None = None  # (peak - grip_target_n) / grip_target_n x 100
    peak_force_n_per_dof: list[float | None] = field(default_factory=lambda: [None] * 6)  # locked DOFs' own peaks
    grip_target_n: float | None = None  # the grasp's grip target (control.grip_force_by_class or force_threshold_n)
    t_start_ns: int = 0
    t_end_ns: int = 0

    def to_dict(self) -> dict[str, Any]:
        d = {k: v for k, v in self.__dict__.items() if not k.startswith("t_")}
        d["trial_time_s"] = round((self.t_end_ns - self.t_start_ns) * 1e-9, 4)
        return d


class ObjectIds:
    """Stable object ids across detector runs (the head camera turns, so positions move).

    A detection of class c takes the id of the known object of class c when there is
    exactly one; among several, the nearest within ``match_m``; otherwise a new id
    (``c``, ``c#2``, ...). ``known`` keeps every object seen in this scene with its latest
    estimate (a missed detection does not make an object vanish).

    One object, several classes: a real detector names an object differently from run to
    run (a small bowl is "bowl" in one run, "orange" or "donut" in the next; docs/sim.md
    "SIL detector stage"), and class-aware NMS may report both for one box. A detection of
    class c with no known object of c within ``match_m`` that lies within ``merge_m`` of a
    known object of another class is that object: its score is added to the object's
    evidence for c, and the object's class is the one with the most evidence, a class in
    ``prefer`` (the gesture library's: what this user grasps) counting ``prefer_weight``
    times its score. The id stays the one it was given first. ``merge_m`` = 0 keeps every
    class apart (the earlier rule).

    The hand in the box: once the wrist (``assign(..., wrist=)``) is within ``guard_m`` of a
    known object, the hand covers part of its box, and the object estimator's centre (the
    nearest cluster of the box's depth) can jump onto the hand, ~0.1 m toward the camera. A
    new estimate that moves such an object by more than ``jump_m`` is not taken: the object
    keeps its position (table objects do not move while the hand approaches them; counted
    in ``held_updates``). ``guard_m`` = 0 takes every estimate."""

    def __init__(self, match_m: float = 0.15, merge_m: float = 0.06, prefer: Sequence[str] = (),
                 prefer_weight: float = 2.0, guard_m: float = 0.40, jump_m: float = 0.04) -> None:
        self.match_m = match_m
        self.guard_m = float(guard_m)
        self.jump_m = float(jump_m)
        self.held_updates = 0
        self.last_held: list[str] = []
        self.merge_m = float(merge_m)
        self.prefer = frozenset(prefer)
        self.prefer_weight = float(prefer_weight)
        self._known: dict[str, SceneObject] = {}
        self._evidence: dict[str, dict[str, float]] = {}
        self.reclassified = 0  # objects whose class changed on evidence (this scene)

    @property
    def known(self) -> list[SceneObject]:
        return list(self._known.values())

    def reset(self) -> None:
        self._known = {}
        self._evidence = {}
        self.reclassified = 0

    def get(self, oid: str | None) -> SceneObject | None:
        return None if oid is None else self._known.get(oid)

    @property
    def table(self) -> dict[str, SceneObject]:
        """The live id -> object table (the pipeline moves tracked objects between detector results)."""
        return self._known

    def class_of(self, oid: str | None) -> str | None:
        if oid is None:
            return None
        o = self._known.get(oid)
        return o.class_name if o is not None else oid

    def evidence(self, oid: str) -> dict[str, float]:
        """Summed (weighted) detector scores per class of one object."""
        return dict(self._evidence.get(oid, {}))

    def _weight(self, cls: str, score: float) -> float:
        return score * (self.prefer_weight if cls in self.prefer else 1.0)

    def _other_class_near(self, cls: str, xyz: np.ndarray) -> SceneObject | None:
        if self.merge_m <= 0.0:
            return None
        best, best_d = None, self.merge_m
        for o in self._known.values():
            if o.class_name == cls:
                continue
            d = float(np.linalg.norm(np.asarray(o.xyz) - xyz))
            if d < best_d:
                best, best_d = o, d
        return best

    def _held(self, obj: SceneObject, xyz: np.ndarray, wrist: np.ndarray | None) -> bool:
        """Whether the new estimate ``xyz`` of ``obj`` is refused (the hand is in its box)."""
        if wrist is None or self.guard_m <= 0.0:
            return False
        old = np.asarray(obj.xyz)
        return bool(np.linalg.norm(old - wrist) < self.guard_m and np.linalg.norm(xyz - old) > self.jump_m)

    def assign(self, found: list[Any], wrist: np.ndarray | None = None) -> list[SceneObject]:
        """Ids for one detector run's objects (``rt.rigs.FoundObject``: class, centre, size,
        box, score; best score first); ``wrist``: the wrist now, in the objects' frame (the
        hand guard), or None."""
        if wrist is not None and not np.all(np.isfinite(wrist)):
            wrist = None
        self.last_held: list[str] = []  # ids whose new estimate this run refused
        out: list[SceneObject] = []
        used: set[str] = set()
        for f in found:
            cls, xyz, size = f[0], np.asarray(f[1], dtype=float), f[2]
            score = float(f[4]) if len(f) > 4 else 1.0
            cands = [o for o in self._known.values() if o.class_name == cls and o.id not in used]
            best = None
            if len(cands) == 1 and sum(1 for g in found if g[0] == cls) == 1:
                best = cands[0]
            elif cands:
                d = [float(np.linalg.norm(np.asarray(o.xyz) - xyz)) for o in cands]
                i = int(np.argmin(d))
                best = cands[i] if d[i] < self.match_m else None
            if best is None:
                near = self._other_class_near(cls, xyz)
                if near is not None:
                    ev = self._evidence.setdefault(near.id, {})
                    ev[cls] = ev.get(cls, 0.0) + self._weight(cls, score)
                    if near.id in used:
                        continue  # the same box named twice in one run: the evidence is all it adds
                    best = near
            if best is not None:
                oid = best.id
            else:
                taken = set(self._known) | used
                oid, n = cls, 2
                while oid in taken:
                    oid, n = f"{cls}#{n}", n + 1
            used.add(oid)
            ev = self._evidence.setdefault(oid, {})
            if best is None or best.class_name == cls:
                ev[cls] = ev.get(cls, 0.0) + self._weight(cls, score)
            name = max(ev, key=lambda c: ev[c]) if ev else cls
            if best is not None and name != best.class_name:
                self.reclassified += 1
            if best is not None and self._held(best, xyz, wrist):
                self.held_updates += 1
                self.last_held.append(oid)
                xyz, size = np.asarray(best.xyz), best.size if best.size is not None else size
            obj = SceneObject(oid, name, tuple(float(v) for v in xyz), tuple(float(v) for v in size))
            self._known[oid] = obj
            out.append(obj)
        return out


class Trace:
    """Per-trial telemetry, preallocated (one row per frame)."""

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self.t_s = np.zeros(capacity)
        self.state = np.zeros(capacity, dtype=np.int8)
        self.d_m = np.full(capacity, np.nan)
        self.target = np.full((capacity, 6), np.nan)  # F(D) (rad) while GRASPING
        self.actual = np.full((capacity, 6), np.nan)  # read back over the bus (rad)
        self.fb_age_s = np.full(capacity, np.nan)
        self.locked = np.zeros((capacity, 6), dtype=np.bool_)  # DOF stopped by contact (GRASPING)
        self.running: list[str | None] = [None] * capacity
        self.n = 0

    def reset(self) -> None:
        self.n = 0
        self.d_m[:] = np.nan
        self.target[:] = np.nan
        self.actual[:] = np.nan
        self.locked[:] = False


def fault_reason(fb: Any) -> str:
    """'hand fault: dof 4 over_current (31 C)' from a HandFeedback."""
    from firmware_bridge.registers import error_names

    parts = [f"dof {j} {'+'.join(error_names(int(fb.errors[j])))} ({fb.temp_c[j]:.0f} C)"
             for j in np.flatnonzero(fb.errors)]
    return "hand fault: " + ", ".join(parts)


def metric_per_dof(obs: np.ndarray, tgt: np.ndarray, window: np.ndarray,
                   min_samples: int = 3) -> tuple[float | None, float | None, list[float | None], list[float | None]]:
    """Mean R², mean RMSE (deg) and the per-DOF lists over the DOFs with ``min_samples`` or
    more samples in their ``window`` (a DOF stopped by contact at once has none: null)."""
    from rt.metrics import anthropomorphism

    ok = window.sum(axis=0) >= min_samples
    r2: list[float | None] = [None] * obs.shape[1]
    e: list[float | None] = [None] * obs.shape[1]
    if not ok.any():
        return None, None, r2, e
    a = anthropomorphism(obs[:, ok], tgt[:, ok], window[:, ok])
    for k, j in enumerate(np.flatnonzero(ok)):
        r2[j] = round(float(a.r2_per_dof[k]), 4)
        e[j] = round(math.degrees(float(a.rmse_per_dof[k])), 4)
    return round(float(a.r2), 4), round(math.degrees(a.rmse), 4), r2, e


def score_trial(tr: TrialRecord, t: Trace, trace: TrialTrace) -> None:
    """R², RMSE (overall, per DOF, per DOF up to contact) of the read-back angles against
    F(D) over the trial's GRASPING frames, into ``tr``; the angle plot's rows into ``trace``."""
    from rt.metrics import anthropomorphism, r2_eq10_mean

    n = t.n
    rows = np.flatnonzero(np.isfinite(t.d_m[:n]) & np.all(np.isfinite(t.actual[:n]), axis=1))
    tr.grasp_samples = int(rows.size)
    if rows.size < 3:
        return
    # R² and RMSE do not change under a common shift per DOF; shifting by the first
    # observed value makes a constant observed DOF exactly 0 (no round-off spread)
    obs = t.actual[rows] - t.actual[rows[0]]
    tgt = t.target[rows] - t.actual[rows[0]]
    a = anthropomorphism(obs, tgt)  # the paper's metric: every GRASPING frame, all DOFs
    tr.r2 = round(float(a.r2), 4)
    tr.rmse_deg = round(math.degrees(a.rmse), 4)
    tr.r2_per_dof = [round(float(x), 4) for x in a.r2_per_dof]
    tr.rmse_deg_per_dof = [round(math.degrees(float(x)), 4) for x in a.rmse_per_dof]
    tr.r2_eq10 = round(r2_eq10_mean(obs, tgt), 4)
    # beside it: each DOF only up to where contact stopped that finger (from there the
    # object, not F(D), sets its angle), which one early-stopped DOF cannot swamp
    tr.r2_to_contact, tr.rmse_deg_to_contact, tr.r2_per_dof_to_contact, _ = metric_per_dof(obs, tgt, ~t.locked[rows])
    d = t.d_m[rows]
    span = d[0] - d.min()
    trace.doc_pct = (d[0] - d) / span * 100.0 if span > 0 else np.zeros_like(d)
    trace.target_deg = np.degrees(t.target[rows])
    trace.actual_deg = np.degrees(t.actual[rows])


class TrialFlow:
    """The phases of the pipeline's current trial (see the module docstring)."""

    def __init__(self, pipe: Pipeline) -> None:
        self.p = pipe
        self.record: TrialRecord | None = None
        self.scene: Any = None  # rt.rigs.TrialScene where the rig has ground truth
        self.phase = "idle"
        self.phase_since_ns = 0
        self.last_trace: TrialTrace | None = None
        self._t_move_ns: int | None = None
        self._t0_wrist: np.ndarray | None = None
        self._commit_frame_t: float | None = None
        self._commit_frame_ns: int | None = None
        self._hold_ns: int | None = None
        self._grasp_pending = False  # grasp_done seen, success not judged yet (world busy)

    # ------------------------------------------------------------------ start and end
    def begin(self, index: int) -> TrialRecord:
        p = self.p
        with p.rig.lock:
            scene = p.rig.new_scene(index)
            if p.head is not None:
                p.head.reset()  # re-anchored from the first frame read after this (under the lock)
            p.min_seq = p.grabber.first_seq_after_now() - 1  # frames of the old scene are refused
        self.scene = scene
        tr = TrialRecord(index=index)
        if scene is not None:
            tr.object = scene.intended
            tr.intended = scene.intended
            tr.spacing_m = scene.spacing_m
            tr.layout = scene.layout
            tr.objects = list(scene.objects)
        tr.t_start_ns = p.clock.now_ns()
        self.record = tr
        p.new_scene()
        self.phase = "wait_objects"
        self.phase_since_ns = tr.t_start_ns
        self._t_move_ns = None
        self._t0_wrist = None
        self._commit_frame_t = None
        self._commit_frame_ns = None
        self._hold_ns = None
        self._grasp_pending = False
        p.monitor.rearm(tr.t_start_ns)
        if p.listeners:
            p.listeners.on_trial_begin(p, tr)
        return tr

    def set_phase(self, phase: str, **detail: Any) -> None:
        self.phase = phase
        self.phase_since_ns = self.p.clock.now_ns()
        self.p.events.log(self.phase_since_ns, f"trial.{phase}", self.p.loop.frames,
                          trial=self.record.index if self.record else -1, **detail)

    def end(self, ctx: Any, outcome: str) -> None:
        tr = self.record
        if tr is not None and tr.outcome == "running":
            tr.outcome = outcome
        self.phase = "done"
        ctx.stop = True

    # ------------------------------------------------------------------ what the stages tell it
    def wrist_seen(self, wrist: np.ndarray, frame_ns: int) -> None:
        """A tracked wrist during the reach: the grasp's duration starts when it has moved 2 cm."""
        if self._t0_wrist is None:
            self._t0_wrist = wrist.copy()
        elif self._t_move_ns is None and float(np.linalg.norm(wrist - self._t0_wrist)) > 0.02:
            self._t_move_ns = frame_ns

    def control_event(self, ev: Any) -> None:
        tr = self.record
        if tr is None:
            return
        p = self.p
        if ev.kind == "state" and ev.detail.get("new") == "GRASPING":
            target = ev.detail.get("target")
            tr.decided = p.ids.class_of(target)
            obj = p.ids.get(target)
            tr.intent_correct = None if obj is None else p.rig.is_intended(p.tframe.to_camera(obj.xyz), p.frame_ns)
            self._commit_frame_t = p.frame_time_s()
            self._commit_frame_ns = p.frame_ns
            if self.scene is None and tr.object is None:
                tr.object = tr.decided
        elif ev.kind == "state" and ev.detail.get("new") == "HOLD":
            self._hold_ns = p.clock.now_ns()
        elif ev.kind == "grasp_done" and self.phase == "reach":
            self._grasp_done()
        elif ev.kind == "released" and self.phase == "release":
            self.set_phase("released")

    def _grasp_done(self) -> None:
        tr = self.record
        assert tr is not None
        p = self.p
        self._grasp_pending = False
        tr.locked_dofs = [int(j) for j in np.flatnonzero(p.controller.locked)]
        target = getattr(p.controller, "grip_target_n", None)
        tr.grip_target_n = None if target is None else round(float(target), 3)
        verdict = p.rig.judge_grasp(tr, p.fb)
        if verdict is None:  # the rig cannot judge without waiting: next frame
            self._grasp_pending = True
            return
        tr.success = verdict.success
        tr.success_reason = verdict.reason
        tr.outcome = "grasp_done"
        end = self._hold_ns if self._hold_ns is not None else p.clock.now_ns()
        start = self._t_move_ns if self._t_move_ns is not None else tr.t_start_ns
        tr.duration_s = round((end - start) * 1e-9, 4)
        reach_end = p.rig.reach_end_ns()
        if reach_end is not None:
            tr.grasp_after_reach_s = round((end - reach_end) * 1e-9, 4)
        self.set_phase("grasped", success=tr.success)

    # ------------------------------------------------------------------ the trial stage
    def step(self, ctx: Any) -> None:
        """Once per frame (the ``trial`` stage): advance the phases; end the trial."""
        tr = self.record
        if tr is None:
            return
        p = self.p
        if self._grasp_pending and self.phase == "reach":
            self._grasp_done()
        tr.frames += 1
        now = p.clock.now_ns()
        in_phase = (now - self.phase_since_ns) * 1e-9
        in_trial = (now - tr.t_start_ns) * 1e-9
        ground_truth = self.scene is not None
        if tr.outcome == "safe_stop":
            self.end(ctx, "safe_stop")
        elif p.cmd_state == "SAFE" and self.phase in ("wait_objects", "reach", "grasped", "release"):
            # the hand faulted (bus fault, or an error latched in the hand): the controller
            # holds the open pose; the trial ends here and the session recovers the hand
            fb = p.fb
            cause = "hand_fault" if fb.hand_fault else "bus_fault"
            if tr.outcome == "running":
                tr.outcome = cause
                tr.success = False
                tr.success_reason = fault_reason(fb) if fb.hand_fault else "hand bus fault"
            self.end(ctx, tr.outcome)
        elif self.phase == "wait_objects" and in_phase > 5.0:
            self.end(ctx, "no_objects")
        elif self.phase == "reach" and in_trial > p.rig.trial_limit_s(p.opts.max_trial_s):
            tr.outcome = "timeout"
            tr.success = False if ground_truth else None
            tr.success_reason = f"no grasp_done within {p.rig.trial_limit_s(p.opts.max_trial_s):.1f} s (state {p.cmd_state})"
            p.controller.request_release()
            self.set_phase("release")
        elif self.phase == "grasped":
            # the simulated user lets go at once; a real one holds the object a while
            if ground_truth or in_phase >= p.opts.real_release_after_s:
                p.controller.request_release()
                self.set_phase("release")
        elif self.phase == "release" and in_phase > p.opts.release_timeout_s:
            self.end(ctx, tr.outcome if tr.outcome != "running" else "released")
        elif self.phase == "released":
            self.end(ctx, tr.outcome if tr.outcome != "running" else "released")

    # ------------------------------------------------------------------ metrics
    def finish(self) -> TrialRecord:
        tr = self.record
        assert tr is not None
        p = self.p
        tr.t_end_ns = p.clock.now_ns()
        if tr.outcome == "running":
            tr.outcome = "stopped"
        if tr.success is None and self.scene is not None:
            tr.success = False
            tr.success_reason = tr.success_reason or tr.outcome
        t = p.trace
        n = t.n
        trace = TrialTrace(label=f"trial {tr.index}", intended=tr.intended, committed=tr.decided)
        score_trial(tr, t, trace)
        if tr.locked_dofs:
            from rt.control.grip import grip_force_stats

            ts, _, forces = p.hand_io.readbacks(since_ns=tr.t_start_ns)
            locked = np.zeros(6, dtype=bool)
            locked[tr.locked_dofs] = True
            target = tr.grip_target_n if tr.grip_target_n is not None else float(p.cfg.control.force_threshold_n)
            g = grip_force_stats(forces[ts <= tr.t_end_ns], locked, target)
            tr.peak_force_n, tr.force_overshoot_pct = g["peak_force_n"], g["force_overshoot_pct"]
            tr.peak_force_n_per_dof = g["peak_force_n_per_dof"]
        if self._commit_frame_t is not None and n:
            tr.decision_time_s = round(self._commit_frame_t - t.t_s[0], 4)
            # DoC at the decision (paper eq. 16), from the rig's ground truth where it has one
            tr.decision_doc = p.rig.decision_doc(self._commit_frame_ns)
        t0 = t.t_s[0] if n else 0.0
        trace.intent_t_s = t.t_s[:n] - t0
        trace.intent_running = [p.ids.class_of(x) for x in t.running[:n]]
        if self._commit_frame_t is not None:
            trace.committed_t_s = self._commit_frame_t - t0
        self.last_trace = trace
        return tr
