"""Preallocated buffers whose memory is really there from the start.

``np.zeros`` of a large array gets zero pages from the OS that are only committed when
first written, so a log that fills over a session shows up as resident-memory growth
(and as page faults inside the loop). ``committed`` is ``np.full``, which writes every
element once, so the memory is resident before the first frame and stays flat afterwards;
the name says why a buffer is allocated this way.
"""

from __future__ import annotations

import numpy as np


def committed(shape: int | tuple[int, ...], dtype: type | np.dtype = np.float64, fill: float | int = 0) -> np.ndarray:
    """A new array of ``shape``/``dtype``, every element written with ``fill``."""
    return np.full(shape, fill, dtype=dtype)
