"""rt.runtime.prealloc.committed: values as asked, and the memory resident at allocation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rt.runtime.prealloc import committed

SMAPS = Path("/proc/self/smaps")


def _resident_mb(a: np.ndarray) -> float:
    """Resident size of the mappings that hold ``a``'s data (a 64 MB array has mappings of
    its own; numpy's huge-page advice may split them), so other threads' or tests' memory
    does not enter the figure."""
    start = a.ctypes.data
    end = start + a.nbytes
    inside = False
    kb = 0
    for line in SMAPS.read_text().splitlines():
        head = line.split()[0] if line else ""
        if "-" in head and not head.endswith(":"):
            lo, hi = (int(x, 16) for x in head.split("-"))
            inside = lo < end and start < hi
        elif inside and line.startswith("Rss:"):
            kb += int(line.split()[1])
    return kb / 1024.0

def test_values_shape_and_dtype() -> None:
    a = committed((3, 4), dtype=np.int64, fill=-1)
    assert a.shape == (3, 4) and a.dtype == np.int64 and np.all(a == -1)
    assert not committed(5, dtype=np.bool_).any()


@pytest.mark.skipif(not SMAPS.exists(), reason="needs /proc/self/smaps (Linux)")
def test_memory_is_resident_at_allocation_unlike_np_zeros() -> None:
    n = 64 * 1024 * 1024 // 8  # 64 MB of float64
    lazy = np.zeros(n)
    eager = committed(n)
    assert _resident_mb(lazy) < 16.0  # zero pages: not resident yet
    assert _resident_mb(eager) > 60.0  # every page written: resident now
    del lazy, eager
