"""Pipeline listeners: every hook comes in order with what the pipeline saw and decided; a
listener that raises is dropped and the session goes on; without listeners there is no
``notify`` stage."""

from __future__ import annotations

import numpy as np

from rt.config import load_config
from rt.session import RunOptions, Session
from rt.session.listeners import PipelineListener


class Tape(PipelineListener):
    def __init__(self) -> None:
        self.calls: list[str] = []
        self.frames = 0
        self.wrists: list[np.ndarray] = []
        self.detections = 0
        self.boxes: list[tuple] = []
        self.event_kinds: set[str] = set()
        self.records: list = []

    def on_session_start(self, pipe):
        self.calls.append("session_start")

    def on_trial_begin(self, pipe, record):
        self.calls.append(f"trial_begin {record.index}")

    def on_objects(self, pipe, objects, reset):
        if reset:
            self.calls.append(f"objects {len(objects)}")

    def on_detections(self, pipe, result):
        self.detections += 1
        self.boxes += [f.box for f in result.value]

    def on_frame(self, pipe, snap):
        self.frames += 1
        if snap.wrist_ok:
            self.wrists.append(snap.wrist.copy())

    def on_event(self, event):
        self.event_kinds.add(event.kind)

    def on_trial_end(self, pipe, record):
        self.calls.append(f"trial_end {record.index} {record.outcome}")
        self.records.append(record)

    def on_session_end(self, pipe):
        self.calls.append("session_end")


class Broken(PipelineListener):
    def on_frame(self, pipe, snap):
        raise RuntimeError("disk full")


def _session(listeners):
    cfg = load_config(None, overrides={"sim": {"detector_model": "geometric"}})  # every object detected
    s = Session(cfg, RunOptions(sim=True, fast=True, trials=1, seed=3, progress=False),
                listeners=listeners)
    return s, s.run()


def test_hooks_come_in_order_with_the_pipelines_view():
    tape = Tape()
    s, r = _session([tape, Broken()])
    assert tape.calls[0] == "session_start" and tape.calls[1] == "trial_begin 0"
    # the estimate starts on the table the detector found (restarted when a missed object appears)
    resets = [c for c in tape.calls if c.startswith("objects")]
    assert tape.calls[2] == resets[0] and resets[-1] == "objects 3"
    assert tape.calls[-2:] == [f"trial_end 0 {r['trials'][0]['outcome']}", "session_end"]
    assert tape.frames == r["latency"]["frames"]  # one snapshot per frame
    assert len(tape.wrists) > 30 and np.all(np.isfinite(tape.wrists))
    assert tape.detections >= 3 and all(b[0] < b[2] and b[1] < b[3] for b in tape.boxes)
    assert {"trial.reach", "trial.grasped", "listener.error"} <= tape.event_kinds
    assert tape.records[0].decided == r["trials"][0]["decided"]
    # the broken listener was dropped on its first frame; the session ran to its end
    assert s.pipe.listeners.failed == ["Broken.on_frame: RuntimeError: disk full"]
    assert r["trials"][0]["outcome"] == "grasp_done"
    assert "notify" in r["latency"]["per_stage"]


def test_without_listeners_there_is_no_notify_stage():
    _, r = _session(None)
    assert "notify" not in r["latency"]["per_stage"]
