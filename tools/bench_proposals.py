"""Depth proposals on the SIL's tables: which objects the depth alone finds, what else it
proposes, and what a run costs (SIMULATED depth, MEASURED time).

For each trial of ``--seeds`` x ``--trials`` multi-object SIL layouts (spacing
``--spacing``), ``--frames`` frames spread over the trial are rendered in full and the
proposer (``rt.perception.depth_proposals.DepthProposer``, the config defaults) runs on
each frame's coarse depth grid with the true wrist (camera frame), and no detector boxes
(what the proposer finds alone). A proposal is matched to the object whose pixels cover
most of its box (the renderer's id buffer); a proposal on no object is "stray". It prints
per class the trials where the object was proposed in at least one frame, the stray
proposals, the proposer's drop counts, and the time per run (p50 / p99 / mean, this
machine). The project has no real RGB-D recording of a table: these figures are the SIL's.

    .venv/bin/python tools/bench_proposals.py [--seeds 4] [--trials 6] [--frames 8] [--json]
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # also runnable as tools/bench_proposals.py

from rt.config import load_config  # noqa: E402
from rt.perception.depth_proposals import DepthProposer  # noqa: E402
from rt.sim.world import SimWorld  # noqa: E402


def run(seeds: int, trials: int, frames: int, spacing: float) -> dict:
    cfg = load_config(None)
    prop = DepthProposer.from_config(cfg.models) or DepthProposer()
    step = prop.step
    found: collections.Counter[str] = collections.Counter()
    total: collections.Counter[str] = collections.Counter()
    stray, times = 0, []
    for seed in range(seeds):
        world = SimWorld(seed=seed, layout="multi", spacing_m=spacing)
        for tr in range(trials):
            spec = world.new_trial(tr, 0.0)
            hit: set[int] = set()
            for t in np.linspace(0.0, spec.end_s, frames):
                _, depth = world.render(float(t), int(t * 30))
                pose = world.camera_pose_at(float(t))
                wrist = pose.rot_cw @ world.wrist_world(float(t)) + pose.t_cw
                t0 = time.perf_counter()
                props = prop.propose(depth[::step, ::step], world.intrinsics, (), wrist)
                times.append(time.perf_counter() - t0)
                ids = world.id_buffer
                for p in props:
                    x1, y1, x2, y2 = (int(v) for v in p.box)
                    u, n = np.unique(ids[y1:y2, x1:x2], return_counts=True)
                    objs = [int(a) for a, _ in sorted(zip(u, n, strict=True), key=lambda q: -q[1]) if 0 <= a < 100]
                    if objs:
                        hit.add(objs[0])
                    else:
                        stray += 1
            for k, o in enumerate(spec.objects):
                total[o.class_name] += 1
                found[o.class_name] += k in hit
            print(f"\rseed {seed} trial {tr + 1}/{trials}", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    ms = np.array(times) * 1e3
    return {"label": "SIMULATED depth (SIL D455 model), MEASURED time on this machine",
            "seeds": seeds, "trials_per_seed": trials, "frames_per_trial": frames, "spacing_m": spacing,
            "per_class": {c: {"trials": total[c], "proposed": found[c]} for c in sorted(total)},
            "stray_proposals": stray, "runs": len(times), "dropped": dict(prop.dropped),
            "ms_p50": round(float(np.percentile(ms, 50)), 2), "ms_p99": round(float(np.percentile(ms, 99)), 2),
            "ms_mean": round(float(ms.mean()), 2)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--trials", type=int, default=6)
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--spacing", type=float, default=0.20)
    ap.add_argument("--json", action="store_true", help="print the result as JSON (keys as in the table)")
    a = ap.parse_args(argv)
    if min(a.seeds, a.trials, a.frames) < 1:
        print("bench_proposals: --seeds, --trials and --frames must be >= 1", file=sys.stderr)
        return 2
    r = run(a.seeds, a.trials, a.frames, a.spacing)
    if a.json:
        print(json.dumps(r, indent=2))
        return 0
    print(f"depth proposals: {r['label']}; {a.seeds} seeds x {a.trials} trials x {a.frames} frames, spacing {a.spacing} m")
    print("| class | trials | proposed in >= 1 frame |")
    print("|---|---|---|")
    for c, v in r["per_class"].items():
        print(f"| {c} | {v['trials']} | {v['proposed']} |")
    print(f"stray proposals: {r['stray_proposals']} in {r['runs']} runs; dropped: {r['dropped']}")
    print(f"time per run: p50 {r['ms_p50']} ms, p99 {r['ms_p99']} ms, mean {r['ms_mean']} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
