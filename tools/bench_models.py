"""Model latency on this machine: every manifest model, YOLOX-nano (shared data, if present),
and the object detector end to end (letterbox + ONNX + decode + NMS on a 640x480 frame).

Prints a table of median and p99 latency (ms) over ``--runs`` calls after warm-up, with
``--threads`` onnxruntime intra-op threads (default 2, the target machine's budget).
Issue targets on 2 cores: detector <= 30 ms, landmark <= 10 ms, palm <= 15 ms.

    .venv/bin/python tools/bench_models.py [--runs 100] [--threads 2] [--spinning]
        [--detector-runs 40] [--repeats 2] [--quick] [--no-detector-configs] [--json OUT]

The second table (``tools/detector_bench.py``) compares detector configurations (input
size, threads, spinning, optimisation level, optimised-graph cache): cost alone, beside a
busy competitor on CPU 0, beside a 90 Hz loop proxy (and that loop's p99), and the COCO
agreement of each with the 320 x 416 reference. Figures are measured on this 2-core
machine while other developers share it (noisy): compare rows of one run, not runs.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rt.perception.detector import Detector  # noqa: E402
from rt.perception.models import load_manifest, model_path  # noqa: E402
from rt.perception.onnx_session import OnnxSession  # noqa: E402

SHARED = ROOT.parent / "shared" / "data"
YOLOX = SHARED / "models" / "yolox_nano.onnx"
FRAME = SHARED / "coco" / "000000003845.jpg"
TARGETS_MS = {"detector": 30.0, "hand_landmark": 10.0, "palm_detection": 15.0}


def timeit(fns: list[Callable[[], object]], runs: int, warmup: int = 5) -> list[tuple[float, float]]:
    """(median, p99) in ms of each function; calls are interleaved round-robin so that load from
    other processes on a shared machine hits every row alike."""
    for fn in fns:
        for _ in range(warmup):
            fn()
    t = np.empty((len(fns), runs))
    for i in range(runs):
        for k, fn in enumerate(fns):
            t0 = time.perf_counter()
            fn()
            t[k, i] = time.perf_counter() - t0
    return [(float(np.median(r) * 1e3), float(np.percentile(r, 99) * 1e3)) for r in t]


def frame() -> tuple[np.ndarray, str]:
    import cv2

    if FRAME.exists():
        img = cv2.imread(str(FRAME))
        return cv2.resize(img, (640, 480), interpolation=cv2.INTER_LINEAR), f"COCO {FRAME.stem} 640x480"
    rng = np.random.default_rng(0)
    return rng.integers(0, 256, (480, 640, 3), dtype=np.uint8), "seeded noise 640x480"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--spinning", action="store_true", help="let onnxruntime threads spin when idle")
    ap.add_argument("--detector-runs", type=int, default=40, help="timed detect() calls per configuration and condition")
    ap.add_argument("--repeats", type=int, default=2, help="repeats of every condition (interleaved configurations)")
    ap.add_argument("--quick", action="store_true", help="fewer detector configurations")
    ap.add_argument("--seconds", type=float, default=3.0, help="length of each loop-proxy measurement (s)")
    ap.add_argument("--in-process-only", action="store_true", help="skip the detector-process condition")
    ap.add_argument("--no-detector-configs", action="store_true", help="skip the detector configuration table")
    ap.add_argument("--json", type=Path, default=None, help="also write the detector table's figures as JSON")
    args = ap.parse_args(argv)
    rows: list[tuple[str, str, str]] = []  # name, what, target
    fns: list[Callable[[], object]] = []
    rng = np.random.default_rng(0)

    models = {name: model_path(name) for name in load_manifest()}
    if YOLOX.exists():
        models["yolox_nano (shared test asset)"] = YOLOX
    manifest = load_manifest()
    for name, path in models.items():
        entry = manifest.get(name, {})
        dims = None
        if entry.get("input_hw"):  # free height/width: the manifest's default size
            shape = entry["inputs"][0]["shape"]
            dims = {shape[2]: entry["input_hw"][0], shape[3]: entry["input_hw"][1]}
        s = OnnxSession(path, threads=args.threads, warmup=2, spinning=args.spinning, dims=dims)
        for buf in s.inputs.values():
            buf[...] = rng.uniform(0, 1, buf.shape)
        shape = "x".join(str(d) for d in s.input_shape)
        target = TARGETS_MS.get(name)
        rows.append((name, f"ONNX run, input {shape}", "" if target is None else f"<= {target:g}"))
        fns.append(s.run)

    img, what = frame()
    detectors = [("detector", None, None)]
    if YOLOX.exists():
        detectors.append((str(YOLOX), "yolox", None))
    for model, fmt, classes in detectors:
        det = Detector(model, fmt, classes, threads=args.threads)
        label = "detector" if fmt is None else "yolox_nano (shared test asset)"
        rows.append((label, f"detect(), {what}", "<= 30" if fmt is None else ""))
        fns.append(lambda d=det: d.detect(img))
    stats = timeit(fns, args.runs)

    print(f"threads={args.threads} spinning={args.spinning} runs={args.runs}")
    print(f"| {'model':32} | {'what':44} | {'median ms':>9} | {'p99 ms':>7} | {'target ms':>9} |")
    print(f"|{'-' * 34}|{'-' * 46}|{'-' * 11}|{'-' * 9}|{'-' * 11}|")
    for (name, what_, target), (med, p99) in zip(rows, stats, strict=True):
        print(f"| {name:32} | {what_:44} | {med:9.2f} | {p99:7.2f} | {target:>9} |")
    if not args.no_detector_configs:
        detector_configs(args)
    return 0


def detector_configs(args: argparse.Namespace) -> None:
    import json
    import tempfile

    import tools.detector_bench as db

    configs = db.QUICK if args.quick else db.CONFIGS

    def progress(msg: str) -> None:
        print(f"  [{time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)

    progress("COCO agreement")
    coco = db.coco_agreement(configs)
    spread = db.output_spread(configs)
    with tempfile.TemporaryDirectory(prefix="ort-cache-") as cache:
        db.DEFAULT.detector(Path(cache))  # its optimised graph saved: the timed sessions load it
        timing = db.run_conditions(configs, args.detector_runs, args.repeats, progress, Path(cache),
                                   seconds=args.seconds, in_process_only=args.in_process_only)
    print()
    print(f"Detector configurations (NanoDet-g, detect() on a 640x480 frame; {args.detector_runs} runs x "
          f"{args.repeats} repeats per condition; measured on this 2-core machine, shared with other developers: noisy)")
    for line in db.table(configs, timing, coco):
        print(line)
    print(f"max abs output difference between configurations of one input size: {spread:.2g}")
    ref = coco.get("_reference_vs_yolox")
    if ref:
        print(f"reference (320x416) vs YOLOX-nano 416: recall {ref['recall']:.2f}, confident {ref['recall_confident']:.2f}")
    if args.json is not None:
        def summary(t: dict) -> dict:
            out = {}
            for k in ("alone_cpu", "alone_run", "alone", "busy", "loop90", "loop90_proc"):
                v = t.get(k, [])
                out[k] = {"p50_ms": db.pct(v, 50) * 1e3, "p99_ms": db.pct(v, 99) * 1e3, "n": len(v)}
            out["loop"] = t.get("loop", [])
            out["loop_proc"] = t.get("loop_proc", [])
            return out

        rows = {c.label: {"config": {"model": c.model, "input_hw": list(c.input_hw), "threads": c.threads, "spinning": c.spinning,
                                     "optimization": c.optimization, "graph_cache": c.graph_cache},
                          "timing": summary(timing.get(c.label, {})), "coco": coco.get(c.label, {})} for c in configs}
        rows["_loop_alone"] = timing.get("_loop_alone", {})
        args.json.write_text(json.dumps(rows, indent=1, default=float))


if __name__ == "__main__":
    sys.exit(main())
