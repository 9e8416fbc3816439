"""SIL detector stage (SIMULATED): what the shipped detector would report, not an ONNX run.

The shipped ONNX detector (COCO-trained NanoDet) cannot recognise flat-shaded primitives,
so in the SIL world this stage reports each rendered object the way the shipped detector
treats *real* objects of its class, pixel size and visible fraction, as measured on real
COCO photographs by ``tools/calibrate_sim_detector.py`` (table:
``rt/sim/detector_calibration.json``, with its provenance; docs/sim.md, "SIL detector
stage"). Everything downstream (ROI point cloud from the rendered depth, depth window,
k-means, size, marker tracking, intent, control) runs on the rendered pixels.

Per object and frame (``model="calibrated"``, the default):

- occlusion from the renderer (``SimWorld.visibility``): silhouette and visible pixels
  of the object in that render; visible fraction = visible / silhouette pixels x the
  fraction of its projected box inside the image; below ``min_visible`` it vanishes;
- box = the pixel box of its *visible* pixels (it shrinks when the arm covers part of
  it, as the real detector's does: calibration, ``box_iou_with_visible_median``), each
  edge + N(0, ``edge_sigma_px``);
- score of its true class = the calibrated score quantile at a draw ``u`` for its class
  and size (sqrt of the silhouette box area in network-input pixels), times the
  calibrated occlusion ratio at its visible fraction; reported when >= ``score_threshold``
  (``[models] score_threshold``): score-dependent misses;
- other classes the real detector reports on such objects (class confusion), each drawn
  the same way and reported beside it when their score passes the threshold (the real
  detector's NMS is class-aware, so both boxes appear);
- ``u = Phi(sqrt(rho) z_object + sqrt(1 - rho) z_frame)``: a per-(trial, object) part
  (``rho`` measured: how alike the detector's scores are on shifted views of one object),
  so an object the detector cannot see stays unseen for most of a trial;
- per-class tables come from 1-4 real objects: an object draws from its class's table
  with probability n / (n + 2) (n references), else from the pooled table (no confusion);
  fork and pitcher (no reference; COCO has no pitcher) always from the pooled one;
- an extra independent miss with probability ``miss_p`` per object and call (causes the
  still photographs cannot show: motion blur, exposure).

``model="geometric"`` is the former stage, kept for comparison: the true class always,
the projected geometric box, no occlusion, misses with ``miss_p`` only, score
U(0.55, 0.95).

Output type: ``rt.perception.detector.Detection(class_id, class_name, score, box)``
with ``box = (x1, y1, x2, y2)`` in image pixels. ``class_id`` is the COCO-80 index of
the class (pitcher has none: 80). ``SimDetector.simulated`` is True and ``description``
says what it is, for reports.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rt.errors import ConfigError
from rt.sim.objects import BOX, SPHERE, object_primitives
from rt.sim.render import STAT_FULL, STAT_FULL_BOX, STAT_VIS_BOX, STAT_VISIBLE
from rt.sim.world import SimWorld

try:
    from rt.perception.detector import Detection
except ImportError:  # pragma: no cover - only while the perception room is absent

    @dataclass(frozen=True)
    class Detection:  # type: ignore[no-redef]
        class_id: int
        class_name: str
        score: float
        box: tuple[float, float, float, float]


COCO_IDS = {"bottle": 39, "cup": 41, "fork": 42, "bowl": 45, "apple": 47, "carrot": 51, "mouse": 64, "pitcher": 80}
COCO80_FILE = Path(__file__).resolve().parents[2] / "models_onnx" / "coco80.txt"
CALIBRATION_FILE = Path(__file__).with_name("detector_calibration.json")
CALIBRATION_FORMAT = "prosthand-sim-detector-calibration/1"
MODELS = ("calibrated", "geometric")
NET_INPUT_HW = (320, 416)  # the shipped detector's input (the geometric model has no table to read it from)
PRIOR_REFERENCES = 2.0  # strength of the pooled table against a class's own (in references)

DESCRIPTION = {
    "calibrated": (
        "SIMULATED detector stage: each rendered object reported as the shipped detector reports real "
        "objects of its class, size and visible fraction (calibrated on COCO photographs, "
        "rt/sim/detector_calibration.json): occlusion by the arm from the renderer, boxes of the visible "
        "pixels, score-dependent misses, class confusion; the ONNX detector cannot recognise rendered "
        "primitives; point clouds, sizes, marker tracking, intent and control run on the rendered frames"
    ),
    "geometric": (
        "SIMULATED detector stage (geometric): boxes of the rendered objects projected from the camera pose "
        "with seeded noise and misses, true classes, no occlusion (the ONNX detector cannot recognise "
        "rendered primitives); point clouds, sizes, marker tracking, intent and control run on the rendered frames"
    ),
}


def _coco_ids() -> dict[str, int]:
    try:
        names = [n.strip() for n in COCO80_FILE.read_text(encoding="utf-8").splitlines() if n.strip()]
    except OSError:  # pragma: no cover - the file ships with the package
        names = []
    return {**{n: i for i, n in enumerate(names)}, **COCO_IDS}


def _phi(z: float) -> float:
    return 0.5 * (1.0 + math.erf(z / math.sqrt(2.0)))


class DetectorCalibration:
    """The calibration table (``tools/calibrate_sim_detector.py`` writes it)."""

    def __init__(self, data: dict[str, Any], path: Path | str = "<dict>") -> None:
        self.path = str(path)
        self.data = data

        def need(d: dict[str, Any], key: str, where: str) -> Any:
            if not isinstance(d, dict) or key not in d:
                raise ConfigError(f"{self.path}: SIL detector calibration lacks {where}{key!r}")
            return d[key]

        if need(data, "format", "") != CALIBRATION_FORMAT:
            raise ConfigError(f"{self.path}: format {data.get('format')!r}, expected {CALIBRATION_FORMAT!r}")
        self.levels = np.asarray(need(data, "quantile_levels", ""), dtype=float)
        self.sizes = np.asarray(need(data, "sizes_net_px", ""), dtype=float)
        self.rho = float(need(data, "rho", ""))
        self.input_hw = tuple(int(v) for v in need(need(need(data, "provenance", ""), "detector", "provenance."), "input_hw",
                                                    "provenance.detector."))
        if not 0.0 <= self.rho <= 1.0:
            raise ConfigError(f"{self.path}: rho must be in 0..1, got {self.rho}")
        occ = need(data, "occlusion", "")
        self.occ_visible = np.array([float(need(r, "visible", "occlusion[].")) for r in occ])
        self.occ_ratio = np.array([need(r, "score_ratio_quantiles", "occlusion[].") for r in occ], dtype=float)
        order = np.argsort(self.occ_visible)
        self.occ_visible, self.occ_ratio = self.occ_visible[order], self.occ_ratio[order]
        self.classes: dict[str, dict[str, Any]] = need(data, "classes", "")
        self.pooled: dict[str, Any] = need(data, "pooled", "")
        self._tables: dict[tuple[str, str], tuple[np.ndarray, np.ndarray]] = {}
        for name, entry in [*self.classes.items(), ("<pooled>", self.pooled)]:
            for rep, row in need(entry, "scores", f"classes.{name}.").items():
                sizes = np.array(sorted(float(s) for s in row))
                q = np.array([row[k] for k in sorted(row, key=float)], dtype=float)
                if q.shape[1:] != self.levels.shape:
                    raise ConfigError(f"{self.path}: classes.{name}.scores.{rep}: {q.shape[1]} quantiles, "
                                      f"expected {len(self.levels)}")
                self._tables[(name, rep)] = (np.log(sizes), q)

    @classmethod
    def load(cls, path: str | Path | None = None) -> DetectorCalibration:
        p = Path(path) if path else CALIBRATION_FILE
        try:
            data = json.loads(p.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ConfigError(f"SIL detector calibration not found: {p} (make it with tools/calibrate_sim_detector.py)") from None
        except (OSError, json.JSONDecodeError) as exc:
            raise ConfigError(f"{p}: cannot read the SIL detector calibration: {exc}") from None
        return cls(data, p)

    def references(self, class_name: str) -> int:
        entry = self.classes.get(class_name)
        return int(entry.get("references", 0)) if entry else 0

    def confusions(self, class_name: str) -> list[str]:
        entry = self.classes.get(class_name)
        return [] if entry is None else sorted(r for r in entry["scores"] if r != "<true>")

    def score(self, table: str, reported: str, size_net_px: float, u: float) -> float:
        """Quantile ``u`` of the score of class ``reported`` on objects of class ``table``
        (``"<pooled>"``: all) of that size (interpolated in log size; clamped to the
        measured sizes)."""
        log_sizes, q = self._tables[(table, reported)]
        per_size = np.array([np.interp(u, self.levels, row) for row in q])
        return float(np.interp(math.log(max(size_net_px, 1e-3)), log_sizes, per_size))

    def occlusion_ratio(self, visible: float, u: float) -> float:
        """Quantile ``u`` of (occluded score / unoccluded score) at this visible fraction
        (interpolated between the measured fractions; clamped at the smallest)."""
        per = np.array([np.interp(u, self.levels, row) for row in self.occ_ratio])
        return float(np.interp(visible, self.occ_visible, per))


def _surface_points(name: str) -> np.ndarray:
    """Points on the silhouette-relevant surface of an object (local frame)."""
    pts: list[np.ndarray] = []
    dirs = np.array([[x, y, z] for x in (-1, 0, 1) for y in (-1, 0, 1) for z in (-1, 0, 1) if (x, y, z) != (0, 0, 0)], float)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    ang = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    for p in object_primitives(name):
        if p.kind == SPHERE:
            pts.append(p.p0 + p.radius * dirs)
        elif p.kind == BOX:
            corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) * p.half
            pts.append(corners @ p.rot + p.p0)  # rot rows = box axes
        else:
            w = p.p1 - p.p0
            w = w / np.linalg.norm(w)
            a = np.cross(w, [1.0, 0.0, 0.0] if abs(w[0]) < 0.9 else [0.0, 1.0, 0.0])
            a /= np.linalg.norm(a)
            b = np.cross(w, a)
            ring = p.radius * (np.cos(ang)[:, None] * a + np.sin(ang)[:, None] * b)
            pts.append(p.p0 + ring)
            pts.append(p.p1 + ring)
            if p.kind == 1:  # capsule ends
                pts.append(p.p0 + p.radius * dirs)
                pts.append(p.p1 + p.radius * dirs)
    return np.concatenate(pts)


@dataclass
class _ObjectDraw:
    """The per-(trial, object) part of the draws: which table, and the persistent normals."""

    table: str
    z: dict[str, float]


class SimDetector:
    """The simulated detector stage (see the module docstring).

    ``miss_p``: extra independent miss probability per object and call
    (``[sim] detector_miss_p``); ``edge_sigma_px``: box edge noise (``[sim]
    detector_edge_sigma_px``); ``min_visible``: visible fraction below which an object
    vanishes (``[sim] detector_min_visible``); ``model``: ``calibrated`` | ``geometric``
    (``[sim] detector_model``); ``score_threshold``: the real detector's threshold
    (``[models] score_threshold``); ``calibration``: a table path or object (default: the
    shipped one)."""

    simulated = True

    def __init__(self, world: SimWorld, seed: int | None = None, edge_sigma_px: float = 2.0,
                 miss_p: float = 0.03, score_range: tuple[float, float] = (0.55, 0.95),
                 min_visible: float = 0.15, model: str = "calibrated", score_threshold: float = 0.3,
                 calibration: DetectorCalibration | str | Path | None = None) -> None:
        if model not in MODELS:
            raise ConfigError(f"SIL detector model must be one of {', '.join(MODELS)}, got {model!r}")
        for name, v, lo, hi in (("miss_p", miss_p, 0.0, 1.0), ("min_visible", min_visible, 0.0, 1.0),
                                ("score_threshold", score_threshold, 0.0, 1.0), ("edge_sigma_px", edge_sigma_px, 0.0, 1e3)):
            if not lo <= float(v) <= hi:
                raise ConfigError(f"SIL detector: {name} must be in {lo}..{hi}, got {v}")
        self.world = world
        self.seed = world.seed if seed is None else int(seed)
        self.edge_sigma_px = float(edge_sigma_px)
        self.miss_p = float(miss_p)
        self.score_range = score_range
        self.min_visible = float(min_visible)
        self.model = model
        self.score_threshold = float(score_threshold)
        self.calibration: DetectorCalibration | None = None
        if model == "calibrated":
            self.calibration = (calibration if isinstance(calibration, DetectorCalibration)
                                else DetectorCalibration.load(calibration))
        self._points: dict[str, np.ndarray] = {}
        self._draws: dict[tuple[int, int, int], _ObjectDraw] = {}
        self._class_ids = _coco_ids()
        self.calls = 0
        self.unrendered_frames = 0  # calls for frames whose render was not (or no longer) known

    @property
    def description(self) -> str:
        return DESCRIPTION[self.model]

    @classmethod
    def from_config(cls, world: SimWorld, cfg: Any, seed: int | None = None,
                    score_threshold: float | None = None) -> SimDetector:
        """From the ``[sim]`` section (``cfg.sim``, or a whole ``rt.config.Config``): keys
        ``detector_model``, ``detector_miss_p``, ``detector_edge_sigma_px``,
        ``detector_min_visible``; ``score_threshold`` defaults to ``[models]
        score_threshold`` when ``cfg`` is a whole config, else 0.3."""
        sim = getattr(cfg, "sim", cfg)
        if score_threshold is None:
            models = getattr(cfg, "models", None)
            score_threshold = float(models.score_threshold) if models is not None else 0.3
        return cls(world, seed=seed, miss_p=float(sim.detector_miss_p), edge_sigma_px=float(sim.detector_edge_sigma_px),
                   min_visible=float(sim.detector_min_visible), model=str(sim.detector_model),
                   score_threshold=float(score_threshold))

    # ------------------------------------------------------------------ geometry

    def true_boxes(self, t: float) -> list[tuple[str, str, tuple[float, float, float, float], float]]:
        """(id, class, clipped box, fraction of the unclipped box inside the image) per
        object at t (projected surface points: no occlusion)."""
        pose = self.world.camera_pose_at(t)
        intr = self.world.intrinsics
        out = []
        for o in self.world._t().placed:
            pts = self._points.get(o.class_name)
            if pts is None:  # once per class (``setdefault`` would build the points on every call)
                pts = self._points[o.class_name] = _surface_points(o.class_name)
            pc = (pts + o.base - pose.pos) @ pose.rot_wc  # world -> camera
            pc = pc[pc[:, 2] > 0.05]
            if len(pc) == 0:
                out.append((o.id, o.class_name, (0.0, 0.0, 0.0, 0.0), 0.0))
                continue
            u = intr.fx * pc[:, 0] / pc[:, 2] + intr.ppx
            v = intr.fy * pc[:, 1] / pc[:, 2] + intr.ppy
            x1, x2, y1, y2 = u.min(), u.max(), v.min(), v.max()
            area = max((x2 - x1) * (y2 - y1), 1e-9)
            cx1, cy1 = max(x1, 0.0), max(y1, 0.0)
            cx2, cy2 = min(x2, intr.width - 1.0), min(y2, intr.height - 1.0)
            if cx2 <= cx1 or cy2 <= cy1:
                out.append((o.id, o.class_name, (0.0, 0.0, 0.0, 0.0), 0.0))
                continue
            out.append((o.id, o.class_name, (cx1, cy1, cx2, cy2), (cx2 - cx1) * (cy2 - cy1) / area))
        return out

    def visible_objects(self, t: float, frame_index: int) -> list[dict[str, Any]]:
        """Per object of the frame: ``class``, ``visible`` fraction, ``box`` (of the visible
        pixels; the projected box when the render is unknown), ``size_px`` (sqrt of the
        silhouette box area, frame pixels), ``occlusion_known``."""
        vis = self.world.visibility(frame_index)
        out = []
        for k, (oid, name, box, in_image) in enumerate(self.true_boxes(t)):
            rec: dict[str, Any] = {"id": oid, "class": name, "index": k}
            if vis is None or self.model == "geometric":
                rec.update(visible=in_image, box=box, occlusion_known=False,
                           size_px=math.sqrt(max((box[2] - box[0]) * (box[3] - box[1]), 0.0)))
            else:
                row = vis[k]
                full, seen = int(row[STAT_FULL]), int(row[STAT_VISIBLE])
                vb, fb = row[STAT_VIS_BOX : STAT_VIS_BOX + 4], row[STAT_FULL_BOX : STAT_FULL_BOX + 4]
                frac = in_image * seen / full if full > 0 else 0.0
                size = math.sqrt(float(fb[2] - fb[0] + 1) * float(fb[3] - fb[1] + 1)) if full > 0 else 0.0
                rec.update(visible=frac, occlusion_known=True, size_px=size,
                           box=tuple(float(v) for v in vb) if seen > 0 else (0.0, 0.0, 0.0, 0.0))
            out.append(rec)
        return out

    # ------------------------------------------------------------------ detections

    def _draw_for(self, k: int, name: str) -> _ObjectDraw:
        key = (self.world._trial_serial, self.world.trial.index, k)
        d = self._draws.get(key)
        if d is None:
            if len(self._draws) > 64:
                self._draws.clear()
            cal = self.calibration
            assert cal is not None
            rng = np.random.default_rng(np.random.SeedSequence([self.seed, 7332, self.world.trial.index, k]))
            n = cal.references(name)
            own = n > 0 and rng.random() < n / (n + PRIOR_REFERENCES)
            reps = ["<true>", *(cal.confusions(name) if own else [])]
            z = rng.normal(size=len(reps))
            d = _ObjectDraw(name if own else "<pooled>", dict(zip(reps, (float(v) for v in z), strict=True)))
            self._draws[key] = d
        return d

    def detect_at(self, t: float, frame_index: int,
                  window: tuple[int, int, int, int] | None = None) -> list[Detection]:
        """Detections for the frame captured at session time t (index seeds the noise; the
        occlusion is that of the world's render of this frame index). ``window`` (x1, y1, x2,
        y2 px): the run looks at that part of the frame only, scaled up to the network input
        (``rt.perception.detector_zoom``): each object's visible part is clipped to it, and
        its network size (and so its score) and box noise follow the window's scale."""
        self.calls += 1
        intr = self.world.intrinsics
        dets: list[Detection] = []
        objs = self.visible_objects(t, frame_index)
        if objs and not objs[0]["occlusion_known"] and self.model == "calibrated":
            self.unrendered_frames += 1
        full_scale = self._net_scale(intr.height, intr.width)
        scale, sigma = full_scale, self.edge_sigma_px
        lo_x, lo_y, hi_x, hi_y = 0.0, 0.0, intr.width - 1.0, intr.height - 1.0
        if window is not None:
            wx1, wy1, wx2, wy2 = (int(v) for v in window)
            scale = self._net_scale(wy2 - wy1, wx2 - wx1)
            sigma = self.edge_sigma_px * full_scale / scale  # the same network-pixel error, finer in the frame
            lo_x, lo_y, hi_x, hi_y = float(wx1), float(wy1), wx2 - 1.0, wy2 - 1.0
        for rec in objs:
            k, name, box = rec["index"], rec["class"], rec["box"]
            if window is not None:
                rec = dict(rec)
                cb = (max(box[0], lo_x), max(box[1], lo_y), min(box[2], hi_x), min(box[3], hi_y))
                area = (box[2] - box[0]) * (box[3] - box[1])
                inside = (max(cb[2] - cb[0], 0.0) * max(cb[3] - cb[1], 0.0) / area) if area > 0 else 0.0
                rec["visible"] = rec["visible"] * inside
                box = cb
            rng = np.random.default_rng(np.random.SeedSequence([self.seed, 7331, int(frame_index), k]))
            miss = rng.random() < self.miss_p
            noise = rng.normal(0.0, sigma, 4)
            if self.model == "geometric":
                score = float(rng.uniform(*self.score_range))
                found = [(name, score)] if not miss and rec["visible"] >= max(self.min_visible, 0.3) else []
            else:
                found = [] if miss or rec["visible"] < self.min_visible else self._scores(rec, rng, scale)
            if not found:
                continue
            x1 = float(np.clip(box[0] + noise[0], lo_x, hi_x))
            y1 = float(np.clip(box[1] + noise[1], lo_y, hi_y))
            x2 = float(np.clip(box[2] + noise[2], lo_x, hi_x))
            y2 = float(np.clip(box[3] + noise[3], lo_y, hi_y))
            if x2 - x1 < 2 or y2 - y1 < 2:
                continue
            for cls, score in found:
                dets.append(Detection(self._class_ids.get(cls, 80), cls, score, (x1, y1, x2, y2)))
        dets.sort(key=lambda d: -d.score)
        return dets

    def _net_scale(self, h: float, w: float) -> float:
        """Network-input pixels per image pixel of an h x w image (the letterbox scale)."""
        hw = self.calibration.input_hw if self.calibration is not None else NET_INPUT_HW
        return min(hw[0] / h, hw[1] / w)

    def _scores(self, rec: dict[str, Any], rng: np.random.Generator, net: float) -> list[tuple[str, float]]:
        """(class, score) reported for one object (calibrated model; ``net``: network pixels
        per image pixel), threshold applied."""
        cal = self.calibration
        assert cal is not None
        name = rec["class"]
        draw = self._draw_for(rec["index"], name)
        size = rec["size_px"] * net
        a, b = math.sqrt(cal.rho), math.sqrt(1.0 - cal.rho)
        out = []
        for rep, z_obj in draw.z.items():
            u = _phi(a * z_obj + b * float(rng.normal()))
            s = cal.score(draw.table, rep, size, u) * cal.occlusion_ratio(rec["visible"], u)
            if s >= self.score_threshold and s > 0.0:
                out.append((name if rep == "<true>" else rep, round(min(s, 1.0), 5)))
        return out

    def detect(self, bgr: np.ndarray) -> list[Detection]:
        """``Detector.detect`` signature: detections for the world's most recent render
        (``bgr`` itself is not looked at; prefer ``detect_frame`` on a worker thread)."""
        t, index = self.world.last_render
        return self.detect_at(t, index)

    def detect_frame(self, frame: Any, window: tuple[int, int, int, int] | None = None) -> list[Detection]:
        """Detections for a ``Frame`` from ``SimCamera`` (uses its timestamp and index)."""
        return self.detect_at(frame.timestamp_s, frame.index, window)
