"""The SIL detector stage: simulated; occlusion from the renderer, boxes of the visible
pixels, calibrated score-dependent misses and class confusion, the [sim] keys."""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest

from rt.config import load_config
from rt.errors import ConfigError
from rt.perception.detector import Detection
from rt.sim import SimCamera, SimWorld
from rt.sim.detector import CALIBRATION_FILE, COCO_IDS, DetectorCalibration, SimDetector


def _iou(a, b) -> float:  # noqa: ANN001
    x1, y1 = max(a[0], b[0]), max(a[1], b[1])
    x2, y2 = min(a[2], b[2]), min(a[3], b[3])
    inter = max(0.0, x2 - x1) * max(0.0, y2 - y1)
    ua = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / ua


def _pixel_box(w: SimWorld, j: int) -> tuple[int, int, int, int] | None:
    v, u = np.nonzero(w.id_buffer == j)
    return None if len(u) == 0 else (int(u.min()), int(v.min()), int(u.max()), int(v.max()))


def _shipped() -> dict:
    return json.loads(CALIBRATION_FILE.read_text())


def _table(always: float, confused: dict[str, float] | None = None, rho: float = 0.87) -> DetectorCalibration:
    """The shipped table with every score replaced: the true class scores ``always`` at
    every quantile, the confusions given score theirs (others none)."""
    data = copy.deepcopy(_shipped())
    n = len(data["quantile_levels"])
    data["rho"] = rho
    for entry in [*data["classes"].values(), data["pooled"]]:
        sizes = list(entry["scores"]["<true>"])
        entry["scores"] = {"<true>": {s: [always] * n for s in sizes}}
        for c, sc in (confused or {}).items():
            entry["scores"][c] = {s: [sc] * n for s in sizes}
        entry["references"] = 10**6  # the class's own table, always
    for row in data["occlusion"]:
        row["score_ratio_quantiles"] = [1.0] * n
    return DetectorCalibration(data)


def test_visible_boxes_are_the_rendered_pixels_of_each_object() -> None:
    w = SimWorld(seed=4)
    det = SimDetector(w)
    assert det.simulated is True and "SIMULATED" in det.description and "calibrated" in det.description
    n = 0
    for k in range(4):
        spec = w.new_trial(k)
        for t in (0.0, spec.end_s):
            idx = k * 100 + int(t * 30)
            w.render(t, idx)
            for rec in det.visible_objects(t, idx):
                assert rec["occlusion_known"]
                pix = _pixel_box(w, rec["index"])
                if pix is None:
                    assert rec["visible"] == 0.0
                    continue
                assert rec["box"] == pix  # exactly the extent of its visible pixels
                assert 0.0 < rec["visible"] <= 1.0 + 1e-9
                n += 1
    assert n >= 20


def test_the_arm_in_front_of_an_object_shrinks_its_box_and_hides_it() -> None:
    """At the end of the reach the hand is around the intended object: fewer visible
    pixels than its silhouette, a smaller box; the box follows what is left of it, and an
    object hidden below ``min_visible`` is not reported."""
    seen_occluded = 0
    for seed in range(6):
        w = SimWorld(seed=seed, layout="single")
        spec = w.new_trial(0)
        w.render(0.0, 0)
        free = SimDetector(w, model="calibrated", min_visible=0.0).visible_objects(0.0, 0)[0]
        w.render(spec.end_s, 1)
        det = SimDetector(w, miss_p=0.0, edge_sigma_px=0.0, calibration=_table(0.9), min_visible=0.0)
        held = det.visible_objects(spec.end_s, 1)[0]
        vis = w.visibility(1)[0]
        assert vis[0] >= vis[1]  # silhouette >= visible pixels
        if held["visible"] < 0.9 * free["visible"]:
            seen_occluded += 1
            b, f = held["box"], vis[6:10]
            assert f[0] <= b[0] and f[1] <= b[1] and b[2] <= f[2] and b[3] <= f[3]
            assert (b[2] - b[0]) * (b[3] - b[1]) < (f[2] - f[0]) * (f[3] - f[1])
            dets = det.detect_at(spec.end_s, 1)
            assert [d.box for d in dets] == [tuple(float(v) for v in b)]  # noise 0: the visible box
            hide = SimDetector(w, miss_p=0.0, calibration=_table(0.9), min_visible=held["visible"] + 0.01)
            assert hide.detect_at(spec.end_s, 1) == []
    assert seen_occluded >= 3


def test_score_dependent_misses_follow_the_threshold_and_the_calibration() -> None:
    w = SimWorld(seed=5)
    w.new_trial(0)
    w.render(0.0, 0)
    counts = {}
    for thr in (0.0, 0.3, 0.5, 0.99):
        d = SimDetector(w, miss_p=0.0, score_threshold=thr)
        counts[thr] = sum(len([x for x in d.detect_at(0.0, 0) if x.class_name in COCO_IDS]) for _ in range(1))
    assert counts[0.0] >= counts[0.3] >= counts[0.5] >= counts[0.99]
    assert SimDetector(w, calibration=_table(0.9), miss_p=0.0, score_threshold=0.95).detect_at(0.0, 0) == []
    assert len(SimDetector(w, calibration=_table(0.9), miss_p=0.0, score_threshold=0.85).detect_at(0.0, 0)) == 3
    # over many seeds, the shipped table misses some objects at the runtime threshold, not all
    found = total = 0
    for seed in range(12):
        w = SimWorld(seed=seed)
        w.new_trial(0)
        w.render(0.0, 0)
        found += len(SimDetector(w, miss_p=0.0).detect_at(0.0, 0))
        total += 3
    assert 0.2 * total < found < 0.95 * total


def test_calibration_table_recall_falls_with_size_and_occlusion() -> None:
    cal = DetectorCalibration.load()
    us = np.linspace(0.01, 0.99, 99)

    def recall(size: float, visible: float = 1.0) -> float:
        return float(np.mean([cal.score("<pooled>", "<true>", size, u) * cal.occlusion_ratio(visible, u) >= 0.3 for u in us]))

    assert recall(14) < recall(28) < recall(56)
    assert recall(40, 0.3) < recall(40, 0.6) < recall(40, 1.0)
    assert all(cal.score("cup", "<true>", 40, a) <= cal.score("cup", "<true>", 40, b) for a, b in zip(us[:-1], us[1:], strict=True))
    assert "orange" in cal.confusions("bowl")  # what the shipped detector calls a bowl of food at a distance
    assert cal.confusions("fork") == [] and cal.references("pitcher") == 0  # no images: pooled
    data = _shipped()
    assert data["provenance"]["detector"]["sha256"] and len(data["provenance"]["references"]) >= 10


def test_class_confusion_is_reported_beside_the_true_class() -> None:
    w = SimWorld(seed=2)
    w.new_trial(0)
    w.render(0.0, 0)
    det = SimDetector(w, miss_p=0.0, calibration=_table(0.8, {"orange": 0.6, "vase": 0.1}))
    dets = det.detect_at(0.0, 0)
    names = [o.class_name for o in w.objects_in_camera(0.0)]
    assert sorted(d.class_name for d in dets) == sorted([*names, *["orange"] * len(names)])
    for d in dets:
        assert d.class_id == (49 if d.class_name == "orange" else COCO_IDS[d.class_name])
        twin = [e for e in dets if e.box == d.box]
        assert len(twin) == 2  # same box, two classes (class-aware NMS keeps both)


def test_object_part_of_the_draw_persists_over_a_trial() -> None:
    """rho = 1: an object is either seen in every frame of a trial or in none; rho = 0:
    frame by frame."""
    data = _shipped()
    w = SimWorld(seed=7)
    w.new_trial(0)
    for rho, persistent in ((1.0, True), (0.0, False)):
        d = copy.deepcopy(data)
        d["rho"] = rho
        det = SimDetector(w, miss_p=0.0, edge_sigma_px=0.0, calibration=DetectorCalibration(d))
        per_object: dict[str, set[bool]] = {}
        for k in range(40):
            w.render(0.0, k)
            got = {x.class_name for x in det.detect_at(0.0, k)}
            for o in w.objects_in_camera(0.0):
                per_object.setdefault(o.class_name, set()).add(o.class_name in got)
        flips = sum(len(v) == 2 for v in per_object.values())
        assert (flips == 0) if persistent else (flips >= 1), (rho, per_object)


def test_geometric_model_misses_noise_and_determinism() -> None:
    w = SimWorld(seed=5)
    w.new_trial(0)
    assert SimDetector(w, miss_p=1.0, model="geometric").detect_at(0.0, 0) == []
    d = SimDetector(w, miss_p=0.3, model="geometric")
    counts = [len(d.detect_at(0.0, i)) for i in range(200)]
    assert 0.6 < np.mean(counts) / 3 < 0.8
    a = SimDetector(w, miss_p=0.3, model="geometric").detect_at(0.0, 17)
    b = SimDetector(w, miss_p=0.3, model="geometric").detect_at(0.0, 17)
    assert a == b
    quiet = SimDetector(w, miss_p=0.0, edge_sigma_px=0.0, model="geometric").detect_at(0.0, 1)
    noisy = SimDetector(w, miss_p=0.0, edge_sigma_px=3.0, model="geometric").detect_at(0.0, 1)
    diffs = [abs(x - y) for q, n in zip(quiet, noisy, strict=True) for x, y in zip(q.box, n.box, strict=True)]
    assert 0.5 < np.mean(diffs) < 6.0
    assert all(0.5 <= x.score <= 1.0 and isinstance(x, Detection) and x.class_id == COCO_IDS[x.class_name] for x in noisy)


def test_calibrated_draws_are_deterministic_and_the_edge_noise_applies() -> None:
    w = SimWorld(seed=3)
    w.new_trial(1)
    w.render(0.0, 5)
    a = SimDetector(w).detect_at(0.0, 5)
    assert a == SimDetector(w).detect_at(0.0, 5)
    quiet = SimDetector(w, miss_p=0.0, edge_sigma_px=0.0, calibration=_table(0.9)).detect_at(0.0, 5)
    noisy = SimDetector(w, miss_p=0.0, edge_sigma_px=3.0, calibration=_table(0.9)).detect_at(0.0, 5)
    diffs = [abs(x - y) for q, n in zip(quiet, noisy, strict=True) for x, y in zip(q.box, n.box, strict=True)]
    assert 0.5 < np.mean(diffs) < 6.0


def test_an_unrendered_frame_falls_back_to_the_projection_and_is_counted() -> None:
    w = SimWorld(seed=6)
    w.new_trial(0)
    det = SimDetector(w, miss_p=0.0, calibration=_table(0.9))
    dets = det.detect_at(0.0, 3)  # frame 3 was never rendered
    assert det.unrendered_frames == 1 and len(dets) == 3
    w.render(0.0, 3)
    det.detect_at(0.0, 3)
    assert det.unrendered_frames == 1
    w.new_trial(1)  # a new trial: the old renders do not count
    assert w.visibility(3) is None


def test_detect_frame_uses_the_frame_time() -> None:
    class Clock:
        t = 0

        def now_ns(self) -> int:
            return self.t

        def sleep_until_ns(self, d: int) -> None:
            self.t = max(self.t, d)

    w = SimWorld(seed=6)
    w.new_trial(0)
    cam = SimCamera(w, clock=Clock())
    cam.open()
    f = cam.read()
    det = SimDetector(w, miss_p=0.0, calibration=_table(0.9))
    assert det.detect_frame(f) == det.detect_at(f.timestamp_s, f.index) and len(det.detect_frame(f)) == 3


@pytest.mark.parametrize(("key", "value", "attr", "expected"), [
    ("detector_miss_p", 0.4, "miss_p", 0.4),
    ("detector_edge_sigma_px", 5.0, "edge_sigma_px", 5.0),
    ("detector_min_visible", 0.5, "min_visible", 0.5),
    ("detector_model", "geometric", "model", "geometric"),
])
def test_from_config_uses_every_detector_key(tmp_path, key, value, attr, expected) -> None:  # noqa: ANN001
    path = tmp_path / "c.toml"
    path.write_text(f"[sim]\n{key} = {json.dumps(value)}\n[models]\nscore_threshold = 0.45\n")
    cfg = load_config(path)
    w = SimWorld.from_config(cfg, seed=1)
    det = SimDetector.from_config(w, cfg, seed=9)
    assert getattr(det, attr) == expected and det.seed == 9 and det.score_threshold == 0.45
    sec = SimDetector.from_config(w, cfg.sim)  # the section alone: the default threshold
    assert getattr(sec, attr) == expected and sec.score_threshold == 0.3


def test_from_config_keys_change_what_is_detected(tmp_path) -> None:  # noqa: ANN001
    def run(text: str, at_end: bool = False) -> tuple[list[list[Detection]], str]:
        path = tmp_path / "c.toml"
        path.write_text(text)
        cfg = load_config(path)
        w = SimWorld.from_config(cfg, seed=4)
        spec = w.new_trial(0)
        det = SimDetector.from_config(w, cfg)
        t = spec.end_s if at_end else 0.0
        out = []
        for k in range(30):
            w.render(t, k)
            out.append(det.detect_at(t, k))
        return out, spec.intended_class

    base, _ = run("[sim]\ndetector_model = 'geometric'\ndetector_miss_p = 0.0\n")
    assert all(len(d) == 3 for d in base)
    assert all(d == [] for d in run("[sim]\ndetector_model = 'geometric'\ndetector_miss_p = 1.0\n")[0])
    assert all(d == [] for d in run("[sim]\ndetector_miss_p = 0.0\n[models]\nscore_threshold = 1.0\n")[0])
    # the hand covers part of the intended object at the end of the reach
    seen, name = run("[sim]\ndetector_miss_p = 0.0\ndetector_min_visible = 0.0\n[models]\nscore_threshold = 0.01\n", True)
    hidden, _ = run("[sim]\ndetector_miss_p = 0.0\ndetector_min_visible = 1.0\n[models]\nscore_threshold = 0.01\n", True)
    assert any(name in {x.class_name for x in d} for d in seen)
    assert not any(name in {x.class_name for x in d} for d in hidden)


def test_bad_calibration_and_parameters_are_named() -> None:
    w = SimWorld(seed=1)
    with pytest.raises(ConfigError, match="model must be one of"):
        SimDetector(w, model="yolo")
    with pytest.raises(ConfigError, match="miss_p"):
        SimDetector(w, miss_p=1.5)
    with pytest.raises(ConfigError, match="not found"):
        DetectorCalibration.load("/nonexistent/cal.json")
    bad = _shipped()
    del bad["rho"]
    with pytest.raises(ConfigError, match="'rho'"):
        DetectorCalibration(bad, "x.json")
    assert math.isclose(DetectorCalibration.load().rho, _shipped()["rho"])
