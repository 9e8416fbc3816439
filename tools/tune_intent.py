"""Leave-objects-out tuning of the reach-goal intent estimator on real reaches (grab_dev).

The real reaches (``../shared/data/grab_dev/reach_trials.jsonl``: GRAB subject s1, one
real wrist path per sequence, decoys at +-spacing) are split into ``--folds`` folds by
the intended OBJECT (every sequence and spacing of an object in one fold). For each
fold the parameters are searched on the OTHER folds only (nested: coordinate descent
over ``SPACE`` from ``START``, every parameter in turn, up to ``ROUNDS`` rounds, until
nothing improves) and then scored on the held-out fold; the table pools those held-out
decisions, so every figure comes from parameters that never saw that object. The last
line is the same search on all folds: what the [intent] defaults are.

Each trial is scored twice: as recorded (motion capture, noise-free) and with the
tracking noise the project assumes for the head camera's wrist marker (seeded Gaussian,
``NOISE_M`` = 2 mm x, y and 4 mm z (depth), as ``tools/synth_trials.py``), because the
estimator runs on tracked wrists; the training score is the mean of both. Training
score per version: mean accuracy + 0.5 x accuracy at 0.15 m - 2 x max(0, mean DoC -
DOC_CAP) (no decision = wrong; DOC_CAP 0.5, between the issue's limit 0.6 and its aim 0.4).

Constraint (the issue's "synthetic trials no worse than today"): a setting is only accepted
if it is no worse than MTR-GIE (the [intent] defaults) at every spacing on a synthetic check
set (``tools/synth_trials.py`` seed ``CHECK_SEED``, ``CHECK_PER_SPACING`` per spacing, both
styles; the benchmark uses seed 0). It uses no real data, so the folds stay held out.

An evidence setting (the keys that change the posterior) is run once per trial and
version, recording per frame the running object, its posterior, run length, travel and
covered fraction; the commit rule (``PosteriorCommit``) is replayed on those records for
every commit setting of ``SPACE`` and the outcomes cached, so a search costs a few
hundred runs over the file. Real data, never copied here: only the chosen numbers are.

    nice -n 10 .venv/bin/python tools/tune_intent.py [--trials PATH] [--folds 5] [--space full|tiny] [--json]
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # also runnable as tools/tune_intent.py

from rt.config import load_config  # noqa: E402
from rt.intent.mtr_gie import MtrGie  # noqa: E402
from rt.intent.reach_goal import PosteriorCommit, ReachGoal  # noqa: E402
from rt.intent.trials import (  # noqa: E402
    Trial,
    degree_of_completion,
    evaluate,
    load_trials,
    parse_trial,
    spacing_key,
)
from tools.synth_trials import STYLES, generate_trials  # noqa: E402

DEFAULT_TRIALS = Path(__file__).resolve().parents[2] / "shared" / "data" / "grab_dev" / "reach_trials.jsonl"
DOC_CAP = 0.5
SPACINGS = ("0.3", "0.25", "0.2", "0.15")
NOISE_M = (0.002, 0.002, 0.004)
NOISE_SEED = 20261217
ROUNDS = 3
CHECK_SEED = 7
CHECK_PER_SPACING = 50
COMMIT_KEYS = ("goal_commit_posterior", "goal_commit_frames")

# The search starts from a-priori values (the GRAB stop offset rounded, a 10 deg heading
# tolerance, the paper's planes and the stop cue off) and may move every key along its list.
# Not searched, because grab_dev's paths start at their peak speed and cannot show them: how a
# reach from rest is read (goal_sigma_early_deg 45, goal_settle_frac 0.5: kinesis' heading error
# before half of the way) and how tracking noise is kept from faking the speed peak
# (goal_step_m 0.04, goal_peak_frames 2: the earliest setting that is no worse than MTR-GIE at
# any spacing on synthetic trials of seed 7, both styles; the benchmark uses seed 0); nor
# goal_peak_ratio 0.9, goal_min_speed_m_s, goal_min_travel_m, goal_fallback_frac (docs/intent.md).
START: dict[str, Any] = {
    "goal_lateral_m": 0.05, "goal_short_m": 0.10, "goal_sigma_deg": 10.0, "goal_sigma_m": 0.02,
    "goal_memory_m": 0.02, "goal_curvature_gain": 1.0, "goal_stop_tau_s": 0.0, "goal_other_side_p": 0.0,
    "goal_plane_weight": 0.0, "goal_commit_posterior": 0.9, "goal_commit_frames": 3,
}
SPACES: dict[str, dict[str, Sequence[Any]]] = {
    "full": {
        "goal_lateral_m": (0.03, 0.04, 0.05, 0.06, 0.07),
        "goal_short_m": (0.02, 0.04, 0.06, 0.08, 0.10, 0.12),
        "goal_sigma_deg": (5.0, 7.0, 10.0, 14.0),
        "goal_sigma_m": (0.01, 0.02, 0.03, 0.05),
        "goal_memory_m": (0.0, 0.01, 0.02, 0.04, 0.08),
        "goal_curvature_gain": (0.0, 0.5, 1.0, 1.5),
        "goal_stop_tau_s": (0.0, 0.2, 0.3, 0.5),
        "goal_other_side_p": (0.0, 0.05, 0.1),
        "goal_plane_weight": (0.0, 0.5, 1.0),
        "goal_commit_posterior": (0.8, 0.85, 0.9, 0.95, 0.98),
        "goal_commit_frames": (1, 2, 3, 4),
    },
    "tiny": {  # the tests' space
        "goal_sigma_deg": (7.0, 10.0),
        "goal_commit_frames": (2, 3),
    },
}


def object_of(trial: Trial) -> str:
    return trial.intended_object().class_name


def object_folds(trials: Sequence[Trial], k: int) -> np.ndarray:
    """Fold index per trial: the sorted object names dealt round-robin into ``k`` folds."""
    names = sorted({object_of(t) for t in trials})
    fold_of = {n: i % k for i, n in enumerate(names)}
    return np.array([fold_of[object_of(t)] for t in trials])


def record(est: ReachGoal, trial: Trial) -> dict[str, np.ndarray]:
    """Per-frame running index (-1 = none), its posterior, run length, travel, covered fraction,
    whether the heading has settled, and DoC."""
    est.reset(trial.objects)
    ids = [o.id for o in trial.objects]
    w = trial.wrist
    n = w.shape[0]
    out = {k: np.zeros(n) for k in ("best", "post", "run", "travel", "covered", "settled")}
    for i in range(n):
        e = est.update(float(w[i, 0]), w[i, 1:4])
        out["best"][i] = -1 if e.running is None else ids.index(e.running)
        out["post"][i] = est.best_posterior
        out["run"][i] = est._run if e.running is not None else 0
        out["travel"][i] = e.travel_m
        out["covered"][i] = est.covered_frac
        out["settled"][i] = est.settled
    target = np.asarray(trial.intended_object().xyz)
    out["doc"] = degree_of_completion(np.linalg.norm(w[:, 1:4] - target, axis=1))
    out["intended"] = np.array([ids.index(trial.intended)])
    return out


def replay(tr: dict[str, np.ndarray], rule: PosteriorCommit) -> tuple[bool, float | None]:
    """(correct, DoC at the decision) of one recorded trial under a commit rule."""
    for i in range(tr["best"].shape[0]):
        if tr["best"][i] < 0:
            continue
        if rule.observe(tr["post"][i], int(tr["run"][i]), tr["travel"][i], tr["covered"][i], bool(tr["settled"][i])):
            d = tr["doc"][i]
            return bool(tr["best"][i] == tr["intended"][0]), None if np.isnan(d) else float(d)
    return False, None


def with_tracking_noise(trials: Sequence[Trial], seed: int = NOISE_SEED) -> list[Trial]:
    """The same trials with seeded Gaussian wrist noise ``NOISE_M`` (x, y, z)."""
    rng = np.random.default_rng(seed)
    out = []
    for t in trials:
        w = t.wrist.copy()
        w[:, 1:4] += rng.normal(0.0, 1.0, size=(w.shape[0], 3)) * np.asarray(NOISE_M)
        out.append(dataclasses.replace(t, wrist=w))
    return out


def summarise(correct: np.ndarray, doc: np.ndarray, spacing: np.ndarray) -> dict[str, Any]:
    out: dict[str, Any] = {"trials": int(correct.size), "accuracy": float(correct.mean()),
                           "mean_decision_doc": float(np.nanmean(doc)) if np.isfinite(doc).any() else None}
    for s in SPACINGS:
        sel = spacing == s
        if sel.any():
            out[s] = {"accuracy": float(correct[sel].mean()),
                      "mean_decision_doc": float(np.nanmean(doc[sel])) if np.isfinite(doc[sel]).any() else None}
    return out


def score(correct: np.ndarray, doc: np.ndarray, spacing: np.ndarray) -> float:
    acc = float(correct.mean())
    acc15 = float(correct[spacing == "0.15"].mean()) if (spacing == "0.15").any() else acc
    d = float(np.nanmean(doc)) if np.isfinite(doc).any() else 1.0
    return acc + 0.5 * acc15 - 2.0 * max(0.0, d - DOC_CAP)


def check_trials(per_spacing: int = CHECK_PER_SPACING, seed: int = CHECK_SEED) -> dict[str, list[Trial]]:
    """The synthetic check set of the constraint, one list per style."""
    return {st: [parse_trial(t, f"check-{st}:{i}") for i, t in enumerate(generate_trials(per_spacing, seed=seed, style=st))]
            for st in STYLES}


class Outcomes:
    """Cached (correct, DoC) per trial of every (evidence, commit) setting, clean and noisy, and
    whether it meets the synthetic constraint."""

    def __init__(self, versions: dict[str, list[Trial]], space: dict[str, Sequence[Any]], progress: bool,
                 check: dict[str, list[Trial]] | None = None) -> None:
        self.versions = versions
        self.commit_values = {k: tuple(space.get(k, (START[k],))) for k in COMMIT_KEYS}
        self.cache: dict[tuple, dict[str, dict[tuple, tuple[np.ndarray, np.ndarray]]]] = {}
        self.progress = progress
        self.check = check or {}
        cfg = load_config().intent
        self.floor = {st: {k: v["accuracy"] for k, v in evaluate(MtrGie.from_config(cfg), tr, "mtr-gie")["by_spacing"].items()}
                      for st, tr in self.check.items()}
        self.check_spacing = {st: np.array([spacing_key(t.spacing_m) for t in tr]) for st, tr in self.check.items()}

    def feasible(self, p: dict[str, Any]) -> bool:
        """No worse than MTR-GIE at any spacing of the synthetic check set."""
        for st in self.check:
            correct, _ = self.get(p, f"check:{st}")
            sp = self.check_spacing[st]
            for key, floor in self.floor[st].items():
                if float(correct[sp == key].mean()) < floor - 1e-12:
                    return False
        return True

    @staticmethod
    def evidence_key(p: dict[str, Any]) -> tuple:
        return tuple(sorted((k, v) for k, v in p.items() if k not in COMMIT_KEYS))

    def get(self, p: dict[str, Any], version: str) -> tuple[np.ndarray, np.ndarray]:
        ek = self.evidence_key(p)
        if ek not in self.cache:
            self.cache[ek] = {}
            est = ReachGoal(**dict(ek))
            for name, trials in [*self.versions.items(), *((f"check:{st}", tr) for st, tr in self.check.items())]:
                recs = [record(est, t) for t in trials]
                res = {}
                for cp, cf in itertools.product(self.commit_values["goal_commit_posterior"],
                                                self.commit_values["goal_commit_frames"]):
                    rule = PosteriorCommit(cp, cf, est.commit.min_travel_m, est.commit.fallback_frac)
                    pairs = [replay(r, rule) for r in recs]
                    res[(cp, cf)] = (np.array([ok for ok, _ in pairs]),
                                     np.array([np.nan if d is None else d for _, d in pairs], dtype=float))
                self.cache[ek][name] = res
            if self.progress:
                print(f"  evidence settings run: {len(self.cache)}", file=sys.stderr, flush=True)
        return self.cache[ek][version][(p["goal_commit_posterior"], p["goal_commit_frames"])]

    def train_score(self, p: dict[str, Any], sel: np.ndarray, spacing: np.ndarray) -> float:
        """The training score; -inf for a setting that breaks the synthetic constraint."""
        if not self.feasible(p):
            return -np.inf
        return float(np.mean([score(c[sel], d[sel], spacing[sel]) for c, d in
                              (self.get(p, v) for v in self.versions)]))


def search(out: Outcomes, space: dict[str, Sequence[Any]], sel: np.ndarray, spacing: np.ndarray) -> dict[str, Any]:
    """Coordinate descent from START over ``space`` on the trials ``sel``."""
    p = dict(START)
    best = out.train_score(p, sel, spacing)
    for _ in range(ROUNDS):
        changed = False
        for key, values in space.items():
            for v in values:
                if v == p[key]:
                    continue
                q = {**p, key: v}
                s = out.train_score(q, sel, spacing)
                if s > best + 1e-12:
                    p, best, changed = q, s, True
        if not changed:
            break
    return p


def run(trials_path: Path, n_folds: int, space_name: str, progress: bool = True) -> dict[str, Any]:
    """The leave-objects-out search on a trial file (see the module docstring)."""
    return run_trials(load_trials(trials_path), n_folds, space_name, progress, str(trials_path))


def run_trials(trials: list[Trial], n_folds: int, space_name: str, progress: bool = True,
               source: str = "", check_per_spacing: int = CHECK_PER_SPACING) -> dict[str, Any]:
    folds = object_folds(trials, n_folds)
    spacing = np.array([spacing_key(t.spacing_m) for t in trials])
    space = SPACES[space_name]
    check = check_trials(check_per_spacing) if check_per_spacing > 0 else None
    out = Outcomes({"clean": trials, "noisy": with_tracking_noise(trials)}, space, progress, check)
    n = len(trials)
    held = {v: (np.zeros(n, dtype=bool), np.full(n, np.nan)) for v in out.versions}
    per_fold = []
    for f in range(n_folds):
        test = folds == f
        p = search(out, space, ~test, spacing)
        entry: dict[str, Any] = {"fold": f, "objects": sorted({object_of(t) for t, s in zip(trials, test, strict=True) if s}),
                                 "chosen": {k: p[k] for k in space}}
        for v in out.versions:
            c, d = out.get(p, v)
            held[v][0][test], held[v][1][test] = c[test], d[test]
            entry[f"held_out_{v}"] = summarise(c[test], d[test], spacing[test])
        per_fold.append(entry)
    p_all = search(out, space, np.ones(n, dtype=bool), spacing)
    return {
        "trials_file": source, "trials": n, "folds": n_folds, "space": space_name,
        "evidence_settings_run": len(out.cache), "doc_cap": DOC_CAP, "noise_m": list(NOISE_M),
        "held_out": {v: summarise(held[v][0], held[v][1], spacing) for v in out.versions},
        "per_fold": per_fold,
        "chosen_on_all": p_all,
        "all_data_fit": {v: summarise(*out.get(p_all, v), spacing) for v in out.versions},
        "constraint": {"seed": CHECK_SEED, "per_spacing": check_per_spacing, "mtr_gie_floor": out.floor,
                       "chosen_on_all": {st: summarise(*out.get(p_all, f"check:{st}"), out.check_spacing[st])
                                         for st in out.check},
                       "chosen_on_all_feasible": out.feasible(p_all)},
    }


def _fmt(v: float | None) -> str:
    return "-" if v is None else f"{v:.3f}"


def print_tables(res: dict[str, Any]) -> None:
    print(f"# reach-goal, leave-objects-out ({res['folds']} folds over objects, {res['trials']} real grab_dev trials, "
          f"{res['evidence_settings_run']} evidence settings run)\n")
    for v in ("clean", "noisy"):
        label = "as recorded" if v == "clean" else f"with tracking noise {res['noise_m']} m"
        print(f"## held-out folds, {label}\n")
        print("| fold | objects | acc | " + " | ".join(f"acc {s}" for s in SPACINGS) + " | mean DoC |")
        print("|---|---|---|" + "---|" * len(SPACINGS) + "---|")
        for f in res["per_fold"]:
            h = f[f"held_out_{v}"]
            per = " | ".join(_fmt(h[s]["accuracy"]) if s in h else "-" for s in SPACINGS)
            print(f"| {f['fold']} | {', '.join(f['objects'])} | {_fmt(h['accuracy'])} | {per} | {_fmt(h['mean_decision_doc'])} |")
        h = res["held_out"][v]
        per = " | ".join(_fmt(h[s]["accuracy"]) for s in SPACINGS)
        print(f"| **pooled** | | **{_fmt(h['accuracy'])}** | {per} | **{_fmt(h['mean_decision_doc'])}** |\n")
    print("## chosen per fold (on the other folds)\n")
    for f in res["per_fold"]:
        print(f"- fold {f['fold']}: {json.dumps(f['chosen'])}")
    print(f"\nchosen on all folds (the [intent] defaults): {json.dumps(res['chosen_on_all'])}")
    c = res.get("constraint")
    if c and c["per_spacing"]:
        got = {st: {k: round(v["accuracy"], 3) for k, v in r.items() if k in SPACINGS} for st, r in c["chosen_on_all"].items()}
        print(f"synthetic constraint (seed {c['seed']}, {c['per_spacing']} per spacing): MTR-GIE {json.dumps(c['mtr_gie_floor'])}, "
              f"chosen {json.dumps(got)}, met: {c['chosen_on_all_feasible']}")
    fit = res["all_data_fit"]
    print(f"(its fit on all of grab_dev, NOT a held-out figure: acc {_fmt(fit['clean']['accuracy'])} as recorded, "
          f"{_fmt(fit['noisy']['accuracy'])} with noise)")


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--trials", type=Path, default=DEFAULT_TRIALS, help="grab_dev reach_trials.jsonl")
    p.add_argument("--folds", type=int, default=5)
    p.add_argument("--space", choices=sorted(SPACES), default="full")
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    if not a.trials.is_file():
        print(f"tune_intent: real reach trials not found: {a.trials} (../shared/data/grab_dev)", file=sys.stderr)
        return 1
    res = run(a.trials, a.folds, a.space)
    if a.json:
        print(json.dumps(res))
    else:
        print_tables(res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
