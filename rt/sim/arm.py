"""The prosthetic hand + forearm as render primitives, and the hand frame.

Hand frame at the wrist W (metres, world axes): ``h`` points from the wrist to the
fingers, ``n`` is the palm normal (the side the fingers flex toward), ``s = h x n``
points across the palm toward the index/thumb side. At the pre-grasp pose of the
right hand the palm faces left (n = -x), the fingers point forward (h = +z) and the
thumb side is up (s = -y).

Fingers are two-link (proximal ``FINGER_L1``, fused middle+distal ``FINGER_L2``) with
the distal link coupled to the proximal joint angle theta (RH56 linkage: distal
angle = ``FINGER_COUPLING`` * theta relative to the proximal link). The calibration
map (``calib/rh56_default.toml``) equates alpha with the proximal joint angle, and so
do we. The white wrist marker (emissive sphere, radius ``MARKER_R``) sits on top of
the wrist cuff, where the head camera sees it.
"""

from __future__ import annotations

import numpy as np

from rt.geometry.vectors import cross3
from rt.sim.objects import BOX, Primitive, box, capsule, cylinder, sphere

PALM_LENGTH = 0.085  # wrist -> MCP line along h
PALM_HALF_THICK = 0.015  # palm surface offset along n
PALM_HALF_WIDTH = 0.040
FINGER_L1 = 0.045
FINGER_L2 = 0.040
FINGER_COUPLING = 1.0
FINGER_R = 0.008
# spread offsets along s of pinky, ring, middle, index
FINGER_SPREAD = np.array([-0.027, -0.009, 0.009, 0.027])
FINGER_SCALE = np.array([0.80, 0.95, 1.0, 0.95])  # relative finger lengths
THUMB_L1 = 0.035
THUMB_L2 = 0.030
THUMB_COUPLING = 0.6
THUMB_BASE_ALONG = 0.030
THUMB_BASE_SIDE = 0.035
CUFF_R = 0.032
CUFF_LEN = 0.05
FOREARM_R = 0.034
FOREARM_LEN = 0.26
MARKER_R = 0.012
MARKER_LIFT = CUFF_R + MARKER_R * 0.6  # marker centre above the wrist axis

HAND_BGR = (120, 118, 115)
FINGER_BGR = (70, 70, 75)
CUFF_BGR = (60, 60, 62)
FOREARM_BGR = (110, 140, 185)  # sleeve / skin
MARKER_BGR = (255, 255, 255)

UP = np.array([0.0, -1.0, 0.0])


def marker_centre(wrist: np.ndarray) -> np.ndarray:
    """World centre of the white marker for a wrist at ``wrist``."""
    return wrist + UP * MARKER_LIFT


def finger_points(theta: float, scale: float = 1.0, l1: float = FINGER_L1, l2: float = FINGER_L2,
                  coupling: float = FINGER_COUPLING) -> tuple[np.ndarray, np.ndarray]:
    """(knuckle, tip) of a two-link finger in its plane: x along h, y along n."""
    k = l1 * scale * np.array([np.cos(theta), np.sin(theta)])
    a2 = theta * (1.0 + coupling)
    tip = k + l2 * scale * np.array([np.cos(a2), np.sin(a2)])
    return k, tip


def hand_primitives(wrist: np.ndarray, h: np.ndarray, n: np.ndarray, forearm_dir: np.ndarray,
                    alpha: np.ndarray) -> list[Primitive]:
    """Forearm, cuff, marker, palm, four fingers and thumb for the angle vector alpha
    (radians, DOF order pinky, ring, middle, index, thumb_bend, thumb_rotation)."""
    s = cross3(h, n)
    out: list[Primitive] = []
    f = forearm_dir / np.linalg.norm(forearm_dir)
    out.append(capsule(wrist + f * (CUFF_LEN + 0.01), wrist + f * FOREARM_LEN, FOREARM_R, FOREARM_BGR))
    out.append(cylinder(wrist - f * 0.005, wrist + f * CUFF_LEN, CUFF_R, CUFF_BGR))
    marker = sphere(marker_centre(wrist), MARKER_R, MARKER_BGR)
    marker.emissive = True
    out.append(marker)
    rot = np.stack([s, n, h])  # rows = box axes
    palm = box(wrist + h * (PALM_LENGTH * 0.5 + 0.005), (PALM_HALF_WIDTH, PALM_HALF_THICK, PALM_LENGTH * 0.5), HAND_BGR, rot)
    assert palm.kind == BOX
    out.append(palm)
    mcp0 = wrist + h * PALM_LENGTH + n * PALM_HALF_THICK * 0.3
    for i in range(4):
        base = mcp0 + s * FINGER_SPREAD[i]
        k, tip = finger_points(float(alpha[i]), FINGER_SCALE[i])
        kw = base + h * k[0] + n * k[1]
        tw = base + h * tip[0] + n * tip[1]
        out.append(capsule(base, kw, FINGER_R, FINGER_BGR))
        out.append(capsule(kw, tw, FINGER_R * 0.9, FINGER_BGR))
    # thumb: rotation swings it from the palm side plane (s) toward opposition (n)
    tr = float(alpha[5])
    tb = float(alpha[4])
    tbase = wrist + h * THUMB_BASE_ALONG + s * THUMB_BASE_SIDE + n * PALM_HALF_THICK
    side = s * np.cos(tr) + n * np.sin(tr)
    d1 = h * np.cos(0.6 + tb) + side * np.sin(0.6 + tb)
    d2 = h * np.cos(0.6 + tb * (1 + THUMB_COUPLING)) + side * np.sin(0.6 + tb * (1 + THUMB_COUPLING))
    tk = tbase + d1 * THUMB_L1
    out.append(capsule(tbase, tk, FINGER_R * 1.1, FINGER_BGR))
    out.append(capsule(tk, tk + d2 * THUMB_L2, FINGER_R, FINGER_BGR))
    return out
