"""The detector path of one frame: detections -> 3D objects, usable before numba has compiled.

``DetectorPath(detector, estimator, jit_ready)`` is the function the detector worker runs
on a frame: ``Detector.detect`` on the colour image (or, for the SIL's simulated detector,
any ``detections(frame)`` callable given instead), then the object estimator on each
box with the aligned depth, giving a ``FoundObject`` (class name, position [3], size [3],
box, score) per object (camera frame, m; private copies). ``jit_ready()`` says whether the estimator's numba
kernels are compiled (or in the cache): until it first says True (an empty numba cache at
start-up, while the warm-up children compile), each object is estimated by the estimator's
plain numpy reference (``ObjectEstimator.estimate_reference``: the same steps; measured
~16 ms an object on this machine against ~0.5 ms compiled, on the detector thread, not
the loop's), so the first detection does not wait for the compile. Once True it stays True
and only the compiled kernels are used. ``jit_ready=None`` means compiled from the start.

With a ``BoxTracker`` (``tracker=``) every result also updates it at the frame's time
(``time_of(frame)``, default ``frame.timestamp_s``), positions included, so the loop can
``predict`` between detector runs (``rt.perception.box_tracker``).

With a ``ZoomSchedule`` (``zoom=``, ``rt.perception.detector_zoom``) some runs look at a
zoomed window of the frame where the objects are: the detector is called with
``window=(x1, y1, x2, y2)`` (``Detector.detect(bgr, window)``, or the callable's
``fn(frame, window)``), detections cut by the window's inner edges are dropped, and every
run's boxes tell the schedule where the objects are. ``new_scene()`` forgets them.

With a ``DepthProposer`` (``proposals=``, ``rt.perception.depth_proposals``) every
``proposal_every``-th run also looks for objects in the depth alone: on a coarse grid of
the frame's depth (``grid_depth(frame, step)``, default ``frame.depth[::step, ::step]``;
the SIL renders it), away from the wrist (``wrist()``: camera frame, or None) and from
this run's detection boxes. Each proposal is estimated like a detection box (the SIL
renders its depth first: ``box_depth(frame, boxes)``) and reported under the class
``"object"`` with the score ``proposal_score``. Proposals do not feed the box tracker.
``proposals_wanted()`` (the pipeline sets it: until the trial's commit) skips the runs that
could no longer change the decision.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np

from rt.perception.box_tracker import BoxTracker
from rt.perception.depth_proposals import PROPOSAL_CLASS, DepthProposer, Proposal
from rt.perception.detector import Detector
from rt.perception.detector_zoom import Window, ZoomSchedule, inside_window
from rt.perception.objects import ObjectEstimator


class FoundObject(NamedTuple):
    """One object of a detector run (camera frame, SI units; the box in image pixels)."""

    class_name: str
    xyz: np.ndarray  # centre [3] (m)
    size: np.ndarray  # extents [3] (m)
    box: tuple[float, float, float, float]  # x1, y1, x2, y2 (px) of the detection
    score: float  # the detector's score (SIL: the simulated stage's)


class DetectorPath:
    def __init__(
        self,
        detector: Detector | Callable[[Any], Sequence[Any]],
        estimator: ObjectEstimator | None = None,
        jit_ready: Callable[[], bool] | None = None,
        tracker: BoxTracker | None = None,
        time_of: Callable[[Any], float] | None = None,
        zoom: ZoomSchedule | None = None,
        proposals: DepthProposer | None = None,
        proposal_every: int = 4,
        proposal_score: float = 0.15,
        grid_depth: Callable[[Any, int], np.ndarray | None] | None = None,
        box_depth: Callable[[Any, list[tuple[float, float, float, float]]], Any] | None = None,
        wrist: Callable[[], np.ndarray | None] | None = None,
    ) -> None:
        self.detector = detector
        if isinstance(detector, Detector) or hasattr(detector, "detect"):
            det = detector

            def detections(frame: Any, window: Window | None = None) -> Sequence[Any]:
                return det.detect(frame.color, window) if window is not None else det.detect(frame.color)  # type: ignore[union-attr]

            self._detections: Callable[..., Sequence[Any]] = detections
        elif callable(detector):
            self._detections = detector
        else:
            raise TypeError(f"detector must have detect(bgr) or be a callable of a frame, got {type(detector).__name__}")
        self.estimator = estimator if estimator is not None else ObjectEstimator()
        self._jit_ready = jit_ready
        self.jit = jit_ready is None
        self.tracker = tracker
        self.time_of = time_of if time_of is not None else (lambda frame: float(frame.timestamp_s))
        self.reference_frames = 0  # frames estimated with the numpy reference
        self.last_detections: Sequence[Any] = []
        self.zoom = zoom if zoom is not None and zoom.enabled else None
        self.last_window: Window | None = None
        self.cut_detections = 0  # dropped: cut by a zoomed window's inner edge
        m = tracker.max_tracks if tracker is not None else 0
        self._positions = np.full((max(m, 1), 3), np.nan)
        self.proposals = proposals
        self.proposal_every = max(1, int(proposal_every))
        self.proposal_score = float(proposal_score)
        self._grid_depth = grid_depth if grid_depth is not None else (lambda frame, step: frame.depth[::step, ::step])
        self._box_depth = box_depth
        self.wrist = wrist
        # whether proposals are worth a run now (the pipeline: until the commit); None = always
        self.proposals_wanted: Callable[[], bool] | None = None
        self.runs = 0
        self.proposed = 0  # proposals reported (before the estimator)
        self.last_proposals: list[Proposal] = []

    def defer_jit(self, jit_ready: Callable[[], bool]) -> None:
        """Use the numpy reference from now on until ``jit_ready()`` says True (a cold start
        found after construction: the session hands it ``DeferredDetectorPath.ready``)."""
        self._jit_ready = jit_ready
        self.jit = False

    def uses_jit(self) -> bool:
        """Whether the compiled kernels are used (asks ``jit_ready`` until it says True)."""
        if not self.jit and self._jit_ready is not None and self._jit_ready():
            self.jit = True
        return self.jit

    def new_scene(self) -> None:
        """A new table: the zoom schedule forgets where the last one's objects were."""
        if self.zoom is not None:
            self.zoom.new_scene()

    def __call__(self, frame: Any) -> list[FoundObject]:
        window = None
        if self.zoom is not None:
            hw = _frame_hw(frame)
            window = self.zoom.window(self.time_of(frame), hw)
        self.last_window = window
        if window is None:
            dets = self._detections(frame)
        else:
            raw = self._detections(frame, window)
            dets = inside_window(raw, window, hw)
            self.cut_detections += len(raw) - len(dets)
        if self.zoom is not None:
            self.zoom.seen(self.time_of(frame), dets)
        self.last_detections = dets
        self.runs += 1
        props = self._propose(frame, dets) if self.proposals is not None else []
        jit = self.uses_jit()
        if not jit:
            self.reference_frames += 1
        out: list[FoundObject] = []
        track = self.tracker is not None
        if track and len(dets) > self._positions.shape[0]:
            self._positions = np.full((len(dets), 3), np.nan)
        for k, det in enumerate(dets):
            found = self._estimate(frame, det.box, jit)
            if track:
                self._positions[k] = found[0] if found is not None else np.nan
            if found is not None:
                out.append(FoundObject(det.class_name, found[0], found[1], tuple(det.box), float(det.score)))
        if self.tracker is not None:
            self.tracker.update(dets, self.time_of(frame), self._positions[: len(dets)])
        for p in props:
            est = self._estimate(frame, p.box, jit)
            if est is not None:
                out.append(FoundObject(PROPOSAL_CLASS, est[0], est[1], p.box, self.proposal_score))
        return out

    def _estimate(self, frame: Any, box: tuple[float, float, float, float], jit: bool) -> tuple[np.ndarray, np.ndarray] | None:
        if jit:
            est = self.estimator.estimate(frame.depth, frame.intrinsics, box)
            return None if est is None else (est.position.copy(), est.size.copy())
        ref = self.estimator.estimate_reference(frame.depth, frame.intrinsics, box)
        return None if ref is None else (np.array(ref[0], float), np.array(ref[1], float))

    def _propose(self, frame: Any, dets: Sequence[Any]) -> list[Proposal]:
        """This run's depth proposals (every ``proposal_every``-th run), their depth
        rendered where the frame needs it (``box_depth``)."""
        prop = self.proposals
        if prop is None or (self.runs - 1) % self.proposal_every != 0:
            return []
        if self.proposals_wanted is not None and not self.proposals_wanted():
            return []
        grid = self._grid_depth(frame, prop.step)
        if grid is None:
            return []
        wrist = self.wrist() if self.wrist is not None else None
        found = prop.propose(grid, frame.intrinsics, [d.box for d in dets], wrist)
        self.last_proposals = found
        self.proposed += len(found)
        if found and self._box_depth is not None:
            self._box_depth(frame, [p.box for p in found])
        return found


def proposal_settings(models_cfg: Any) -> dict[str, Any]:
    """``DetectorPath`` keyword arguments of the depth proposals from ``[models]``."""
    return {"proposals": DepthProposer.from_config(models_cfg), "proposal_every": int(models_cfg.proposal_every),
            "proposal_score": float(models_cfg.proposal_score)}


def _frame_hw(frame: Any) -> tuple[int, int]:
    """(height, width) of a frame's colour image (its intrinsics when it has no image)."""
    color = getattr(frame, "color", None)
    if color is not None and getattr(color, "ndim", 0) >= 2:
        return int(color.shape[0]), int(color.shape[1])
    intr = frame.intrinsics
    return int(intr.height), int(intr.width)
