"""Box tracker between detector runs: accuracy on real COCO images under a moving head
camera, and cost per call.

Real images, synthetic motion: each COCO image of ``../shared/data/coco`` is scaled to
960 x 720 and a 640 x 480 window moves over it like a head camera looking around: each
second 0.5 s still, then a 160 px turn in 0.5 s (raised cosine, up to 500 px/s, about
75 deg/s at the D455's fx = 385 px), alternating left and right, with a slow vertical
drift (0.3 Hz, 30 px). The detector (the default
configuration) runs on the real crop of every ``90 / detector_hz``-th frame of a 90 Hz
sequence (3 s). The true box of an object on frame k is its box on the whole image
(the float model, its input sized so that objects have the scale the detector sees on a
crop) moved by the window offset, which is exact for a pure translation; objects with score >= 0.5 whose true box stays inside the window
(and is not cut by it) count. Per 90 Hz frame, each true box is compared with

- ``hold``: the last detection (what the loop has today between detector runs),
- ``tracker``: ``BoxTracker.predict`` at the frame time,

as the IoU with the same-class box nearest to it (0 when there is none). A second figure
isolates the motion: the truth is the last detection itself moved with the window since
its frame, so detector differences drop out. Tracker
settings (``alpha``, ``beta``) are chosen on one half of the images and reported on the
other half, both ways (2-fold cross-validation over images); the default ones are
reported too.

    .venv/bin/python tools/bench_tracker.py [--detector-hz 15] [--seconds 2] [--quick]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rt.perception.box_tracker import BoxTracker  # noqa: E402
from rt.perception.detection_agreement import box_iou  # noqa: E402
from rt.perception.detector import Detection, Detector  # noqa: E402

COCO = ROOT.parent / "shared" / "data" / "coco"
RATE = 90.0
BIG = (960, 720)
WIN = (640, 480)


def offset(t: float) -> tuple[float, float]:
    """Window offset (px) at ``t``: each second the head holds still for 0.5 s, then turns
    by 160 px in 0.5 s (raised cosine, peak 500 px/s), alternating left and right; a slow
    vertical drift (0.3 Hz, 30 px) on top."""
    k, u = int(t // 1.0), t % 1.0
    left, right = 80.0, 240.0
    a, b = (left, right) if k % 2 == 0 else (right, left)
    x = a if u < 0.5 else a + (b - a) * 0.5 * (1.0 - np.cos(np.pi * (u - 0.5) / 0.5))
    y = (BIG[1] - WIN[1]) / 2 + 30.0 * np.sin(2 * np.pi * 0.3 * t)
    return float(x), float(y)


def crop(img: np.ndarray, t: float) -> tuple[np.ndarray, float, float]:
    import cv2

    ox, oy = offset(t)
    m = np.float32([[1, 0, -ox], [0, 1, -oy]])  # sub-pixel window: bilinear
    return cv2.warpAffine(img, m, WIN, flags=cv2.INTER_LINEAR), ox, oy


def sequences(detector: Detector, reference: Detector, seconds: float, every: int) -> list[dict]:
    import cv2

    out = []
    for path in sorted(COCO.glob("*.jpg")):
        big = cv2.resize(cv2.imread(str(path)), BIG, interpolation=cv2.INTER_LINEAR)
        truth = [d for d in reference.detect(big) if d.score >= 0.5]
        n = int(seconds * RATE)
        runs = {}
        for k in range(0, n, every):
            frame, _, _ = crop(big, k / RATE)
            runs[k] = detector.detect(frame)
        out.append({"image": path.stem, "truth": truth, "runs": runs, "frames": n})
    return out


def _nearest_iou(box: tuple[float, ...], cls: str, cands: list[tuple[str, tuple[float, ...]]]) -> float:
    best = 0.0
    for c, b in cands:
        if c == cls:
            best = max(best, box_iou(box, b))
    return best


def evaluate(seq: dict, every: int, tracker: BoxTracker | None, names: list[str]) -> list[float]:
    """IoU of every countable true box on every frame with the method's boxes."""
    ious = []
    last: list[Detection] = []
    if tracker is not None:
        tracker.clear()
    for k in range(seq["frames"]):
        t = k / RATE
        if k in seq["runs"]:
            last = seq["runs"][k]
            if tracker is not None:
                tracker.update(last, t)
        if tracker is not None:
            n = tracker.predict(t)
            cands = [(names[int(tracker.class_ids[i])], tuple(tracker.pred_boxes[i])) for i in range(n) if tracker.valid[i]]
        else:
            cands = [(d.class_name, d.box) for d in last]
        ox, oy = offset(t)
        for d in seq["truth"]:
            x1, y1, x2, y2 = d.box[0] - ox, d.box[1] - oy, d.box[2] - ox, d.box[3] - oy
            if x1 < 0 or y1 < 0 or x2 > WIN[0] or y2 > WIN[1]:
                continue
            ious.append(_nearest_iou((x1, y1, x2, y2), d.class_name, cands))
    return ious


def evaluate_motion(seq: dict, every: int, tracker: BoxTracker | None, names: list[str]) -> list[float]:
    """Motion alone: the true box on frame k is the last detection moved by the window's
    motion since its frame (exact; no detector differences); IoU with the method's box."""
    ious = []
    last: list[Detection] = []
    k0 = 0
    if tracker is not None:
        tracker.clear()
    for k in range(seq["frames"]):
        t = k / RATE
        if k in seq["runs"]:
            last, k0 = seq["runs"][k], k
            if tracker is not None:
                tracker.update(last, t)
        if k == k0:
            continue
        if tracker is not None:
            n = tracker.predict(t)
            cands = [(names[int(tracker.class_ids[i])], tuple(tracker.pred_boxes[i])) for i in range(n) if tracker.valid[i]]
        else:
            cands = [(d.class_name, d.box) for d in last]
        (ox, oy), (px, py) = offset(t), offset(k0 / RATE)
        dx, dy = ox - px, oy - py
        for d in last:
            if d.score < 0.5:
                continue
            x1, y1, x2, y2 = d.box[0] - dx, d.box[1] - dy, d.box[2] - dx, d.box[3] - dy
            if x1 < 0 or y1 < 0 or x2 > WIN[0] or y2 > WIN[1]:
                continue
            ious.append(_nearest_iou((x1, y1, x2, y2), d.class_name, cands))
    return ious


def summary(ious: list[float]) -> str:
    a = np.asarray(ious)
    return f"mean IoU {a.mean():.3f}, IoU >= 0.5 {np.mean(a >= 0.5):.3f} ({len(a)} box-frames)"


def cost(runs: int = 2000) -> tuple[float, float, float, float]:
    """(update p50, p99, predict p50, p99) in microseconds, 5 tracked objects."""
    tr = BoxTracker()
    dets = [Detection(i, "x", 0.9 - 0.1 * i, (100.0 * i, 50.0, 100.0 * i + 60, 120.0)) for i in range(5)]
    up, pr = [], []
    for k in range(runs):
        moved = [Detection(d.class_id, d.class_name, d.score, (d.box[0] + k, d.box[1], d.box[2] + k, d.box[3])) for d in dets]
        t0 = time.perf_counter()
        tr.update(moved, k / 15)
        up.append(time.perf_counter() - t0)
        for j in range(6):
            t0 = time.perf_counter()
            tr.predict(k / 15 + j / 90)
            pr.append(time.perf_counter() - t0)
    q = lambda v, p: float(np.percentile(v, p) * 1e6)  # noqa: E731
    return q(up, 50), q(up, 99), q(pr, 50), q(pr, 99)


GRID = [(a, b) for a in (0.5, 0.7, 0.85, 1.0) for b in (0.3, 0.5, 0.8, 1.0, 1.2, 1.5)]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--detector-hz", type=float, default=15.0)
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--quick", action="store_true", help="fewer images (first 8)")
    args = ap.parse_args(argv)
    u50, u99, p50, p99 = cost()
    print("Box tracker cost (measured on this 2-core machine, shared with other developers: noisy), 5 tracks:")
    print(f"  update(): p50 {u50:.0f} us, p99 {u99:.0f} us; predict(): p50 {p50:.0f} us, p99 {p99:.0f} us")
    if not COCO.is_dir():
        print(f"no COCO images at {COCO}: accuracy part skipped")
        return 0
    every = max(1, int(round(RATE / args.detector_hz)))
    det = Detector.from_config(__import__("rt.config", fromlist=["load_config"]).load_config().models)
    # truth: the float model on the whole image at the object scale the detector sees on a crop
    s = min(det.input_hw[0] / WIN[1], det.input_hw[1] / WIN[0])
    matched = (int(np.ceil(BIG[1] * s / 32) * 32), int(np.ceil(BIG[0] * s / 32) * 32))
    ref = Detector("detector", input_hw=matched, threads=2)
    print(f"detector {det.path.name} {det.input_hw[0]}x{det.input_hw[1]}, truth float {matched[0]}x{matched[1]} "
          f"on {BIG[0]}x{BIG[1]}; every {every} frames of {RATE:g} Hz "
          f"({RATE / every:.1f} Hz), {args.seconds:g} s per image; running...", file=sys.stderr, flush=True)
    seqs = sequences(det, ref, args.seconds, every)
    if args.quick:
        seqs = seqs[:8]
    names = det.class_names
    folds = [seqs[0::2], seqs[1::2]]

    def score(fold: list[dict], tracker: BoxTracker | None) -> list[float]:
        return [x for s in fold for x in evaluate(s, every, tracker, names)]

    print(f"\nReal COCO images, synthetic look-around (holds and 500 px/s turns), detector at {RATE / every:.1f} Hz, "
          f"loop at {RATE:g} Hz:")
    print(f"  hold last detection: {summary(score(seqs, None))}")
    d = BoxTracker()
    print(f"  tracker, defaults (alpha {d.alpha:g}, beta {d.beta:g}): {summary(score(seqs, d))}")
    held_out = []
    for i, (tune, test) in enumerate((folds, folds[::-1])):
        best = max(GRID, key=lambda ab: statistics.mean(score(tune, BoxTracker(alpha=ab[0], beta=ab[1]))))
        res = score(test, BoxTracker(alpha=best[0], beta=best[1]))
        held_out += res
        print(f"  fold {i + 1}: tuned alpha {best[0]}, beta {best[1]} on {len(tune)} images; held-out: {summary(res)}")
        print(f"          hold last detection on the same held-out images: {summary(score(test, None))}")
    print(f"  tracker, tuned per fold, held-out overall: {summary(held_out)}")
    motion = lambda tr: [x for q in seqs for x in evaluate_motion(q, every, tr, names)]  # noqa: E731
    print("Motion alone (truth = the last detection moved with the window, frames between detector runs):")
    print(f"  hold last detection: {summary(motion(None))}")
    print(f"  tracker, defaults: {summary(motion(BoxTracker()))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
