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


CHECK = """
import sys
sys.path[:0] = [{root!r}, {tests!r}]
import numpy as np
from rt.runtime.prealloc import committed
from test_runtime_prealloc import _resident_mb
n = 64 * 1024 * 1024 // 8  # 64 MB of float64
lazy = np.zeros(n)
eager = committed(n)
print(_resident_mb(lazy), _resident_mb(eager))
"""


@pytest.mark.skipif(not SMAPS.exists(), reason="needs /proc/self/smaps (Linux)")
def test_memory_is_resident_at_allocation_unlike_np_zeros() -> None:
    # in a fresh interpreter: in this one, memory earlier tests freed may be handed back
    # already resident, which would say nothing about ``committed``
    import subprocess
    import sys

    here = Path(__file__).resolve().parent
    code = CHECK.format(root=str(here.parent), tests=str(here))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    lazy_mb, eager_mb = float(out[0]), float(out[1])
    assert lazy_mb < 16.0  # zero pages: not resident yet
    assert eager_mb > 60.0  # every page written: resident now
