"""A trial's r2_to_contact: each DOF over its grasping stage, which ends where contact stops it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rt.metrics import r2_score, rmse
from rt.session.trial import metric_per_dof as _metric_per_dof


def _trial(n: int = 40, lock_at: int = 12):
    d = np.linspace(0.0, 1.0, n)
    tgt = np.stack([0.2 + 0.9 * d ** 2 * (1 + 0.1 * j) for j in range(6)], axis=1)
    obs = tgt + 0.01 * np.sin(np.arange(n))[:, None]  # follows F(D) closely
    obs[lock_at:, 4] = obs[lock_at - 1, 4]  # the thumb meets the object and stops
    locked = np.zeros((n, 6), dtype=bool)
    locked[lock_at:, 4] = True
    return obs, tgt, locked


def test_a_dof_stopped_by_contact_is_measured_up_to_the_contact():
    obs, tgt, locked = _trial()
    r2, e_deg, r2_j, e_j = _metric_per_dof(obs, tgt, ~locked)
    want4 = r2_score(obs[:12, 4], tgt[:12, 4])
    assert r2_j[4] == pytest.approx(want4, abs=1e-4)
    assert e_j[4] == pytest.approx(math.degrees(rmse(obs[:12, 4], tgt[:12, 4])), abs=1e-4)
    free = [r2_score(obs[:, j], tgt[:, j]) for j in (0, 1, 2, 3, 5)]
    assert r2_j[0] == pytest.approx(free[0], abs=1e-4)
    assert r2 == pytest.approx(np.mean(free + [want4]), abs=1e-4)
    assert e_deg > 0
    # over every frame (the report's r2) the stopped thumb swamps the trial
    all_thumb = r2_score(obs[:, 4], tgt[:, 4])
    assert all_thumb < want4 - 1.0


def test_a_dof_stopped_at_once_has_no_window_and_stays_out_of_the_mean():
    obs, tgt, locked = _trial(lock_at=2)
    r2, _, r2_j, e_j = _metric_per_dof(obs, tgt, ~locked)
    assert r2_j[4] is None and e_j[4] is None
    assert r2 == pytest.approx(np.mean([r2_j[j] for j in (0, 1, 2, 3, 5)]), abs=1e-4)


def test_no_window_at_all_gives_null():
    obs, tgt, _ = _trial()
    r2, e_deg, r2_j, e_j = _metric_per_dof(obs, tgt, np.zeros(obs.shape, dtype=bool))
    assert r2 is None and e_deg is None and r2_j == [None] * 6 and e_j == [None] * 6


def test_score_trial_reports_the_papers_eq10_beside_the_standard_r2():
    from rt.metrics import r2_eq10
    from rt.session.trial import Trace, TrialRecord, TrialTrace, score_trial

    obs, tgt, locked = _trial()
    t = Trace(64)
    n = obs.shape[0]
    t.n = n
    t.actual[:n], t.target[:n], t.locked[:n] = obs, tgt, locked
    t.d_m[:n] = np.linspace(0.4, 0.05, n)
    tr = TrialRecord(index=0)
    score_trial(tr, t, TrialTrace("trial 1"))
    assert tr.r2_eq10 == pytest.approx(np.mean([r2_eq10(obs[:, j], tgt[:, j]) for j in range(6)]), abs=1e-4)
    assert tr.r2_eq10 > tr.r2  # the stopped thumb: F's spread is the larger denominator
