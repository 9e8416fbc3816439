"""Gesture-library benchmark: real GRAB grasps (LOSO, leave-objects-out CV) and synthetic demonstrations.

1. **Real, grab_dev LOSO** (``../shared/data/grab_dev/demos``, GRAB subject s1, tests
   and benchmarks only): leave-one-sequence-out RMSE per object
   (``rt.gesture.evaluation.loso``, the code of ``prosthand library eval --loso``) for
   the mean pose held constant, one demonstration (paper fit, and the pooled method
   from one take), the paper's fit to all other sequences pooled, and the pooled
   method with its shipped defaults; the pooled entries' stored spread against the
   held-out sequences (z_rms, within_1sd).
2. **Real, leave-objects-out CV** (on unless ``--no-cv``): the pooled method's tuning
   grid (alignment, rejection factor, prior pseudo-takes at DoC 0 and 1, prior
   similarity bandwidth) is chosen on
   3 of 4 folds of objects (objects sorted by name, fold = rank mod 4; criterion: mean
   LOSO RMSE over the training objects) and scored on the held-out fold; the held-out
   per-object figures of all folds are summarised. ``--cv-repeats N`` repeats it with
   N random fold splits (seeded) to show how much the held-out figure depends on the
   split. The spread's pseudo degrees of freedom are chosen the same way (criterion:
   mean (log z_rms)^2).
3. **Synthetic** (``--pairs``, 0 = skip): the closure model of tools/synth_demos.py, one
   demonstration fitted, a second one scored (R^2, RMSE): a unit check of the fit, not
   evidence about people.

Without ../shared/data the real sections print a skip line. Timing-free; figures are
deterministic.

    python tools/bench_gesture.py [--data DIR] [--no-cv] [--cv-repeats 0] [--pairs 10] [--json]
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rt.gesture.build import build_entries, score_demonstration  # noqa: E402
from rt.gesture.evaluation import METHODS, LosoData, loso  # noqa: E402
from rt.gesture.library import GestureLibrary  # noqa: E402
from rt.gesture.pooling import DEFAULT_POOL, PoolRules  # noqa: E402

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "grab_dev"
GRID = {
    "align": ("doc", "distance"),
    "reject_factor": (None, 2.0),
    "prior_k": ((0.0, 0.0), (0.5, 0.25), (1.0, 0.5), (1.0, 1.0), (2.0, 1.0), (3.0, 1.5), (4.0, 2.0)),
    "prior_bandwidth_deg": (None, 5.0, 7.5, 10.0, 15.0, 20.0),
}
SPREAD_DOF = (0.5, 1.0, 2.0, 4.0)
N_FOLDS = 4


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def real_loso(data: LosoData) -> dict[str, Any]:
    return loso(data, DEFAULT_POOL, METHODS, progress=lambda i, n, c: _log(f"  loso {i + 1}/{n} {c}"))


def _configs() -> list[dict[str, Any]]:
    """The tuning grid as PoolRules keyword sets (a bandwidth without a prior is left out)."""
    out = []
    for align, reject, (k0, k1), bw in itertools.product(*GRID.values()):
        if (k0, k1) == (0.0, 0.0) and bw is not None:
            continue
        out.append({"align": align, "reject_factor": reject, "prior_k_start": k0, "prior_k_hold": k1,
                    "prior_bandwidth_deg": bw})
    return out


def _per_object(result: dict[str, Any], method: str = "pooled") -> dict[str, float]:
    return {o["class"]: o["rmse_deg"][method] for o in result["objects"]}


def cross_validate(data: LosoData, repeats: int) -> dict[str, Any]:
    """Leave-objects-out CV of the pooled method's tuning (module docstring, section 2)."""
    configs = _configs()
    table = []  # [config][object]
    objects: list[str] = []
    for i, cfg in enumerate(configs):
        res = loso(data, PoolRules(**cfg), ("pooled",))
        per = _per_object(res)
        objects = sorted(per)
        table.append([per[o] for o in objects])
        if (i + 1) % 20 == 0:
            _log(f"  cv grid {i + 1}/{len(configs)}")
    a = np.array(table)
    n_obj = len(objects)

    def run(folds: list[np.ndarray]) -> tuple[np.ndarray, list[int]]:
        held = np.full(n_obj, np.nan)
        chosen = []
        for f in folds:
            train = np.setdiff1d(np.arange(n_obj), f)
            best = int(np.argmin(a[:, train].mean(axis=1)))
            chosen.append(best)
            held[f] = a[best, f]
        return held, chosen

    ranked = np.arange(n_obj)
    folds = [ranked[k::N_FOLDS] for k in range(N_FOLDS)]
    held, chosen = run(folds)
    default_idx = next(i for i, c in enumerate(configs) if all(getattr(DEFAULT_POOL, k) == v for k, v in c.items()))
    best_all = int(np.argmin(a.mean(axis=1)))
    out: dict[str, Any] = {
        "objects": objects,
        "folds": [[objects[i] for i in f] for f in folds],
        "chosen": [configs[c] for c in chosen],
        "held_out_rmse_deg": {o: float(v) for o, v in zip(objects, held, strict=True)},
        "held_out_median_deg": float(np.median(held)),
        "held_out_mean_deg": float(np.mean(held)),
        "default_config": configs[default_idx],
        "chosen_on_all_objects": configs[best_all],
        "default_in_sample_median_deg": float(np.median(a[default_idx])),
        "default_in_sample_mean_deg": float(np.mean(a[default_idx])),
        "grid_size": len(configs),
    }
    if repeats > 0:
        rng = np.random.default_rng(0)
        meds, means = [], []
        for _ in range(repeats):
            perm = rng.permutation(n_obj)
            h, _ = run([perm[k::N_FOLDS] for k in range(N_FOLDS)])
            meds.append(float(np.median(h)))
            means.append(float(np.mean(h)))
        out["random_splits"] = {
            "repeats": repeats,
            "held_out_median_deg": {"mean": float(np.mean(meds)), "min": float(np.min(meds)), "max": float(np.max(meds))},
            "held_out_mean_deg": {"mean": float(np.mean(means)), "min": float(np.min(means)), "max": float(np.max(means))},
        }
    # the spread's pseudo degrees of freedom, same folds, criterion mean (log z_rms)^2
    zt = []
    for nu in SPREAD_DOF:
        res = loso(data, PoolRules(spread_prior_dof=nu), ("pooled",))
        zt.append([next(o["spread"]["z_rms"] for o in res["objects"] if o["class"] == name) for name in objects])
    z = np.log(np.array(zt)) ** 2
    held_z = np.full(n_obj, np.nan)
    chosen_nu = []
    for f in folds:
        train = np.setdiff1d(np.arange(n_obj), f)
        best = int(np.argmin(z[:, train].mean(axis=1)))
        chosen_nu.append(SPREAD_DOF[best])
        held_z[f] = np.exp(np.sqrt(z[best, f]))
    out["spread_dof"] = {
        "chosen": chosen_nu,
        "held_out_median_calibration_factor": float(np.median(held_z)),
        "note": "calibration factor = exp(|log z_rms|): 1 = the stored spread matches the held-out RMS deviation",
    }
    return out


def synthetic(pairs: int, noise_deg: float) -> list[dict[str, Any]]:
    from tools.synth_demos import OBJECTS, synth_demonstration

    default = GestureLibrary.load(None)
    rows = []
    for i, name in enumerate(OBJECTS):
        r2, e = [], []
        for s in range(pairs):
            train = synth_demonstration(name, 1000 * s + i, noise_deg=noise_deg)
            test = synth_demonstration(name, 1000 * s + i + 50, noise_deg=noise_deg)
            res = score_demonstration(GestureLibrary(build_entries([train], method="paper")), test)
            r2.append(res["r2"])
            e.append(res["rmse_deg"])
        dres = score_demonstration(default, synth_demonstration(name, 777 + i, noise_deg=noise_deg))
        rows.append({"object": name, "r2_min": min(r2), "r2_mean": float(np.mean(r2)), "rmse_max_deg": max(e),
                     "rmse_mean_deg": float(np.mean(e)), "shipped_r2": dres["r2"], "shipped_rmse_deg": dres["rmse_deg"]})
    return rows


def _fmt(v: float | None) -> str:
    return "   -  " if v is None else f"{v:6.2f}"


def print_loso(res: dict[str, Any]) -> None:
    print("REAL grab_dev, leave-one-sequence-out RMSE per object (deg, mean over the 6 DOFs):")
    names = {"mean_pose": "meanpose", "single_paper": "1 paper", "pooled_paper": "pool pap", "single": "1 pooled",
             "pooled": "pooled"}
    print(f"{'object':<15} {'seq':>3}  " + "  ".join(f"{names[m]:>8}" for m in res["methods"]) + "   spread  z_rms  in1sd")
    for o in res["objects"]:
        sp = o.get("spread")
        tail = f"   {sp['sd_rms_deg']:6.2f} {sp['z_rms']:6.2f} {sp['within_1sd']:6.2f}" if sp else ""
        print(f"{o['class']:<15} {o['sequences']:>3}  " + "  ".join(f"  {_fmt(o['rmse_deg'][m])}" for m in res["methods"]) + tail)
    for key, label in (("median_rmse_deg", "median"), ("mean_rmse_deg", "mean")):
        print(f"{label:<15} {'':>3}  " + "  ".join(f"  {_fmt(res[key][m])}" for m in res["methods"]))
    print(f"{'median (seqs)':<15} {'':>3}  " + "  ".join(f"  {_fmt(res['median_over_sequences_rmse_deg'][m])}"
                                                          for m in res["methods"]))
    failed = {m: b["failed"] for m, b in res["builds"].items() if b["total"]}
    print(f"builds failed: {failed}; not scored (one sequence): {', '.join(res['skipped']) or '-'}")
    if "spread" in res:
        s = res["spread"]
        print(f"pooled spread vs held-out: median z_rms {s['median_z_rms']:.2f}, median within 1 sd "
              f"{s['median_within_1sd']:.2f} (Gaussian 0.68), median sd RMS {s['median_sd_rms_deg']:.2f} deg")


def print_cv(cv: dict[str, Any]) -> None:
    print("\nREAL grab_dev, leave-objects-out CV of the pooled method's tuning "
          f"({N_FOLDS} folds of objects, grid of {cv['grid_size']}):")
    for k, (f, c) in enumerate(zip(cv["folds"], cv["chosen"], strict=True)):
        held = np.median([cv["held_out_rmse_deg"][o] for o in f])
        print(f"  fold {k}: chosen {c}; held-out median {held:.2f} deg over {', '.join(f)}")
    print(f"  HELD-OUT folds together: median {cv['held_out_median_deg']:.2f} deg, mean {cv['held_out_mean_deg']:.2f} deg")
    print(f"  shipped defaults {cv['default_config']}: in-sample median {cv['default_in_sample_median_deg']:.2f}, "
          f"mean {cv['default_in_sample_mean_deg']:.2f} deg")
    print(f"  chosen on all {len(cv['objects'])} objects (the shipped defaults should be this): {cv['chosen_on_all_objects']}")
    if "random_splits" in cv:
        r = cv["random_splits"]
        m = r["held_out_median_deg"]
        print(f"  {r['repeats']} random fold splits: held-out median {m['mean']:.2f} deg (range {m['min']:.2f}-{m['max']:.2f})")
    s = cv["spread_dof"]
    print(f"  spread pseudo-dof chosen per fold {s['chosen']}; held-out median calibration factor "
          f"{s['held_out_median_calibration_factor']:.2f} (1 = exact)")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA, help="GRAB-format folder with demos/ (default ../shared/data/grab_dev)")
    ap.add_argument("--no-cv", action="store_true", help="skip the leave-objects-out CV (about a minute)")
    ap.add_argument("--cv-repeats", type=int, default=0, help="also repeat the CV with N random fold splits")
    ap.add_argument("--pairs", type=int, default=10, help="synthetic seed pairs per object (0: skip)")
    ap.add_argument("--noise-deg", type=float, default=1.0)
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of the tables")
    args = ap.parse_args(argv)
    out: dict[str, Any] = {}
    demo_dir = args.data / "demos"
    if demo_dir.is_dir():
        from rt.gesture.demo_io import load_demonstration

        demos = [load_demonstration(p) for p in sorted(demo_dir.glob("*.jsonl"))]
        data = LosoData(demos)
        out["real_loso"] = real_loso(data)
        if not args.json:
            print_loso(out["real_loso"])
        if not args.no_cv:
            out["real_cv"] = cross_validate(data, args.cv_repeats)
            if not args.json:
                print_cv(out["real_cv"])
    else:
        out["real_skipped"] = f"{demo_dir} not found (../shared/data is not in a user's clone)"
        if not args.json:
            print(f"REAL: skipped, {out['real_skipped']}")
    if args.pairs > 0:
        out["synthetic"] = synthetic(args.pairs, args.noise_deg)
        if not args.json:
            print("\nSYNTHETIC (tools/synth_demos.py closure model; one demonstration fitted by the paper's method, "
                  "a second scored):")
            print(f"{'object':<9} {'R2 min':>7} {'R2 mean':>8} {'RMSE max':>9} {'RMSE mean':>10}   {'shipped R2':>10} {'RMSE':>6}")
            for r in out["synthetic"]:
                print(f"{r['object']:<9} {r['r2_min']:7.4f} {r['r2_mean']:8.4f} {r['rmse_max_deg']:8.2f}° "
                      f"{r['rmse_mean_deg']:9.2f}°   {r['shipped_r2']:10.4f} {r['shipped_rmse_deg']:5.2f}°")
            print("goal: R2 >= 0.97 and RMSE <= 2 deg on the second demonstration")
    if args.json:
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
