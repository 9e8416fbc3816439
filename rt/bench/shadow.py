"""Shadow estimators: intent baselines run beside the session's own estimator on exactly what
it sees (the tracked wrist of every frame, the detected objects), as a pipeline listener.

In the SIL the simulated user's arm does not react to the hand, so an estimator's decision
on a trial does not depend on which estimator drives the fingers: running the baselines as
shadows of one closed-loop trial is a paired comparison on the same reach, the same frames
and the same detections. The shadows never command anything."""

from __future__ import annotations

from typing import Any

from rt.intent import make_estimator
from rt.session.listeners import PipelineListener


class ShadowIntent(PipelineListener):
    """Per trial, per method: the class it committed to, whether that object is the intended
    one (by identity: ``rig.is_intended``), and at which DoC along the true wrist path
    (``rig.decision_doc``)."""

    reads_frames = False  # only the snapshot's wrist and the detections: the SIL may render just what the pipeline reads

    def __init__(self, cfg_intent: Any, methods: list[str]) -> None:
        self.methods = list(methods)
        self.estimators = {m: make_estimator(m, cfg_intent) for m in self.methods}
        self._commit: dict[str, tuple[str | None, int, bool | None] | None] = {}
        self.results: list[dict[str, Any]] = []  # one per finished trial

    def _reset(self, objects: list) -> None:
        for est in self.estimators.values():
            est.reset(objects)
            if hasattr(est, "objects_confirmed"):
                est.objects_confirmed = False

    def on_trial_begin(self, pipe: Any, record: Any) -> None:
        self._reset([])
        self._commit = {m: None for m in self.methods}

    def on_objects(self, pipe: Any, objects: list, reset: bool) -> None:
        history = pipe.wrist_history() if reset and hasattr(pipe, "replays") and pipe.replays() else None
        if reset and history is not None and len(history):
            # an object found mid-reach: every method replays the path so far, as the pipeline's
            # estimator does (a paired comparison on the same table)
            from rt.session.wrist_path import replay

            for m, est in self.estimators.items():
                e = replay(est, objects, history)
                self._note_commit(pipe, m, e, int(round(float(history[-1, 0]) * 1e9)))
        elif reset:
            self._reset(objects)
        else:  # as the pipeline does: the estimators see the table again (head-turn compensation),
            for est in self.estimators.values():  # a second detector result that agrees confirms it
                update = getattr(est, "update_objects", None)
                if update is not None:
                    update(objects)
                if hasattr(est, "objects_confirmed"):
                    est.objects_confirmed = True

    def on_frame(self, pipe: Any, snap: Any) -> None:
        if snap.phase != "reach" or not snap.wrist_ok:
            return
        t = snap.frame_time_ns * 1e-9
        for m, est in self.estimators.items():
            self._note_commit(pipe, m, est.update(t, snap.wrist), snap.frame_time_ns)

    def _note_commit(self, pipe: Any, m: str, e: Any, frame_time_ns: int) -> None:
        if e is not None and e.committed is not None and self._commit[m] is None:
            obj = pipe.ids.get(e.committed)
            correct = None if obj is None else pipe.rig.is_intended(pipe.tframe.to_camera(obj.xyz), frame_time_ns)
            self._commit[m] = (pipe.ids.class_of(e.committed), frame_time_ns, correct)

    def on_trial_end(self, pipe: Any, record: Any) -> None:
        out: dict[str, Any] = {}
        for m in self.methods:
            c = self._commit[m]
            out[m] = {"decided": None if c is None else c[0], "correct": False if c is None else bool(c[2]),
                      "decision_doc": None if c is None else pipe.rig.decision_doc(c[1])}
        self.results.append(out)
