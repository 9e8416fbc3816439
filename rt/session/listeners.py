"""Listeners of the pipeline: recorders, live viewers, shadow estimators (python-can's
``Notifier`` listeners are the model). A listener is told what the pipeline saw and decided;
it is never a stage: every hook runs on the loop thread and must return at once (a
recorder copies into a bounded queue and counts what it drops, it never blocks a frame).

Hooks, in the order they come (all optional: subclass ``PipelineListener``):

- ``on_session_start(pipe)`` once the pipeline is built, before the first trial;
- ``on_trial_begin(pipe, record)`` a trial's table is set up (``TrialRecord``);
- ``on_objects(pipe, objects, reset)`` the objects the estimator works with (``reset``: a
  new estimate starts on them; else an update of their positions);
- ``on_detections(pipe, result)`` a new detector result (``rt.runtime.workers.DetectorResult``,
  its ``value`` the rig's ``FoundObject`` list: class, centre, size, box, score);
- ``on_frame(pipe, snap)`` after every frame's stages (``FrameSnapshot``, reused: copy what
  you keep);
- ``on_event(event)`` every event the session logs (``rt.runtime.events.Event``);
- ``on_trial_end(pipe, record)`` the trial is scored (its final ``TrialRecord``);
- ``on_session_end(pipe)`` after the last trial (flush, close).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class FrameSnapshot:
    """One frame as the pipeline saw and decided it (loop-clock ns, SI units)."""

    frame: int = 0  # loop frame number
    t_ns: int = 0  # loop clock at the end of the frame's stages
    have_frame: bool = False
    frame_seq: int = -1  # ring sequence number of the camera frame
    frame_time_ns: int = 0  # its capture time
    wrist: np.ndarray = field(default_factory=lambda: np.zeros(3))
    wrist_ok: bool = False
    estimate: Any = None  # the estimator's IntentEstimate (updated in place)
    state: str = "INTENT"  # controller state
    command: np.ndarray = field(default_factory=lambda: np.full(6, np.nan))  # commanded angles (rad), NaN: none
    angles: np.ndarray = field(default_factory=lambda: np.full(6, np.nan))  # read back (rad)
    forces: np.ndarray = field(default_factory=lambda: np.zeros(6))  # read back (N)
    d_m: float = float("nan")  # hand-object distance D of the committed target
    target_id: str | None = None  # committed target
    target_class: str | None = None
    phase: str = "idle"  # trial phase


class PipelineListener:
    """No-op hooks (module docstring); override what you need. ``reads_frames``: whether the
    listener reads whole camera frames (from ``pipe.ring``: a recorder, a viewer); a listener
    that does not sets it False, so a ``--fast`` SIL may render only what the pipeline reads."""

    reads_frames = True

    def on_session_start(self, pipe: Any) -> None:
        return None

    def on_trial_begin(self, pipe: Any, record: Any) -> None:
        return None

    def on_objects(self, pipe: Any, objects: list, reset: bool) -> None:
        return None

    def on_detections(self, pipe: Any, result: Any) -> None:
        return None

    def on_frame(self, pipe: Any, snap: FrameSnapshot) -> None:
        return None

    def on_event(self, event: Any) -> None:
        return None

    def on_trial_end(self, pipe: Any, record: Any) -> None:
        return None

    def on_session_end(self, pipe: Any) -> None:
        return None


class Listeners(PipelineListener):
    """Fans every hook out to the listeners in order; a listener that raises is removed and
    the failure logged once (``listener.error``), so it cannot stop the session."""

    def __init__(self, listeners: list[PipelineListener] | None = None, events: Any = None) -> None:
        self.items: list[PipelineListener] = list(listeners or [])
        self.events = events
        self.failed: list[str] = []

    def __bool__(self) -> bool:
        return bool(self.items)

    def _call(self, name: str, *args: Any) -> None:
        for item in list(self.items):
            try:
                getattr(item, name)(*args)
            except Exception as exc:  # noqa: BLE001 - a listener never stops the session
                self.items.remove(item)
                self.failed.append(f"{type(item).__name__}.{name}: {type(exc).__name__}: {exc}")
                if self.events is not None and name != "on_event":
                    self.events.log(0, "listener.error", listener=type(item).__name__, hook=name,
                                    error=f"{type(exc).__name__}: {exc}")

    def on_session_start(self, pipe: Any) -> None:
        self._call("on_session_start", pipe)

    def on_trial_begin(self, pipe: Any, record: Any) -> None:
        self._call("on_trial_begin", pipe, record)

    def on_objects(self, pipe: Any, objects: list, reset: bool) -> None:
        self._call("on_objects", pipe, objects, reset)

    def on_detections(self, pipe: Any, result: Any) -> None:
        self._call("on_detections", pipe, result)

    def on_frame(self, pipe: Any, snap: FrameSnapshot) -> None:
        self._call("on_frame", pipe, snap)

    def on_event(self, event: Any) -> None:
        self._call("on_event", event)

    def on_trial_end(self, pipe: Any, record: Any) -> None:
        self._call("on_trial_end", pipe, record)

    def on_session_end(self, pipe: Any) -> None:
        self._call("on_session_end", pipe)
