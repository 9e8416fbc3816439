"""The real perception code on rendered SIL frames: marker tracking and object estimates."""

from __future__ import annotations

import numpy as np

from rt.geometry.marker import MarkerTracker
from rt.perception.objects import estimate_object
from rt.sim import SimCamera, SimWorld, arm
from rt.sim.detector import SimDetector


class _Clock:
    t = 0

    def now_ns(self) -> int:
        return self.t

    def sleep_until_ns(self, deadline_ns: int) -> None:
        self.t = max(self.t, deadline_ns)


def test_marker_tracker_follows_the_rendered_wrist_marker() -> None:
    w = SimWorld(seed=2)
    clock = _Clock()
    cam = SimCamera(w, clock=clock, fps=30)
    cam.open()
    spec = w.new_trial(0, start_time_s=cam.time_s())
    tracker = MarkerTracker(640, 480)
    errs = []
    while cam.time_s() < spec.start_time_s + spec.end_s:
        f = cam.read()
        p = tracker.update(f)
        assert p is not None, f"marker lost at t={f.timestamp_s:.3f}"
        errs.append(np.linalg.norm(p - w.marker_at(f.timestamp_s)))
        clock.t += cam.period_ns
    # the tracker measures the marker's visible surface: about one radius from its centre
    assert len(errs) > 50
    assert np.median(errs) < 1.5 * arm.MARKER_R and max(errs) < 2.5 * arm.MARKER_R


def test_object_estimates_from_rendered_depth_and_sil_boxes() -> None:
    """The real estimator on rendered depth inside the SIL stage's boxes: the projected
    boxes of the geometric stage and the visible-pixel boxes of the calibrated one.

    Measured (this seed, 3 trials x 3 objects): median 0.48 cm, max 1.38 cm (geometric);
    seeds 2-6: medians 0.37-0.77 cm, maxima 1.31-1.64 cm; the calibrated stage's boxes (the
    objects it reports): median 0.43-0.64 cm. Bounds: median < 1.0 cm (1.3x the worst seed's
    median, 2x this one's), max < 2.5 cm (1.5x the worst maximum). A centre that is not
    completed behind the visible surface lands ~2-5 cm off (half an object's depth)."""
    errs: dict[str, list[float]] = {"geometric": [], "calibrated": []}
    for model in errs:
        w = SimWorld(seed=2)
        det = SimDetector(w, miss_p=0.0, model=model)
        for k in range(3):
            w.new_trial(k)
            _, depth = w.render(0.0, k)
            truth = {o.class_name: np.array(o.xyz) for o in w.objects_in_camera(0.0)}
            for d in det.detect_at(0.0, k):
                if d.class_name not in truth:  # a confused class: not this test's business
                    continue
                est = estimate_object(depth, w.intrinsics, d.box)
                assert est is not None, d
                errs[model].append(float(np.linalg.norm(est.position - truth[d.class_name])))
    assert len(errs["geometric"]) == 9 and len(errs["calibrated"]) >= 3
    for model, e in errs.items():
        assert np.median(e) < 0.010 and max(e) < 0.025, (model, np.round(e, 4))
