"""Calibrate the SIL detector stage from the SHIPPED detector on real COCO photographs.

    .venv/bin/python tools/calibrate_sim_detector.py [--coco ../shared/data/coco]
        [--out rt/sim/detector_calibration.json] [--views-out views.jsonl]

The SIL scene is flat-shaded primitives, which the shipped detector (manifest entry
``detector``, NanoDet-g) cannot recognise; so the SIL stage (``rt.sim.detector``) does
not run it on rendered frames. Instead it reproduces how the shipped detector behaves on
*real* objects of the same class, pixel size and visible fraction. This tool measures
that on the COCO val2017 images in ``../shared/data/coco`` and writes the table.

The COCO copy has no box annotations. Protocol (all of it in this file):

1. References: objects of the class ``../shared/data/README.md`` says the image holds,
   that the shipped detector finds at its native resolution with score >= 0.3 (the
   runtime threshold) and that the author checked by eye to be one real object with a
   tight box (``REFERENCES``; rejected candidates are listed in ``REJECTED``). So the
   table says how the detector's output *degrades* from a view in which it sees the
   object; objects it never sees at all are not in it (see ``EYE_COUNT``: they are the
   reason for the ``[sim] detector_miss_p`` floor, not modelled by the table).
2. Views: each reference is cut out and scaled into a 640x480 canvas (the SIL camera's
   frame; the detector letterboxes it by 0.65) so that the square root of its box area is
   ``SIZES_NET_PX`` network-input pixels (the SIL objects span 19-72), at 5 small shifts
   and scales (``JITTER``); canvas outside the photograph = its mean colour; at most 1.5x
   upsampling. Occlusion: at two sizes, a flat grey band (the SIL arm's grey) covers the
   box from one side (left/right/top/bottom) leaving ``VISIBLE`` of it.
3. Per view, the detector (threshold 0.05) runs; each class's best score among
   detections overlapping the reference (IoU >= 0.5 with the full box or, occluded, with
   its visible part) is recorded; 0 = none.
4. Derived: per class and size, quantiles of the true class's score and of every other
   class that scored >= 0.1 there (confusions); per visible fraction, the median ratio of
   the occluded to the unoccluded true-class score, and the IoU of the detector's box with
   the visible part and with the full box; the intra-object correlation of the score
   ranks across the jitter views (``rho``: the SIL draws a persistent per-object part).

Fork and pitcher have no reference (no such object in the images; COCO has no pitcher
class): the SIL stage uses the pooled table for them and says so (``source``).
Nothing of the images is stored: only the derived numbers and this provenance.
"""

from __future__ import annotations

import argparse
import datetime
import hashlib
import json
import math
import re
import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_COCO = ROOT.parent / "shared" / "data" / "coco"
DEFAULT_OUT = ROOT / "rt" / "sim" / "detector_calibration.json"

# (image id, class, native box (x1, y1, x2, y2) px as the shipped detector gives it, what it is)
REFERENCES: list[tuple[str, str, tuple[int, int, int, int], str]] = [
    ("000000001503", "mouse", (124, 180, 158, 199), "computer mouse on a desk (image 320x240)"),
    ("000000002149", "apple", (335, 70, 585, 316), "green apple, right, whole"),
    ("000000002149", "apple", (82, 72, 338, 323), "green apple, left, whole"),
    ("000000002149", "apple", (1, 238, 241, 395), "green apple, bottom left, cut by the image edge"),
    ("000000002149", "apple", (238, 309, 405, 395), "green apple, bottom, partly behind the others"),
    ("000000002592", "cup", (221, 33, 436, 242), "white mug with handle"),
    ("000000003845", "cup", (111, 0, 188, 58), "drinking glass, cut by the top edge"),
    ("000000003845", "carrot", (212, 136, 277, 196), "carrot slice in a stir-fry"),
    ("000000003845", "carrot", (259, 188, 298, 266), "carrot slice in a stir-fry"),
    ("000000003845", "carrot", (182, 255, 255, 321), "carrot slices in a stir-fry"),
    ("000000005600", "bowl", (125, 0, 377, 180), "metal bowl, cut by the top edge"),
    ("000000007574", "bottle", (293, 297, 345, 389), "green detergent bottle"),
    ("000000007574", "bottle", (503, 313, 534, 391), "blue gin bottle"),
]
# candidates of the README class with native score >= 0.3 that were not taken, and why
REJECTED = [
    ("000000002149", "apple", (14, 70, 632, 415), "one box around the whole group of apples"),
    ("000000003845", "carrot", (137, 274, 177, 304), "not checked by eye (small, cluttered)"),
    ("000000003845", "carrot", (171, 242, 216, 280), "not checked by eye (small, cluttered)"),
    ("000000007574", "bottle", (205, 56, 232, 92), "dark glass on top of a cabinet: vase or bottle, unclear"),
    ("000000007574", "bottle", (242, 57, 268, 94), "dark glass on top of a cabinet: vase or bottle, unclear"),
    ("000000007574", "bottle", (277, 249, 296, 284), "too small to tell"),
    ("000000007574", "bottle", (322, 285, 353, 381), "overlaps the detergent bottle and a paper roll"),
    ("000000007574", "bottle", (331, 270, 355, 343), "overlaps the detergent bottle and a paper roll"),
]
# objects of the README classes counted by eye in the README images (all sizes, natural
# occlusion) and how many of them the shipped detector boxes with score >= 0.3 at native
# resolution (IoU >= 0.5 by eye): context for the table's recall, not used by the model
EYE_COUNT = {
    "mouse": {"seen": 1, "detected": 1, "images": ["000000001503"]},
    "apple": {"seen": 6, "detected": 4, "images": ["000000002149"]},
    "cup": {"seen": 2, "detected": 2, "images": ["000000002592", "000000003845"]},
    "bowl": {"seen": 2, "detected": 1, "images": ["000000005600"], "note": "the second, lower bowl only by a box 0.41 at IoU ~0.5"},
    "bottle": {"seen": None, "detected": 2, "images": ["000000007574"], "note": "a cluttered kitchen: >= 6 bottles, not all countable"},
    "carrot": {"seen": None, "detected": 3, "images": ["000000003845"], "note": "carrot slices in a stir-fry, > 10, not all countable"},
}
POOLED_ONLY = {"fork": "no fork in the images", "pitcher": "COCO has no pitcher class: the shipped detector can never report one"}

CANVAS_WH = (640, 480)
SIZES_NET_PX = (14, 20, 28, 40, 56, 80, 113)
OCCLUSION_SIZES = (28, 56)
VISIBLE = (1.0, 0.8, 0.6, 0.45, 0.3, 0.15)
SIDES = ("left", "right", "top", "bottom")
JITTER = ((0, 0, 1.0), (7, 3, 1.05), (-5, 6, 0.95), (4, -7, 1.0), (-7, -2, 1.03))  # dx, dy px, scale
MAX_UPSAMPLE = 1.5
QUANTILES = tuple(round(q, 2) for q in np.linspace(0.0, 1.0, 21))
MATCH_IOU = 0.5
SCORE_FLOOR = 0.05
CONFUSION_MIN = 0.1
OCCLUDER_BGR = (128, 128, 128)  # rt.sim.objects.Primitive's default grey (the SIL arm)


def iou(a, b) -> float:  # noqa: ANN001 - 4-sequences
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    ua = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / ua if ua > 0 else 0.0


def make_view(img: np.ndarray, box, net_px: float, net_scale: float, dx: float, dy: float, ds: float):  # noqa: ANN001
    """(canvas 640x480, mapped box) with the box's sqrt(area) = net_px network pixels, or None
    when that needs more than MAX_UPSAMPLE."""
    w, h = box[2] - box[0], box[3] - box[1]
    s = ds * (net_px / net_scale) / math.sqrt(w * h)
    if s > MAX_UPSAMPLE:
        return None
    cw, ch = CANVAS_WH
    resized = cv2.resize(img, None, fx=s, fy=s, interpolation=cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR)
    cx, cy = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2
    ox, oy = int(round(cw / 2 + dx - s * cx)), int(round(ch / 2 + dy - s * cy))
    canvas = np.empty((ch, cw, 3), np.uint8)
    canvas[:] = img.reshape(-1, 3).mean(axis=0).astype(np.uint8)
    x0, y0 = max(ox, 0), max(oy, 0)
    x1, y1 = min(ox + resized.shape[1], cw), min(oy + resized.shape[0], ch)
    if x1 > x0 and y1 > y0:
        canvas[y0:y1, x0:x1] = resized[y0 - oy : y1 - oy, x0 - ox : x1 - ox]
    mapped = (s * box[0] + ox, s * box[1] + oy, s * box[2] + ox, s * box[3] + oy)
    return canvas, mapped


def occlude(canvas: np.ndarray, box, visible: float, side: str):  # noqa: ANN001
    """Cover the box from ``side`` with the grey band (to the canvas edge, 30 % beyond the box
    across); return the visible part of the box."""
    x1, y1, x2, y2 = box
    w, h = x2 - x1, y2 - y1
    c = 1.0 - visible
    H, W = canvas.shape[:2]
    if side == "left":
        band, vis = (0, y1 - 0.3 * h, x1 + c * w, y2 + 0.3 * h), (x1 + c * w, y1, x2, y2)
    elif side == "right":
        band, vis = (x2 - c * w, y1 - 0.3 * h, W, y2 + 0.3 * h), (x1, y1, x2 - c * w, y2)
    elif side == "top":
        band, vis = (x1 - 0.3 * w, 0, x2 + 0.3 * w, y1 + c * h), (x1, y1 + c * h, x2, y2)
    else:
        band, vis = (x1 - 0.3 * w, y2 - c * h, x2 + 0.3 * w, H), (x1, y1, x2, y2 - c * h)
    if c > 0:
        bx1, by1 = int(max(round(band[0]), 0)), int(max(round(band[1]), 0))
        bx2, by2 = int(min(round(band[2]), W)), int(min(round(band[3]), H))
        shade = np.linspace(0.85, 1.1, max(by2 - by1, 1))[:, None, None]
        canvas[by1:by2, bx1:bx2] = np.clip(np.array(OCCLUDER_BGR)[None, None, :] * shade, 0, 255).astype(np.uint8)
    return vis


def best_scores(dets, targets) -> tuple[dict[str, float], dict[str, tuple[float, ...]]]:  # noqa: ANN001
    """Per class: the best score of a detection overlapping any target box (IoU >= MATCH_IOU)."""
    scores: dict[str, float] = {}
    boxes: dict[str, tuple[float, ...]] = {}
    for d in dets:
        if max(iou(d.box, t) for t in targets) >= MATCH_IOU and d.score > scores.get(d.class_name, 0.0):
            scores[d.class_name] = float(d.score)
            boxes[d.class_name] = tuple(float(v) for v in d.box)
    return scores, boxes


def quantiles(values: list[float]) -> list[float]:
    return [round(float(v), 4) for v in np.quantile(np.asarray(values, float), QUANTILES)]


def icc_of_ranks(groups: list[list[float]]) -> float:
    """One-way intraclass correlation of the normal scores of the values' pooled ranks."""
    from scipy.stats import norm, rankdata

    flat = np.concatenate([np.asarray(g, float) for g in groups])
    z = norm.ppf((rankdata(flat) - 0.5) / len(flat))
    out, i = [], 0
    for g in groups:
        out.append(z[i : i + len(g)])
        i += len(g)
    k = np.mean([len(g) for g in out])
    grand = z.mean()
    msb = sum(len(g) * (g.mean() - grand) ** 2 for g in out) / (len(out) - 1)
    msw = sum(((g - g.mean()) ** 2).sum() for g in out) / (len(z) - len(out))
    return float(max(0.0, (msb - msw) / (msb + (k - 1) * msw)))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--coco", type=Path, default=DEFAULT_COCO, help="folder of the COCO images (default: %(default)s)")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="calibration JSON to write (default: %(default)s)")
    ap.add_argument("--views-out", type=Path, default=None, help="also write every view's record (JSON lines)")
    args = ap.parse_args(argv)
    if not args.coco.is_dir():
        print(f"calibrate_sim_detector: COCO folder not found: {args.coco}", file=sys.stderr)
        return 1
    from rt.config import load_config
    from rt.perception.detector import Detector
    from rt.perception.models import model_entry

    # the runtime's default detector at its configured input size ([models] detector, detector_input_hw)
    models = load_config(None).models
    det = Detector(models.detector, score_threshold=SCORE_FLOOR, threads=1, input_hw=models.detector_input_hw or None)
    in_h, in_w = det.input_hw
    net_scale = min(in_h / CANVAS_WH[1], in_w / CANVAS_WH[0])
    images: dict[str, np.ndarray] = {}
    digests: dict[str, str] = {}
    for iid, *_ in REFERENCES:
        if iid not in images:
            path = args.coco / f"{iid}.jpg"
            if not path.is_file():
                print(f"calibrate_sim_detector: image not found: {path}", file=sys.stderr)
                return 1
            images[iid] = cv2.imread(str(path))
            digests[iid] = hashlib.sha256(path.read_bytes()).hexdigest()
    # 1. the references are the verified objects this detector finds at native resolution
    #    (score >= 0.3, its box on the verified one); the others are listed as not reproduced
    refs, not_reproduced = [], []
    for ref in REFERENCES:
        iid, cls, box, what = ref
        found = [d for d in det.detect(images[iid]) if d.class_name == cls and iou(d.box, box) >= 0.7]
        if found and max(d.score for d in found) >= 0.3:
            refs.append(ref)
        else:
            not_reproduced.append(ref)
            print(f"calibrate_sim_detector: reference {iid} {cls} {box} ({what}) not found by {models.detector} "
                  "at native resolution: left out", file=sys.stderr)
    if not refs:
        print("calibrate_sim_detector: the detector finds none of the references", file=sys.stderr)
        return 1
    views: list[dict] = []
    n_total = len(refs) * (len(SIZES_NET_PX) * len(JITTER) + len(OCCLUSION_SIZES) * len(SIDES) * (len(VISIBLE) - 1))
    done = 0
    for r, (iid, cls, box, _what) in enumerate(refs):
        img = images[iid]
        for size in SIZES_NET_PX:
            for j, (dx, dy, ds) in enumerate(JITTER):
                done += 1
                v = make_view(img, box, size, net_scale, dx, dy, ds)
                if v is None:
                    continue
                canvas, mapped = v
                scores, _ = best_scores(det.detect(canvas), [mapped])
                views.append({"ref": r, "class": cls, "kind": "size", "size": size, "jitter": j, "scores": scores})
        for size in OCCLUSION_SIZES:
            base = make_view(img, box, size, net_scale, 0, 0, 1.0)
            if base is None:
                continue
            for side in SIDES:
                for vis in VISIBLE[1:]:
                    done += 1
                    canvas, mapped = base[0].copy(), base[1]
                    vbox = occlude(canvas, mapped, vis, side)
                    scores, boxes = best_scores(det.detect(canvas), [mapped, vbox])
                    rec = {"ref": r, "class": cls, "kind": "occlusion", "size": size, "side": side, "visible": vis,
                           "scores": scores}
                    if cls in boxes:
                        rec["iou_visible"] = round(iou(boxes[cls], vbox), 4)
                        rec["iou_full"] = round(iou(boxes[cls], mapped), 4)
                    views.append(rec)
        print(f"\rviews {done}/{n_total}", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    if args.views_out:
        with open(args.views_out, "w") as fh:
            for v in views:
                fh.write(json.dumps(v) + "\n")

    # 4. derived tables
    size_views = [v for v in views if v["kind"] == "size"]
    classes = sorted({c for _, c, _, _ in refs})

    def score_table(vs: list[dict], cls: str | None) -> dict[str, dict[str, list[float]]]:
        """{reported class: {size: quantiles}} for views of true class ``cls`` (None: all)."""
        out: dict[str, dict[str, list[float]]] = {}
        own = [v for v in vs if cls is None or v["class"] == cls]
        reported = {"<true>"} | {k for v in own for k, s in v["scores"].items() if k != v["class"] and s >= CONFUSION_MIN}
        for rep in sorted(reported):
            row = {}
            for size in SIZES_NET_PX:
                at = [v for v in own if v["size"] == size]
                if not at:
                    continue
                vals = [v["scores"].get(v["class"] if rep == "<true>" else rep, 0.0) for v in at]
                row[str(size)] = quantiles(vals)
            out[rep] = row
        return out

    def n_views(cls: str | None) -> dict[str, int]:
        return {str(s): sum(1 for v in size_views if (cls is None or v["class"] == cls) and v["size"] == s)
                for s in SIZES_NET_PX}

    table = {}
    for cls in classes:
        table[cls] = {"source": "measured", "references": sum(1 for _, c, _, _ in refs if c == cls),
                      "views": n_views(cls), "scores": score_table(size_views, cls)}
    pooled = {"source": "pooled over the measured classes", "references": len(refs), "views": n_views(None),
              "scores": {"<true>": score_table(size_views, None)["<true>"]}}
    # occlusion: ratio of occluded to unoccluded (same size, same reference) true-class score
    unocc = {(v["ref"], v["size"]): v["scores"].get(v["class"], 0.0) for v in size_views if v["jitter"] == 0}
    occ_rows = []
    for vis in VISIBLE:
        ratios, detected, iv, ifull = [], [], [], []
        for v in views:
            if v["kind"] != "occlusion" or v["visible"] != vis:
                continue
            s0 = unocc.get((v["ref"], v["size"]), 0.0)
            s = v["scores"].get(v["class"], 0.0)
            if s0 > 0:
                ratios.append(min(s / s0, 2.0))
            detected.append(s >= 0.3)
            if "iou_visible" in v:
                iv.append(v["iou_visible"])
                ifull.append(v["iou_full"])
        if vis == 1.0:
            ratios = [1.0]
            detected = [unocc[k] >= 0.3 for k in unocc if k[1] in OCCLUSION_SIZES]
        occ_rows.append({"visible": vis, "views": len(detected), "score_ratio_median": round(float(np.median(ratios)), 4),
                         "score_ratio_quantiles": quantiles(ratios),
                         "detected_at_0.3": round(float(np.mean(detected)), 4),
                         "box_iou_with_visible_median": round(float(np.median(iv)), 4) if iv else None,
                         "box_iou_with_full_median": round(float(np.median(ifull)), 4) if ifull else None})
    groups = []
    for r in range(len(refs)):
        for size in SIZES_NET_PX:
            g = [v["scores"].get(v["class"], 0.0) for v in size_views if v["ref"] == r and v["size"] == size]
            if len(g) >= 3 and max(g) > 0:
                groups.append(g)
    entry = model_entry(models.detector)
    result = {
        "format": "prosthand-sim-detector-calibration/1",
        "provenance": {
            "tool": "tools/calibrate_sim_detector.py",
            "created_utc": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "detector": {"manifest": models.detector, "file": entry["file"], "sha256": entry["sha256"],
                         "input_hw": [in_h, in_w], "score_floor": SCORE_FLOOR},
            "images": {"source": "COCO val2017 copy in ../shared/data/coco (CC BY 4.0); nothing of them is stored here",
                       "sha256": digests},
            "references": [{"image": i, "class": c, "native_box": list(b), "what": w} for i, c, b, w in refs],
            "rejected": [{"image": i, "class": c, "native_box": list(b), "why": w} for i, c, b, w in REJECTED],
            "not_reproduced": [{"image": i, "class": c, "native_box": list(b), "what": w}
                               for i, c, b, w in not_reproduced],
            "eye_count": EYE_COUNT,
            "protocol": "see the docstring of tools/calibrate_sim_detector.py and docs/sim.md, 'SIL detector stage'",
        },
        "canvas_wh": list(CANVAS_WH),
        "size": "sqrt(box area) in network-input pixels (frame pixels x the letterbox scale)",
        "sizes_net_px": list(SIZES_NET_PX),
        "quantile_levels": list(QUANTILES),
        "match_iou": MATCH_IOU,
        "confusion_min_score": CONFUSION_MIN,
        "rho": round(icc_of_ranks(groups), 4),
        "classes": table,
        "pooled": pooled,
        "pooled_only": POOLED_ONLY,
        "occlusion": occ_rows,
        "occlusion_sizes_net_px": list(OCCLUSION_SIZES),
    }
    text = json.dumps(result, indent=1)
    # one line per list of numbers (a quantile row), not one line per number
    text = re.sub(r"\[\s*([-0-9.eE,\s]+?)\s*\]", lambda m: "[" + ", ".join(m.group(1).split()).replace(",,", ",") + "]", text)
    args.out.write_text(text + "\n")
    # summary table
    print(f"wrote {args.out} ({len(views)} views of {len(refs)} references)")
    print("recall at score >= 0.3 (fraction of views), by size (network px):")
    print(f"{'class':<10}" + "".join(f"{s:>7}" for s in SIZES_NET_PX) + "   confusions >= 0.3 (any size)")
    for cls in [*classes, None]:
        name = cls or "pooled"
        own = [v for v in size_views if cls is None or v["class"] == cls]
        row = ""
        for s in SIZES_NET_PX:
            at = [v for v in own if v["size"] == s]
            row += f"{np.mean([v['scores'].get(v['class'], 0) >= 0.3 for v in at]):>7.2f}" if at else f"{'-':>7}"
        conf: dict[str, int] = {}
        for v in own:
            for k, sc in v["scores"].items():
                if k != v["class"] and sc >= 0.3:
                    conf[k] = conf.get(k, 0) + 1
        cs = ", ".join(f"{k} {n / len(own):.2f}" for k, n in sorted(conf.items(), key=lambda kv: -kv[1]))
        print(f"{name:<10}{row}   {cs}")
    print("occlusion (sizes " + "/".join(map(str, OCCLUSION_SIZES)) + " px): visible, score ratio median, detected >= 0.3, "
          "box IoU with visible part / full box")
    for row in occ_rows:
        print(f"  {row['visible']:.2f}  {row['score_ratio_median']:.2f}  {row['detected_at_0.3']:.2f}  "
              f"{row['box_iou_with_visible_median']} / {row['box_iou_with_full_median']}")
    print(f"rho (score-rank correlation within an object's jittered views) = {result['rho']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
