"""Benchmark of the intent estimators: the default (reach-goal) and the paper's MTR-GIE side
by side, with the Head-VMC / Hand-VMC baselines (the issue's "must show").

Prints markdown tables, every one labelled with where its trials come from:

1. REAL: ``../shared/data/grab_dev/reach_trials.jsonl`` as recorded (GRAB s1 motion
   capture; skipped with a note when the folder is absent). Not a held-out figure: the
   reach-goal defaults were chosen on these files by the leave-objects-out search of
   ``tools/tune_intent.py``, whose held-out folds are the figures that count
   (docs/intent.md);
2. REAL paths + simulated tracking noise (2 mm x, y, 4 mm z, seeded; as the tuner);
3. SYNTHETIC trials of ``tools.synth_trials`` (the paper's set-up, seeded);
4. SYNTHETIC "diagonal" trials (the issue's other synthetic reaches: in from the right and
   in front, bowed, stopping beside the object), with where the wrong decisions went
   (the neighbour beyond the intended object along the approach, or another);
5. MTR-GIE's commit rule trade-off and short reaches on synthetic trials (for its tuning);
6. the cost of one ``update`` of each estimator (best of 5 passes over every sample; wall
   time on this machine, not a pass/fail goal).

    .venv/bin/python tools/bench_intent.py [--per-spacing 100] [--seed 0] [--trials GRAB.jsonl] [--json]

Accuracy counts a trial without a decision as wrong (paper eq. 14). DoC is paper eq. 16
on the wrist's distance to the intended object, at the decision.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # also runnable as tools/bench_intent.py

from rt.config import load_config  # noqa: E402
from rt.intent import DEFAULT_METHOD, METHODS, MtrGie, make_estimator  # noqa: E402
from rt.intent.trials import Trial, evaluate, load_trials, parse_trial  # noqa: E402
from tools.synth_trials import SPACINGS, generate_trials  # noqa: E402
from tools.tune_intent import DEFAULT_TRIALS, NOISE_M, with_tracking_noise  # noqa: E402

# (commit_frames, min_travel_m, min_travel_frac, forget_s); None = the [intent] default
TRADEOFF = ((3, 0.10, 0.0, None), (3, 0.20, 0.0, None), (8, 0.10, 0.0, None), (8, 0.20, 0.0, None),
            (8, 0.30, 0.0, None), (15, 0.10, 0.0, None), (15, 0.20, 0.0, None), (25, 0.20, 0.0, None),
            (8, 0.20, None, None), (8, 0.20, None, 0.0))
SHORT_START_M = 0.25
COST_PASSES = 5


def _fmt(v: float | None, digits: int = 3) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def update_cost_us(est, trials, passes: int = 1) -> float:  # noqa: ANN001
    """Mean wall time of one ``update`` (us), every sample of every trial fed; best of ``passes``."""
    rows = [(tr.objects, [(float(r[0]), r[1:4]) for r in tr.wrist]) for tr in trials]
    n = sum(len(s) for _, s in rows)
    best = float("inf")
    for _ in range(passes):
        total = 0.0
        for objects, samples in rows:
            est.reset(objects)
            t0 = time.perf_counter()
            for t, p in samples:
                est.update(t, p)
            total += time.perf_counter() - t0
        best = min(best, total / n * 1e6)
    return best


def _strip(r: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in r.items() if k != "per_trial"}


def beyond_breakdown(trials: Sequence[Trial], result: dict[str, Any]) -> dict[str, int]:
    """Wrong decisions: the neighbour beyond the intended object along the approach (first wrist
    sample -> intended object, horizontally) or another one; and trials without a decision."""
    out = {"beyond": 0, "other": 0, "undecided": 0}
    for tr, r in zip(trials, result["per_trial"], strict=True):
        if r["correct"]:
            continue
        if r["decided"] is None:
            out["undecided"] += 1
            continue
        ok = np.flatnonzero(np.isfinite(tr.wrist[:, 1]))
        p0 = tr.wrist[ok[0], 1:4]
        tgt = np.asarray(tr.intended_object().xyz)
        dec = np.asarray(next(o.xyz for o in tr.objects if o.id == r["decided"]))
        a = np.array([tgt[0] - p0[0], tgt[2] - p0[2]])
        out["beyond" if float(a @ np.array([dec[0] - tgt[0], dec[2] - tgt[2]])) > 0.0 else "other"] += 1
    return out


def evaluate_set(trials: Sequence[Trial], label: str, cfg_intent) -> dict[str, Any]:  # noqa: ANN001
    res = {m: evaluate(make_estimator(m, cfg_intent), trials, m) for m in METHODS}
    return {"label": label, "trials": len(trials),
            "methods": {m: _strip(r) for m, r in res.items()},
            "wrong": {m: beyond_breakdown(trials, r) for m, r in res.items()}}


def run(per_spacing: int, seed: int, grab_path: Path | None = DEFAULT_TRIALS) -> dict[str, Any]:
    cfg = load_config().intent
    sets: dict[str, Any] = {}
    real: list[Trial] | None = None
    if grab_path is not None and Path(grab_path).is_file():
        real = load_trials(grab_path)
        sets["grab_dev"] = evaluate_set(real, "REAL: grab_dev reach_trials.jsonl as recorded (GRAB s1; the defaults "
                                              "were chosen on it: held-out folds in docs/intent.md)", cfg)
        sets["grab_dev_noisy"] = evaluate_set(with_tracking_noise(real), f"REAL paths + simulated tracking noise "
                                                                         f"{list(NOISE_M)} m", cfg)
    synth = [parse_trial(t, f"synth:{i}") for i, t in enumerate(generate_trials(per_spacing, SPACINGS, seed))]
    sets["synthetic"] = evaluate_set(synth, f"SYNTHETIC: tools/synth_trials.py (paper set-up), seed {seed}", cfg)
    diag = [parse_trial(t, f"diag:{i}") for i, t in
            enumerate(generate_trials(per_spacing, SPACINGS, seed + 2, style="diagonal"))]
    sets["synthetic_diagonal"] = evaluate_set(diag, f"SYNTHETIC: diagonal reaches stopping beside the object, "
                                                    f"seed {seed + 2}", cfg)
    trade = []
    for k, travel, frac, forget in TRADEOFF:
        f = cfg.forget_s if forget is None else forget
        fr = cfg.min_travel_frac if frac is None else frac
        r = evaluate(MtrGie(cfg.hand_side, cfg.min_points, cfg.still_m, k, travel, f, fr), synth, "mtr-gie")
        trade.append({
            "commit_frames": k, "min_travel_m": travel, "min_travel_frac": fr, "forget_s": f, "accuracy": r["accuracy"],
            "decided": r["decided"], "mean_decision_doc": r["mean_decision_doc"],
            "mean_decision_time_s": r["mean_decision_time_s"],
            "by_spacing_accuracy": {s: v["accuracy"] for s, v in r["by_spacing"].items()},
        })
    short = [parse_trial(t, f"short:{i}") for i, t in
             enumerate(generate_trials(per_spacing, SPACINGS, seed + 1, start_distance_m=SHORT_START_M))]
    short_rows = []
    for frac in (cfg.min_travel_frac, 0.0):
        est = MtrGie(cfg.hand_side, cfg.min_points, cfg.still_m, cfg.commit_frames, cfg.min_travel_m, cfg.forget_s, frac)
        r = evaluate(est, short, "mtr-gie")
        short_rows.append({"min_travel_frac": frac, "accuracy": r["accuracy"], "decided": r["decided"],
                           "mean_decision_doc": r["mean_decision_doc"]})
    short_rg = evaluate(make_estimator(DEFAULT_METHOD, cfg), short, DEFAULT_METHOD)
    cost_trials = real if real is not None else synth
    cost_us = {m: update_cost_us(make_estimator(m, cfg), cost_trials, COST_PASSES) for m in METHODS}
    return {
        "per_spacing": per_spacing, "seed": seed, "default_method": DEFAULT_METHOD, "sets": sets,
        "tradeoff": trade, "short_reach": short_rows,
        "short_reach_default": {k: short_rg[k] for k in ("accuracy", "decided", "mean_decision_doc")},
        "us_per_update": cost_us, "cost_samples": int(sum(t.wrist.shape[0] for t in cost_trials)),
        "cost_on": "grab_dev" if real is not None else "synthetic",
        "mtr_gie_defaults": {"commit_frames": cfg.commit_frames, "min_travel_m": cfg.min_travel_m,
                             "forget_s": cfg.forget_s, "min_travel_frac": cfg.min_travel_frac},
    }


def print_set(s: dict[str, Any]) -> None:
    print(f"## {s['label']} ({s['trials']} trials)\n")
    print("| spacing (m) |" + "".join(f" {m} acc | {m} DoC |" for m in METHODS))
    print("|---|" + "---|---|" * len(METHODS))
    first = s["methods"][METHODS[0]]
    for key in list(first["by_spacing"]) + ["all"]:
        row = f"| {key} |"
        for m in METHODS:
            r = s["methods"][m] if key == "all" else s["methods"][m]["by_spacing"][key]
            row += f" {_fmt(r['accuracy'])} | {_fmt(r['mean_decision_doc'], 2)} |"
        print(row)
    wrong = ", ".join(f"{m} {w['beyond']} beyond / {w['other']} other / {w['undecided']} undecided"
                      for m, w in s["wrong"].items())
    print(f"\nwrong decisions (the neighbour beyond the intended one along the approach / another / none): {wrong}\n")


def print_tables(res: dict[str, Any]) -> None:
    print(f"# Intent estimation: {res['default_method']} (default) and mtr-gie (the paper's) with the baselines\n")
    if "grab_dev" not in res["sets"]:
        print("(real grab_dev trials not found: ../shared/data is absent in this checkout; synthetic tables only)\n")
    for s in res["sets"].values():
        print_set(s)
    d = res["mtr_gie_defaults"]
    print(f"## MTR-GIE commit rule trade-off (SYNTHETIC, accuracy vs. how early; defaults k={d['commit_frames']}, "
          f"travel {d['min_travel_m']} m x{d['min_travel_frac']}, forget {d['forget_s']} s)\n")
    keys = list(res["tradeoff"][0]["by_spacing_accuracy"])
    print("| k (frames) | min travel (m) | travel frac | forget (s) | accuracy | " + " | ".join(f"acc {k}" for k in keys)
          + " | decided | mean DoC | mean time (s) |")
    print("|---|---|---|---|---|" + "---|" * len(keys) + "---|---|---|")
    for t in res["tradeoff"]:
        per = " | ".join(_fmt(t["by_spacing_accuracy"][k]) for k in keys)
        print(f"| {t['commit_frames']} | {t['min_travel_m']:.2f} | {t['min_travel_frac']:g} | {t['forget_s']:g} | "
              f"{_fmt(t['accuracy'])} | {per} | {_fmt(t['decided'])} | {_fmt(t['mean_decision_doc'], 2)} | "
              f"{_fmt(t['mean_decision_time_s'], 2)} |")
    print(f"\n## Short reaches (SYNTHETIC, start {SHORT_START_M} m from the object)\n")
    print("| estimator | accuracy | decided | mean DoC |")
    print("|---|---|---|---|")
    for r in res["short_reach"]:
        print(f"| mtr-gie, min_travel_frac {r['min_travel_frac']:g} | {_fmt(r['accuracy'])} | {_fmt(r['decided'])} | "
              f"{_fmt(r['mean_decision_doc'], 2)} |")
    r = res["short_reach_default"]
    print(f"| {res['default_method']} | {_fmt(r['accuracy'])} | {_fmt(r['decided'])} | {_fmt(r['mean_decision_doc'], 2)} |")
    print(f"\n## Cost of one update (wall time on this machine, best of {COST_PASSES} passes over the "
          f"{res['cost_samples']} {res['cost_on']} samples; one core)\n")
    print("| method | us per update |")
    print("|---|---|")
    for m, us in res["us_per_update"].items():
        print(f"| {m} | {us:.1f} |")


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--per-spacing", type=int, default=100)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--trials", type=Path, default=DEFAULT_TRIALS, help="real reach trials (grab_dev reach_trials.jsonl)")
    p.add_argument("--json", action="store_true", help="print the numbers as JSON instead of tables")
    a = p.parse_args(argv)
    res = run(a.per_spacing, a.seed, a.trials)
    if a.json:
        print(json.dumps(res))
    else:
        print_tables(res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
