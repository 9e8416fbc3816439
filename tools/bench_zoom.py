"""Foveated detection on real photographs: does the shipped detector find a small object
better in a zoomed window of the same 640x480 frame? (MEASURED on REAL images.)

The SIL's detector stage models a zoomed run (``[models] detector_zoom``) as the calibrated
table read at the object's zoomed network size (docs/sim.md). That table was measured on
views rendered at each size from the full photograph, with more detail than a window cut
from a 640x480 frame and scaled up can have. This bench measures the real case: each
reference object of ``tools/calibrate_sim_detector.py`` (COCO photographs, checked by eye)
is placed in a 640x480 canvas at a small full-frame network size (14-40 px at the 0.65
letterbox scale; 5 small shifts and scales each), then the shipped ONNX detector runs on
the whole canvas and on a window 1/zoom of it around the object, as
``rt.perception.detector_zoom`` places it (the window's position is jittered too).
Recall = the true class at score >= 0.3 on a box with IoU >= 0.5. It prints a table: per
size, recall on the whole frame, in the window, and what the SIL's table says for the
object's size and for the zoomed size (the model), per class and pooled.

    .venv/bin/python tools/bench_zoom.py [--zoom 2] [--coco DIR] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # also runnable as tools/bench_zoom.py
from tools.calibrate_sim_detector import (
    CANVAS_WH,
    DEFAULT_COCO,
    JITTER,
    REFERENCES,
    best_scores,
    iou,
    make_view,
)

SIZES = (14, 20, 28, 40)
THRESHOLD = 0.3


def window_around(box: tuple[float, ...], zoom: float, shift: tuple[float, float]) -> tuple[int, int, int, int]:
    """The 1/zoom window of the canvas around ``box``, its centre shifted by ``shift`` (fractions
    of the window) and clamped into the canvas."""
    cw, ch = CANVAS_WH
    ww, wh = int(round(cw / zoom)), int(round(ch / zoom))
    cx = (box[0] + box[2]) / 2 + shift[0] * ww
    cy = (box[1] + box[3]) / 2 + shift[1] * wh
    x1 = int(round(min(max(cx - ww / 2, 0), cw - ww)))
    y1 = int(round(min(max(cy - wh / 2, 0), ch - wh)))
    return x1, y1, x1 + ww, y1 + wh


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--coco", type=Path, default=DEFAULT_COCO, help="folder of the COCO images (default: %(default)s)")
    ap.add_argument("--zoom", type=float, default=2.0, help="window = 1/zoom of the frame (default: %(default)s)")
    ap.add_argument("--json", action="store_true", help="print the results as one JSON object instead of the table")
    args = ap.parse_args(argv)
    if not args.coco.is_dir():
        print(f"bench_zoom: COCO folder not found: {args.coco} (../shared/data/coco)", file=sys.stderr)
        return 1
    from rt.config import load_config
    from rt.perception.detector import Detector
    from rt.sim.detector import DetectorCalibration

    models = load_config(None).models
    det = Detector(models.detector, score_threshold=0.05, threads=1, input_hw=models.detector_input_hw or None)
    cal = DetectorCalibration.load()
    in_h, in_w = det.input_hw
    net_scale = min(in_h / CANVAS_WH[1], in_w / CANVAS_WH[0])
    shifts = ((0.0, 0.0), (0.2, -0.1), (-0.25, 0.15), (0.1, 0.25), (-0.15, -0.2))  # the object off the window's centre
    rows: list[dict] = []
    images: dict[str, np.ndarray] = {}
    for iid, cls, box, _what in REFERENCES:
        path = args.coco / f"{iid}.jpg"
        if not path.is_file():
            print(f"bench_zoom: image not found: {path}", file=sys.stderr)
            return 1
        img = images.setdefault(iid, cv2.imread(str(path)))
        if not any(d.class_name == cls and iou(d.box, box) >= 0.7 and d.score >= THRESHOLD for d in det.detect(img)):
            continue  # as the calibration: only objects the detector finds at native resolution
        for size in SIZES:
            for (dx, dy, ds), shift in zip(JITTER, shifts, strict=True):
                v = make_view(img, box, size, net_scale, dx, dy, ds)
                if v is None:
                    continue
                canvas, mapped = v
                full, _ = best_scores(det.detect(canvas), [mapped])
                win = window_around(mapped, args.zoom, shift)
                inside = win[0] <= mapped[0] and mapped[2] <= win[2] and win[1] <= mapped[1] and mapped[3] <= win[3]
                zoomed, _ = best_scores(det.detect(canvas, win), [mapped]) if inside else ({}, {})
                rows.append({"class": cls, "size": size, "inside": inside, "full": full.get(cls, 0.0),
                             "zoom": zoomed.get(cls, 0.0)})
    out: dict = {"zoom": args.zoom, "threshold": THRESHOLD, "detector": str(models.detector), "views": len(rows),
                 "by_size": {}}
    for size in SIZES:
        sel = [r for r in rows if r["size"] == size and r["inside"]]
        if not sel:
            continue
        classes = sorted({r["class"] for r in sel})
        rec = {"views": len(sel),
               "recall_full": round(float(np.mean([r["full"] >= THRESHOLD for r in sel])), 3),
               "recall_zoom": round(float(np.mean([r["zoom"] >= THRESHOLD for r in sel])), 3),
               # the SIL's model: the table's recall at the object's size and at the zoomed size
               "table_at_size": round(float(np.mean([_table_recall(cal, r["class"], size) for r in sel])), 3),
               "table_at_zoomed_size": round(float(np.mean([_table_recall(cal, r["class"], size * args.zoom)
                                                           for r in sel])), 3),
               "per_class": {c: {"views": sum(r["class"] == c for r in sel),
                                 "full": round(float(np.mean([r["full"] >= THRESHOLD for r in sel if r["class"] == c])), 3),
                                 "zoom": round(float(np.mean([r["zoom"] >= THRESHOLD for r in sel if r["class"] == c])), 3)}
                             for c in classes}}
        out["by_size"][str(size)] = rec
    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    print(f"MEASURED on REAL photographs (COCO references), {models.detector}, zoom {args.zoom:g}, "
          f"recall at score >= {THRESHOLD} ({out['views']} views)")
    print("| full-frame size (net px) | views | whole frame | zoomed window | SIL table at size | SIL table at zoomed size |")
    print("|---|---|---|---|---|---|")
    for size, r in out["by_size"].items():
        print(f"| {size} | {r['views']} | {r['recall_full']:.2f} | {r['recall_zoom']:.2f} | {r['table_at_size']:.2f} | "
              f"{r['table_at_zoomed_size']:.2f} |")
    for size, r in out["by_size"].items():
        parts = ", ".join(f"{c} {v['full']:.2f} -> {v['zoom']:.2f} (n={v['views']})" for c, v in r["per_class"].items())
        print(f"  {size} px: {parts}")
    return 0


def _table_recall(cal, cls: str, size: float) -> float:  # noqa: ANN001
    """Recall at THRESHOLD of the SIL table for an object of ``cls`` at ``size`` net px: the
    fraction of quantile levels whose score passes (the class's own table when it has one)."""
    table = cls if cal.references(cls) > 0 else "<pooled>"
    levels = np.linspace(0.0, 1.0, 201)
    return float(np.mean([cal.score(table, "<true>", size, float(u)) >= THRESHOLD for u in levels]))


if __name__ == "__main__":
    raise SystemExit(main())
