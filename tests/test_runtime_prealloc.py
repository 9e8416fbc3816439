"""rt.prealloc.committed: values as asked, and the memory resident at allocation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rt.prealloc import committed

STATUS = Path("/proc/self/status")


def _rss_mb() -> float:
    for line in STATUS.read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise AssertionError("no VmRSS")


def test_values_shape_and_dtype() -> None:
    a = committed((3, 4), dtype=np.int64, fill=-1)
    assert a.shape == (3, 4) and a.dtype == np.int64 and np.all(a == -1)
    assert not committed(5, dtype=np.bool_).any()


@pytest.mark.skipif(not STATUS.exists(), reason="needs /proc/self/status (Linux)")
def test_memory_is_resident_at_allocation_unlike_np_zeros() -> None:
    n = 64 * 1024 * 1024 // 8  # 64 MB of float64
    before = _rss_mb()
    lazy = np.zeros(n)
    after_lazy = _rss_mb()
    eager = committed(n)
    after_eager = _rss_mb()
    assert after_lazy - before < 16.0  # zero pages: not resident yet
    assert after_eager - after_lazy > 48.0  # every page written: resident now
    del lazy, eager
