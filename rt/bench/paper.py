"""The paper's experiment as a benchmark: intent accuracy against object spacing, and the
grasp table (success, R², RMSE, duration) of SG-GM against Static-MC, regenerated in the SIL.

Protocol (docs/bench.md has it with every key of ``bench.json``):

- **intent**: for each spacing 0.30 / 0.25 / 0.20 / 0.15 m, ``trials`` closed-loop SIL trials
  on the multi layout (three objects drawn from the paper's eight, the intended one at
  random): rendered frames -> marker tracking -> the runtime's default estimator -> library
  -> controller -> emulated hand. MTR-GIE, Head-VMC and Hand-VMC run as shadow estimators
  on the same frames (``rt.bench.shadow``). Accuracy = decided == intended (no decision
  counts as wrong); DoC at the decision along the true wrist path.
- **grasp**: SG-GM on the single layout (``trials``) and on the multi layout (the intent
  trials, pooled); Static-MC on both layouts (``trials`` each; the simulated user selects
  the object's static gesture and triggers the close on arrival).

Trials run in fixed units of ``UNIT_TRIALS`` (one SIL session each, a seed per unit derived
from ``seed``), spread over ``jobs`` worker processes: the same seed gives the same
``bench.json`` whatever ``jobs`` is (wall times aside).
"""

from __future__ import annotations

import io
import multiprocessing as mp
import statistics
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

SPACINGS = ("0.30", "0.25", "0.20", "0.15")
BASELINES = ("mtr-gie", "head-vmc", "hand-vmc")
CONTROLLERS = ("sggm", "static-mc")
LAYOUTS = ("single", "multi")
UNIT_TRIALS = 5

# The paper's own figures (Xu et al.; percentages as fractions). Head-VMC / Hand-VMC: only
# the mean over the spacings is published (Table II); Static-MC: single object only.
PAPER: dict[str, Any] = {
    "intent": {
        "mtr-gie": {"0.30": {"accuracy": 0.9863}, "0.25": {"accuracy": 0.9750}, "0.20": {"accuracy": 0.9250},
                    "0.15": {"accuracy": 0.8875}, "mean": {"accuracy": 0.9435}},
        "head-vmc": {"mean": {"accuracy": 0.7569}},
        "hand-vmc": {"mean": {"accuracy": 0.9163}},
    },
    "grasp": {
        "sggm": {
            "single": {"success_rate": 0.9543, "r2_mean": 0.911, "rmse_deg_mean": 2.47, "duration_s_mean": 3.07,
                       "duration_s_std": 0.41},
            "multi": {"success_rate": 0.8875, "success_rate_by_spacing": {"0.30": 0.9375, "0.25": 0.9250,
                                                                           "0.20": 0.8625, "0.15": 0.8250}},
        },
        "static-mc": {"single": {"duration_s_mean": 6.14, "r2_mean": "< 0", "rmse_deg_mean": 26.13}},
    },
    "source": "Xu et al., A Powered Prosthetic Hand with Vision System for Enhancing the Anthropopathic Grasp: "
              "Fig. 7, Fig. 8, Table I, Table II",
}


@dataclass
class Unit:
    """One SIL session of the benchmark."""

    index: int
    condition: str  # "intent 0.30" | "grasp sggm single" | "grasp static-mc multi" ...
    trials: int
    seed: int
    overrides: dict[str, dict[str, Any]]
    shadows: list[str] = field(default_factory=list)
    keep_traces: bool = False


def conditions(trials: int, default_method: str) -> list[tuple[str, dict[str, dict[str, Any]], list[str], bool]]:
    """(name, config overrides, shadow methods, keep angle traces) of every condition."""
    shadows = [m for m in BASELINES if m != default_method]
    out: list[tuple[str, dict[str, dict[str, Any]], list[str], bool]] = []
    for s in SPACINGS:
        out.append((f"intent {s}", {"sim": {"layout": "multi", "spacing_m": float(s)}}, shadows, False))
    for ctrl in CONTROLLERS:
        for layout in LAYOUTS:
            if ctrl == "sggm" and layout == "multi":
                continue  # the intent trials are SG-GM's multi-object grasps
            out.append((f"grasp {ctrl} {layout}", {"sim": {"layout": layout, "spacing_m": 0.0},
                                                   "control": {"controller": ctrl}}, [], layout == "single"))
    return out


def plan(trials: int, seed: int, default_method: str) -> list[Unit]:
    units: list[Unit] = []
    for ci, (name, overrides, shadows, keep) in enumerate(conditions(trials, default_method)):
        for k, start in enumerate(range(0, trials, UNIT_TRIALS)):
            n = min(UNIT_TRIALS, trials - start)
            unit_seed = int(np.random.SeedSequence([int(seed), ci, k]).generate_state(1)[0] % (2**31 - 1))
            units.append(Unit(len(units), name, n, unit_seed, overrides, shadows, keep))
    return units


def _merge(base: dict[str, dict[str, Any]], extra: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    out = {k: dict(v) for k, v in base.items()}
    for k, v in extra.items():
        out.setdefault(k, {}).update(v)
    return out


def run_unit(args: tuple[Any, ...]) -> dict[str, Any]:
    """One unit in a worker process: a ``--sim --fast`` session with the shadow estimators
    (``args``: unit, config path, overrides[, fault plan])."""
    unit, config_path, base_overrides = args[:3]
    faults = args[3] if len(args) > 3 else None
    from rt.bench.shadow import ShadowIntent
    from rt.config import load_config
    from rt.session import RunOptions, Session

    cfg = load_config(config_path, overrides=_merge(base_overrides, unit.overrides))
    shadow = ShadowIntent(cfg.intent, unit.shadows)
    t0 = time.perf_counter()
    s = Session(cfg, RunOptions(sim=True, fast=True, trials=unit.trials, seed=unit.seed, progress=False, plots=False,
                                faults=faults, emulated_hand=True),
                out=io.StringIO(), err=io.StringIO(), listeners=[shadow])
    report = s.run()
    wall = time.perf_counter() - t0
    trials = report["trials"]
    for tr, sh in zip(trials, shadow.results, strict=True):
        tr["shadows"] = sh
    traces = []
    if unit.keep_traces:
        for tr, tt in zip(trials[-len(s.traces):], s.traces, strict=True):
            if tt.doc_pct.size:
                traces.append({"intended": tr["intended"], "success": tr["success"], "r2": tr["r2"],
                               "doc_pct": tt.doc_pct.tolist(), "target_deg": tt.target_deg.tolist(),
                               "actual_deg": tt.actual_deg.tolist()})
    saf = report["safety"]
    safety = {k: saf[k] for k in ("commands_out_of_range", "stale_commands", "bus_losses", "camera_losses")}
    safety["faults_seen"] = {k: v for k, v in saf["faults_seen"].items() if k != "injected"}
    return {"index": unit.index, "condition": unit.condition, "trials": trials, "traces": traces,
            "sim_s": s.clock.now_ns() * 1e-9, "wall_s": wall, "safety": safety}


def _mean(xs: list[float]) -> float | None:
    return None if not xs else round(float(statistics.fmean(xs)), 4)


def grasp_summary(trials: list[dict[str, Any]]) -> dict[str, Any]:
    ok = [t for t in trials if t["outcome"] == "grasp_done"]
    r2 = [t["r2"] for t in trials if t["r2"] is not None]
    r2p = [t["r2_eq10"] for t in trials if t.get("r2_eq10") is not None]
    rmse = [t["rmse_deg"] for t in trials if t["rmse_deg"] is not None]
    dur = [t["duration_s"] for t in ok if t["duration_s"] is not None]
    after = [t["grasp_after_reach_s"] for t in ok if t.get("grasp_after_reach_s") is not None]
    return {
        "trials": len(trials),
        "success_rate": None if not trials else round(sum(bool(t["success"]) for t in trials) / len(trials), 4),
        "r2_median": None if not r2 else round(float(statistics.median(r2)), 4),
        "r2_mean": _mean(r2),
        "r2_eq10_median": None if not r2p else round(float(statistics.median(r2p)), 4),
        "r2_eq10_mean": _mean(r2p),
        "rmse_deg_mean": _mean(rmse),
        "duration_s_mean": _mean(dur),
        "duration_s_std": None if len(dur) < 2 else round(float(statistics.stdev(dur)), 4),
        "after_reach_s_mean": _mean(after),
        "after_reach_s_median": None if not after else round(float(statistics.median(after)), 4),
    }


def intent_summary(trials: list[dict[str, Any]], method: str, default_method: str) -> dict[str, Any]:
    correct, docs, decided = [], [], 0
    for t in trials:
        if method == default_method:
            d, ok, doc = t["decided"], bool(t["intent_correct"]), t["decision_doc"]
        else:
            sh = t["shadows"][method]
            d, ok, doc = sh["decided"], sh["correct"], sh["decision_doc"]
        correct.append(ok)  # by identity: the committed object is the intended one
        if d is not None:
            decided += 1
            if doc is not None:
                docs.append(doc)
    return {"trials": len(trials), "accuracy": None if not trials else round(sum(correct) / len(trials), 4),
            "decision_doc_mean": _mean(docs), "decided": decided}


def aggregate(results: list[dict[str, Any]], default_method: str) -> dict[str, Any]:
    by: dict[str, list[dict[str, Any]]] = {}
    for r in sorted(results, key=lambda r: r["index"]):
        by.setdefault(r["condition"], []).extend(r["trials"])
    methods = list(dict.fromkeys([*BASELINES, default_method]))
    intent: dict[str, Any] = {}
    for m in methods:
        intent[m] = {s: intent_summary(by.get(f"intent {s}", []), m, default_method) for s in SPACINGS}
        pooled = [t for s in SPACINGS for t in by.get(f"intent {s}", [])]
        intent[m]["mean"] = intent_summary(pooled, m, default_method)
    multi = [t for s in SPACINGS for t in by.get(f"intent {s}", [])]
    grasp = {
        "sggm": {"single": grasp_summary(by.get("grasp sggm single", [])), "multi": grasp_summary(multi)},
        "static-mc": {layout: grasp_summary(by.get(f"grasp static-mc {layout}", [])) for layout in LAYOUTS},
    }
    grasp["sggm"]["multi"]["success_rate_by_spacing"] = {
        s: grasp_summary(by.get(f"intent {s}", []))["success_rate"] for s in SPACINGS}
    return {"intent": intent, "grasp": grasp}


def run_bench(out: Path, trials: int = 10, jobs: int = 2, seed: int = 0, config: str | None = None,
              progress: bool = True, base_overrides: dict[str, dict[str, Any]] | None = None,
              faults: Any = None) -> dict[str, Any]:
    """Run the protocol, write ``bench.json``, ``bench.md`` and the PNG figures into ``out``."""
    from rt.bench.figures import write_figures, write_markdown
    from rt.config import load_config
    from rt.errors import ProsthandError
    from rt.runtime.host import cpu_info
    from rt.runtime.jsonout import write_json

    if trials < 1:
        raise ProsthandError(f"--trials {trials}: must be >= 1")
    if jobs < 1:
        raise ProsthandError(f"--jobs {jobs}: must be >= 1")
    overrides = base_overrides or {}
    cfg = load_config(config, overrides=overrides)
    default_method = str(cfg.intent.method)
    units = plan(trials, seed, default_method)
    out.mkdir(parents=True, exist_ok=True)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=sum(u.trials for u in units), desc="bench paper", unit="trial")
    t0 = time.perf_counter()
    results: list[dict[str, Any]] = []
    work = [(u, config, overrides, faults) for u in units]
    if jobs == 1:
        for w in work:
            results.append(run_unit(w))
            if bar is not None:
                bar.update(w[0].trials)
    else:
        with mp.get_context("spawn").Pool(jobs) as pool:
            for r in pool.imap_unordered(run_unit, work):
                results.append(r)
                if bar is not None:
                    bar.update(len(r["trials"]))
    wall = time.perf_counter() - t0
    if bar is not None:
        bar.close()
    sim_s = sum(r["sim_s"] for r in results)
    doc: dict[str, Any] = {
        "format": "prosthand-bench-paper",
        "version": 1,
        "default_method": default_method,
        **aggregate(results, default_method),
        "paper": PAPER,
        "trials_per_condition": trials,
        "jobs": jobs,
        "seed": seed,
        "config": cfg.source,
        "clock": "simulated (SIL --fast lockstep): durations are simulated seconds, not host timings",
        "wall_s": round(wall, 2),
        "sim_s": round(sim_s, 2),
        "realtime_factor": round(sim_s / wall, 3) if wall > 0 else None,
        "realtime_factor_per_job": round(sim_s / wall / min(jobs, len(units)), 3) if wall > 0 else None,
        "host": cpu_info(),
        "notes": [
            "SIMULATED: every figure comes from the SIL world (rendered D455, simulated detector stage, "
            "simulated user's reaches, emulated RH56 on a pty), closed loop through the real pipeline",
            "Head-VMC, Hand-VMC and (when it is not the default) MTR-GIE run as shadow estimators on the same "
            "frames as the default estimator that drives the hand (a paired comparison)",
            "circular calibrations: the SIL reach timing and the library's d_end come from this project's own "
            "choices, partly from the paper's figures; durations compared with the paper's are not independent "
            "evidence (docs/bench.md)",
            "the SIL user's path shape (sim.reach_model = human, the default) is drawn from grab_dev's real "
            "approaches, the reaches the default estimator was tuned on: its intent figures here are not independent "
            "of that tuning; sim.reach_model = human-kinesis (kinesis' bow, 0.18 of the chord) is the harder case "
            "(docs/sim.md)",
        ],
    }
    if faults is not None:
        total: dict[str, Any] = {"commands_out_of_range": 0, "stale_commands": 0, "bus_losses": 0, "camera_losses": 0,
                                 "faults_seen": {}}
        for r in results:
            for k in ("commands_out_of_range", "stale_commands", "bus_losses", "camera_losses"):
                total[k] += r["safety"][k]
            for k, v in r["safety"]["faults_seen"].items():
                total["faults_seen"][k] = total["faults_seen"].get(k, 0) + v
        doc["faults"] = {"plan": faults.describe(), "safety": total}
        doc["notes"].append(f"fault injection in every session: {faults.describe()}")
    traces = [t for r in sorted(results, key=lambda r: r["index"]) for t in r["traces"]]
    figures = write_figures(doc, traces, out)
    doc["figures"] = [p.name for p in figures]
    doc["files"] = ["bench.json", "bench.md", "trials.json", *doc["figures"]]
    write_json(out / "bench.json", doc)
    write_json(out / "trials.json", trial_records(results, seed))
    write_markdown(doc, out / "bench.md")
    return doc


def trial_records(results: list[dict[str, Any]], seed: int) -> dict[str, Any]:
    """Every trial of the run, in plan order, as the session's report.json has it, with its
    ``condition`` and ``unit`` (``trials.json``: what a researcher re-analyses, and what a
    failure is diagnosed from)."""
    rows = []
    for r in sorted(results, key=lambda r: r["index"]):
        for tr in r["trials"]:
            rows.append({"condition": r["condition"], "unit": r["index"], **tr})
    return {"format": "prosthand-bench-trials", "version": 1, "seed": seed, "clock": "simulated",
            "trials": rows}
