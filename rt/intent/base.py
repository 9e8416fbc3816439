"""Shared types of the intent estimators: scene objects, the estimate, the protocol.

Every estimator (reach-goal, MTR-GIE, Head-VMC, Hand-VMC) has the same interface::

    est.reset(objects)                  # new reach: the objects on the table
    e = est.update(t, wrist_xyz)        # each frame: time (s), wrist (m, camera frame)
    e.running, e.committed, e.committed_t

``update`` returns the estimator's own :class:`IntentEstimate`, updated in place
(no allocation per frame); its arrays are overwritten by the next update, so call
``e.copy()`` to keep one. ``running`` is the current best guess (may change every
frame); ``committed`` is set once, by the estimator's commit rule, and then stays.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from rt.errors import InputError


@dataclass(frozen=True)
class SceneObject:
    """One object on the table: id, detector class, centre (m), size (m) or None."""

    id: str
    class_name: str
    xyz: tuple[float, float, float]
    size: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        xyz = tuple(float(v) for v in self.xyz)
        if len(xyz) != 3 or not all(np.isfinite(xyz)):
            raise InputError(f"object {self.id!r}: xyz must be 3 finite numbers, got {self.xyz!r}")
        object.__setattr__(self, "xyz", xyz)
        if self.size is not None:
            size = tuple(float(v) for v in self.size)
            if len(size) != 3 or not all(np.isfinite(size)) or min(size) < 0:
                raise InputError(f"object {self.id!r}: size must be 3 numbers >= 0, got {self.size!r}")
            object.__setattr__(self, "size", size)


# reasons an estimate has no running target
OK = "ok"
TOO_FEW_POINTS = "too_few_points"
NOT_MOVING = "not_moving"
NO_OBJECTS = "no_objects"
NO_OBJECT_ON_SIDE = "no_object_on_side"
VERTICAL_LINE = "vertical_line"
OUTSIDE = "outside"  # Head-VMC: wrist in no sphere; Hand-VMC: no object in view


@dataclass
class IntentEstimate:
    """The state of an estimator after the latest update.

    running      id of the current best target, or None (see ``reason``)
    committed    id fixed by the commit rule (set once), or None
    committed_t  time of the commit (the ``t`` passed to ``update``), or None
    line_point   a point of the predicted line (m) (MTR-GIE; Hand-VMC: camera position)
    line_dir     unit direction of the predicted line, along the motion (Hand-VMC: optical axis)
    valid_line   whether line_point/line_dir hold a line this frame
    n_points     wrist samples seen since reset
    travel_m     distance of the latest wrist sample from the first one
    reason       why ``running`` is None, or "ok"
    line_method  MTR-GIE: "two-plane" (eq. 5-8) or "pca" (degenerate-case fallback); "" otherwise
    confidence   how sure the estimator is of ``running`` (0..1: a posterior), or None when it
                 has no such measure (MTR-GIE); the controller pre-shapes on it
    scores       per-object posterior (the estimator's array, updated in place), aligned with
                 ``score_ids``; None when the estimator has none
    """

    running: str | None = None
    committed: str | None = None
    committed_t: float | None = None
    line_point: np.ndarray = field(default_factory=lambda: np.zeros(3))
    line_dir: np.ndarray = field(default_factory=lambda: np.zeros(3))
    valid_line: bool = False
    n_points: int = 0
    travel_m: float = 0.0
    reason: str = TOO_FEW_POINTS
    line_method: str = ""
    confidence: float | None = None
    scores: np.ndarray | None = None
    score_ids: list[str] | None = None

    def copy(self) -> IntentEstimate:
        return IntentEstimate(
            self.running, self.committed, self.committed_t, self.line_point.copy(),
            self.line_dir.copy(), self.valid_line, self.n_points, self.travel_m,
            self.reason, self.line_method, self.confidence,
            None if self.scores is None else self.scores.copy(),
            None if self.score_ids is None else list(self.score_ids),
        )

    def clear(self) -> None:
        self.running = None
        self.committed = None
        self.committed_t = None
        self.line_point[:] = 0.0
        self.line_dir[:] = 0.0
        self.valid_line = False
        self.n_points = 0
        self.travel_m = 0.0
        self.reason = TOO_FEW_POINTS
        self.line_method = ""
        self.confidence = None
        self.scores = None
        self.score_ids = None


class IntentEstimator(Protocol):
    name: str

    def reset(self, objects: Sequence[SceneObject]) -> None: ...

    def update(self, t: float, wrist_xyz: Sequence[float] | np.ndarray) -> IntentEstimate: ...


def objects_array(objects: Sequence[SceneObject]) -> tuple[list[str], np.ndarray]:
    """Ids and an (m, 3) float array of centres; duplicate ids are an error."""
    ids = [o.id for o in objects]
    if len(set(ids)) != len(ids):
        raise InputError(f"object ids must be unique, got {ids}")
    xyz = np.array([o.xyz for o in objects], dtype=np.float64).reshape(len(ids), 3)
    return ids, xyz
