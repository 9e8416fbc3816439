"""Reach-trial files (JSONL) and the offline evaluation of an intent estimator on them.

One trial per line (blank lines are skipped)::

    {"objects": [{"id": "o0", "class": "cup", "xyz": [x, y, z], "size": [sx, sy, sz]}, ...],
     "intended": "o0", "spacing_m": 0.2, "wrist": [[t, x, y, z], ...]}

Head-camera frame (x right, y down, z forward), metres and seconds, a right hand.
``size`` (or ``size_m``) is optional; ``spacing_m`` is optional (trials without it are
grouped under "none" in ``by_spacing``). ``class`` must be a known class
(``rt.intent.classes``: the detector's COCO names, the paper's objects, GRAB's objects,
"decoy"). ``t`` must be finite and strictly increasing; a sample whose x, y, z are all
null is a tracking gap (kept, skipped by the estimators); NaN / Infinity (not JSON, but
Python writes them) are errors; a trial needs at least ``MIN_SAMPLES`` samples that are
not gaps. Other keys are ignored. Every problem raises ``InputError`` naming the file,
line and field.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rt.errors import InputError
from rt.intent.base import IntentEstimator, SceneObject
from rt.intent.classes import known_classes

MIN_SAMPLES = 3  # valid wrist samples a trial needs (the paper's n >= 3 for a line)


@dataclass(frozen=True)
class Trial:
    objects: tuple[SceneObject, ...]
    intended: str
    spacing_m: float | None
    wrist: np.ndarray  # (n, 4): t, x, y, z
    source: str = ""

    def intended_object(self) -> SceneObject:
        for o in self.objects:
            if o.id == self.intended:
                return o
        raise InputError(f"{self.source}: intended {self.intended!r} is not among the objects")

    def to_json(self) -> dict[str, Any]:
        objs = []
        for o in self.objects:
            d: dict[str, Any] = {"id": o.id, "class": o.class_name, "xyz": [round(v, 6) for v in o.xyz]}
            if o.size is not None:
                d["size"] = [round(v, 6) for v in o.size]
            objs.append(d)
        return {
            "objects": objs,
            "intended": self.intended,
            "spacing_m": self.spacing_m,
            "wrist": [[round(float(row[0]), 6)] + ([None] * 3 if np.isnan(row[1:4]).any() else
                                                    [round(float(v), 6) for v in row[1:4]]) for row in self.wrist],
        }


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


MAX_POSITION_M = 100.0  # head-camera coordinates beyond this are not a reach to a table


def _vec3(where: str, field: str, v: Any) -> tuple[float, float, float]:
    if not isinstance(v, list) or len(v) != 3 or not all(_is_num(c) for c in v):
        raise InputError(f"{where}: field {field!r} must be a list of 3 finite numbers, got {v!r}")
    if any(abs(c) > MAX_POSITION_M for c in v):
        raise InputError(f"{where}: field {field!r} must be within +-{MAX_POSITION_M:g} m, got {v!r}")
    return (float(v[0]), float(v[1]), float(v[2]))


def _non_finite(v: Any) -> bool:
    return isinstance(v, float) and not math.isfinite(v)


def parse_trial(data: Any, where: str, classes: frozenset[str] | None = None) -> Trial:
    """One trial from a decoded JSON object; ``where`` (e.g. "file:3") prefixes errors;
    ``classes`` the allowed class names (default ``rt.intent.classes.known_classes()``)."""
    known = known_classes() if classes is None else classes
    if not isinstance(data, dict):
        raise InputError(f"{where}: a trial must be a JSON object, got {type(data).__name__}")
    for key in ("objects", "intended", "wrist"):
        if key not in data:
            raise InputError(f"{where}: missing field {key!r}")
    objs_raw = data["objects"]
    if not isinstance(objs_raw, list) or not objs_raw:
        raise InputError(f"{where}: field 'objects' must be a non-empty list")
    objects: list[SceneObject] = []
    seen: set[str] = set()
    for i, o in enumerate(objs_raw):
        f = f"objects[{i}]"
        if not isinstance(o, dict):
            raise InputError(f"{where}: field {f!r} must be an object")
        for key in ("id", "class", "xyz"):
            if key not in o:
                raise InputError(f"{where}: missing field '{f}.{key}'")
        if not isinstance(o["id"], str) or not o["id"]:
            raise InputError(f"{where}: field '{f}.id' must be a non-empty string, got {o['id']!r}")
        if o["id"] in seen:
            raise InputError(f"{where}: field '{f}.id': duplicate id {o['id']!r}")
        seen.add(o["id"])
        if not isinstance(o["class"], str):
            raise InputError(f"{where}: field '{f}.class' must be a string, got {o['class']!r}")
        if o["class"] not in known:
            raise InputError(f"{where}: field '{f}.class' = {o['class']!r} is not a known class "
                             "(the detector's COCO names, the paper's objects, GRAB's objects or 'decoy'; rt/intent/classes.py)")
        xyz = _vec3(where, f"{f}.xyz", o["xyz"])
        size = None
        size_key = "size" if o.get("size") is not None else "size_m"
        if o.get(size_key) is not None:
            size = _vec3(where, f"{f}.{size_key}", o[size_key])
            if min(size) < 0:
                raise InputError(f"{where}: field '{f}.{size_key}' must be >= 0, got {o[size_key]!r}")
        objects.append(SceneObject(o["id"], o["class"], xyz, size))
    intended = data["intended"]
    if not isinstance(intended, str) or intended not in seen:
        raise InputError(f"{where}: field 'intended' = {intended!r} is not one of the object ids {sorted(seen)}")
    spacing = data.get("spacing_m")
    if spacing is not None and (not _is_num(spacing) or spacing < 0):
        raise InputError(f"{where}: field 'spacing_m' must be a number >= 0, got {spacing!r}")
    wrist_raw = data["wrist"]
    if not isinstance(wrist_raw, list) or not wrist_raw:
        raise InputError(f"{where}: field 'wrist' must be a non-empty list of [t, x, y, z]")
    wrist = np.empty((len(wrist_raw), 4))
    n_valid = 0
    for i, row in enumerate(wrist_raw):
        if isinstance(row, list) and any(_non_finite(c) for c in row):
            raise InputError(f"{where}: field 'wrist[{i}]' holds NaN or Infinity, got {row!r} "
                             "(not a number; a tracking gap is [t, null, null, null])")
        if not isinstance(row, list) or len(row) != 4 or not _is_num(row[0]):
            raise InputError(f"{where}: field 'wrist[{i}]' must be [t, x, y, z] with a finite t, got {row!r}")
        xyz = row[1:]
        if all(c is None for c in xyz):
            wrist[i] = (row[0], math.nan, math.nan, math.nan)  # tracking gap
        elif all(_is_num(c) for c in xyz):
            if any(abs(c) > MAX_POSITION_M for c in xyz):
                raise InputError(f"{where}: field 'wrist[{i}]' must be within +-{MAX_POSITION_M:g} m, got {row!r}")
            wrist[i] = row
            n_valid += 1
        else:
            raise InputError(f"{where}: field 'wrist[{i}]' must be [t, x, y, z] (finite numbers, or x, y, z all null for a tracking gap), got {row!r}")
        if i and wrist[i, 0] <= wrist[i - 1, 0]:
            raise InputError(f"{where}: field 'wrist[{i}]': t = {row[0]} is not after the previous sample's "
                             f"{wrist[i - 1, 0]} (time must increase)")
    if n_valid < MIN_SAMPLES:
        raise InputError(f"{where}: field 'wrist' has {n_valid} samples with a position, needs at least {MIN_SAMPLES}")
    return Trial(tuple(objects), intended, None if spacing is None else float(spacing), wrist, where)


def load_trials(path: str | Path, classes: frozenset[str] | None = None) -> list[Trial]:
    """Every trial of a JSONL file (see the module docstring); ``classes`` as ``parse_trial``."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"trials file not found: {p}") from None
    except UnicodeDecodeError as exc:
        raise InputError(f"{p}: not a UTF-8 text file ({exc.reason})") from None
    trials: list[Trial] = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        where = f"{p}:{lineno}"
        try:
            data = json.loads(line)
        except json.JSONDecodeError as exc:
            raise InputError(f"{where}: not valid JSON: {exc.msg} (column {exc.colno})") from None
        trials.append(parse_trial(data, where, classes))
    if not trials:
        raise InputError(f"{p}: no trials (expected one JSON object per line)")
    return trials


def write_trials(trials: Iterable[Trial | dict[str, Any]], path: str | Path) -> None:
    with open(path, "w", encoding="utf-8") as fh:
        for tr in trials:
            fh.write(json.dumps(tr.to_json() if isinstance(tr, Trial) else tr) + "\n")


def degree_of_completion(d: np.ndarray) -> np.ndarray:
    """DoC per sample (paper eq. 16) from the distance series: 0 at the first, 1 at the last
    valid (finite) sample; NaN at gaps, and everywhere when those two distances are equal."""
    d = np.asarray(d, dtype=np.float64)
    ok = np.flatnonzero(np.isfinite(d))
    if ok.size == 0:
        return np.full(d.shape, np.nan)
    span = d[ok[0]] - d[ok[-1]]
    if span == 0.0:
        return np.full(d.shape, np.nan)
    return (d[ok[0]] - d) / span


def run_trial(est: IntentEstimator, trial: Trial) -> dict[str, Any]:
    """Feed a trial to ``est``; the decision (first commit), its time from the first sample and DoC."""
    est.reset(trial.objects)
    w = trial.wrist
    commit_i: int | None = None
    decided: str | None = None
    for i in range(w.shape[0]):
        e = est.update(float(w[i, 0]), w[i, 1:4])
        if e.committed is not None:
            decided = e.committed
            commit_i = i
            break
    target = np.asarray(trial.intended_object().xyz)
    d = np.linalg.norm(w[:, 1:4] - target, axis=1)
    doc = degree_of_completion(d)
    out: dict[str, Any] = {
        "decided": decided,
        "correct": decided == trial.intended,
        "decision_time_s": None,
        "decision_doc": None,
    }
    if commit_i is not None:
        out["decision_time_s"] = float(w[commit_i, 0] - w[0, 0])
        out["decision_doc"] = None if math.isnan(doc[commit_i]) else float(doc[commit_i])
    return out


def spacing_key(spacing: float | None) -> str:
    return "none" if spacing is None else format(float(spacing), "g")


def evaluate(est: IntentEstimator, trials: Sequence[Trial], method: str) -> dict[str, Any]:
    """The ``intent eval --json`` document (keys documented in docs/intent.md)."""
    per_trial = [run_trial(est, tr) for tr in trials]
    groups: dict[str, list[dict[str, Any]]] = {}
    for tr, res in zip(trials, per_trial, strict=True):
        groups.setdefault(spacing_key(tr.spacing_m), []).append(res)

    def summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
        docs = [r["decision_doc"] for r in rows if r["decision_doc"] is not None]
        times = [r["decision_time_s"] for r in rows if r["decision_time_s"] is not None]
        return {
            "trials": len(rows),
            "accuracy": sum(r["correct"] for r in rows) / len(rows),
            "decided": sum(r["decided"] is not None for r in rows) / len(rows),
            "mean_decision_doc": float(np.mean(docs)) if docs else None,
            "mean_decision_time_s": float(np.mean(times)) if times else None,
        }

    def order(k: str) -> tuple[int, float]:
        return (1, 0.0) if k == "none" else (0, -float(k))

    total = summary(per_trial)
    return {
        "method": method,
        "trials": len(per_trial),
        "accuracy": total["accuracy"],
        "decided": total["decided"],
        "mean_decision_doc": total["mean_decision_doc"],
        "mean_decision_time_s": total["mean_decision_time_s"],
        "per_trial": per_trial,
        "by_spacing": {k: summary(groups[k]) for k in sorted(groups, key=order)},
    }
