"""Detector configurations side by side: cost beside a control loop, and COCO agreement.

Used by ``tools/bench_models.py`` (``make bench``). Every configuration is a real
``rt.perception.detector.Detector`` on the shipped model (free input size, fixed at
session creation) with its own onnxruntime settings. Three conditions, each timing all
configurations interleaved round-robin (so load from other processes on a shared machine
hits every row alike), repeated ``--repeats`` times:

- ``alone``: nothing else of ours runs; the detector thread is not pinned;
- ``busy``: a competitor process pinned to CPU 0 spins without pause (a loop that never
  sleeps: the worst case for a detector whose threads need CPU 0 too); the detector's
  calling thread is pinned to CPU 1;
- ``loop90``: a thread of this process pinned to CPU 0 runs a 90 Hz loop proxy (each tick
  a fixed mix of small numpy calls and Python glue, about 1.5 ms, all of it holding the
  GIL: pessimistic, the real loop's numba kernels release it) and records the time from each
  scheduled tick to the end of its work ("tick latency", a stand-in for frame-to-command,
  GIL waits included); the detector runs back to back on CPU 1 (its highest rate, the
  worst case for the loop). Reported: the loop's p99 tick latency and its ticks over the
  9.1 ms budget (11.1 ms period, 2 ms margin), beside the same loop with no detector;
- ``loop90-proc``: the same loop proxy, with the detector in a child process pinned to
  CPU 1 (no GIL shared with the loop): what a detector process would give.

COCO agreement: every image of ``../shared/data/coco`` through each input size, compared
with the reference configuration (the 320 x 416 graph, the shipped size before this
benchmark) by ``rt.perception.detection_agreement``, and the README's (image, class) pairs
found. Threads, spinning and the graph cache do not change detections (checked: max abs
output difference printed), so agreement is per input size and optimisation level.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
SHARED = ROOT.parent / "shared" / "data"
COCO = SHARED / "coco"
YOLOX = SHARED / "models" / "yolox_nano.onnx"
# The README of the shared data: an object of the paper's set each of these images holds.
README_CLASSES = {
    "000000001503": {"mouse"},
    "000000002149": {"apple"},
    "000000002592": {"cup"},
    "000000005600": {"bowl"},
    "000000007574": {"bottle"},
    "000000003845": {"cup", "carrot"},
}
PERIOD_S = 1.0 / 90.0
BUDGET_S = PERIOD_S - 0.002


@dataclass(frozen=True)
class Config:
    label: str
    input_hw: tuple[int, int]
    threads: int = 1
    spinning: bool = False
    optimization: str = "all"
    graph_cache: bool = False
    model: str = "detector"
    extra: dict[str, Any] = field(default_factory=dict)

    def detector(self, cache_dir: Path | None = None) -> Any:
        from rt.perception.detector import Detector

        det = Detector(
            self.model, input_hw=self.input_hw, threads=self.threads, spinning=self.spinning,
            optimization=self.optimization, graph_cache=cache_dir if self.graph_cache else None,
        )
        return det


REFERENCE = Config("320x416 t2 (before)", (320, 416), threads=2)
CONFIGS = [
    REFERENCE,
    Config("320x416 t1", (320, 416)),
    Config("320x416 t2 spin", (320, 416), threads=2, spinning=True),
    Config("288x384 t1", (288, 384)),
    Config("256x320 t1", (256, 320)),
    Config("256x320 t2", (256, 320), threads=2),
    Config("256x320 t1 extended", (256, 320), optimization="extended"),
    Config("224x288 t1", (224, 288)),
    Config("192x256 t1", (192, 256)),
    Config("int8 256x320 t1", (256, 320), model="detector_int8"),
    Config("int8 320x416 t1 (default)", (320, 416), model="detector_int8", graph_cache=True),
]
DEFAULT = CONFIGS[-1]
QUICK = [REFERENCE, CONFIGS[1], CONFIGS[4], CONFIGS[5], CONFIGS[9], DEFAULT]


def pct(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values), q)) if values else float("nan")


# ---------------------------------------------------------------- competitors
def start_busy_competitor(cpu: int = 0) -> subprocess.Popen[bytes]:
    """A process pinned to ``cpu`` that spins until killed (a loop that never sleeps)."""
    code = f"import os\nos.sched_setaffinity(0, {{{cpu}}})\nwhile True:\n    pass\n"
    return subprocess.Popen([sys.executable, "-c", code])


class Loop90:
    """The 90 Hz loop proxy: a thread pinned to ``cpu``; see the module docstring."""

    def __init__(self, cpu: int = 0, work_iters: int = 0) -> None:
        self.cpu = cpu
        self._stop = threading.Event()
        self.latency: list[float] = []
        self.work_iters = work_iters or self.calibrate()
        self._a = np.random.default_rng(0).normal(size=(64, 64))
        self._thread: threading.Thread | None = None

    @staticmethod
    def _work(a: np.ndarray, iters: int) -> float:
        acc = 0.0
        for i in range(iters):  # Python glue and small numpy calls, like a control tick
            acc += float((a[i % 64] * 1.0001).sum()) + i * 1e-9
        return acc

    @classmethod
    def calibrate(cls, target_s: float = 0.0015) -> int:
        a = np.random.default_rng(0).normal(size=(64, 64))
        iters = 200
        t = time.perf_counter()
        cls._work(a, iters)
        dt = max(time.perf_counter() - t, 1e-6)
        return max(50, int(iters * target_s / dt))

    def _run(self) -> None:
        if hasattr(os, "sched_setaffinity"):
            os.sched_setaffinity(0, {self.cpu})
        t_next = time.perf_counter() + PERIOD_S
        while not self._stop.is_set():
            now = time.perf_counter()
            if t_next > now:
                time.sleep(t_next - now)
            self._work(self._a, self.work_iters)
            self.latency.append(time.perf_counter() - t_next)
            t_next += PERIOD_S
            if time.perf_counter() > t_next + PERIOD_S:  # overran a whole period: skip ticks
                t_next = time.perf_counter() + PERIOD_S

    def __enter__(self) -> Loop90:
        self._thread = threading.Thread(target=self._run, name="loop90", daemon=True)
        self._thread.start()
        time.sleep(0.2)
        self.latency.clear()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)

    def figures(self) -> dict[str, float]:
        lat = self.latency
        return {
            "ticks": len(lat), "p50_ms": pct(lat, 50) * 1e3, "p99_ms": pct(lat, 99) * 1e3,
            "over_budget": sum(1 for x in lat if x > BUDGET_S),
        }


# ---------------------------------------------------------------- timing
def pin_self(cpus: set[int] | None) -> None:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, cpus if cpus else set(range(os.cpu_count() or 1)))


def time_round_robin(
    fns: list[Callable[[], object]], runs: int, warmup: int = 3, cpu: list[list[float]] | None = None
) -> list[list[float]]:
    """Wall time (s) of each call, interleaved; with ``cpu`` also the process CPU time of
    each call (all threads of this process: the work a run puts on the cores, which other
    processes sharing the machine barely change, unlike the wall time)."""
    for fn in fns:
        for _ in range(warmup):
            fn()
    out: list[list[float]] = [[] for _ in fns]
    if cpu is not None:
        cpu[:] = [[] for _ in fns]
    for _ in range(runs):
        for k, fn in enumerate(fns):
            c0 = time.process_time()
            t0 = time.perf_counter()
            fn()
            out[k].append(time.perf_counter() - t0)
            if cpu is not None:
                cpu[k].append(time.process_time() - c0)
    return out


def frame_640x480() -> np.ndarray:
    import cv2

    src = COCO / "000000003845.jpg"
    if src.exists():
        return cv2.resize(cv2.imread(str(src)), (640, 480), interpolation=cv2.INTER_LINEAR)
    return np.random.default_rng(0).integers(0, 256, (480, 640, 3), dtype=np.uint8)


def timed_for(fn: Callable[[], object], seconds: float) -> list[float]:
    """Call ``fn`` back to back for ``seconds``; each call's time (s)."""
    fn()
    out = []
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def start_detector_process(c: Config, seconds: float, cache_dir: Path | None) -> subprocess.Popen[bytes]:
    """This module as a child: ``c`` back to back for ``seconds`` on CPU 1 (prints "ready",
    then a JSON list of detect() times)."""
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", c.label, "--seconds", str(seconds)]
    if cache_dir is not None:
        cmd += ["--cache", str(cache_dir)]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, cwd=ROOT)


def _wait_ready(child: subprocess.Popen[bytes]) -> None:
    assert child.stdout is not None
    line = child.stdout.readline()
    if line.strip() != b"ready":
        raise RuntimeError(f"detector child did not start: {line!r}")


def child_main(argv: list[str]) -> int:
    import argparse

    ap = argparse.ArgumentParser()
    ap.add_argument("--child", required=True)
    ap.add_argument("--seconds", type=float, required=True)
    ap.add_argument("--cache", type=Path, default=None)
    a = ap.parse_args(argv)
    pin_self({1})
    config = {c.label: c for c in CONFIGS}[a.child]
    det = config.detector(a.cache)
    img = frame_640x480()
    det.detect(img)
    print("ready", flush=True)
    print(json.dumps(timed_for(lambda: det.detect(img), a.seconds)), flush=True)
    return 0


def run_conditions(
    configs: list[Config], runs: int, repeats: int, progress: Callable[[str], None], cache_dir: Path | None = None,
    seconds: float = 3.0, in_process_only: bool = False,
) -> dict[str, dict[str, Any]]:
    """Per configuration label: detect() and ONNX-run times (s) in each condition, loop figures."""
    img = frame_640x480()
    dets = [c.detector(cache_dir) for c in configs]
    detect_fns: list[Callable[[], object]] = [lambda d=d: d.detect(img) for d in dets]
    run_fns: list[Callable[[], object]] = [d.session.run for d in dets]
    res: dict[str, dict[str, Any]] = {
        c.label: {"alone": [], "alone_cpu": [], "alone_run": [], "busy": [], "loop90": [], "loop": [], "loop90_proc": [], "loop_proc": []}
        for c in configs
    }
    baseline: list[dict[str, float]] = []
    for rep in range(repeats):
        progress(f"repeat {rep + 1}/{repeats}: alone")
        pin_self(None)
        cpu: list[list[float]] = []
        for k, t in enumerate(time_round_robin(detect_fns, runs, cpu=cpu)):
            res[configs[k].label]["alone"] += t
            res[configs[k].label]["alone_cpu"] += cpu[k]
        for k, t in enumerate(time_round_robin(run_fns, runs)):
            res[configs[k].label]["alone_run"] += t
        progress(f"repeat {rep + 1}/{repeats}: busy competitor on CPU 0")
        proc = start_busy_competitor(0)
        try:
            time.sleep(0.2)
            pin_self({1})
            for k, t in enumerate(time_round_robin(detect_fns, runs)):
                res[configs[k].label]["busy"] += t
        finally:
            proc.kill()
            proc.wait()
        progress(f"repeat {rep + 1}/{repeats}: 90 Hz loop proxy on CPU 0")
        pin_self({1})
        with Loop90(0) as loop:
            time.sleep(seconds)
        baseline.append(loop.figures())
        for k, fn in enumerate(detect_fns):
            with Loop90(0, loop.work_iters) as lp:
                t = timed_for(fn, seconds)
            res[configs[k].label]["loop90"] += t
            res[configs[k].label]["loop"].append(lp.figures())
        if in_process_only:
            continue
        for c in configs:
            progress(f"repeat {rep + 1}/{repeats}: loop proxy, detector process {c.label}")
            child = start_detector_process(c, seconds, cache_dir)
            try:
                _wait_ready(child)
                with Loop90(0, loop.work_iters) as lp:
                    out, _ = child.communicate(timeout=seconds * 10 + 60)
            finally:
                if child.poll() is None:
                    child.kill()
            res[c.label]["loop90_proc"] += json.loads(out.decode().strip().splitlines()[-1])
            res[c.label]["loop_proc"].append(lp.figures())
        pin_self(None)
    res["_loop_alone"] = {"loop": baseline}
    return res


# ---------------------------------------------------------------- COCO agreement
def coco_images() -> dict[str, np.ndarray]:
    import cv2

    return {p.stem: cv2.imread(str(p)) for p in sorted(COCO.glob("*.jpg"))}


def coco_agreement(configs: list[Config]) -> dict[str, dict[str, Any]]:
    """Agreement figures of each distinct (input size, optimisation) with the reference."""
    from rt.perception.detection_agreement import agreement, expected_found
    from rt.perception.detector import Detector

    images = coco_images()
    if not images:
        return {}

    def run(det: Any) -> dict[str, list[Any]]:
        return {k: det.detect(v) for k, v in images.items()}

    ref = run(REFERENCE.detector())
    yolox = run(Detector(YOLOX, "yolox")) if YOLOX.exists() else None
    out: dict[str, dict[str, Any]] = {}
    done: dict[tuple[str, tuple[int, int], str], dict[str, Any]] = {}
    for c in configs:
        key = (c.model, c.input_hw, c.optimization)
        if key not in done:
            test = run(c.detector())
            fig = agreement(ref, test)
            fig["readme_found"], fig["readme_total"] = expected_found(README_CLASSES, test)
            fig["detections"] = sum(len(v) for v in test.values())
            if yolox is not None:
                fig["vs_yolox_recall_confident"] = agreement(yolox, test)["recall_confident"]
            done[key] = fig
        out[c.label] = done[key]
    if yolox is not None:
        out["_reference_vs_yolox"] = agreement(yolox, ref)
    return out


def output_spread(configs: list[Config]) -> float:
    """Max abs difference of the raw output between configurations of the same model and
    input size (threads, spinning, cache change nothing but summation order)."""
    rng = np.random.default_rng(0)
    by_hw: dict[tuple[str, tuple[int, int]], list[np.ndarray]] = {}
    for c in configs:
        if c.optimization != "all":
            continue
        key = (c.model, c.input_hw)
        det = c.detector()
        x = rng.uniform(0, 255, det.session.input.shape).astype(np.float32) if key not in by_hw else by_hw[key][0]
        det.session.input[...] = x
        out = det.session.run()[det.session.output_names[0]].copy()
        by_hw.setdefault(key, [x]).append(out)
    worst = 0.0
    for arrays in by_hw.values():
        outs = arrays[1:]
        for o in outs[1:]:
            worst = max(worst, float(np.abs(o - outs[0]).max()))
    return worst


# ---------------------------------------------------------------- table
def table(
    configs: list[Config], timing: dict[str, dict[str, Any]], coco: dict[str, dict[str, Any]]
) -> list[str]:
    def ms(v: list[float], q: float) -> str:
        return f"{pct(v, q) * 1e3:6.1f}"

    lines = [
        "| configuration | detect CPU ms p50 | alone ONNX p50/p99 | alone detect p50/p99 | busy CPU0 detect p50/p99 | beside loop90 detect p50/p99 "
        "| loop90 p99 ms / over budget | detector process: detect p50/p99, loop90 p99 / over "
        "| COCO recall / conf. / precision / IoU | README pairs | vs YOLOX conf. |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in configs:
        t = timing.get(c.label, {})
        loops = t.get("loop", [])
        loop_p99 = statistics.median([lp["p99_ms"] for lp in loops]) if loops else float("nan")
        over = sum(lp["over_budget"] for lp in loops)
        ticks = sum(lp["ticks"] for lp in loops)
        lp_proc = t.get("loop_proc", [])
        if lp_proc:
            proc_txt = (
                f"{ms(t['loop90_proc'], 50)} / {ms(t['loop90_proc'], 99)}, "
                f"{statistics.median([x['p99_ms'] for x in lp_proc]):5.2f} / "
                f"{sum(x['over_budget'] for x in lp_proc)} of {sum(x['ticks'] for x in lp_proc)}"
            )
        else:
            proc_txt = "n/a"
        g = coco.get(c.label, {})
        coco_txt = (
            f"{g['recall']:.2f} / {g['recall_confident']:.2f} / {g['precision']:.2f} / {g['mean_iou']:.2f}" if g else "n/a"
        )
        readme = f"{g['readme_found']}/{g['readme_total']}" if g else "n/a"
        vy = f"{g['vs_yolox_recall_confident']:.2f}" if g and "vs_yolox_recall_confident" in g else "n/a"
        lines.append(
            f"| {c.label} | {ms(t.get('alone_cpu', []), 50)} | {ms(t.get('alone_run', []), 50)} / {ms(t.get('alone_run', []), 99)} "
            f"| {ms(t.get('alone', []), 50)} / {ms(t.get('alone', []), 99)} "
            f"| {ms(t.get('busy', []), 50)} / {ms(t.get('busy', []), 99)} "
            f"| {ms(t.get('loop90', []), 50)} / {ms(t.get('loop90', []), 99)} "
            f"| {loop_p99:5.2f} / {over} of {ticks} | {proc_txt} | {coco_txt} | {readme} | {vy} |"
        )
    base = timing.get("_loop_alone", {}).get("loop", [])
    if base:
        lines.append(
            f"| (loop90 with no detector) | | | | | | {statistics.median([b['p99_ms'] for b in base]):5.2f} / "
            f"{sum(b['over_budget'] for b in base)} of {sum(b['ticks'] for b in base)} | | | | |"
        )
    return lines


if __name__ == "__main__":
    sys.exit(child_main(sys.argv[1:]))
