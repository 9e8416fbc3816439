"""REAL vs SIMULATED wrist paths: the statistics that matter for goal inference.

REAL: ``../shared/data/grab_dev/reach_trials.jsonl`` (GRAB s1, 83 table-top approaches, the
last 0.40 m of each; non-commercial research data, read here, never copied) and
``kinesis/rtgData.txt`` (45 reaches from rest of one subject to an object at eye height:
its horizontal figures are inflated by a short horizontal chord; the goal is the stop
point, kinesis has no object position). SIMULATED: the marker paths ``prosthand bench paper``
drives on its intent conditions (the same units, unit seeds and trial indices as
``rt.bench.paper.plan``, the world built by ``SimWorld.from_config``), for each ``--seeds`` and
``--models`` (``sim.reach_model``), from the reach's onset to its stop at 30 Hz.

Definitions: ``rt/sim/path_stats.py``. With ``--intent``, reach-goal and MTR-GIE (default
[intent] config) also run on the SIL's true marker paths in the world frame (no camera, no
detector, no tracking noise): how much of the closed-loop intent the paths alone allow.

    .venv/bin/python tools/reach_compare.py [--seeds 0 1 2] [--models human human-kinesis]
        [--trials 10] [--intent] [--json] [--data ../shared/data]
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # also runnable as tools/reach_compare.py
from rt.sim.path_stats import DOC_LEVELS, STRONG_BOW, path_stats, summarise  # noqa: E402
from tools.reach_stats import (  # noqa: E402
    DEFAULT_DATA,
    _kinesis_trials,
    _movement,
    grab_sequences,
    real_data_files,
)

RATE_HZ = 30.0


def grab_rows(path: Path) -> list[dict[str, Any]]:
    """path_stats of every grab_dev sequence."""
    return [path_stats(w[:, 0], w[:, 1:4], goal) for _, w, goal in grab_sequences(path)]


def kinesis_rows(path: Path) -> list[dict[str, Any]]:
    rows = []
    for t, p in _kinesis_trials(path):
        on, _, off, _ = _movement(t, p)
        q = p[on:off + 1] * np.array([1.0, -1.0, -1.0])  # kinesis y up, z backward -> y down, z forward
        rows.append(path_stats(t[on:off + 1], q, q[-1]))
    return rows


def sil_trials(seed: int, model: str, trials: int = 10) -> list[tuple[Any, np.ndarray, np.ndarray]]:
    """(TrialSpec-like record, times, marker path in the world) of every intent trial that
    ``bench paper --seed seed --trials trials`` drives, with ``sim.reach_model = model``."""
    from rt.bench.paper import plan as bench_plan
    from rt.config import load_config
    from rt.intent import DEFAULT_METHOD
    from rt.sim import arm
    from rt.sim.world import SimWorld

    out = []
    for unit in bench_plan(trials, seed, DEFAULT_METHOD):
        if not unit.condition.startswith("intent"):
            continue
        overrides = {k: dict(v) for k, v in unit.overrides.items()}
        overrides["sim"]["reach_model"] = model
        world = SimWorld.from_config(load_config(None, overrides=overrides), seed=unit.seed)
        for i in range(unit.trials):
            world.new_trial(i, 0.0)
            tr = world._t()
            ts = np.arange(0.0, tr.plan.end_s + 0.3, 1.0 / RATE_HZ)
            xyz = np.array([arm.marker_centre(tr.plan.position(x)) for x in ts])
            out.append((tr, ts, xyz))
    return out


def sil_rows(seed: int, model: str, trials: int = 10) -> tuple[list[dict[str, Any]], list[Any]]:
    rows, recs = [], []
    for tr, ts, xyz in sil_trials(seed, model, trials):
        moving = (ts >= tr.plan.onset_s) & (ts <= tr.plan.end_s)
        rows.append(path_stats(ts[moving], xyz[moving], tr.intended.centre_world()))
        recs.append((tr, ts, xyz))
    return rows, recs


def offline_intent(recs: list[Any]) -> dict[str, dict[str, float]]:
    """reach-goal and MTR-GIE on the SIL's true marker paths (SIMULATED, no camera)."""
    from rt.config import load_config
    from rt.intent import SceneObject, make_estimator
    from rt.intent.trials import Trial, evaluate

    trials = [Trial(tuple(SceneObject(o.id, o.class_name, tuple(c)) for o, c in zip(tr.placed, tr.centres, strict=True)),
                    tr.intended.id, tr.spec.spacing_m, np.c_[ts, xyz]) for tr, ts, xyz in recs]
    cfg = load_config(None).intent
    out = {}
    for method in ("reach-goal", "mtr-gie"):
        r = evaluate(make_estimator(method, cfg), trials, method)
        out[method] = {k: v["accuracy"] for k, v in r["by_spacing"].items()} | {"mean": r["accuracy"]}
    return out


def table(columns: dict[str, dict[str, Any]]) -> str:
    """The markdown table: one row per statistic, one column per source."""
    names = list(columns)

    def row(label: str, get) -> str:  # noqa: ANN001
        return "| " + label + " | " + " | ".join(get(columns[n]) for n in names) + " |"

    lines = ["| statistic | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    lines.append(row("paths", lambda s: str(s["paths"])))
    lines.append(row("chord (horizontal, m)", lambda s: f"{s['chord_m']:.3f}"))
    lines.append(row("bow = lateral / chord, mean +- sd (+ = hand side)", lambda s: f"{s['bow']['mean']:+.3f} +- {s['bow']['sd']:.3f}"))
    lines.append(row(f"paths with abs(bow) >= {STRONG_BOW}", lambda s: f"{100 * s['bow']['strong_frac']:.0f} %"))
    lines.append(row("abs(bow), 90th percentile", lambda s: f"{s['bow']['abs_p90']:.3f}"))
    lines.append(row("bow toward the hand side", lambda s: f"{100 * s['bow']['toward_hand_frac']:.0f} %"))
    lines.append(row("peak lateral deviation at (chord progress, median)", lambda s: f"{s['bow_at']:.2f}"))
    lines.append(row("lateral weights w1 / w2 (mean)", lambda s: "{:+.3f} / {:+.3f}".format(*s["lateral_w"]["mean"])))
    for lv in DOC_LEVELS:
        lines.append(row(f"heading error vs stop point at DoC {lv:.1f}: mean / rms (deg)",
                         lambda s, k=f"{lv:.1f}": f"{s['heading_err_deg'][k]['mean']:+.1f} / {s['heading_err_deg'][k]['rms']:.1f}"))
    for lv in (0.3, 0.7):
        lines.append(row(f"heading error vs object centre at DoC {lv:.1f}: mean / rms (deg)",
                         lambda s, k=f"{lv:.1f}": f"{s['heading_obj_deg'][k]['mean']:+.1f} / {s['heading_obj_deg'][k]['rms']:.1f}"))
    lines.append(row("peak speed at DoC (mean)", lambda s: f"{s['peak_speed_doc']:.2f}"))
    lines.append(row("speed at the first sample / peak", lambda s: f"{s['start_speed']:.2f}"))
    lines.append(row("speed / peak at DoC 0.5 / 0.7 / 0.9", lambda s: " / ".join(f"{s['speed_at'][k]:.2f}" for k in ("0.5", "0.7", "0.9"))))
    lines.append(row("speed / peak at 0.5 / 0.7 / 0.9 of the way from the peak to the stop",
                     lambda s: " / ".join(f"{s['decel_speed_at'][k]:.2f}" for k in ("0.5", "0.7", "0.9"))))
    lines.append(row("duration of the path (s)", lambda s: f"{s['duration_s']:.2f}"))
    # kinesis has no object position: its goal is the stop point ("-")
    lines.append(row("stop from the object centre: right / along / up (m)",
                     lambda s: "-" if s["stop_horizontal_m"] == 0 else
                     "{:+.3f} / {:+.3f} / {:+.3f}".format(*(s["stop_m"][k] for k in ("right", "along", "up")))))
    lines.append(row("stop, horizontal distance to the centre (m)",
                     lambda s: "-" if s["stop_horizontal_m"] == 0 else f"{s['stop_horizontal_m']:.3f}"))
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", type=Path, default=DEFAULT_DATA, help="the shared data folder")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="bench paper seeds")
    p.add_argument("--models", nargs="+", default=["human", "human-kinesis"], help="sim.reach_model values")
    p.add_argument("--trials", type=int, default=10, help="bench paper --trials")
    p.add_argument("--intent", action="store_true", help="also run the estimators on the SIL's true paths")
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    files = real_data_files(a.data, "reach_compare")
    if files is None:
        return 1
    kin, grab = files
    columns: dict[str, dict[str, Any]] = {
        "REAL grab_dev": summarise(grab_rows(grab)),
        "REAL kinesis (lift to eye height)": summarise(kinesis_rows(kin)),
    }
    intent: dict[str, Any] = {}
    for model in a.models:
        for seed in a.seeds:
            rows, recs = sil_rows(seed, model, a.trials)
            name = f"SIMULATED {model} seed {seed}"
            columns[name] = summarise(rows)
            if a.intent:
                intent[name] = offline_intent(recs)
    if a.json:
        print(json.dumps({"columns": columns, "intent_on_true_paths": intent}))
        return 0
    print(table(columns))
    if intent:
        print("\nintent on the SIL's true marker paths (SIMULATED; no camera, detector or tracking noise):\n")
        print("| paths | method | " + " | ".join(("0.3", "0.25", "0.2", "0.15", "mean")) + " |")
        print("|---|---|" + "---|" * 5)
        for name, res in intent.items():
            for method, acc in res.items():
                print(f"| {name} | {method} | " + " | ".join(f"{100 * acc[k]:.0f} %" for k in ("0.3", "0.25", "0.2", "0.15", "mean")) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
