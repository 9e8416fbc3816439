"""Plain numpy references of the SIL renderer's kernels (``rt.sim.render``), for a list of
pixels: ``background_numpy`` (the environment planes, ``background_kernel``) and
``raycast_rays_numpy`` (the primitives, ``raycast_kernel``). Tests compare the kernels with
them; nothing in a session calls them."""

from __future__ import annotations

import numpy as np

from rt.sim.objects import BOX, CAPSULE, SPHERE
from rt.sim.render import K_COL, K_EMIT, K_HALF, K_ID, K_KIND, K_P0, K_P1, K_R, K_ROT, NEAR_M


def background_numpy(rot_wc: np.ndarray, cam_pos: np.ndarray, fx: float, fy: float, cx: float, cy: float,
                     env: np.ndarray, env_bgr: np.ndarray, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Reference of ``background_kernel`` for pixels [k, 2]: (z, id, bgr)."""
    k = len(pixels)
    z = np.full(k, np.inf)
    ids = np.full(k, -1, dtype=np.int64)
    bgr = np.zeros((k, 3), dtype=np.int64)
    for j, (u, v) in enumerate(pixels):
        d = rot_wc @ np.array([(u - cx) / fx, (v - cy) / fy, 1.0])
        cands = []
        table_hit = False
        if d[1] > 1e-12:
            t = (env[0] - cam_pos[1]) / d[1]
            h = cam_pos + t * d
            if t > NEAR_M and env[1] <= h[0] <= env[2] and env[3] <= h[2] <= env[4]:
                cands.append((t, 0))
                table_hit = True
            else:
                t = (env[5] - cam_pos[1]) / d[1]
                if t > NEAR_M:
                    cands.append((t, 1))
        if not table_hit and d[2] > 1e-12:
            t = (env[6] - cam_pos[2]) / d[2]
            if t > NEAR_M:
                cands.append((t, 2))
        if cands:
            t, w = min(cands)
            z[j], ids[j] = t, -2 - w
            bgr[j] = env_bgr[w].astype(np.int64)
    return z.astype(np.float32), ids, bgr


# --------------------------------------------------------------------------- numpy reference


def _np_sphere(d: np.ndarray, c: np.ndarray, r: float) -> tuple[float, np.ndarray]:
    a = d @ d
    b = d @ c
    cc = c @ c - r * r
    disc = b * b - a * cc
    if disc < 0:
        return np.inf, np.zeros(3)
    for t in ((b - np.sqrt(disc)) / a, (b + np.sqrt(disc)) / a):
        if t >= NEAR_M:
            return float(t), (t * d - c) / r
    return np.inf, np.zeros(3)


def _np_hit(prim: np.ndarray, d: np.ndarray) -> tuple[float, np.ndarray]:
    kind = int(prim[K_KIND])
    if kind == SPHERE:
        return _np_sphere(d, prim[K_P0 : K_P0 + 3], prim[K_R])
    if kind == BOX:
        rot = prim[K_ROT : K_ROT + 9].reshape(3, 3)
        c = prim[K_P0 : K_P0 + 3]
        half = prim[K_HALF : K_HALF + 3]
        o_l = -(rot @ c)
        d_l = rot @ d
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (-half - o_l) / d_l
            t2 = (half - o_l) / d_l
        if np.any((np.abs(d_l) < 1e-12) & (np.abs(o_l) > half)):
            return np.inf, np.zeros(3)
        tmin = np.where(np.abs(d_l) < 1e-12, -np.inf, np.minimum(t1, t2))
        tmax = np.where(np.abs(d_l) < 1e-12, np.inf, np.maximum(t1, t2))
        tn, tf = tmin.max(), tmax.min()
        if tn > tf or tn < NEAR_M:
            return np.inf, np.zeros(3)
        ax = int(np.argmax(tmin))
        return float(tn), -np.sign(d_l[ax]) * rot[ax]
    a = prim[K_P0 : K_P0 + 3]
    b = prim[K_P1 : K_P1 + 3]
    r = prim[K_R]
    length = float(np.linalg.norm(b - a))
    w = (b - a) / length
    cands: list[tuple[float, np.ndarray]] = []
    # side: |(t d - a) x w| = r
    dp = d - (d @ w) * w
    qp = -a - (-a @ w) * w
    A, B, C = dp @ dp, dp @ qp, qp @ qp - r * r
    disc = B * B - A * C
    if A > 1e-18 and disc >= 0:
        for t in ((-B - np.sqrt(disc)) / A, (-B + np.sqrt(disc)) / A):
            s = (t * d - a) @ w
            if t >= NEAR_M and 0 <= s <= length:
                cands.append((float(t), (t * d - a - s * w) / r))
                break
    if kind == CAPSULE:
        cands.append(_np_sphere(d, a, r))
        cands.append(_np_sphere(d, b, r))
    else:
        for c, sgn in ((a, -1.0), (b, 1.0)):
            dw = d @ w
            if abs(dw) > 1e-12:
                t = (c @ w) / dw
                if t >= NEAR_M and np.sum((t * d - c) ** 2) <= r * r:
                    cands.append((float(t), sgn * w))
    if not cands:
        return np.inf, np.zeros(3)
    return min(cands, key=lambda h: h[0])


def raycast_rays_numpy(
    cam: np.ndarray,
    n: int,
    pixels: np.ndarray,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    to_light: np.ndarray,
    ambient: float,
    init: tuple[np.ndarray, np.ndarray, np.ndarray],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Reference renderer for a few pixels [k, 2] = (u, v) over the background ``init``
    = (z, id, bgr) of ``background_numpy``: (z [k], id [k], bgr [k, 3]). Tests every
    primitive (no culling)."""
    z = init[0].astype(np.float64).copy()
    ids = init[1].copy()
    bgr = init[2].copy()
    for j, (u, v) in enumerate(pixels):
        d = np.array([(u - cx) / fx, (v - cy) / fy, 1.0])
        for i in range(n):
            t, nrm = _np_hit(cam[i], d)
            if t < z[j]:
                z[j] = t
                ids[j] = int(cam[i, K_ID])
                col = cam[i, K_COL : K_COL + 3]
                if cam[i, K_EMIT] > 0.5:
                    bgr[j] = col.astype(np.int64)
                else:
                    if nrm @ d > 0:
                        nrm = -nrm
                    lam = max(float(nrm @ to_light), 0.0)
                    s = ambient + (1 - ambient) * lam
                    bgr[j] = np.minimum(col * s, 255.0).astype(np.int64)
    return z.astype(np.float32), ids, bgr


# --------------------------------------------------------------------------- renderer
