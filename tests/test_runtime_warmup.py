"""rt.warmup: the cold-cache warm-up children compile exactly what the session will call."""

from __future__ import annotations

from typing import Any

import numba
import pytest

import rt.geometry.support_plane as support_plane
import rt.perception.objects as objects
from rt import warmup


def _recorder(calls: list[tuple[Any, ...]]):
    def record(*args: Any) -> None:
        calls.append(tuple(numba.typeof(a) for a in args))

    return record


def test_shape_child_compiles_the_signature_estimate_uses(monkeypatch: pytest.MonkeyPatch) -> None:
    seen_by_estimate: list[tuple[Any, ...]] = []
    monkeypatch.setattr(objects, "object_shape_on_plane", _recorder(seen_by_estimate))
    warmup.warm_object_estimator()
    assert len(seen_by_estimate) == 1, "the synthetic frame must take the support-plane path"

    seen_by_child: list[tuple[Any, ...]] = []
    monkeypatch.setattr(support_plane, "object_shape_on_plane", _recorder(seen_by_child))
    warmup.warm_shape_kernel()
    assert seen_by_child == seen_by_estimate  # same numba types: the child's cache entry is the one used


def test_no_children_with_a_warm_cache(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(warmup, "cache_is_cold", lambda: False)
    assert warmup.start_background_warmup() == []
    warmup.wait_for([])  # nothing to wait for


def test_every_job_is_a_known_child() -> None:
    assert set(warmup.JOBS) == {"estimator", "shape"}
    assert all(callable(fn) for fn in warmup.JOBS.values())
