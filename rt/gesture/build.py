"""Building library entries from demonstrations, and scoring a library on a demonstration.

``build_entries`` is the one code path behind ``prosthand library build`` (and hence
behind the shipped default library): demonstrations of the same class whose sizes
agree within ``POOL_SIZE_TOLERANCE`` (size mismatch, see ``rt.gesture.library``) and
are pooled into one entry unless ``separate`` is set: by ``method="pooled"``
(default, ``rt.gesture.pooling``: per-demonstration curves aligned in DoC, rejection
of a disagreeing demonstration, mean, a prior from the build's other entries, stored
spread) or ``method="paper"`` (``rt.gesture.sggm``: the paper's least-squares
4th-order fit to the segment frames, pooled frames when several). Demonstrations of
the other hand than ``target_hand`` are mirrored first
(``rt.gesture.sggm.mirror_demonstration``). The shipped default library is built
with ``method="paper"`` (tools/synth_demos.py).

``score_demonstration`` is ``prosthand library eval``: the library entry found for
the demonstration's class / size / cloud is evaluated at the raw distances D of the
demonstration's grasping segment (same segment rule as the build) and compared with
the demonstration's angles there, R^2 and RMSE per DOF and averaged
(``rt.metrics``). Frames flagged by the Hampel filter (measurement glitches: a jump
in D or in one angle) are left out unless ``reject_outliers=False``; no residual
refit is done against the library's F.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from rt import __version__
from rt.errors import InputError
from rt.gesture.demo_io import Demonstration
from rt.gesture.library import (
    GestureLibrary,
    GestureSpread,
    LibraryEntry,
    size_mismatch,
    utc_now_iso,
)
from rt.gesture.pooling import (
    DEFAULT_POOL,
    PoolRules,
    Population,
    Take,
    pool_takes,
    population,
    prepare_takes,
)
from rt.gesture.sggm import (
    DEFAULT_RULES,
    DOF_NAMES,
    SggmRules,
    fit_demonstrations,
    segment_demonstration,
)
from rt.metrics import anthropomorphism

POOL_SIZE_TOLERANCE = 0.15
CLOUD_MAX_POINTS = 300


def group_demonstrations(demos: Sequence[Demonstration], separate: bool = False) -> list[list[Demonstration]]:
    """Groups of demonstrations that make one entry each (same class, similar size)."""
    groups: list[list[Demonstration]] = []
    for d in demos:
        if not separate:
            for g in groups:
                if g[0].class_name.lower() == d.class_name.lower() and size_mismatch(d.size_m, g[0].size_m) <= POOL_SIZE_TOLERANCE:
                    g.append(d)
                    break
            else:
                groups.append([d])
        else:
            groups.append([d])
    return groups


METHODS = ("pooled", "paper")
DEFAULT_METHOD = "pooled"


def _provenance(
    group: Sequence[Demonstration], target_hand: str, created: str, rejected: dict[int, str] | None = None
) -> dict[str, Any]:
    demos = []
    for i, d in enumerate(group):
        item: dict[str, Any] = {
            "file": os.path.basename(d.source) if d.source else "",
            "sha256": d.sha256,
            "hand": d.hand,
            "mirrored": d.hand != target_hand,
            "frames": d.n_frames,
        }
        if rejected is not None:
            item["used"] = i not in rejected
            if i in rejected:
                item["rejected"] = rejected[i]
        demos.append(item)
    synthetic = any(bool(d.extra.get("synthetic")) for d in group)
    prov: dict[str, Any] = {
        "demos": demos,
        "created": created,
        "tool": f"prosthand {__version__} library build",
        "synthetic": synthetic,
    }
    generators = sorted({str(d.extra["generator"]) for d in group if "generator" in d.extra})
    if generators:
        prov["generator"] = generators[0] if len(generators) == 1 else generators
    if synthetic:
        prov["note"] = "SYNTHETIC: fitted to generated demonstrations, not to recorded human grasps"
    return prov


def _cloud(group: Sequence[Demonstration], target_hand: str, seed: int) -> np.ndarray | None:
    src = next((d for d in group if d.cloud_m is not None), None)
    if src is None:
        return None
    cloud = src.cloud_m
    assert cloud is not None
    if src.hand != target_hand:
        cloud = cloud * np.array([-1.0, 1.0, 1.0])
    if cloud.shape[0] > CLOUD_MAX_POINTS:
        rng = np.random.default_rng(seed)
        cloud = cloud[np.sort(rng.choice(cloud.shape[0], CLOUD_MAX_POINTS, replace=False))]
    return cloud


def build_entry(
    group: Sequence[Demonstration], rules: SggmRules = DEFAULT_RULES, target_hand: str = "right", seed: int = 0
) -> LibraryEntry:
    """One library entry from demonstrations of one object by the paper's method (``sggm``)."""
    fit = fit_demonstrations(group, rules, target_hand)
    frames = int(sum(int(m.any(axis=1).sum()) for m in fit.inliers))
    total = int(sum(s.d.size for s in fit.segments))
    assert fit.r2_per_dof is not None and fit.rmse_per_dof_rad is not None
    info = {
        "method": "paper",
        "frames": frames,
        "frames_rejected": total - frames,
        "r2": [round(float(v), 5) for v in fit.r2_per_dof],
        "rmse_deg": [round(float(v), 4) for v in np.degrees(fit.rmse_per_dof_rad)],
    }
    return LibraryEntry(
        class_name=group[0].class_name,
        size_m=np.mean([d.size_m for d in group], axis=0),
        function=fit.function,
        hand=target_hand,
        d_start_m=fit.d_start,
        d_end_m=fit.d_end,
        provenance=_provenance(group, target_hand, utc_now_iso()),
        fit=info,
        cloud_m=_cloud(group, target_hand, seed),
    )


def pooled_entry(
    group: Sequence[Demonstration],
    takes: Sequence[Take],
    pool: PoolRules = DEFAULT_POOL,
    prior: Population | None = None,
    target_hand: str = "right",
    seed: int = 0,
) -> LibraryEntry:
    """One library entry from the prepared takes of one object (``rt.gesture.pooling``)."""
    fit = pool_takes(takes, pool, prior)
    index = {id(t): i for i, t in enumerate(takes)}
    rejected = {index[id(t)]: reason for t, reason in fit.rejected}
    spread = None
    if fit.spread_d_m is not None and fit.spread_sd_rad is not None and fit.spread_source is not None:
        spread = GestureSpread(fit.spread_d_m, fit.spread_sd_rad, len(fit.used), fit.spread_source)
    info: dict[str, Any] = {
        "method": "pooled",
        "align": pool.align,
        "takes": len(takes),
        "takes_used": len(fit.used),
        "frames": fit.frames,
        "frames_rejected": fit.frames_rejected,
        "r2": [round(float(v), 5) for v in fit.r2_per_dof],
        "rmse_deg": [round(float(v), 4) for v in np.degrees(fit.rmse_per_dof_rad)],
        "prior": fit.prior,
        "rules": {"reject_factor": pool.reject_factor, "prior_k_start": pool.prior_k_start,
                  "prior_k_hold": pool.prior_k_hold, "prior_bandwidth_deg": pool.prior_bandwidth_deg,
                  "prior_min_groups": pool.prior_min_groups,
                  "spread_prior_dof": pool.spread_prior_dof},
    }
    if fit.disagreement_rad:
        info["disagreement_deg"] = [round(float(np.degrees(v)), 3) for v in fit.disagreement_rad]
    return LibraryEntry(
        class_name=group[0].class_name,
        size_m=np.mean([d.size_m for d in group], axis=0),
        function=fit.function,
        hand=target_hand,
        d_start_m=fit.d_start,
        d_end_m=fit.d_end,
        provenance=_provenance(group, target_hand, utc_now_iso(), rejected),
        fit=info,
        cloud_m=_cloud(group, target_hand, seed),
        spread=spread,
    )


def build_entries(
    demos: Sequence[Demonstration],
    rules: SggmRules = DEFAULT_RULES,
    target_hand: str = "right",
    separate: bool = False,
    seed: int = 0,
    method: str = DEFAULT_METHOD,
    pool: PoolRules = DEFAULT_POOL,
) -> list[LibraryEntry]:
    """Entries for all demonstrations (grouped as in :func:`group_demonstrations`).

    ``method="pooled"`` (default): ``rt.gesture.pooling`` (alignment, robust mean,
    rejection of a disagreeing demonstration, prior from the build's other entries,
    spread); ``method="paper"``: the paper's least-squares 4th-order fit of F(D) to the
    segment frames (``rt.gesture.sggm``), pooled frames when there are several.
    """
    if method not in METHODS:
        raise InputError(f"library build: method: expected one of {list(METHODS)}, got {method!r}")
    groups = group_demonstrations(demos, separate)
    if method == "paper":
        return [build_entry(g, rules, target_hand, seed) for g in groups]
    takes = [prepare_takes(g, rules, pool, target_hand) for g in groups]
    out = []
    for i, g in enumerate(groups):
        others = [t for k, t in enumerate(takes) if k != i]
        prior = population(others) if len(others) >= pool.prior_min_groups else None
        out.append(pooled_entry(g, takes[i], pool, prior, target_hand, seed))
    return out


def score_demonstration(
    library: GestureLibrary, demo: Demonstration, rules: SggmRules = DEFAULT_RULES, reject_outliers: bool = True
) -> dict[str, Any]:
    """R^2 / RMSE of the library's F against a demonstration (JSON-ready, degrees)."""
    found = library.lookup(demo.class_name, size_m=demo.size_m, cloud=demo.cloud_m, hand=demo.hand)
    seg = segment_demonstration(demo, rules)
    mask = seg.keep_dof if reject_outliers else np.ones(seg.keep_dof.shape, dtype=bool)
    pred = found.entry.function.evaluate_many(seg.d)
    a = anthropomorphism(seg.alpha, pred, mask)
    used = mask.any(axis=1)
    out: dict[str, Any] = {
        "class": demo.class_name,
        "entry_class": found.entry.class_name,
        "default_used": found.is_default,
        "r2": a.r2,
        "rmse_deg": float(np.degrees(a.rmse)),
        "per_dof": [
            {"dof": DOF_NAMES[j], "r2": float(a.r2_per_dof[j]), "rmse_deg": float(np.degrees(a.rmse_per_dof[j]))}
            for j in range(len(DOF_NAMES))
        ],
        "frames": int(used.sum()),
        "frames_rejected": int(seg.d.size - used.sum()),
        "segment": {
            "start_s": float(demo.t[seg.start]),
            "end_s": float(demo.t[seg.end]),
            "duration_s": float(demo.t[seg.end] - demo.t[seg.start]),
            "d_start_m": seg.d_start,
            "d_end_m": seg.d_end,
        },
        "fitness": found.fitness,
        "warning": found.warning,
    }
    return out
