"""The trial's wrist path as the intent estimator is fed it, and its replay on a grown table.

``WristPath(estimator, capacity, chunk)`` keeps every wrist sample of the trial's reach
(t s, x, y, z m; the tracking frame) in a preallocated array and feeds the estimator from
it through a cursor, at most ``chunk`` samples a frame. In steady state that is one sample
a frame, the call the pipeline made before. ``restart(objects)`` resets the estimator on a
grown table (an object the detector found mid-reach, ``intent.replay_late_objects``) and
rewinds the cursor: the next frames feed the path again from its start, ``chunk`` samples
each, so a replay of a long path costs the loop a few milliseconds over a few frames, not
one long stall (a replay of 180 samples costs reach-goal ~8-15 ms on this machine). While
it catches up ``step`` returns None (no estimate, no commit); once caught up, the estimate
equals that of an estimator that knew the whole table from the first sample
(``replay``, ``tests/test_intent_reach_goal.py``). A full array (``capacity`` samples)
feeds new samples directly and cannot replay.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

REPLAY_CHUNK = 32  # samples fed per frame while a replay catches up


def _restart(estimator: Any, objects: Sequence[Any]) -> None:
    """Reset ``estimator`` on the grown table."""
    estimator.reset(list(objects))
    if hasattr(estimator, "objects_confirmed"):
        estimator.objects_confirmed = True  # found by a later run: the table has been seen again


def replay(estimator: Any, objects: Sequence[Any], history: np.ndarray) -> Any:
    """Restart ``estimator`` on ``objects`` and feed it ``history`` ([n, 4]: t, x, y, z) at
    once: what it would estimate now had it known the whole table from the start. Returns
    the last estimate (None without samples)."""
    _restart(estimator, objects)
    est = None
    for row in history:
        est = estimator.update(float(row[0]), row[1:4])
    return est


class WristPath:
    def __init__(self, estimator: Any, capacity: int = 5400, chunk: int = REPLAY_CHUNK) -> None:
        if capacity < 1 or chunk < 1:
            raise ValueError(f"capacity and chunk must be >= 1, got {capacity}, {chunk}")
        self.estimator = estimator
        self.samples = np.zeros((int(capacity), 4))
        self.chunk = int(chunk)
        self.n = 0  # samples kept
        self.fed = 0  # samples the estimator has seen since its last reset
        self.replays = 0
        self.full = False

    def clear(self) -> None:
        """A new trial (the estimator is reset by the caller)."""
        self.n = 0
        self.fed = 0
        self.full = False

    def history(self) -> np.ndarray:
        """[n, 4] (t, x, y, z) of the trial so far (a view, valid until the next ``push``)."""
        return self.samples[: self.n]

    @property
    def catching_up(self) -> bool:
        return self.fed < self.n

    def restart(self, objects: Sequence[Any]) -> bool:
        """Reset the estimator on ``objects`` and replay the path from its start over the next
        frames; False (nothing done) when there is no path or the array has filled up."""
        if self.n == 0 or self.full:
            return False
        _restart(self.estimator, objects)
        self.fed = 0
        self.replays += 1
        return True

    def step(self, t: float, xyz: np.ndarray) -> Any:
        """A new wrist sample: keep it and feed the estimator up to ``chunk`` samples; the
        newest estimate once every kept sample is fed, else None (catching up)."""
        if self.n >= self.samples.shape[0]:
            self.full = True
        if self.full:
            self.fed = self.n
            return self.estimator.update(float(t), xyz)
        row = self.samples[self.n]
        row[0] = t
        row[1:4] = xyz
        self.n += 1
        est = None
        end = min(self.fed + self.chunk, self.n)
        s = self.samples
        for k in range(self.fed, end):
            est = self.estimator.update(float(s[k, 0]), s[k, 1:4])
        self.fed = end
        return est if end == self.n else None
