"""Model of the head-mounted Intel RealSense D455 (colour-aligned RGB-D).

Intrinsics (colour stream, depth aligned to colour, no distortion):

- The D455 colour imager (OV9782, 1280x800) has a 90 x 65 deg field of view
  (Intel D400 series datasheet, doc. 337029, D455 section), i.e. fx = 640 / tan(45 deg)
  = 640 px at 1280x800. The 640x480 mode is the 4:3 centre crop (1067x800) scaled by
  0.6 -> fx = fy = 384 px; 848x480 is the 16:9 crop (1280x720) scaled by 0.6625 ->
  fx = fy = 424 px. Factory calibrations of real units report fx = fy ~ 382-390 px at
  640x480 (e.g. the values printed by ``rs-enumerate-devices -c``); we use 385.0 and
  425.0 and the image centre as principal point.
- Depth scale 0.001 m per unit (the D400 default).

Depth error: sigma_z = k z^2 with k = 0.005 1/m, i.e. 2 % at 4 m, the datasheet's
"< 2 % at 4 m" D455 depth accuracy figure (at 0.6 m: 1.8 mm; at 1 m: 5 mm). Intel's
stereo RMS formula (depth tuning white paper) RMS = z^2 * subpixel / (f * baseline),
with subpixel 0.08, f = 640 px, baseline 95 mm, gives k = 0.0013 1/m (the "good
texture" case): ours is the conservative datasheet bound.

Valid range: min-Z ~0.52 m at 1280 width (datasheet) scales with the horizontal
resolution -> 0.26 m at 640, 0.35 m at 848; max 6 m. Outside: depth 0 (invalid).

Dropped pixels (depth 0): a base rate everywhere, a high rate on depth
discontinuities (stereo occlusion / edge fattening) and a rate on a border band.
Dropped frames: each frame index is dropped with a small probability (seeded).
All noise is deterministic given the seed and the frame index.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rt.camera.base import Intrinsics
from rt.geometry.vectors import cross3
from rt.jit import helper, kernel

D455_FX_640 = 385.0
D455_FX_848 = 425.0
DEPTH_SCALE_M = 0.001
DEPTH_K_PER_M = 0.005
MAX_Z_M = 6.0
NOISE_TABLE = 1 << 21
DROP_MEMO = 512  # frame_draw memo: frame indices held (the camera asks about the last few)


def d455_intrinsics(width: int = 640, height: int = 480) -> Intrinsics:
    """Colour intrinsics of the modelled D455 at 640x480 or 848x480."""
    if (width, height) == (640, 480):
        f = D455_FX_640
    elif (width, height) == (848, 480):
        f = D455_FX_848
    else:
        raise ValueError(f"D455 model supports 640x480 and 848x480, got {width}x{height}")
    return Intrinsics(width, height, f, f, (width - 1) / 2.0, (height - 1) / 2.0, DEPTH_SCALE_M)


@dataclass(frozen=True)
class SensorModel:
    """Noise parameters (defaults documented above and in docs/sim.md)."""

    depth_k_per_m: float = DEPTH_K_PER_M
    min_z_m: float = 0.26
    max_z_m: float = MAX_Z_M
    drop_base: float = 0.003  # everywhere
    drop_edge: float = 0.35  # pixels next to a depth step
    edge_step_rel: float = 0.04  # a neighbour differing by > 4 % of z is a depth step
    drop_border: float = 0.15  # within border_px of the image edge
    border_px: int = 6
    color_sigma: float = 2.0  # colour noise (grey levels, 1 sigma)
    frame_drop_p: float = 0.01  # probability a frame index is dropped

    @staticmethod
    def for_width(width: int, **kw: float) -> SensorModel:
        return SensorModel(min_z_m=0.52 * width / 1280.0, **kw)


class NoiseTables:
    """Seeded tables of N(0, 1) and U(0, 1) values; a frame uses them at a per-frame
    offset (so no random-number state is shared with other code)."""

    def __init__(self, seed: int) -> None:
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), 455]))
        self.gauss = rng.standard_normal(NOISE_TABLE).astype(np.float32)
        self.unif = rng.random(NOISE_TABLE).astype(np.float32)
        self.seed = int(seed)
        self._color: dict[float, np.ndarray] = {}
        # frame_draw's memo: a preallocated table by frame index modulo DROP_MEMO (a session
        # of hours asks about ever new frames; a dict of them grew and was cleared in saw teeth)
        # (one (index, draw) tuple a slot, replaced whole: the camera thread and the loop both ask)
        self._drop: list[tuple[int, float]] = [(-1, 0.0)] * DROP_MEMO

    def color_noise(self, sigma: float) -> np.ndarray:
        """int16 table round(sigma * N(0, 1)) for the colour noise (cached per sigma)."""
        key = float(sigma)
        if key not in self._color:
            self._color[key] = np.floor(key * self.gauss.astype(np.float64) + 0.5).astype(np.int16)
        return self._color[key]

    def offsets(self, frame_index: int) -> np.ndarray:
        """Three table offsets (depth noise, drop test, colour noise) for one frame."""
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, 4550, int(frame_index)]))
        return rng.integers(0, NOISE_TABLE, size=3).astype(np.int64)

    def frame_dropped(self, frame_index: int, p: float) -> bool:
        return self.frame_draw(frame_index) < p

    def frame_draw(self, frame_index: int) -> float:
        """U(0, 1) draw of frame ``frame_index`` for the drop test (memoised in a fixed table:
        the camera and its schedule ask several times per frame, about frames close together)."""
        k = int(frame_index)
        slot = k % DROP_MEMO
        entry = self._drop[slot]
        if entry[0] != k:
            entry = (k, float(np.random.default_rng(np.random.SeedSequence([self.seed, 4551, k])).random()))
            self._drop[slot] = entry
        return entry[1]


def table_starts(offs: np.ndarray, n_pix: int, table_len: int = NOISE_TABLE) -> np.ndarray:
    """Per-frame start indices into the noise tables: depth noise, drop test (n_pix
    values each) and colour noise (3 n_pix values), so every read is contiguous."""
    return np.array([offs[0] % (table_len - n_pix), offs[1] % (table_len - n_pix), offs[2] % (table_len - 3 * n_pix)],
                    dtype=np.int64)


@kernel
def sensor_kernel(zbuf, depth_out, color, gauss, unif, cnoise, starts, k, min_z, max_z, depth_scale,
                  p_base, p_edge, edge_rel, p_border, border_px, add_color,
                  x0=0, y0=0, x1=-1, y1=-1, step=1, full_w=-1, full_h=-1):  # pragma: no cover - numba
    """zbuf (float32 z, inf = no return) -> uint16 depth with noise and drops; add the
    integer colour noise table ``cnoise`` to ``color`` in place when ``add_color``.
    Pixel p reads gauss[starts[0] + p], unif[starts[1] + p], colour channel value j
    (flat index) cnoise[starts[2] + j] (``table_starts``), so a pixel's output does not
    depend on the region it is computed in. Region: x0 <= u < x1, y0 <= v < y1 (x1 / y1
    = -1: the whole width / height); the depth-step rule reads ``zbuf`` one pixel around
    it, which must hold the frame's z there.

    ``step`` > 1: ``zbuf`` is a coarse grid, its pixel (u, v) the image's pixel (u step,
    v step) of a ``full_w`` x ``full_h`` image (``SimWorld.render_grid``): the noise, drop
    and border rules read that pixel's entries, so a grid pixel equals the full render's
    except where the depth-step rule differs: it reads the grid's neighbours, ``step`` px
    away, against a threshold ``step`` times larger. Colour is not written with ``step`` > 1."""
    h = zbuf.shape[0]
    w = zbuf.shape[1]
    fw = w if full_w < 0 else full_w
    fh = h if full_h < 0 else full_h
    inv_scale = 1.0 / depth_scale
    p_top = max(p_base, max(p_edge, p_border))
    g0 = starts[0]
    u0 = starts[1]
    rx0 = max(x0, 0)
    ry0 = max(y0, 0)
    rx1 = w if x1 < 0 else min(x1, w)
    ry1 = h if y1 < 0 else min(y1, h)
    for v in range(ry0, ry1):
        vf = v * step
        for u in range(rx0, rx1):
            uf = u * step
            pix = vf * fw + uf
            z = zbuf[v, u]
            out = 0
            if z >= min_z and z <= max_z:
                x = unif[u0 + pix]
                keep = x >= p_top
                if not keep and x >= p_base:  # only here do the border / edge rules matter
                    p = p_base
                    if uf < border_px or vf < border_px or uf >= fw - border_px or vf >= fh - border_px:
                        p = max(p, p_border)
                    if x < p_edge and p < p_edge:
                        thr = edge_rel * z * step  # the grid's neighbours are ``step`` px away
                        if (u > 0 and abs(zbuf[v, u - 1] - z) > thr) or (u < w - 1 and abs(zbuf[v, u + 1] - z) > thr) \
                                or (v > 0 and abs(zbuf[v - 1, u] - z) > thr) or (v < h - 1 and abs(zbuf[v + 1, u] - z) > thr):
                            p = p_edge
                    keep = x >= p
                if keep:
                    zn = z + k * z * z * gauss[g0 + pix]
                    q = int(zn * inv_scale + 0.5)
                    if q > 0 and q < 65536:
                        out = q
            depth_out[v, u] = out
    if add_color and step == 1 and rx1 > rx0 and ry1 > ry0:
        flat = color.reshape(-1)
        c0 = starts[2]
        if rx0 == 0 and rx1 == w:  # whole rows: one contiguous span of ``flat``
            _add_color_noise(flat, cnoise, c0, 3 * ry0 * w, 3 * ry1 * w)
        else:
            for v in range(ry0, ry1):  # each row's span of the region is contiguous in ``flat``
                _add_color_noise(flat, cnoise, c0, 3 * (v * w + rx0), 3 * (v * w + rx1))


@helper
def _add_color_noise(flat, cnoise, c0, lo, hi):  # pragma: no cover - numba
    """flat[lo:hi] += cnoise[c0 + lo : c0 + hi], clamped to 0..255 (on 1-D views from 0,
    which the compiler vectorises)."""
    sub = flat[lo:hi]
    cn = cnoise[c0 + lo : c0 + hi]
    for j in range(hi - lo):
        xi = np.int32(sub[j]) + np.int32(cn[j])
        sub[j] = min(max(xi, 0), 255)


def sensor_numpy(zbuf: np.ndarray, color: np.ndarray, gauss: np.ndarray, unif: np.ndarray, starts: np.ndarray,
                 model: SensorModel, depth_scale: float = DEPTH_SCALE_M) -> tuple[np.ndarray, np.ndarray]:
    """Reference of ``sensor_kernel``: returns (depth uint16, noisy colour)."""
    h, w = zbuf.shape
    n = h * w
    z = zbuf.astype(np.float32)
    valid = (z >= model.min_z_m) & (z <= model.max_z_m)
    p = np.full((h, w), model.drop_base, dtype=np.float64)
    border = np.zeros((h, w), bool)
    b = model.border_px
    border[:b, :] = border[-b:, :] = True
    border[:, :b] = border[:, -b:] = True
    p[border] = np.maximum(p[border], model.drop_border)
    thr = model.edge_step_rel * z.astype(np.float64)
    with np.errstate(invalid="ignore"):
        edge = np.zeros((h, w), bool)
        edge[:, 1:] |= np.abs(z[:, :-1] - z[:, 1:]) > thr[:, 1:]
        edge[:, :-1] |= np.abs(z[:, 1:] - z[:, :-1]) > thr[:, :-1]
        edge[1:, :] |= np.abs(z[:-1, :] - z[1:, :]) > thr[1:, :]
        edge[:-1, :] |= np.abs(z[1:, :] - z[:-1, :]) > thr[:-1, :]
    p[edge] = np.maximum(p[edge], model.drop_edge)
    keep = valid & (unif[starts[1] : starts[1] + n].reshape(h, w) >= p)
    with np.errstate(invalid="ignore"):
        z64 = z.astype(np.float64)
        zn = z64 + model.depth_k_per_m * z64**2 * gauss[starts[0] : starts[0] + n].reshape(h, w)
        q = np.floor(zn * (1.0 / depth_scale) + 0.5)
    q = np.where(keep & (q > 0) & (q < 65536), q, 0)
    depth = q.astype(np.uint16)
    col = color.astype(np.int64)
    if model.color_sigma > 0:
        cnoise = np.floor(model.color_sigma * gauss.astype(np.float64) + 0.5).astype(np.int64)
        col = np.clip(col + cnoise[starts[2] : starts[2] + 3 * n].reshape(h, w, 3), 0, 255)
    return depth, col.astype(np.uint8)


# --------------------------------------------------------------------------- head pose


def look_at(cam_pos: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Camera-to-world rotation (columns = camera x, y, z axes in the world) of a
    camera at ``cam_pos`` looking at ``target``, with no roll (world y = down)."""
    z = target - cam_pos
    z = z / np.linalg.norm(z)
    down = np.array([0.0, 1.0, 0.0])
    x = cross3(down, z)
    x = x / np.linalg.norm(x)
    y = cross3(z, x)
    return np.stack([x, y, z], axis=1)


def yaw_pitch_of(direction: np.ndarray) -> tuple[float, float]:
    """(yaw about world y, pitch below horizontal) of a viewing direction (radians)."""
    yaw = math.atan2(direction[0], direction[2])
    pitch = math.atan2(direction[1], math.hypot(direction[0], direction[2]))
    return yaw, pitch


def direction_of(yaw: float, pitch: float) -> np.ndarray:
    return np.array([math.sin(yaw) * math.cos(pitch), math.sin(pitch), math.cos(yaw) * math.cos(pitch)])
