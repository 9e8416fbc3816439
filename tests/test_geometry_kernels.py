"""Each numba geometry kernel against its plain numpy reference."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from rt.geometry.deproject import (
    deproject_box,
    deproject_box_np,
    deproject_pixel,
    deproject_pixel_np,
    robust_depth,
    robust_depth_np,
)
from rt.geometry.depth_window import depth_window, depth_window_np, window_half_depth
from rt.geometry.kmeans import kmeans2, kmeans2_np, select_label
from rt.geometry.marker import largest_blob, largest_blob_np, marker_mask, marker_mask_np
from rt.geometry.object_shape import _percentile, _select, object_shape, object_shape_np


@numba.njit(cache=False)
def _select_py(a: np.ndarray, n: int, k: int) -> float:  # the helpers have no Python entry point
    return _select(a, n, k)


@numba.njit(cache=False)
def _percentile_py(a: np.ndarray, n: int, q: float) -> float:
    return _percentile(a, n, q)


K = np.array([385.0, 384.0, 321.5, 239.25])


def _depth(seed: int, h: int = 120, w: int = 160, dtype=np.uint16) -> np.ndarray:
    rng = np.random.default_rng(seed)
    d = rng.integers(300, 3000, size=(h, w)).astype(dtype)
    d[rng.random((h, w)) < 0.2] = 0
    return d


def test_deproject_pixel_matches_reference_and_eq1() -> None:
    out = np.zeros(3)
    for u, v, z in [(0.0, 0.0, 1.0), (321.5, 239.25, 0.7), (600.3, 10.0, 2.5)]:
        deproject_pixel(u, v, z, K, out)
        np.testing.assert_allclose(out, deproject_pixel_np(u, v, z, K), rtol=1e-15)
        # eq. 1, and projecting back gives the pixel
        assert out[2] == z
        assert K[0] * out[0] / out[2] + K[2] == pytest.approx(u)
        assert K[1] * out[1] / out[2] + K[3] == pytest.approx(v)


@pytest.mark.parametrize("seed", range(6))
def test_robust_depth_matches_reference(seed: int) -> None:
    d = _depth(seed)
    rng = np.random.default_rng(100 + seed)
    scratch = np.zeros(256)
    for _ in range(40):
        u, v = rng.uniform(-5, 165), rng.uniform(-5, 125)
        radius, step = int(rng.integers(0, 8)), int(rng.integers(1, 3))
        args = (d, 0.001, u, v, radius, step, 0.5, 2.5, 0.3, 3)
        got = robust_depth(*args, scratch)
        want = robust_depth_np(*args)
        if np.isnan(want):
            assert np.isnan(got)
        else:
            assert got == pytest.approx(want, rel=1e-12)


def test_robust_depth_rejects_zeros_and_outliers() -> None:
    d = np.zeros((20, 20), np.uint16)
    d[5:16, 5:16] = 800
    d[10, 10] = 0  # hole at the centre
    d[9, 9] = 3000  # outlier
    d[11, 11] = 100  # near outlier (below min)
    d[8, 12] = 830  # inside the outlier band: kept, but the median stays 800
    z = robust_depth(d, 0.001, 10.0, 10.0, 2, 1, 0.2, 4.0, 0.05, 3, np.zeros(64))
    assert z == pytest.approx(0.8)
    assert np.isnan(robust_depth(np.zeros((20, 20), np.uint16), 0.001, 10.0, 10.0, 2, 1, 0.2, 4.0, 0.05, 3, np.zeros(64)))


@pytest.mark.parametrize("dtype,scale", [(np.uint16, 0.001), (np.float32, 1.0), (np.float64, 1.0)])
@pytest.mark.parametrize("stride", [1, 2, 5])
def test_deproject_box_matches_reference(dtype, scale, stride) -> None:
    d = _depth(7)
    if dtype != np.uint16:
        d = (d.astype(np.float64) * 0.001).astype(dtype)
    out = np.zeros((5000, 3))
    for box in [(10, 20, 90, 100), (-5, -5, 30, 40), (150, 100, 200, 200), (0, 0, 160, 120)]:
        n = deproject_box(d, scale, K, *box, stride, 0.4, 2.5, out)
        want = deproject_box_np(d, scale, K, *box, stride, 0.4, 2.5, 5000)
        assert n == len(want)
        np.testing.assert_allclose(out[:n], want, rtol=1e-12)


def test_deproject_box_stops_at_capacity() -> None:
    d = np.full((50, 50), 1000, np.uint16)
    out = np.zeros((100, 3))
    n = deproject_box(d, 0.001, K, 0, 0, 50, 50, 1, 0.1, 4.0, out)
    assert n == 100
    np.testing.assert_allclose(out, deproject_box_np(d, 0.001, K, 0, 0, 50, 50, 1, 0.1, 4.0, 100))


def test_depth_window_matches_reference_in_place() -> None:
    rng = np.random.default_rng(3)
    p = rng.uniform(-1, 1, size=(3000, 3))
    p[:, 2] = rng.uniform(0.3, 2.0, 3000)
    want = depth_window_np(p, 2500, 0.9, 0.2)
    buf = p.copy()
    m = depth_window(buf, 2500, 0.9, 0.2, buf)
    assert m == len(want) > 0
    np.testing.assert_array_equal(buf[:m], want)
    # definition: window = factor x width, centred: half depth = width for factor 2
    assert window_half_depth(77.0, 0.5, 385.0) == pytest.approx(77.0 * 0.5 / 385.0)


@pytest.mark.parametrize("seed", range(5))
def test_kmeans2_matches_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    a = rng.normal([0.0, 0.0, 0.6], 0.02, size=(400, 3))
    b = rng.normal([0.1, 0.05, 0.7], 0.025, size=(700, 3))
    perm = rng.permutation(1100)
    p = np.concatenate([a, b])[perm]
    is_a = perm < 400
    ref = np.array([0.0, 0.0, 0.6])
    labels = np.zeros(1100, np.int64)
    cents = np.zeros((2, 3))
    counts = np.zeros(2, np.int64)
    obj = kmeans2(p, 1100, ref, 10, labels, cents, counts)
    l_np, c_np, obj_np = kmeans2_np(p, 1100, ref, 10)
    assert obj == obj_np
    np.testing.assert_array_equal(labels, l_np)
    np.testing.assert_allclose(cents, c_np, rtol=1e-10)
    assert counts.sum() == 1100
    # it separates the two blobs: the object cluster is blob a
    assert ((labels == obj) == is_a).mean() > 0.97
    out = np.zeros((1100, 3))
    m = select_label(p, 1100, labels, obj, out)
    np.testing.assert_array_equal(out[:m], p[labels == obj])


def test_kmeans2_empty_and_single() -> None:
    labels = np.zeros(4, np.int64)
    cents = np.zeros((2, 3))
    counts = np.zeros(2, np.int64)
    assert kmeans2(np.zeros((4, 3)), 0, np.zeros(3), 5, labels, cents, counts) == -1
    p = np.array([[0.0, 0.0, 1.0]])
    assert kmeans2(p, 1, np.zeros(3), 5, labels, cents, counts) == kmeans2_np(p, 1, np.zeros(3), 5)[2]


def test_select_and_percentile_match_numpy() -> None:
    rng = np.random.default_rng(11)
    for n in [1, 2, 3, 10, 101, 1000]:
        x = rng.normal(size=n)
        x[: n // 3] = np.round(x[: n // 3], 1)  # ties
        for k in {0, n // 2, n - 1}:
            assert _select_py(x.copy(), n, k) == np.sort(x)[k]
        for q in [0.0, 2.0, 50.0, 97.5, 100.0]:
            assert _percentile_py(x.copy(), n, q) == pytest.approx(np.percentile(x, q), rel=1e-12, abs=1e-15)


@pytest.mark.parametrize("seed", range(5))
def test_object_shape_matches_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 2000
    p = rng.uniform(-0.5, 0.5, size=(n, 3)) * [0.12, 0.06, 0.02]
    rot, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    p = p @ rot.T + [0.05, -0.1, 0.8]
    pos, size, axes = np.zeros(3), np.zeros(3), np.zeros((3, 3))
    got = object_shape(p, n, 2.0, 98.0, np.zeros(n), np.zeros((3, 3)), pos, size, axes)
    assert got == n
    p_np, s_np, a_np = object_shape_np(p, n, 2.0, 98.0)
    np.testing.assert_allclose(pos, p_np, atol=1e-12)
    np.testing.assert_allclose(size, s_np, rtol=1e-9)
    np.testing.assert_allclose(axes, a_np, atol=1e-9)
    # and it measures the box: 96 % of a uniform side
    np.testing.assert_allclose(size, 0.96 * np.array([0.12, 0.06, 0.02]), rtol=0.05)
    np.testing.assert_allclose(pos, [0.05, -0.1, 0.8], atol=2e-3)
    np.testing.assert_allclose(np.abs(axes @ rot), np.eye(3), atol=0.05)


def test_object_shape_empty_zeroes_outputs() -> None:
    pos, size, axes = np.ones(3), np.ones(3), np.ones((3, 3))
    assert object_shape(np.zeros((4, 3)), 0, 2.0, 98.0, np.zeros(4), np.zeros((3, 3)), pos, size, axes) == 0
    assert not pos.any() and not size.any() and not axes.any()


def _marker_image(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = rng.integers(0, 256, size=(120, 160, 3), dtype=np.uint8)
    img[rng.random((120, 160)) < 0.5] //= 3  # darker half: fewer random whites
    for _ in range(5):
        r, c, s = rng.integers(5, 110), rng.integers(5, 150), rng.integers(2, 9)
        img[r : r + s, c : c + s + 1] = rng.integers(215, 256, size=3)
    # a ring, a diagonal line (8-connectivity) and a near-white tinted patch (rejected)
    img[60:70, 60:70] = 240
    img[62:68, 62:68] = 0
    for i in range(12):
        img[100 - i, 100 + i] = 250
    img[10:20, 10:20] = (250, 250, 150)
    return img


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("roi", [(0, 0, 160, 120), (30, 20, 130, 110), (55, 55, 75, 75)])
def test_marker_mask_and_blob_match_reference(seed: int, roi) -> None:
    img = _marker_image(seed)
    x0, y0, x1, y1 = roi
    mask = np.full((120, 160), 7, np.uint8)
    count = marker_mask(img, x0, y0, x1, y1, 200, 40, mask)
    want = marker_mask_np(img, x0, y0, x1, y1, 200, 40)
    np.testing.assert_array_equal(mask[y0:y1, x0:x1], want)
    assert count == want.sum()
    assert (mask[:y0] == 7).all() and (mask[y1:] == 7).all()  # outside the ROI: untouched
    labels = np.zeros((120, 160), np.int32)
    nl = (160 // 2 + 1) * (120 // 2 + 1) + 1
    parent = np.zeros(nl, np.int32)
    stats = np.zeros((nl, 3))
    uv = np.zeros(2)
    for min_area, max_area in [(1, 10**6), (5, 60), (30, 10**6)]:
        area = largest_blob(mask, x0, y0, x1, y1, min_area, max_area, labels, parent, stats, uv)
        a_np, u_np, v_np = largest_blob_np(want, x0, y0, min_area, max_area)
        assert area == a_np
        if area:
            assert uv[0] == pytest.approx(u_np) and uv[1] == pytest.approx(v_np)


def test_blob_uses_8_connectivity() -> None:
    mask = np.zeros((10, 10), np.uint8)
    for i in range(6):
        mask[i, i] = 1  # one diagonal line of 6 pixels
    mask[8, 0:4] = 1  # a straight line of 4
    labels = np.zeros((10, 10), np.int32)
    parent = np.zeros(40, np.int32)
    stats = np.zeros((40, 3))
    uv = np.zeros(2)
    assert largest_blob(mask, 0, 0, 10, 10, 1, 100, labels, parent, stats, uv) == 6
    assert tuple(uv) == (2.5, 2.5)


def test_pixel_deprojector_wrist_point() -> None:
    from rt.camera.base import Intrinsics
    from rt.geometry.deproject import PixelDeprojector

    intr = Intrinsics(160, 120, K[0], K[1], K[2], K[3], depth_scale=0.001)
    d = _depth(9)
    dp = PixelDeprojector(radius_px=3, max_depth_m=4.0)
    for u, v in [(10.2, 20.7), (80.0, 60.0), (159.0, 0.0)]:
        z = robust_depth_np(d, 0.001, u, v, 3, 1, 0.1, 4.0, 0.03, 3)
        got = dp.point(d, intr, u, v)
        if np.isnan(z):
            assert got is None
        else:
            np.testing.assert_allclose(got, deproject_pixel_np(u, v, z, K), rtol=1e-12)
    assert dp.point(np.zeros((120, 160), np.uint16), intr, 50.0, 50.0) is None
    flat = np.full((120, 160), 0.75, np.float32)  # metres
    np.testing.assert_allclose(dp.point(flat, intr, 80.0, 60.0), deproject_pixel_np(80.0, 60.0, 0.75, K), rtol=1e-6)
