"""Static-MC in a session: the paper's no-vision baseline (Discussion V.A) driven by a user.

The paper's subjects select a predefined static gesture per object and trigger opening and
closing with myoelectric signals; the hand moves at one constant speed. Here the user's
selection and trigger come from ``user`` (``UserInput``: the SIL rig's simulated user, who
knows the object they reach for and triggers the close when the wrist has arrived); the
static gesture of an object is the final pose of its gesture function, F(d_min), from the
library (the grasp the demonstrations end in). Sequence: the hand opens at constant speed as
the reach starts, holds open during the approach, closes at constant speed on the trigger
(a DOF whose force reaches control.force_threshold_n stops there), holds, and opens again on
release.

For the session this looks like the grasp controller (``rt.control.grasp``): the state
``GRASPING`` runs from the selection until the hold (so the report's R² / RMSE compare the
hand's angles with the human F(D) over the whole grasping process, as the paper scores
Static-MC), then ``HOLD``, ``grasp_done`` after control.hold_s, ``RELEASE`` and ``released``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from rt.control.feedback import Command, ControlEvent
from rt.control.static_mc import StaticMcController
from rt.intent.base import SceneObject


@dataclass(frozen=True)
class UserInput:
    """What the user tells a myoelectric controller: the selected object's class, whether
    the close is triggered now."""

    selected_class: str | None
    close: bool


class StaticMcSession:
    name = "static-mc"

    def __init__(self, cfg_control: Any, library: Any, angle_map: Any, events: Any = None) -> None:
        self.inner = StaticMcController(cfg_control, angle_map, events)
        self.library = library
        self.limits = self.inner.limits
        self.open_pose = self.inner.open_pose
        self.semi_fist = self.open_pose  # no intent stage: the hand is opened for the approach
        self.hold_s = float(cfg_control.hold_s)
        self.event_log = events
        self.user: UserInput | None = None
        self.reset([])

    def reset(self, objects: Sequence[SceneObject]) -> None:
        self.inner.reset()
        self._objects = {o.id: o for o in objects}
        self.state = "INTENT"
        self.target_id: str | None = None
        self.target_obj: SceneObject | None = None
        self.function: Any = None
        self.d_m: float | None = None
        self._hold_since: float | None = None
        self._done_reported = False
        self._release = False
        self._triggered = False

    def update_objects(self, objects: Sequence[SceneObject], now: float | None = None) -> None:
        self._objects = {o.id: o for o in objects}
        if self.target_id in self._objects:
            self.target_obj = self._objects[self.target_id]

    def request_release(self) -> None:
        self._release = True

    @property
    def locked(self) -> np.ndarray:
        return self.inner.locked

    def locked_into(self, out: np.ndarray) -> np.ndarray:
        out[:] = self.inner._locked
        return out

    def _event(self, events: list[ControlEvent], now: float, kind: str, **detail: Any) -> None:
        events.append(ControlEvent(now, kind, detail))
        if self.event_log is not None:
            self.event_log.log(int(now * 1e9), f"control.{kind}", **detail)

    def _enter(self, events: list[ControlEvent], now: float, state: str, **detail: Any) -> None:
        self._event(events, now, "state", old=self.state, new=state, **detail)
        self.state = state

    def _select(self, events: list[ControlEvent], now: float, cls: str) -> None:
        obj = next((o for o in self._objects.values() if o.class_name == cls), None)
        if obj is None:
            return
        res = self.library.lookup(obj.class_name, size_m=None if obj.size is None else np.asarray(obj.size))
        self.function = res.entry.function
        self.target_id, self.target_obj = obj.id, obj
        # the object's static gesture: where its human gesture function ends
        self.limits.clip_into(np.asarray(self.function.evaluate(self.function.d_min)), self.inner.grasp)
        self._enter(events, now, "GRASPING", target=obj.id, class_name=obj.class_name, entry=res.entry.class_name,
                    controller="static-mc")

    def step(self, now: float, wrist_xyz: Any, frame_time: float | None, estimate: Any, feedback: Any) -> Command:
        events: list[ControlEvent] = []
        user = self.user
        if self.state == "INTENT" and user is not None and user.selected_class is not None:
            self._select(events, now, user.selected_class)
        if self.state == "GRASPING" and user is not None and user.close and not self._triggered:
            self._triggered = True
            self.inner.trigger_close()
        if self._release and self.state in ("GRASPING", "HOLD"):
            self.inner.trigger_open()
            self._enter(events, now, "RELEASE")
        self._release = False
        if self.target_obj is not None and wrist_xyz is not None:
            self.d_m = math.dist(tuple(float(v) for v in wrist_xyz), self.target_obj.xyz)
        cmd = self.inner.step(now, wrist_xyz, frame_time, None, feedback)
        for ev in cmd.events:
            events.append(ev)
            if ev.kind != "state":
                continue
            new = ev.detail.get("new")
            if new == "HOLD" and self.state == "GRASPING":
                self._enter(events, now, "HOLD")
                self._hold_since = now
            elif new == "IDLE" and self.state == "RELEASE":
                self._event(events, now, "released")
            elif new == "SAFE":
                self._enter(events, now, "SAFE")
        if self.state == "HOLD" and not self._done_reported and now - (self._hold_since or now) >= self.hold_s:
            self._event(events, now, "grasp_done", locked=self.inner.locked.tolist())
            self._done_reported = True
        return Command(cmd.angles_rad, self.state, events)
