"""A small thread-safe event log for the runtime (degrade steps, bus faults, phase changes).

Events are rare by design (not per frame); the log is bounded so neither a fault storm nor
a session of hours grows memory without limit: it keeps the first ``capacity // 2`` events
(start-up) and the last ``capacity - capacity // 2`` (a ring: the latest faults), counts
every event per kind, and counts the ones it no longer holds (``dropped``).

With a ``sink`` file every event is also kept until ``flush()`` writes it there as one JSON
line (the session flushes between trials and at the end, off the deadline): the full log
of a long session is on disk while memory holds only the bounded log and one trial's
events (at most ``max_pending``; beyond that they are counted in ``sink_dropped``).
"""

from __future__ import annotations

import json
import sys
import threading
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, TextIO

from rt.errors import ProsthandError


def open_log_file(path: Path, what: str) -> IO[str]:
    """``path`` opened for writing (its folder made): a session's log, checked before the
    session starts; ``ProsthandError`` naming ``what`` and the cause when it cannot be."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        return path.open("w", encoding="utf-8")
    except OSError as exc:
        raise ProsthandError(f"{what}: cannot write {path.name} ({exc.strerror or exc})") from exc


@dataclass(frozen=True)
class Event:
    t_ns: int
    kind: str
    frame: int = -1
    detail: dict[str, Any] = field(default_factory=dict)

    def to_dict(self, t0_ns: int = 0) -> dict[str, Any]:
        out: dict[str, Any] = {"t_s": round((self.t_ns - t0_ns) * 1e-9, 6), "kind": self.kind}
        if self.frame >= 0:
            out["frame"] = self.frame
        out.update(self.detail)
        return out


class EventLog:
    """Bounded (first and last events), thread-safe; optionally echoes each event to a stream."""

    def __init__(self, capacity: int = 1000, echo: TextIO | None = None, sink: Path | None = None,
                 max_pending: int = 10_000) -> None:
        self.capacity = max(2, int(capacity))
        self.dropped = 0
        self._head: list[Event] = []
        self._head_cap = self.capacity // 2
        self._tail: deque[Event] = deque(maxlen=self.capacity - self._head_cap)
        self._counts: dict[str, int] = {}
        self._lock = threading.Lock()
        self._echo = echo
        self.sink = sink
        self.sink_dropped = 0
        self.sink_errors = 0
        self._max_pending = int(max_pending)
        self._pending: list[Event] = []
        self._sink_fh: IO[str] | None = None
        # called with every event after it is logged, from the logging thread (a pipeline
        # listener's ``on_event``): must return at once and be thread-safe
        self.tap: Any = None
        if sink is not None:
            self._sink_fh = open_log_file(sink, f"event log {sink}")

    def log(self, t_ns: int, kind: str, frame: int = -1, **detail: Any) -> None:
        event = Event(int(t_ns), kind, int(frame), detail)
        with self._lock:
            self._counts[kind] = self._counts.get(kind, 0) + 1
            if len(self._head) < self._head_cap:
                self._head.append(event)
            else:
                if len(self._tail) == self._tail.maxlen:
                    self.dropped += 1
                self._tail.append(event)
            if self._sink_fh is not None:
                if len(self._pending) < self._max_pending:
                    self._pending.append(event)
                else:
                    self.sink_dropped += 1
        if self.tap is not None:
            self.tap(event)
        if self._echo is not None:
            extra = " ".join(f"{k}={v}" for k, v in detail.items())
            print(f"event {kind} frame={frame} {extra}".rstrip(), file=self._echo)

    def flush(self) -> int:
        """Write the events logged since the last flush to the sink; returns how many."""
        from rt.runtime.jsonout import json_safe

        with self._lock:
            items, self._pending = self._pending, []
        fh = self._sink_fh
        if fh is None or not items:
            return 0
        try:
            fh.write("".join(json.dumps(json_safe(e.to_dict()), separators=(",", ":")) + "\n" for e in items))
            fh.flush()
        except OSError:
            self.sink_errors += 1
        return len(items)

    def close(self) -> None:
        """Flush and close the sink (the bounded log stays readable)."""
        self.flush()
        if self._sink_fh is not None:
            try:
                self._sink_fh.close()
            except OSError:
                self.sink_errors += 1
            self._sink_fh = None

    def events(self, kind: str | None = None) -> list[Event]:
        """The events held (the first and the last ones), in order."""
        with self._lock:
            items = self._head + list(self._tail)
        return items if kind is None else [e for e in items if e.kind == kind]

    def kinds(self) -> list[str]:
        return [e.kind for e in self.events()]

    def count(self, kind: str) -> int:
        """How many ``kind`` events were logged (held or not)."""
        with self._lock:
            return self._counts.get(kind, 0)

    def counts(self) -> dict[str, int]:
        """Events logged per kind (held or not)."""
        with self._lock:
            return dict(self._counts)

    def to_list(self, t0_ns: int = 0) -> list[dict[str, Any]]:
        return [e.to_dict(t0_ns) for e in self.events()]

    def __len__(self) -> int:
        with self._lock:
            return len(self._head) + len(self._tail)


def stderr_log() -> EventLog:
    return EventLog(echo=sys.stderr)
