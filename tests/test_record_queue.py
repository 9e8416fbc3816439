"""The recorder's bounded queue: a writer that is stuck never holds up a frame; what does not
fit is dropped and counted (per kind, and in report.json's recording section), and what was
queued is written once the writer goes on."""

from __future__ import annotations

import threading

import pytest

from rt.camera.mcap_format import McapOut
from rt.config import load_config
from rt.record.mcap_recorder import McapRecorder
from rt.record.queued import QueuedListener
from rt.session import RunOptions, Session
from rt.session.listeners import PipelineListener

pytest.importorskip("mcap", reason="mcap is a project dependency (pyproject.toml); CI installs it")


def test_put_drops_and_counts_when_full():
    q = QueuedListener(queue_items=3)  # no worker thread: nothing drains
    assert [q.put("frame", i) for i in range(3)] == [True] * 3
    assert q.put("frame", 3) is False and q.put("event", 4) is False
    assert q.dropped == {"frame": 1, "event": 1} and q.dropped_total == 2 and q.queued == 3
    q.close()
    assert q.put("event", 5) is False and q.after_close == 1 and q.dropped_total == 2  # after the end: not a drop
    with pytest.raises(ValueError):
        QueuedListener(queue_items=0)


class StuckOut(McapOut):
    """A real MCAP file whose writes block until ``go`` is set (a slow disk)."""

    def __init__(self, path):
        super().__init__(path)
        self.go = threading.Event()
        self.entered = threading.Event()
        self.writes = 0

    def write(self, topic, data, log_ns, publish_ns=None):
        self.entered.set()
        self.go.wait()
        self.writes += 1
        return super().write(topic, data, log_ns, publish_ns)


class CountingRecorder(McapRecorder):
    """Counts what the hooks offered and what the queue took, per kind."""

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.offered: dict[str, int] = {}
        self.taken: dict[str, int] = {}

    def put(self, kind, item):
        if self._closed:  # the session's shutdown events, after on_session_end: counted apart
            return super().put(kind, item)
        self.offered[kind] = self.offered.get(kind, 0) + 1
        ok = super().put(kind, item)
        if ok:
            self.taken[kind] = self.taken.get(kind, 0) + 1
        return ok


class Releaser(PipelineListener):
    """Lets the stuck writer go at the session's end, after noting how far it had got."""

    def __init__(self, out):
        self.out = out
        self.writes_during_session = None

    def on_session_end(self, pipe):
        self.writes_during_session = self.out.writes
        self.out.go.set()


def test_a_stuck_writer_never_blocks_the_session(tmp_path):
    path = tmp_path / "slow.mcap"
    out = StuckOut(path)
    rec = CountingRecorder(path, out=out, queue_items=16)
    rel = Releaser(out)  # before the recorder: its on_session_end releases the writer first
    cfg = load_config(None, overrides={"sim": {"detector_model": "geometric"}})  # every object detected
    s = Session(cfg, RunOptions(sim=True, fast=True, trials=1, seed=3, progress=False), listeners=[rel, rec])
    r = s.run()
    assert out.entered.is_set() and rel.writes_during_session == 0  # stuck in its first write all session
    assert r["trials"][0]["outcome"] == "grasp_done"  # the session ran to its end regardless
    assert rec.offered["frame"] == r["latency"]["frames"]  # one item per frame was offered...
    sec = r["recording"]
    # ... but the worker, stuck in start(), took nothing: the queue held exactly 16 items
    assert sum(rec.taken.values()) == rec.queued == 16 and sec["queue"]["max_depth"] == 16
    for kind, n in rec.offered.items():  # the rest were dropped and counted, per kind
        assert sec["dropped_by_kind"].get(kind, 0) == n - rec.taken.get(kind, 0)
    assert sec["dropped"] == sum(rec.offered.values()) - 16 > 100
    # once released, what was queued is in a valid file
    assert sec["finished"] is True and sec["messages_by_channel"]["/control"] == rec.taken.get("frame", 0)
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        summary = make_reader(fh, validate_crcs=True).get_summary()
    counts = {summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()}
    assert counts == {t: n for t, n in sec["messages_by_channel"].items() if n}
