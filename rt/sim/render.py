"""Ray casting of the SIL scene into preallocated BGR uint8 / depth buffers.

One ray per pixel from the camera centre through the pixel coordinate (u, v)
(RealSense convention: a point (x, y, z) projects to u = fx x / z + ppx,
v = fy y / z + ppy, so ``rs2_deproject_pixel_to_point`` of (u, v, depth) returns the
hit point). The ray direction is (x', y', 1), so the hit parameter t *is* the depth z
(RealSense depth is z, not range).

Kernels (``numba.njit(cache=True, nogil=True)``), each beside a numpy reference:

- ``to_camera_kernel``: world -> camera transform of the packed primitives and
  their screen-space culling rectangles (bounding-sphere projection).
- ``raycast_kernel``: per primitive, per pixel of its rectangle: exact ray/primitive
  intersection, z-buffer, Lambert shading (ambient + diffuse), emissive marker; then
  each object's visibility (silhouette and visible pixel counts and boxes, ``stats``)
  for the SIL detector stage's occlusion (``visibility_numpy`` is its reference).
- ``sensor_kernel`` (in ``rt.sim.d455``): depth noise, dropped pixels, colour noise.

``raycast_rays_numpy`` and ``background_numpy`` (in ``rt.sim.render_reference``) are the
plain references for a list of pixels.
"""

from __future__ import annotations

import math

import numpy as np

from rt.jit import helper, kernel
from rt.sim.objects import BOX, CAPSULE, CYLINDER, SPHERE, Primitive

# packed primitive layout (float64 row per primitive)
K_KIND, K_P0, K_P1, K_R, K_HALF, K_ROT, K_COL, K_ID, K_EMIT, K_BS = 0, 1, 4, 7, 8, 11, 20, 23, 24, 25
PRIM_COLS = 29
NEAR_M = 0.02
NO_HIT = np.float32(np.inf)
# visibility statistics (``raycast_kernel``): one int32 row per object id 0 .. MAX_OBJECTS-1:
# silhouette pixels (the object alone), visible pixels (not hidden), and the two pixel boxes
# (u0, v0, u1, v1 inclusive)
MAX_OBJECTS = 16
STAT_FULL, STAT_VISIBLE, STAT_VIS_BOX, STAT_FULL_BOX = 0, 1, 2, 6
STAT_COLS = 10
# ``raycast_kernel`` flags: shade colour, set the silhouette mask, run the statistics pass
RC_COLOR, RC_MASK, RC_STATS = 1, 2, 4
RC_ALL = RC_COLOR | RC_MASK | RC_STATS


def pack_primitives(prims: list[tuple[Primitive, int]], out: np.ndarray) -> int:
    """Write (primitive, id) pairs into ``out`` [max_n, PRIM_COLS]; return the count."""
    if len(prims) > out.shape[0]:
        raise ValueError(f"scene has {len(prims)} primitives, buffer holds {out.shape[0]}")
    for i, (p, ident) in enumerate(prims):
        row = out[i]
        row[K_KIND] = p.kind
        row[K_P0 : K_P0 + 3] = p.p0
        row[K_P1 : K_P1 + 3] = p.p1
        row[K_R] = p.radius
        row[K_HALF : K_HALF + 3] = p.half
        row[K_ROT : K_ROT + 9] = p.rot.reshape(9)
        row[K_COL : K_COL + 3] = p.color_bgr
        row[K_ID] = ident
        row[K_EMIT] = 1.0 if p.emissive else 0.0
        c, r = p.bounding_sphere()
        row[K_BS : K_BS + 3] = c
        row[K_BS + 3] = r
    return len(prims)


# --------------------------------------------------------------------------- transform


@kernel
def to_camera_kernel(world, n, rot_cw, t_cw, fx, fy, cx, cy, width, height, cam, rects):  # pragma: no cover - numba
    """x_cam = rot_cw @ x_world + t_cw for the n packed primitives; fill ``rects``
    [n, 4] = (u0, v0, u1, v1) (u1/v1 exclusive; u0 >= u1 means off-screen)."""
    for i in range(n):
        for k in range(PRIM_COLS):
            cam[i, k] = world[i, k]
        for base in (K_P0, K_P1, K_BS):
            x = world[i, base]
            y = world[i, base + 1]
            z = world[i, base + 2]
            for r in range(3):
                cam[i, base + r] = rot_cw[r, 0] * x + rot_cw[r, 1] * y + rot_cw[r, 2] * z + t_cw[r]
        # box axes (rows) expressed in the camera frame: rot_c = rot_w @ rot_cw^T
        for a in range(3):
            for r in range(3):
                s = 0.0
                for k in range(3):
                    s += world[i, K_ROT + 3 * a + k] * rot_cw[r, k]
                cam[i, K_ROT + 3 * a + r] = s
        kind = int(cam[i, K_KIND])
        if kind == CAPSULE or kind == CYLINDER:
            # the shape lies in the convex hull of its two end spheres: the union of
            # their projected boxes bounds it (tighter than one bounding sphere)
            r0 = cam[i, K_R] * 1.02 + 1e-4
            ok0, a0, b0, c0, d0 = _sphere_rect(cam[i, K_P0], cam[i, K_P0 + 1], cam[i, K_P0 + 2], r0, fx, fy, cx, cy)
            ok1, a1, b1, c1, d1 = _sphere_rect(cam[i, K_P1], cam[i, K_P1 + 1], cam[i, K_P1 + 2], r0, fx, fy, cx, cy)
            u0, v0, u1, v1 = min(a0, a1), min(b0, b1), max(c0, c1), max(d0, d1)
            if ok0 == 1 and ok1 == 1:
                ok = 1
            elif ok0 == 0 and ok1 == 0:
                ok = 0
            else:  # one end crosses the near plane or lies behind the camera
                ok = 2
        else:
            ok, u0, v0, u1, v1 = _sphere_rect(cam[i, K_BS], cam[i, K_BS + 1], cam[i, K_BS + 2],
                                             cam[i, K_BS + 3] * 1.02 + 1e-4, fx, fy, cx, cy)
        if ok == 0:
            rects[i, 0] = 0
            rects[i, 1] = 0
            rects[i, 2] = 0
            rects[i, 3] = 0
            continue
        if ok == 2:
            rects[i, 0] = 0
            rects[i, 1] = 0
            rects[i, 2] = width
            rects[i, 3] = height
            continue
        rects[i, 0] = min(max(u0, 0), width)
        rects[i, 1] = min(max(v0, 0), height)
        rects[i, 2] = min(max(u1, 0), width)
        rects[i, 3] = min(max(v1, 0), height)


@helper
def _sphere_rect(bx, by, bz, br, fx, fy, cx, cy):  # pragma: no cover - numba
    """Conservative pixel box of a sphere: (status, u0, v0, u1, v1); status 0 = behind
    the camera, 2 = crosses the near plane (whole image), 1 = box valid."""
    if bz + br <= NEAR_M:
        return 0, 0, 0, 0, 0
    if bz - br <= NEAR_M:
        return 2, 0, 0, 0, 0
    zn = bz - br
    zf = bz + br
    xlo = min((bx - br) / zn, (bx - br) / zf)
    xhi = max((bx + br) / zn, (bx + br) / zf)
    ylo = min((by - br) / zn, (by - br) / zf)
    yhi = max((by + br) / zn, (by + br) / zf)
    return (1, int(math.floor(fx * xlo + cx)), int(math.floor(fy * ylo + cy)),
            int(math.ceil(fx * xhi + cx)) + 1, int(math.ceil(fy * yhi + cy)) + 1)


def to_camera_numpy(world: np.ndarray, n: int, rot_cw: np.ndarray, t_cw: np.ndarray) -> np.ndarray:
    """Reference of the transform part of ``to_camera_kernel`` (no rectangles)."""
    cam = world[:n].copy()
    for base in (K_P0, K_P1, K_BS):
        cam[:, base : base + 3] = world[:n, base : base + 3] @ rot_cw.T + t_cw
    for i in range(n):
        rw = world[i, K_ROT : K_ROT + 9].reshape(3, 3)
        cam[i, K_ROT : K_ROT + 9] = (rw @ rot_cw.T).reshape(9)
    return cam


# --------------------------------------------------------------------------- intersections


@helper
def _hit_sphere(dx, dy, dz, c0, c1, c2, r):  # pragma: no cover - numba
    a = dx * dx + dy * dy + dz * dz
    b = dx * c0 + dy * c1 + dz * c2
    c = c0 * c0 + c1 * c1 + c2 * c2 - r * r
    disc = b * b - a * c
    if disc < 0.0:
        return np.inf, 0.0, 0.0, 0.0
    s = math.sqrt(disc)
    t = (b - s) / a
    if t < NEAR_M:
        t = (b + s) / a
        if t < NEAR_M:
            return np.inf, 0.0, 0.0, 0.0
    return t, (t * dx - c0) / r, (t * dy - c1) / r, (t * dz - c2) / r


@helper
def _hit_tube(dx, dy, dz, a0, a1, a2, w0, w1, w2, length, r):  # pragma: no cover - numba
    """Side of the finite cylinder (axis a + s w, 0 <= s <= length)."""
    # ray origin is 0: oc = -a
    o0 = -a0
    o1 = -a1
    o2 = -a2
    dw = dx * w0 + dy * w1 + dz * w2
    ow = o0 * w0 + o1 * w1 + o2 * w2
    p0 = dx - dw * w0
    p1 = dy - dw * w1
    p2 = dz - dw * w2
    q0 = o0 - ow * w0
    q1 = o1 - ow * w1
    q2 = o2 - ow * w2
    A = p0 * p0 + p1 * p1 + p2 * p2
    if A < 1e-18:
        return np.inf, 0.0, 0.0, 0.0
    B = p0 * q0 + p1 * q1 + p2 * q2
    C = q0 * q0 + q1 * q1 + q2 * q2 - r * r
    disc = B * B - A * C
    if disc < 0.0:
        return np.inf, 0.0, 0.0, 0.0
    sq = math.sqrt(disc)
    for sign in (-1.0, 1.0):
        t = (-B + sign * sq) / A
        if t < NEAR_M:
            continue
        s = ow + t * dw
        if s < 0.0 or s > length:
            continue
        h0 = t * dx - a0 - s * w0
        h1 = t * dy - a1 - s * w1
        h2 = t * dz - a2 - s * w2
        return t, h0 / r, h1 / r, h2 / r
    return np.inf, 0.0, 0.0, 0.0


@helper
def _hit_disc(dx, dy, dz, c0, c1, c2, w0, w1, w2, r, sign):  # pragma: no cover - numba
    dw = dx * w0 + dy * w1 + dz * w2
    if abs(dw) < 1e-12:
        return np.inf, 0.0, 0.0, 0.0
    t = (c0 * w0 + c1 * w1 + c2 * w2) / dw
    if t < NEAR_M:
        return np.inf, 0.0, 0.0, 0.0
    e0 = t * dx - c0
    e1 = t * dy - c1
    e2 = t * dz - c2
    if e0 * e0 + e1 * e1 + e2 * e2 > r * r:
        return np.inf, 0.0, 0.0, 0.0
    return t, sign * w0, sign * w1, sign * w2


@helper
def _hit_row(prim, dx, dy, dz):  # pragma: no cover - numba
    kind = int(prim[K_KIND])
    if kind == SPHERE:
        return _hit_sphere(dx, dy, dz, prim[K_P0], prim[K_P0 + 1], prim[K_P0 + 2], prim[K_R])
    if kind == BOX:
        c0 = prim[K_P0]
        c1 = prim[K_P0 + 1]
        c2 = prim[K_P0 + 2]
        tnear = -np.inf
        tfar = np.inf
        nax = -1
        nsign = 1.0
        for ax in range(3):
            r0 = prim[K_ROT + 3 * ax]
            r1 = prim[K_ROT + 3 * ax + 1]
            r2 = prim[K_ROT + 3 * ax + 2]
            o = -(r0 * c0 + r1 * c1 + r2 * c2)
            d = r0 * dx + r1 * dy + r2 * dz
            h = prim[K_HALF + ax]
            if abs(d) < 1e-12:
                if abs(o) > h:
                    return np.inf, 0.0, 0.0, 0.0
                continue
            t1 = (-h - o) / d
            t2 = (h - o) / d
            sgn = -1.0
            if t1 > t2:
                t1, t2 = t2, t1
                sgn = 1.0
            if t1 > tnear:
                tnear = t1
                nax = ax
                nsign = sgn
            if t2 < tfar:
                tfar = t2
            if tnear > tfar:
                return np.inf, 0.0, 0.0, 0.0
        if tfar < NEAR_M or nax < 0 or tnear < NEAR_M:
            return np.inf, 0.0, 0.0, 0.0
        return (
            tnear,
            nsign * prim[K_ROT + 3 * nax],
            nsign * prim[K_ROT + 3 * nax + 1],
            nsign * prim[K_ROT + 3 * nax + 2],
        )
    a0 = prim[K_P0]
    a1 = prim[K_P0 + 1]
    a2 = prim[K_P0 + 2]
    b0 = prim[K_P1]
    b1 = prim[K_P1 + 1]
    b2 = prim[K_P1 + 2]
    r = prim[K_R]
    l0 = b0 - a0
    l1 = b1 - a1
    l2 = b2 - a2
    length = math.sqrt(l0 * l0 + l1 * l1 + l2 * l2)
    if length < 1e-12:
        return _hit_sphere(dx, dy, dz, a0, a1, a2, r)
    w0 = l0 / length
    w1 = l1 / length
    w2 = l2 / length
    best = _hit_tube(dx, dy, dz, a0, a1, a2, w0, w1, w2, length, r)
    if kind == CAPSULE:
        h = _hit_sphere(dx, dy, dz, a0, a1, a2, r)
        if h[0] < best[0]:
            best = h
        h = _hit_sphere(dx, dy, dz, b0, b1, b2, r)
        if h[0] < best[0]:
            best = h
        return best
    h = _hit_disc(dx, dy, dz, a0, a1, a2, w0, w1, w2, r, -1.0)
    if h[0] < best[0]:
        best = h
    h = _hit_disc(dx, dy, dz, b0, b1, b2, w0, w1, w2, r, 1.0)
    if h[0] < best[0]:
        best = h
    return best


@kernel
def raycast_kernel(cam, rects, n, fx, fy, cx, cy, to_light, ambient, zbuf, idbuf, color, maskbuf,
                   stats, x0=0, y0=0, x1=-1, y1=-1, flags=RC_ALL):  # pragma: no cover - numba
    """Render the n camera-frame primitives over the buffers ``background_kernel``
    filled: zbuf float32 [H, W] (z in metres, inf = no hit), idbuf int16 [H, W] (object
    id), color uint8 [H, W, 3]; then the visibility statistics of the objects (ids 0 ..
    MAX_OBJECTS - 1) into ``stats`` int32 [MAX_OBJECTS, STAT_COLS] (see ``STAT_*``).

    ``maskbuf`` uint16 [H, W], all zero on entry and on return: while ray casting, bit k
    of a pixel is set when a primitive of object k is hit there in front of the
    background planes, whatever primitive lies in front of it (the object's own
    silhouette, as if nothing occluded it; objects must come before the arm in ``cam``,
    as ``SceneRenderer`` packs them, and a part both behind another object and below the
    table top would count); the statistics pass reads and clears it over the objects'
    rectangles. Visible pixels are those whose final id is k (not hidden by the arm or
    another object).

    Region (``rt.sim.world`` "roi" render): only pixels with x0 <= u < x1, y0 <= v < y1 are
    cast (x1 / y1 = -1: the image's width / height); ``flags`` (``RC_*``): ``RC_COLOR``
    shade into ``color``, ``RC_MASK`` set the silhouette bits, ``RC_STATS`` run the
    statistics pass at the end (over the objects' whole rectangles: every pixel of them
    must have been cast with ``RC_MASK`` since the last pass). Each pixel's result does
    not depend on the region it was cast in."""
    inv_fx = 1.0 / fx
    inv_fy = 1.0 / fy
    height = zbuf.shape[0]
    width = zbuf.shape[1]
    rx1 = width if x1 < 0 else min(x1, width)
    ry1 = height if y1 < 0 else min(y1, height)
    rx0 = max(x0, 0)
    ry0 = max(y0, 0)
    shade = (flags & RC_COLOR) != 0
    do_mask = (flags & RC_MASK) != 0
    for i in range(n):
        prim = cam[i]
        ident = int(prim[K_ID])
        bit = 0
        if ident >= 0 and ident < MAX_OBJECTS:
            bit = 1 << ident
        emissive = prim[K_EMIT] > 0.5
        c0 = prim[K_COL]
        c1 = prim[K_COL + 1]
        c2 = prim[K_COL + 2]
        for vs in range(max(rects[i, 1], ry0), min(rects[i, 3], ry1)):
            dy = (vs - cy) * inv_fy
            v = np.uint64(vs)  # unsigned indices (both bounds are >= 0): no negative-index fix-up
            for us in range(max(rects[i, 0], rx0), min(rects[i, 2], rx1)):
                dx = (us - cx) * inv_fx
                u = np.uint64(us)
                t, nx, ny, nz = _hit_row(prim, dx, dy, 1.0)
                if do_mask and bit != 0 and (t < zbuf[v, u] or (t < np.inf and idbuf[v, u] >= 0)):
                    # in front of the background planes (a part below the table top is
                    # not silhouette), or behind another primitive (occluded)
                    maskbuf[v, u] = maskbuf[v, u] | bit
                if t < zbuf[v, u]:
                    zbuf[v, u] = t
                    idbuf[v, u] = ident
                    if not shade:
                        continue
                    if emissive:
                        color[v, u, 0] = int(c0)
                        color[v, u, 1] = int(c1)
                        color[v, u, 2] = int(c2)
                    else:
                        if nx * dx + ny * dy + nz > 0.0:
                            nx = -nx
                            ny = -ny
                            nz = -nz
                        lam = nx * to_light[0] + ny * to_light[1] + nz * to_light[2]
                        if lam < 0.0:
                            lam = 0.0
                        s = ambient + (1.0 - ambient) * lam
                        color[v, u, 0] = int(min(c0 * s, 255.0))
                        color[v, u, 1] = int(min(c1 * s, 255.0))
                        color[v, u, 2] = int(min(c2 * s, 255.0))
    if (flags & RC_STATS) != 0:
        _visibility_stats(cam, rects, n, idbuf, maskbuf, stats)


@helper
def _visibility_stats(cam, rects, n, idbuf, maskbuf, stats):  # pragma: no cover - numba
    """Per object id k: silhouette pixels (mask bit k) and visible pixels (id k), each with
    its pixel bounding box (inclusive; empty: count 0 and the box undefined); clears the
    mask over the union of the objects' rectangles (the only place it was written)."""
    height = idbuf.shape[0]
    width = idbuf.shape[1]
    for k in range(MAX_OBJECTS):
        stats[k, STAT_FULL] = 0
        stats[k, STAT_VISIBLE] = 0
        for b in range(2):
            stats[k, STAT_VIS_BOX + 4 * b] = width
            stats[k, STAT_VIS_BOX + 4 * b + 1] = height
            stats[k, STAT_VIS_BOX + 4 * b + 2] = -1
            stats[k, STAT_VIS_BOX + 4 * b + 3] = -1
    u0 = width
    v0 = height
    u1 = 0
    v1 = 0
    for i in range(n):
        ident = int(cam[i, K_ID])
        if ident >= 0 and ident < MAX_OBJECTS and rects[i, 2] > rects[i, 0] and rects[i, 3] > rects[i, 1]:
            u0 = min(u0, rects[i, 0])
            v0 = min(v0, rects[i, 1])
            u1 = max(u1, rects[i, 2])
            v1 = max(v1, rects[i, 3])
    for v in range(v0, v1):
        for u in range(u0, u1):
            m = maskbuf[v, u]
            if m != 0:
                maskbuf[v, u] = 0
                for k in range(MAX_OBJECTS):
                    if m & (1 << k):
                        stats[k, STAT_FULL] += 1
                        _grow(stats, k, STAT_FULL_BOX, u, v)
            k = int(idbuf[v, u])
            if k >= 0 and k < MAX_OBJECTS:
                stats[k, STAT_VISIBLE] += 1
                _grow(stats, k, STAT_VIS_BOX, u, v)


@helper
def _grow(stats, k, col, u, v):  # pragma: no cover - numba
    if u < stats[k, col]:
        stats[k, col] = u
    if v < stats[k, col + 1]:
        stats[k, col + 1] = v
    if u > stats[k, col + 2]:
        stats[k, col + 2] = u
    if v > stats[k, col + 3]:
        stats[k, col + 3] = v


def visibility_numpy(idbuf: np.ndarray, silhouettes: dict[int, np.ndarray]) -> np.ndarray:
    """Reference of the statistics pass: ``silhouettes`` {object id: bool [H, W] mask of its
    own pixels}; returns the ``stats`` rows [MAX_OBJECTS, STAT_COLS]."""
    h, w = idbuf.shape
    out = np.zeros((MAX_OBJECTS, STAT_COLS), dtype=np.int64)
    out[:, [STAT_VIS_BOX, STAT_FULL_BOX]] = w
    out[:, [STAT_VIS_BOX + 1, STAT_FULL_BOX + 1]] = h
    out[:, [STAT_VIS_BOX + 2, STAT_VIS_BOX + 3, STAT_FULL_BOX + 2, STAT_FULL_BOX + 3]] = -1
    for k in range(MAX_OBJECTS):
        for col, count, mask in ((STAT_VIS_BOX, STAT_VISIBLE, idbuf == k), (STAT_FULL_BOX, STAT_FULL, silhouettes.get(k))):
            if mask is None or not mask.any():
                continue
            v, u = np.nonzero(mask)
            out[k, count] = len(u)
            out[k, col : col + 4] = (u.min(), v.min(), u.max(), v.max())
    return out


@kernel
def background_kernel(rot_wc, cam_pos, fx, fy, cx, cy, env, env_bgr, zbuf, idbuf, color,
                      x0=0, y0=0, x1=-1, y1=-1, write_color=True):  # pragma: no cover - numba
    """Initialise the buffers with the environment, all planes in the world frame:
    the table top (y = env[0], x in [env[1], env[2]], z in [env[3], env[4]]), the floor
    (y = env[5]) and the back wall (z = env[6]). ``env_bgr`` [3, 3]: shaded colours of
    table, floor, wall (flat, id -2, -3, -4); no hit: colour env_bgr-independent black,
    z = inf, id -1. Only the pixels x0 <= u < x1, y0 <= v < y1 (x1 / y1 = -1: the whole
    width / height); ``write_color`` False leaves ``color`` untouched. (The ray-plane code
    is written out twice, once per case: a helper call or a colour test per pixel made the
    full frame 20 % to 4x slower; indices are unsigned for the same reason, 15 %.)"""
    height = zbuf.shape[0]
    width = zbuf.shape[1]
    inv_fx = 1.0 / fx
    inv_fy = 1.0 / fy
    px = cam_pos[0]
    py = cam_pos[1]
    pz = cam_pos[2]
    rx0 = max(x0, 0)
    rx1 = width if x1 < 0 else min(x1, width)
    ry1 = height if y1 < 0 else min(y1, height)
    if write_color:
        for vs in range(max(y0, 0), ry1):
            b = (vs - cy) * inv_fy
            v = np.uint64(vs)  # unsigned indices: no negative-index fix-up per access
            for us in range(rx0, rx1):
                a = (us - cx) * inv_fx
                u = np.uint64(us)
                wx = rot_wc[0, 0] * a + rot_wc[0, 1] * b + rot_wc[0, 2]
                wy = rot_wc[1, 0] * a + rot_wc[1, 1] * b + rot_wc[1, 2]
                wz = rot_wc[2, 0] * a + rot_wc[2, 1] * b + rot_wc[2, 2]
                best = np.inf
                which = -1
                if wy > 1e-12:
                    t = (env[0] - py) / wy
                    if t > NEAR_M:
                        hx = px + t * wx
                        hz = pz + t * wz
                        if hx >= env[1] and hx <= env[2] and hz >= env[3] and hz <= env[4]:
                            best = t
                            which = 0
                    if which < 0:
                        t = (env[5] - py) / wy
                        if t > NEAR_M:
                            best = t
                            which = 1
                if which != 0 and wz > 1e-12:
                    t = (env[6] - pz) / wz
                    if t > NEAR_M and t < best:
                        best = t
                        which = 2
                zbuf[v, u] = best
                if which < 0:
                    idbuf[v, u] = -1
                    color[v, u, 0] = 0
                    color[v, u, 1] = 0
                    color[v, u, 2] = 0
                else:
                    idbuf[v, u] = -2 - which
                    color[v, u, 0] = int(env_bgr[which, 0])
                    color[v, u, 1] = int(env_bgr[which, 1])
                    color[v, u, 2] = int(env_bgr[which, 2])
    else:
        for vs in range(max(y0, 0), ry1):
            b = (vs - cy) * inv_fy
            v = np.uint64(vs)  # unsigned indices: no negative-index fix-up per access
            for us in range(rx0, rx1):
                a = (us - cx) * inv_fx
                u = np.uint64(us)
                wx = rot_wc[0, 0] * a + rot_wc[0, 1] * b + rot_wc[0, 2]
                wy = rot_wc[1, 0] * a + rot_wc[1, 1] * b + rot_wc[1, 2]
                wz = rot_wc[2, 0] * a + rot_wc[2, 1] * b + rot_wc[2, 2]
                best = np.inf
                which = -1
                if wy > 1e-12:
                    t = (env[0] - py) / wy
                    if t > NEAR_M:
                        hx = px + t * wx
                        hz = pz + t * wz
                        if hx >= env[1] and hx <= env[2] and hz >= env[3] and hz <= env[4]:
                            best = t
                            which = 0
                    if which < 0:
                        t = (env[5] - py) / wy
                        if t > NEAR_M:
                            best = t
                            which = 1
                if which != 0 and wz > 1e-12:
                    t = (env[6] - pz) / wz
                    if t > NEAR_M and t < best:
                        best = t
                        which = 2
                zbuf[v, u] = best
                idbuf[v, u] = -1 if which < 0 else -2 - which


class SceneRenderer:
    """Preallocated buffers + the kernels: environment planes and static primitives
    set once per scene, dynamic ones (the arm) per frame, then ``render``."""

    def __init__(self, width: int, height: int, fx: float, fy: float, cx: float, cy: float,
                 env: np.ndarray, env_bgr: np.ndarray, max_prims: int = 64, ambient: float = 0.35) -> None:
        self.width, self.height = int(width), int(height)
        self.fx, self.fy, self.cx, self.cy = float(fx), float(fy), float(cx), float(cy)
        self.world = np.zeros((max_prims, PRIM_COLS), dtype=np.float64)
        self.cam = np.zeros((max_prims, PRIM_COLS), dtype=np.float64)
        self.rects = np.zeros((max_prims, 4), dtype=np.int64)
        self.zbuf = np.full((self.height, self.width), np.inf, dtype=np.float32)
        self.idbuf = np.full((self.height, self.width), -1, dtype=np.int16)
        self.color = np.zeros((self.height, self.width, 3), dtype=np.uint8)
        self.maskbuf = np.zeros((self.height, self.width), dtype=np.uint16)
        self.stats = np.zeros((MAX_OBJECTS, STAT_COLS), dtype=np.int32)
        self.ambient = float(ambient)
        self.env = np.asarray(env, dtype=np.float64)
        self.env_bgr = np.asarray(env_bgr, dtype=np.float64)
        self.to_light_world = np.array([0.25, -1.0, -0.35]) / np.linalg.norm([0.25, -1.0, -0.35])
        self.to_light_cam = np.zeros(3)
        self.n_static = 0
        self.n = 0
        self._rot_wc = np.eye(3)
        self._cam_pos = np.zeros(3)

    def set_static(self, prims: list[tuple[Primitive, int]]) -> None:
        self.n_static = pack_primitives(prims, self.world)
        self.n = self.n_static

    def set_dynamic(self, prims: list[tuple[Primitive, int]]) -> None:
        self.n = self.n_static + pack_primitives(prims, self.world[self.n_static:])

    def render(self, rot_cw: np.ndarray, t_cw: np.ndarray, rot_wc: np.ndarray, cam_pos: np.ndarray) -> None:
        """Fill ``zbuf`` (z in metres, inf = nothing), ``idbuf`` and ``color`` for the
        camera pose x_cam = rot_cw x_world + t_cw (rot_wc = rot_cw^T, cam_pos its centre),
        and the visibility statistics ``stats``."""
        self.begin(rot_cw, t_cw, rot_wc, cam_pos)
        self.render_region(0, 0, self.width, self.height, RC_ALL)

    # ---- region rendering (``SimWorld`` render mode "roi"): ``begin`` once per frame, then
    # any number of ``render_region`` calls; a pixel's result does not depend on the regions

    def begin(self, rot_cw: np.ndarray, t_cw: np.ndarray, rot_wc: np.ndarray, cam_pos: np.ndarray) -> None:
        """Set the frame's pose: light direction, primitives in the camera frame and their
        screen rectangles (``cam``, ``rects``); no pixel is touched."""
        self.to_light_cam[:] = rot_cw @ self.to_light_world
        self._rot_wc = rot_wc
        self._cam_pos = cam_pos
        to_camera_kernel(self.world, self.n, rot_cw, t_cw, self.fx, self.fy, self.cx, self.cy,
                         self.width, self.height, self.cam, self.rects)

    def render_region(self, x0: int, y0: int, x1: int, y1: int, flags: int) -> None:
        """Background planes and primitives over the pixels x0 <= u < x1, y0 <= v < y1 of
        the pose set by ``begin`` (``flags``: ``RC_*``; without ``RC_COLOR`` the colour
        buffer is left untouched, without ``RC_STATS`` no statistics pass)."""
        color = (flags & RC_COLOR) != 0
        background_kernel(self._rot_wc, self._cam_pos, self.fx, self.fy, self.cx, self.cy, self.env, self.env_bgr,
                          self.zbuf, self.idbuf, self.color, int(x0), int(y0), int(x1), int(y1), color)
        raycast_kernel(self.cam, self.rects, self.n, self.fx, self.fy, self.cx, self.cy,
                       self.to_light_cam, self.ambient, self.zbuf, self.idbuf, self.color, self.maskbuf, self.stats,
                       int(x0), int(y0), int(x1), int(y1), int(flags))

    def stats_pass(self) -> None:
        """The visibility statistics of the objects (``stats``) from the pixels cast with
        ``RC_MASK`` since the last pass (every pixel of the objects' rectangles must have
        been); clears the mask."""
        raycast_kernel(self.cam, self.rects, self.n, self.fx, self.fy, self.cx, self.cy,
                       self.to_light_cam, self.ambient, self.zbuf, self.idbuf, self.color, self.maskbuf, self.stats,
                       0, 0, 0, 0, RC_STATS)

    def rect_of(self, ids: np.ndarray | None = None, emissive: bool = False) -> tuple[int, int, int, int] | None:
        """Union of the screen rectangles (``begin``) of the primitives whose id is in
        ``ids`` (or, with ``emissive``, of the emissive ones): (u0, v0, u1, v1), u1 / v1
        exclusive; None when none is on screen."""
        n = self.n
        if emissive:
            sel = self.cam[:n, K_EMIT] > 0.5
        else:
            sel = np.isin(self.cam[:n, K_ID], ids)
        r = self.rects[:n][sel]
        r = r[(r[:, 2] > r[:, 0]) & (r[:, 3] > r[:, 1])]
        if len(r) == 0:
            return None
        return int(r[:, 0].min()), int(r[:, 1].min()), int(r[:, 2].max()), int(r[:, 3].max())
