"""Small 3-vector helpers for per-sample Python code (the kernels have their own).

``cross3``: ``np.cross`` of two 3-vectors with the same products and differences, so the
same bits, without its axis handling (~30 us a call on a small core): the SIL's camera and
arm poses and the head orientation's per-sample updates call it.
"""

from __future__ import annotations

import numpy as np


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross(a, b)`` of two 3-vectors (the same bits)."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])
