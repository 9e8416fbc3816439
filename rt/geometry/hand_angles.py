"""The paper's angle vector alpha from 21 hand keypoints (3D), in radians.

alpha = [pinky, ring, middle, index, thumb_bend, thumb_rotation]; exact definitions,
signs and the palm-side orientation are in docs/angles.md. In short:

- palm plane: least-squares plane through keypoints 0, 5, 9, 13, 17 (centroid +
  eigenvector of the smallest eigenvalue of their scatter matrix); its normal ``n``
  points to the palm side: for a right hand along ``(k5 - k0) x (k17 - k0)``, for a
  left hand against it (coordinates in a right-handed frame, e.g. the camera's).
- finger bend (MCP m, tip t): ``atan2((t - m) . n, (t - m) . f)`` with ``f`` the unit
  projection of ``m - k0`` onto the palm plane: 0 = MCP-to-tip line straight in the
  palm plane, positive = flexion toward the palm side, up to 180 deg.
- thumb bend: ``pi/2 - angle(k4 - k2, k5 - k1)``: 0 when the thumb's MCP-to-tip line
  is perpendicular to the thumb rotation axis (k1 -> k5), positive as it folds toward
  the axis direction.
- thumb rotation: ``asin(unit(k4 - k2) . n)``: 0 in the palm plane, positive toward
  the palm side.

``alpha_kernel`` is the numba kernel (writes into ``out``, allocates nothing);
``alpha_np`` the plain numpy reference; ``alpha_from_keypoints`` the convenient wrapper.
"""

from __future__ import annotations

import math

import numpy as np

from rt.jit import helper, kernel

PALM_POINTS = (0, 5, 9, 13, 17)
# (MCP, tip) per finger in alpha order: pinky, ring, middle, index
FINGERS = ((17, 20), (13, 16), (9, 12), (5, 8))
DOF_NAMES = ("pinky", "ring", "middle", "index", "thumb_bend", "thumb_rotation")


@helper
def _smallest_eigvec(c: np.ndarray, fallback: np.ndarray, out: np.ndarray) -> None:
    """Unit eigenvector of the smallest eigenvalue of the symmetric 3x3 ``c`` (into ``out``)."""
    p1 = c[0, 1] * c[0, 1] + c[0, 2] * c[0, 2] + c[1, 2] * c[1, 2]
    q = (c[0, 0] + c[1, 1] + c[2, 2]) / 3.0
    if p1 <= 1e-30 * (q * q + 1e-300):
        # diagonal: the smallest diagonal entry's axis
        k = 0
        if c[1, 1] < c[k, k]:
            k = 1
        if c[2, 2] < c[k, k]:
            k = 2
        out[0] = 0.0
        out[1] = 0.0
        out[2] = 0.0
        out[k] = 1.0
        return
    p2 = (c[0, 0] - q) ** 2 + (c[1, 1] - q) ** 2 + (c[2, 2] - q) ** 2 + 2.0 * p1
    p = math.sqrt(p2 / 6.0)
    # B = (C - q I) / p ; r = det(B) / 2
    b00 = (c[0, 0] - q) / p
    b11 = (c[1, 1] - q) / p
    b22 = (c[2, 2] - q) / p
    b01 = c[0, 1] / p
    b02 = c[0, 2] / p
    b12 = c[1, 2] / p
    r = 0.5 * (b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02) + b02 * (b01 * b12 - b11 * b02))
    if r <= -1.0:
        phi = math.pi / 3.0
    elif r >= 1.0:
        phi = 0.0
    else:
        phi = math.acos(r) / 3.0
    lam = q + 2.0 * p * math.cos(phi + 2.0 * math.pi / 3.0)  # smallest eigenvalue
    # rows of (C - lam I); the eigenvector is the largest cross product of two rows
    a0 = c[0, 0] - lam
    a1 = c[1, 1] - lam
    a2 = c[2, 2] - lam
    best = -1.0
    for pair in range(3):
        if pair == 0:
            ux, uy, uz = a0, c[0, 1], c[0, 2]
            vx, vy, vz = c[0, 1], a1, c[1, 2]
        elif pair == 1:
            ux, uy, uz = a0, c[0, 1], c[0, 2]
            vx, vy, vz = c[0, 2], c[1, 2], a2
        else:
            ux, uy, uz = c[0, 1], a1, c[1, 2]
            vx, vy, vz = c[0, 2], c[1, 2], a2
        wx = uy * vz - uz * vy
        wy = uz * vx - ux * vz
        wz = ux * vy - uy * vx
        nn = wx * wx + wy * wy + wz * wz
        if nn > best:
            best = nn
            out[0] = wx
            out[1] = wy
            out[2] = wz
    if best <= 1e-300:
        out[0] = fallback[0]
        out[1] = fallback[1]
        out[2] = fallback[2]
        best = out[0] * out[0] + out[1] * out[1] + out[2] * out[2]
    s = 1.0 / math.sqrt(best)
    out[0] *= s
    out[1] *= s
    out[2] *= s


@helper
def _unit_dot(ax: float, ay: float, az: float, bx: float, by: float, bz: float) -> float:
    na = math.sqrt(ax * ax + ay * ay + az * az)
    nb = math.sqrt(bx * bx + by * by + bz * bz)
    if na == 0.0 or nb == 0.0:
        return 0.0
    d = (ax * bx + ay * by + az * bz) / (na * nb)
    return min(1.0, max(-1.0, d))


@kernel
def alpha_kernel(kp: np.ndarray, right_hand: bool, scratch: np.ndarray, out: np.ndarray) -> None:
    """alpha [6] (radians) of keypoints ``kp`` [21, 3] into ``out``.

    ``scratch``: float64 [5, 3] work buffer (scatter matrix, normal, fallback normal).
    """
    # centroid of the palm points
    cx = 0.0
    cy = 0.0
    cz = 0.0
    for i in (0, 5, 9, 13, 17):
        cx += kp[i, 0]
        cy += kp[i, 1]
        cz += kp[i, 2]
    cx /= 5.0
    cy /= 5.0
    cz /= 5.0
    c = scratch[0:3, :]
    for r in range(3):
        for s in range(3):
            c[r, s] = 0.0
    for i in (0, 5, 9, 13, 17):
        dx = kp[i, 0] - cx
        dy = kp[i, 1] - cy
        dz = kp[i, 2] - cz
        c[0, 0] += dx * dx
        c[0, 1] += dx * dy
        c[0, 2] += dx * dz
        c[1, 1] += dy * dy
        c[1, 2] += dy * dz
        c[2, 2] += dz * dz
    c[1, 0] = c[0, 1]
    c[2, 0] = c[0, 2]
    c[2, 1] = c[1, 2]
    # orientation reference: (k5 - k0) x (k17 - k0)
    ux = kp[5, 0] - kp[0, 0]
    uy = kp[5, 1] - kp[0, 1]
    uz = kp[5, 2] - kp[0, 2]
    vx = kp[17, 0] - kp[0, 0]
    vy = kp[17, 1] - kp[0, 1]
    vz = kp[17, 2] - kp[0, 2]
    ref = scratch[4, :]
    ref[0] = uy * vz - uz * vy
    ref[1] = uz * vx - ux * vz
    ref[2] = ux * vy - uy * vx
    n = scratch[3, :]
    _smallest_eigvec(c, ref, n)
    sgn = n[0] * ref[0] + n[1] * ref[1] + n[2] * ref[2]
    if (sgn < 0.0) == right_hand:
        n[0] = -n[0]
        n[1] = -n[1]
        n[2] = -n[2]
    nx, ny, nz = n[0], n[1], n[2]
    # fingers
    for j in range(4):
        if j == 0:
            m, t = 17, 20
        elif j == 1:
            m, t = 13, 16
        elif j == 2:
            m, t = 9, 12
        else:
            m, t = 5, 8
        fx = kp[m, 0] - kp[0, 0]
        fy = kp[m, 1] - kp[0, 1]
        fz = kp[m, 2] - kp[0, 2]
        fn = fx * nx + fy * ny + fz * nz
        fx -= fn * nx
        fy -= fn * ny
        fz -= fn * nz
        fl = math.sqrt(fx * fx + fy * fy + fz * fz)
        dx = kp[t, 0] - kp[m, 0]
        dy = kp[t, 1] - kp[m, 1]
        dz = kp[t, 2] - kp[m, 2]
        up = dx * nx + dy * ny + dz * nz
        fwd = (dx * fx + dy * fy + dz * fz) / fl if fl > 0.0 else 0.0
        out[j] = math.atan2(up, fwd)
    # thumb
    dx = kp[4, 0] - kp[2, 0]
    dy = kp[4, 1] - kp[2, 1]
    dz = kp[4, 2] - kp[2, 2]
    ax = kp[5, 0] - kp[1, 0]
    ay = kp[5, 1] - kp[1, 1]
    az = kp[5, 2] - kp[1, 2]
    out[4] = 0.5 * math.pi - math.acos(_unit_dot(dx, dy, dz, ax, ay, az))
    out[5] = math.asin(_unit_dot(dx, dy, dz, nx, ny, nz))


def palm_normal_np(kp: np.ndarray, right_hand: bool = True) -> np.ndarray:
    """Numpy reference: unit palm-plane normal pointing to the palm side."""
    pts = kp[list(PALM_POINTS)].astype(np.float64)
    d = pts - pts.mean(axis=0)
    _, vecs = np.linalg.eigh(d.T @ d)
    n = vecs[:, 0]
    ref = np.cross(kp[5] - kp[0], kp[17] - kp[0])
    if (float(n @ ref) < 0.0) == right_hand:
        n = -n
    return n


def alpha_np(kp: np.ndarray, right_hand: bool = True) -> np.ndarray:
    """Plain numpy reference of :func:`alpha_kernel`."""
    kp = np.asarray(kp, dtype=np.float64)
    n = palm_normal_np(kp, right_hand)
    out = np.zeros(6)
    for j, (m, t) in enumerate(FINGERS):
        f = kp[m] - kp[0]
        f = f - (f @ n) * n
        fl = np.linalg.norm(f)
        d = kp[t] - kp[m]
        out[j] = np.arctan2(d @ n, (d @ f) / fl if fl > 0 else 0.0)
    d = kp[4] - kp[2]
    a = kp[5] - kp[1]
    cos_da = np.clip(d @ a / (np.linalg.norm(d) * np.linalg.norm(a)), -1.0, 1.0)
    out[4] = 0.5 * np.pi - np.arccos(cos_da)
    out[5] = np.arcsin(np.clip(d @ n / np.linalg.norm(d), -1.0, 1.0))
    return out


def alpha_from_keypoints(
    kp: np.ndarray, right_hand: bool = True, out: np.ndarray | None = None, scratch: np.ndarray | None = None
) -> np.ndarray:
    """alpha_rad [6] from 3D keypoints [21, 3] (any right-handed frame, e.g. world landmarks)."""
    k = np.ascontiguousarray(kp, dtype=np.float64)
    if k.shape != (21, 3):
        raise ValueError(f"keypoints must be [21, 3], got {list(k.shape)}")
    o = np.zeros(6) if out is None else out
    s = np.zeros((5, 3)) if scratch is None else scratch
    alpha_kernel(k, bool(right_hand), s, o)
    return o
