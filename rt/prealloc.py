"""Preallocated buffers whose memory is really there from the start.

``np.zeros`` of a large array gets zero pages from the OS that are only committed when
first written, so a log that fills over a session shows up as resident-memory growth
(and as page faults inside the loop). ``committed`` allocates and writes every element
once, so the memory is resident before the first frame and stays flat afterwards.
"""

from __future__ import annotations

import numpy as np


def committed(shape: int | tuple[int, ...], dtype: type | np.dtype = np.float64, fill: float | int = 0) -> np.ndarray:
    """A new array of ``shape``/``dtype``, every element written with ``fill``."""
    a = np.empty(shape, dtype=dtype)
    a.fill(fill)
    return a
