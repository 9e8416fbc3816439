"""Hand-computed checks of the assessment criteria (paper supplementary eq. 10-15, corrected)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rt.metrics import (
    anthropomorphism,
    grasp_duration_s,
    grasp_success_rate,
    intent_accuracy,
    mean_std,
    r2_eq10,
    r2_eq10_mean,
    r2_score,
    rmse,
)


def test_r2_standard_definition_by_hand():
    # SS_res = 1; mean(obs) = 2.5, SS_tot = 2.25 + 0.25 + 0.25 + 2.25 = 5 -> R2 = 0.8
    assert r2_score([1, 2, 3, 4], [1, 2, 3, 5]) == pytest.approx(0.8)
    # the paper's eq. 10 (spread of F around its own mean, 8.75) would give 1 - 1/8.75
    assert r2_score([1, 2, 3, 4], [1, 2, 3, 5]) != pytest.approx(1 - 1 / 8.75)


def test_r2_eq10_keeps_the_papers_denominator_beside_the_standard_one():
    # the same series as above: SS_res = 1 over the spread of F (mean 2.75: 8.75)
    assert r2_eq10([1, 2, 3, 4], [1, 2, 3, 5]) == pytest.approx(1 - 1 / 8.75)
    # a hand that stops short of F: the observed spread shrinks, the standard R² drops more
    f = np.linspace(0.0, 1.0, 11)
    y = np.minimum(f, 0.7)
    assert r2_eq10(y, f) > r2_score(y, f)
    assert r2_eq10([1, 2, 3], [2, 2, 2]) == 0.0 and r2_eq10([2, 2, 2], [2, 2, 2]) == 1.0  # constant F
    two = np.stack([[1, 2, 3, 4], [0, 1, 2, 3]], axis=1).astype(float)
    pred = np.stack([[1, 2, 3, 5], [0, 1, 2, 3]], axis=1).astype(float)
    assert r2_eq10_mean(two, pred) == pytest.approx((1 - 1 / 8.75 + 1.0) / 2)
    with pytest.raises(ValueError):
        r2_eq10([1, 2], [1, 2, 3])


def test_r2_edge_cases():
    assert r2_score([2, 2, 2], [2, 2, 2]) == 1.0
    assert r2_score([2, 2, 2], [2, 2, 3]) == 0.0
    assert r2_score([1, 2, 3], [2, 2, 2]) == pytest.approx(0.0)  # the mean predicts R2 = 0
    assert r2_score([1, 2, 3], [3, 2, 1]) == pytest.approx(1 - 8 / 2)  # worse than the mean: < 0
    with pytest.raises(ValueError):
        r2_score([1, 2], [1, 2, 3])


def test_rmse_squares_inside_the_sum():
    # errors [0, 0, 0, -1] -> sqrt(1/4) = 0.5 (eq. 11 without the square would be sqrt(-0.25))
    assert rmse([1, 2, 3, 4], [1, 2, 3, 5]) == pytest.approx(0.5)
    assert rmse([0, 0], [3, -4]) == pytest.approx(math.sqrt(12.5))


def test_anthropomorphism_means_over_dofs():
    obs = np.array([[1.0, 0.0], [2.0, 1.0], [3.0, 0.0], [4.0, 1.0]])
    pred = np.array([[1.0, 0.0], [2.0, 1.0], [3.0, 0.0], [5.0, 0.0]])
    a = anthropomorphism(obs, pred)
    # DOF 0: R2 0.8, RMSE 0.5; DOF 1: SS_res 1, SS_tot 1 -> R2 0, RMSE 0.5
    assert a.r2_per_dof == pytest.approx([0.8, 0.0])
    assert a.rmse_per_dof == pytest.approx([0.5, 0.5])
    assert a.r2 == pytest.approx(0.4)
    assert a.rmse == pytest.approx(0.5)
    masked = anthropomorphism(obs, pred, mask=np.array([[1, 1], [1, 1], [1, 1], [0, 1]], dtype=bool))
    assert masked.r2_per_dof[0] == 1.0 and masked.rmse_per_dof[0] == 0.0


def test_durations_rates():
    assert grasp_duration_s(1.25, 4.5) == pytest.approx(3.25)
    with pytest.raises(ValueError):
        grasp_duration_s(2.0, 1.0)
    m, s = mean_std([3.0, 3.2, 3.4])
    assert m == pytest.approx(3.2) and s == pytest.approx(0.2)
    assert mean_std([1.0]) == (1.0, 0.0)
    assert intent_accuracy(["a", "b", None, "a"], ["a", "a", "b", "a"]) == pytest.approx(0.5)
    # a grasp with a wrong intent estimate counts as a failure (eq. 15)
    assert grasp_success_rate([True, True, True, False], [True, False, True, True]) == pytest.approx(0.5)
    assert grasp_success_rate([True, False, True]) == pytest.approx(2 / 3)
    with pytest.raises(ValueError):
        intent_accuracy([], [])


def test_r2_of_a_constant_series_is_not_a_round_off_artefact() -> None:
    from rt.metrics import r2_score

    y = [0.1] * 7  # mean(y) != 0.1 exactly in floating point
    assert r2_score(y, [0.1] * 7) == 1.0
    assert r2_score(y, [0.2] * 7) == 0.0
    assert abs(r2_score([0.1, 0.2, 0.3], [0.1, 0.2, 0.3]) - 1.0) < 1e-12
