"""Where the detector path's start-up time goes, with an empty and with a warm numba cache.

Each measurement is a fresh interpreter (``python tools/bench_detector_coldstart.py
--child``) with its own ``NUMBA_CACHE_DIR`` (empty: a cold start, as after an install;
or filled by the previous child: warm) and its own onnxruntime graph cache (empty or
filled). The child times, in order:

- imports: numpy, cv2, onnxruntime, numba, ``rt.perception.objects``, ``rt.perception.detector``;
- ``Detector`` creation (model sha256 check, onnxruntime session at the default
  configuration, one warm-up run), without and with a saved optimised graph;
- the first ``detect()`` on a 640 x 480 COCO frame;
- the object estimator: ``estimate_reference`` (plain numpy, no JIT), then the first
  ``ObjectEstimator.estimate`` on both of its paths (``rt.warmup.warm_object_estimator``:
  numba compiles every kernel with an empty cache, loads them with a warm one), then one
  more ``estimate``.

Printed: the median over ``--repeats`` children of each step (measured on this 2-core
machine while other developers share it: noisy). The session's own cold start also
compiles in parallel children (rt/warmup.py); this is the detector path alone, in one
process.

    .venv/bin/python tools/bench_detector_coldstart.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FRAME = ROOT.parent / "shared" / "data" / "coco" / "000000003845.jpg"


def child(graph_cache: str) -> dict[str, float]:
    t: dict[str, float] = {}
    t0 = time.perf_counter()

    def mark(name: str, since: float) -> float:
        now = time.perf_counter()
        t[name] = now - since
        return now

    s = time.perf_counter()
    import numpy as np

    s = mark("import numpy", s)
    import cv2

    s = mark("import cv2", s)
    import onnxruntime  # noqa: F401

    s = mark("import onnxruntime", s)
    import numba  # noqa: F401

    s = mark("import numba", s)
    sys.path.insert(0, str(ROOT))
    import rt.perception.objects as objects

    s = mark("import rt.perception.objects", s)
    from rt.perception.detector import Detector

    s = mark("import rt.perception.detector", s)
    from rt.config import load_config

    cfg = load_config(overrides={"models": {"detector_graph_cache": graph_cache}}).models
    det = Detector.from_config(cfg)
    t["graph from cache"] = 1.0 if det.session.graph_source == "cache" else 0.0
    s = mark("Detector() (hash, session, warm-up run)", s)
    img = cv2.resize(cv2.imread(str(FRAME)), (640, 480)) if FRAME.exists() else np.zeros((480, 640, 3), np.uint8)
    dets = det.detect(img)
    s = mark("first detect()", s)
    from rt.warmup import WARM_BOX, _estimator_frames, warm_object_estimator

    intr, frames = _estimator_frames(640, 480)
    est = objects.ObjectEstimator()
    est.estimate_reference(frames[0], intr, WARM_BOX)
    s = mark("estimate_reference (numpy, 1 object)", s)
    warm_object_estimator()
    s = mark("first estimate() both paths (numba compile/load)", s)
    est.estimate(frames[0], intr, WARM_BOX)
    s = mark("next estimate()", s)
    t["first detection (detector + numba estimator), from start"] = s - t0
    t["first detection with the numpy estimator, from start"] = sum(
        v for k, v in t.items()
        if k.startswith("import") or k in ("Detector() (hash, session, warm-up run)", "first detect()",
                                           "estimate_reference (numpy, 1 object)")
    )
    t["detections"] = float(len(dets))
    return t


def run_child(numba_dir: str, graph_dir: str) -> dict[str, float]:
    env = dict(os.environ, NUMBA_CACHE_DIR=numba_dir)
    out = subprocess.run([sys.executable, __file__, "--child", graph_dir], env=env, capture_output=True, text=True,
                         cwd=ROOT, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child is not None:
        print(json.dumps(child(args.child)))
        return 0
    rows: dict[str, list[dict[str, float]]] = {"cold": [], "cold, graph cached": [], "warm": []}
    for rep in range(args.repeats):
        print(f"  repeat {rep + 1}/{args.repeats}", file=sys.stderr, flush=True)
        with tempfile.TemporaryDirectory(prefix="numba-") as nd, tempfile.TemporaryDirectory(prefix="ort-") as gd:
            rows["cold"].append(run_child(nd, gd))  # also fills both caches
        with tempfile.TemporaryDirectory(prefix="numba-") as nd, tempfile.TemporaryDirectory(prefix="ort-") as gd:
            run_child(nd, gd)  # fill the graph cache (and this numba cache)
            with tempfile.TemporaryDirectory(prefix="numba-") as nd2:
                rows["cold, graph cached"].append(run_child(nd2, gd))
            rows["warm"].append(run_child(nd, gd))
    keys = [k for k in rows["cold"][0] if k not in ("detections", "graph from cache")]
    print("Detector path start-up, s (median of", args.repeats, "fresh processes; measured on this 2-core machine, "
          "shared with other developers: noisy)")
    print(f"| step | {' | '.join(rows)} |")
    print(f"|---|{'---|' * len(rows)}")
    for k in keys:
        vals = [statistics.median(r[k] for r in rows[c]) for c in rows]
        print(f"| {k} | {' | '.join(f'{v:.3f}' for v in vals)} |")
    print(f"| graph loaded from the cache | {' | '.join(str(int(statistics.median(r['graph from cache'] for r in rows[c]))) for c in rows)} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
