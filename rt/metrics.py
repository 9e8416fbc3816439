"""The paper's assessment criteria (supplementary eq. 10-15), with two corrections.

* R^2 (eq. 10): the paper divides by the spread of F around its own mean; here the
  **standard** coefficient of determination is used,
  ``R2_j = 1 - sum_k (a_jk - F_j(D_k))^2 / sum_k (a_jk - mean_k a_jk)^2``
  (SS_tot around the mean of the *observed* angles). When SS_tot == 0 (a constant
  observed angle), R2 is 1.0 for a perfect prediction and 0.0 otherwise (as in
  scikit-learn), so it is always finite.
  ``r2_eq10`` keeps the paper's denominator, reported beside it (``r2_eq10`` of a trial)
  for a like-for-like comparison with the paper's figures.
* RMSE (eq. 11): the paper's sum lacks the square; here
  ``RMSE_j = sqrt(mean_k (a_jk - F_j(D_k))^2)``.
* Averages (eq. 12, 13): the plain mean over the six DOFs.
* Acc (eq. 14) = correct intent estimations / total grasping actions.
* Suc (eq. 15) = successful grasps / total grasping actions, where a grasp with a
  wrong intent estimate counts as a failure.

Rates are returned as fractions (0..1); multiply by 100 for the paper's percent.
Angles are in whatever unit the caller passes (radians inside prosthand).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


def _r2(name: str, observed: np.ndarray | Sequence[float], predicted: np.ndarray | Sequence[float],
        spread_of_observed: bool) -> float:
    """1 - SS_res / SS_tot, SS_tot the spread of the observed series (standard) or of the
    predicted one (the paper's eq. 10) around its own mean."""
    y = np.asarray(observed, dtype=np.float64)
    f = np.asarray(predicted, dtype=np.float64)
    if y.shape != f.shape or y.ndim != 1 or y.size == 0:
        raise ValueError(f"{name}: need two equal-length 1-D series, got {y.shape} and {f.shape}")
    ref = y if spread_of_observed else f
    ss_res = float(np.sum((y - f) ** 2))
    ss_tot = float(np.sum((ref - ref.mean()) ** 2))
    # A constant series: its mean is not exact in floating point, so ss_tot is round-off
    # (~1e-32 * sum(ref^2)), not spread. R^2 is undefined there; report 1 for a perfect
    # prediction and 0 otherwise instead of a ~-1e30 artefact.
    scale = 1e-20 * max(1.0, float(np.sum(ref * ref)))
    if ss_tot <= scale:
        return 1.0 if ss_res <= scale else 0.0
    return 1.0 - ss_res / ss_tot


def r2_score(observed: np.ndarray | Sequence[float], predicted: np.ndarray | Sequence[float]) -> float:
    """Standard coefficient of determination of ``predicted`` against ``observed``."""
    return _r2("r2_score", observed, predicted, spread_of_observed=True)


def r2_eq10(observed: np.ndarray | Sequence[float], predicted: np.ndarray | Sequence[float]) -> float:
    """R^2 as the paper's eq. 10 writes it: SS_res over the spread of ``predicted`` (F(D))
    around its own mean, not of the observed angles. For comparison with the paper's
    figures only; ``r2_score`` is the standard one. A constant F: 1 for a perfect match, 0
    otherwise (as ``r2_score``)."""
    return _r2("r2_eq10", observed, predicted, spread_of_observed=False)


def r2_eq10_mean(observed: np.ndarray, predicted: np.ndarray) -> float:
    """Eq. 12's mean over the DOFs of ``r2_eq10`` (``observed``, ``predicted``: [n, J])."""
    y = np.asarray(observed, dtype=np.float64)
    f = np.asarray(predicted, dtype=np.float64)
    if y.ndim != 2 or y.shape != f.shape:
        raise ValueError(f"r2_eq10_mean: need two equal [n, J] arrays, got {y.shape} and {f.shape}")
    return float(np.mean([r2_eq10(y[:, j], f[:, j]) for j in range(y.shape[1])]))


def rmse(observed: np.ndarray | Sequence[float], predicted: np.ndarray | Sequence[float]) -> float:
    """Root mean square error, sqrt(mean((observed - predicted)^2))."""
    y = np.asarray(observed, dtype=np.float64)
    f = np.asarray(predicted, dtype=np.float64)
    if y.shape != f.shape or y.size == 0:
        raise ValueError(f"rmse: need two equal-shape non-empty arrays, got {y.shape} and {f.shape}")
    return float(np.sqrt(np.mean((y - f) ** 2)))


@dataclass(frozen=True)
class Anthropomorphism:
    """Per-DOF and averaged R^2 / RMSE (eq. 10-13, corrected)."""

    r2_per_dof: np.ndarray  # [6]
    rmse_per_dof: np.ndarray  # [6], unit of the inputs
    r2: float  # eq. 12: mean over DOFs
    rmse: float  # eq. 13: mean over DOFs
    n: int  # samples


def anthropomorphism(
    observed: np.ndarray, predicted: np.ndarray, mask: np.ndarray | None = None
) -> Anthropomorphism:
    """R^2 and RMSE per DOF of ``predicted`` [n, J] against ``observed`` [n, J].

    ``mask`` (bool [n, J], optional) selects the samples used for each DOF.
    """
    y = np.asarray(observed, dtype=np.float64)
    f = np.asarray(predicted, dtype=np.float64)
    if y.ndim != 2 or y.shape != f.shape:
        raise ValueError(f"anthropomorphism: need two equal [n, J] arrays, got {y.shape} and {f.shape}")
    m = np.ones(y.shape, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
    r2 = np.array([r2_score(y[m[:, j], j], f[m[:, j], j]) for j in range(y.shape[1])])
    e = np.array([rmse(y[m[:, j], j], f[m[:, j], j]) for j in range(y.shape[1])])
    return Anthropomorphism(r2, e, float(r2.mean()), float(e.mean()), int(y.shape[0]))


def grasp_duration_s(t_start: float, t_end: float) -> float:
    """Duration of the grasping process (T_p or T_h), seconds; t_end must not precede t_start."""
    if not (np.isfinite(t_start) and np.isfinite(t_end)) or t_end < t_start:
        raise ValueError(f"grasp_duration_s: need finite t_start <= t_end, got {t_start}, {t_end}")
    return float(t_end - t_start)


def mean_std(values: Sequence[float]) -> tuple[float, float]:
    """Mean and sample standard deviation (ddof=1; 0.0 for one value), as the paper's 'm +- s'."""
    v = np.asarray(values, dtype=np.float64)
    if v.size == 0:
        raise ValueError("mean_std: no values")
    return float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else 0.0


def intent_accuracy(decided: Sequence[object], intended: Sequence[object]) -> float:
    """Acc (eq. 14): fraction of trials whose decided target equals the intended one.

    A trial without a decision (None) counts as an incorrect estimation.
    """
    if len(decided) != len(intended):
        raise ValueError(f"intent_accuracy: {len(decided)} decisions for {len(intended)} trials")
    if not intended:
        raise ValueError("intent_accuracy: no trials")
    correct = sum(1 for d, i in zip(decided, intended, strict=True) if d is not None and d == i)
    return correct / len(intended)


def grasp_success_rate(grasped: Sequence[bool], intent_correct: Sequence[bool] | None = None) -> float:
    """Suc (eq. 15): fraction of successful grasps; a wrong intent estimate is a failure."""
    if not grasped:
        raise ValueError("grasp_success_rate: no trials")
    if intent_correct is None:
        intent_correct = [True] * len(grasped)
    if len(intent_correct) != len(grasped):
        raise ValueError(f"grasp_success_rate: {len(intent_correct)} intent flags for {len(grasped)} grasps")
    ok = sum(1 for g, c in zip(grasped, intent_correct, strict=True) if g and c)
    return ok / len(grasped)
