"""A small thread-safe event log for the runtime (degrade steps, bus faults, phase changes).

Events are rare by design (not per frame); the log is bounded so neither a fault storm nor
a session of hours grows memory without limit: it keeps the first ``capacity // 2`` events
(start-up) and the last ``capacity - capacity // 2`` (a ring: the latest faults), counts
every event per kind, and counts the ones it no longer holds (``dropped``).
"""

from __future__ import annotations

import sys
import threading
from collections import deque
from dataclasses import dataclass, field
from typing import Any, TextIO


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

    def __init__(self, capacity: int = 1000, echo: TextIO | None = None) -> None:
        self.capacity = max(2, int(capacity))
        self.dropped = 0
        self._head: list[Event] = []
        self._head_cap = self.capacity // 2
        self._tail: deque[Event] = deque(maxlen=self.capacity - self._head_cap)
        self._counts: dict[str, int] = {}
        self._lock = threading.Lock()
        self._echo = echo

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
        if self._echo is not None:
            extra = " ".join(f"{k}={v}" for k, v in detail.items())
            print(f"event {kind} frame={frame} {extra}".rstrip(), file=self._echo)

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
