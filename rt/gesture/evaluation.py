"""Leave-one-sequence-out (LOSO) evaluation of gesture libraries on real demonstrations.

``prosthand library eval --loso`` and ``tools/bench_gesture.py``. For every object
(demonstrations grouped as ``library build`` groups them) with at least two
sequences, each sequence in turn is held out, libraries are built from the rest of
the demonstrations (the same ``rt.gesture.build`` code as ``library build``: the
other objects' sequences stay in the build, so a pooled entry's prior is what a user's
library of the same demonstrations would have) and the held-out sequence is scored
as ``library eval`` scores it: F at the raw D of its grasping segment against its
angles, Hampel outliers left out, RMSE per DOF, mean over the six DOFs (degrees).

Methods (keys of the result):

* ``mean_pose``: the object's mean angle vector over the other sequences' segment
  frames, held constant (no dependence on D): the floor a gesture function must beat;
* ``single_paper``: the paper's 4th-order fit to ONE other sequence (each other
  sequence in turn, their RMSEs averaged);
* ``pooled_paper``: the paper's fit to the frames of all other sequences pooled;
* ``single``: the pooled method (``rt.gesture.pooling``) from one other sequence (its
  prior from the other objects), each in turn;
* ``pooled``: the pooled method from all other sequences (the default of
  ``library build``).

Per object the value is the mean over its held-out sequences; the summary is the
median and the mean over objects (and, beside them, the median over all held-out
sequences). A build that fails is counted in ``failed`` and
its sequence is left out of that method's mean (it is never silently replaced).
For ``pooled`` the stored spread is checked against the held-out sequence:
``z_rms`` = RMS of (alpha - F) / sd over the scored frames (1 = the spread is right
on average) and ``within_1sd`` = the fraction of frames with |alpha - F| <= sd.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rt.errors import InputError
from rt.gesture.build import build_entry, group_demonstrations, pooled_entry
from rt.gesture.demo_io import Demonstration
from rt.gesture.library import LibraryEntry
from rt.gesture.pooling import DEFAULT_POOL, PoolRules, Take, population, prepare_takes
from rt.gesture.sggm import DEFAULT_RULES, Segment, SggmRules

METHODS = ("mean_pose", "single_paper", "pooled_paper", "single", "pooled")


def sequence_rmse_deg(seg: Segment, pred: np.ndarray) -> float:
    """Mean over the DOFs of the RMSE (deg) of ``pred`` [n, 6] on the segment's Hampel inliers."""
    m = seg.keep_dof
    per = [np.sqrt(np.mean((seg.alpha[m[:, j], j] - pred[m[:, j], j]) ** 2)) for j in range(m.shape[1])]
    return float(np.degrees(np.mean(per)))


@dataclass
class LosoData:
    """Demonstrations grouped into objects, with prepared takes cached per pooling rules."""

    demos: list[Demonstration]
    rules: SggmRules = DEFAULT_RULES
    target_hand: str = "right"
    groups: list[list[Demonstration]] = field(init=False)
    _takes: dict[tuple[Any, ...], list[list[Take]]] = field(init=False, default_factory=dict)

    def __post_init__(self) -> None:
        self.groups = group_demonstrations(self.demos)

    def takes(self, pool: PoolRules) -> list[list[Take]]:
        key = (pool.align, pool.doc_points, pool.distance_step_m, pool.distance_max_m)
        if key not in self._takes:
            self._takes[key] = [prepare_takes(g, self.rules, pool, self.target_hand) for g in self.groups]
        return self._takes[key]


def _attempt(
    builds: dict[str, dict[str, int]], failures: dict[str, list[str]], method: str,
    make: Callable[..., LibraryEntry], *args: Any,
) -> LibraryEntry | None:
    """``make(*args)``, counted in ``builds``; an InputError is recorded as a failed build."""
    builds[method]["total"] += 1
    try:
        return make(*args)
    except InputError as exc:
        builds[method]["failed"] += 1
        failures[method].append(str(exc))
        return None


def _score_entry(entry: LibraryEntry, seg: Segment) -> tuple[float, np.ndarray]:
    pred = entry.function.evaluate_many(seg.d)
    return sequence_rmse_deg(seg, pred), pred


def loso(
    data: LosoData,
    pool: PoolRules = DEFAULT_POOL,
    methods: Sequence[str] = METHODS,
    progress: Callable[[int, int, str], None] | None = None,
) -> dict[str, Any]:
    """LOSO figures per object and their median / mean over objects (module docstring)."""
    for m in methods:
        if m not in METHODS:
            raise ValueError(f"unknown method {m!r}; expected one of {METHODS}")
    takes = data.takes(pool)
    scored = [i for i, g in enumerate(data.groups) if len(g) >= 2]
    objects = []
    per_sequence: dict[str, list[float]] = {m: [] for m in methods}
    builds = {m: {"total": 0, "failed": 0} for m in methods}
    for n_done, gi in enumerate(scored):
        group, gtakes = data.groups[gi], takes[gi]
        if progress is not None:
            progress(n_done, len(scored), group[0].class_name)
        others = [t for k, t in enumerate(takes) if k != gi]
        prior = population(others) if len(others) >= pool.prior_min_groups else None
        per: dict[str, list[float]] = {m: [] for m in methods}
        failures: dict[str, list[str]] = {m: [] for m in methods}
        z2: list[np.ndarray] = []
        inside: list[np.ndarray] = []
        spread_rms: list[float] = []
        for i, test in enumerate(gtakes):
            if test.segment is None:
                continue  # a sequence that cannot be segmented cannot be scored either
            seg = test.segment
            singles: dict[str, list[float]] = {m: [] for m in ("single_paper", "single") if m in methods}
            train_idx = [k for k in range(len(group)) if k != i]
            train = [group[k] for k in train_idx]
            train_takes = [gtakes[k] for k in train_idx]

            if "mean_pose" in methods:
                segs = [t.segment for t in train_takes if t.segment is not None]
                if segs:
                    a = np.concatenate([s.alpha for s in segs])
                    k = np.concatenate([s.keep_dof for s in segs])
                    mean = np.array([a[k[:, j], j].mean() for j in range(a.shape[1])])
                    per["mean_pose"].append(sequence_rmse_deg(seg, np.tile(mean, (seg.d.size, 1))))
            if "pooled_paper" in methods:
                e = _attempt(builds, failures, "pooled_paper", build_entry, train, data.rules, data.target_hand)
                if e is not None:
                    per["pooled_paper"].append(_score_entry(e, seg)[0])
            if "pooled" in methods:
                e = _attempt(builds, failures, "pooled", pooled_entry, train, train_takes, pool, prior, data.target_hand)
                if e is not None:
                    r, pred = _score_entry(e, seg)
                    per["pooled"].append(r)
                    if e.spread is not None:
                        sd = e.spread.many(seg.d)
                        m = seg.keep_dof
                        res = (seg.alpha - pred)[m]
                        z2.append((res / sd[m]) ** 2)
                        inside.append(np.abs(res) <= sd[m])
                        spread_rms.append(float(np.degrees(np.sqrt(np.mean(sd[m] ** 2)))))
            for d, t in zip(train, train_takes, strict=True):
                if "single_paper" in methods:
                    e = _attempt(builds, failures, "single_paper", build_entry, [d], data.rules, data.target_hand)
                    if e is not None:
                        singles["single_paper"].append(_score_entry(e, seg)[0])
                if "single" in methods:
                    e = _attempt(builds, failures, "single", pooled_entry, [d], [t], pool, prior, data.target_hand)
                    if e is not None:
                        singles["single"].append(_score_entry(e, seg)[0])
            for method, rs in singles.items():
                if rs:
                    per[method].append(float(np.mean(rs)))
        for m, v in per.items():
            per_sequence[m] += v
        item: dict[str, Any] = {
            "class": group[0].class_name,
            "sequences": len(group),
            "rmse_deg": {m: (float(np.mean(v)) if v else None) for m, v in per.items()},
            "failed": {m: len(v) for m, v in failures.items() if v},
        }
        if failures and any(failures.values()):
            item["first_failure"] = next(v[0] for v in failures.values() if v)
        if z2:
            zz = np.concatenate(z2)
            item["spread"] = {
                "sd_rms_deg": float(np.mean(spread_rms)),
                "z_rms": float(np.sqrt(np.mean(zz))),
                "within_1sd": float(np.mean(np.concatenate(inside))),
            }
        objects.append(item)
    summary = {"objects": objects, "builds": builds, "methods": list(methods)}
    summary["skipped"] = [g[0].class_name for g in data.groups if len(g) < 2]
    summary["median_rmse_deg"] = {}
    summary["mean_rmse_deg"] = {}
    for m in methods:
        vals = [o["rmse_deg"][m] for o in objects if o["rmse_deg"][m] is not None]
        summary["median_rmse_deg"][m] = float(np.median(vals)) if vals else None
        summary["mean_rmse_deg"][m] = float(np.mean(vals)) if vals else None
    summary["median_over_sequences_rmse_deg"] = {m: (float(np.median(v)) if v else None) for m, v in per_sequence.items()}
    zs = [o["spread"] for o in objects if "spread" in o]
    if zs:
        summary["spread"] = {
            "median_z_rms": float(np.median([z["z_rms"] for z in zs])),
            "median_within_1sd": float(np.median([z["within_1sd"] for z in zs])),
            "median_sd_rms_deg": float(np.median([z["sd_rms_deg"] for z in zs])),
        }
    return summary
