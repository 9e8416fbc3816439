"""Depth-window segmentation around the object's centre (paper, section II-A).

The paper takes the object position P_obj^3D as reference centre and "twice the width of
the target object" as the depth threshold. Here: the window is ``factor * width`` deep
(factor = 2), centred on the object's centre depth ``z_c``, i.e. a point is kept when
``|z - z_c| <= factor * width / 2``; ``width = box_width_px * z_c / fx`` is the metric
width of the detection box at the centre depth.
"""

from __future__ import annotations

import numpy as np

from rt.jit import kernel


def window_half_depth(box_width_px: float, z_center: float, fx: float, factor: float = 2.0) -> float:
    """Half depth (metres) of the window: ``factor * (box_width_px * z_center / fx) / 2``."""
    return 0.5 * factor * box_width_px * z_center / fx


@kernel
def depth_window(
    points: np.ndarray, n: int, z_center: float, half_depth: float, out: np.ndarray
) -> int:
    """Copy the points of ``points[:n]`` with ``|z - z_center| <= half_depth`` into
    ``out`` (order kept; ``out`` may be ``points`` itself); returns how many."""
    m = 0
    for i in range(n):
        z = points[i, 2]
        if abs(z - z_center) <= half_depth:
            out[m, 0] = points[i, 0]
            out[m, 1] = points[i, 1]
            out[m, 2] = z
            m += 1
    return m


def depth_window_np(points: np.ndarray, n: int, z_center: float, half_depth: float) -> np.ndarray:
    """Numpy reference of :func:`depth_window`."""
    p = points[:n]
    return p[np.abs(p[:, 2] - z_center) <= half_depth]
