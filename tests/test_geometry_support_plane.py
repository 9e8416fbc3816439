"""Support-plane kernels (rt.geometry.support_plane) and the hidden-depth completion
against their numpy references, and on constructed clouds with a known answer."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from rt.geometry.object_shape import complete_hidden_depth, complete_hidden_depth_np
from rt.geometry.plane_box import (
    TAIL,
    _extents,
    object_shape_on_plane,
    object_shape_on_plane_np,
    run_filter,
    run_filter_np,
)
from rt.geometry.support_plane import (
    above_plane,
    above_plane_np,
    fit_support_plane,
    fit_support_plane_np,
    split_gap,
    split_gap_np,
)


@numba.njit(cache=False)
def _extents_py(points, n, step, ox, oy, oz, ax, ay, az, lo, hi, scratch, tails, out):  # noqa: ANN001, ANN202
    _extents(points, n, step, ox, oy, oz, ax, ay, az, lo, hi, scratch, tails, out)  # the helper has no Python entry point

K = np.array([385.0, 385.0, 320.0, 240.0])
PITCH = 0.6


def _rot() -> np.ndarray:
    c, s = np.cos(PITCH), np.sin(PITCH)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])  # p_cam = R p_world


def _table_scene(seed: int, n_table: int = 900, noise: float = 0.0015) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Camera-frame cloud, row-major-ish: a table 0.45 m below the camera (world y down)
    and a 6 x 20 x 6 cm box standing on it; returns (points, box pixels, true plane)."""
    rng = np.random.default_rng(seed)
    R = _rot()
    table = np.stack([rng.uniform(-0.12, 0.12, n_table), np.full(n_table, 0.45), rng.uniform(0.5, 0.75, n_table)], 1)
    m = 700
    face = np.stack([rng.uniform(-0.03, 0.03, m), rng.uniform(0.25, 0.45, m), np.full(m, 0.57)], 1)  # front face
    top = np.stack([rng.uniform(-0.03, 0.03, 150), np.full(150, 0.25), rng.uniform(0.57, 0.63, 150)], 1)
    keep = ~((np.abs(table[:, 0]) < 0.03) & (table[:, 2] > 0.57) & (table[:, 2] < 0.63))
    pts_w = np.concatenate([table[keep], face, top])
    pts = pts_w @ R.T
    pts += noise * rng.standard_normal(pts.shape) * pts[:, 2:3]
    order = np.lexsort((pts[:, 0] / pts[:, 2], np.round(pts[:, 1] / pts[:, 2] * 385)))  # image rows, then columns
    pts = np.ascontiguousarray(pts[order])
    u = K[0] * pts[:, 0] / pts[:, 2] + K[2]
    v = K[1] * pts[:, 1] / pts[:, 2] + K[3]
    box = np.array([u.min(), v.min(), u.max() + 1, v.max() + 1, 0.2])
    n_true = R @ np.array([0.0, -1.0, 0.0])
    plane = np.array([*n_true, -(n_true @ (R @ np.array([0.0, 0.45, 0.0])))])
    return pts, box, plane


ARGS = dict(tol=0.005, n_hyp=100, sample_radius=0.05, max_tries=32, score_points=256, behind_weight=2.0,
            refine=2, seed=12345)


def _fit(pts: np.ndarray, box: np.ndarray, **kw) -> tuple[np.ndarray, np.ndarray, int]:
    a = {**ARGS, **kw}
    plane = np.zeros(4)
    stats = np.zeros(2, np.int64)
    inl = fit_support_plane(pts, len(pts), a["tol"], a["n_hyp"], a["sample_radius"], a["max_tries"], K, box,
                            a["score_points"], a["behind_weight"], a["refine"], a["seed"], plane, stats,
                            np.zeros((3, 3)), np.zeros((3, 3)))
    return plane, stats, inl


@pytest.mark.parametrize("seed", range(5))
def test_fit_support_plane_matches_reference_and_finds_the_table(seed: int) -> None:
    pts, box, truth = _table_scene(seed)
    plane, stats, inl = _fit(pts, box)
    a = ARGS
    want, w_inl, w_beh = fit_support_plane_np(pts, len(pts), a["tol"], a["n_hyp"], a["sample_radius"], a["max_tries"],
                                              K, box, a["score_points"], a["behind_weight"], a["refine"], a["seed"])
    np.testing.assert_allclose(plane, want, atol=1e-9)
    assert (inl, stats[0], stats[1]) == (w_inl, w_inl, w_beh)
    assert np.degrees(np.arccos(min(1.0, plane[:3] @ truth[:3]))) < 1.5  # the table, not the box face
    assert abs(plane[3] - truth[3]) < 0.005
    assert plane[3] > 0  # oriented toward the camera
    assert stats[1] < 0.05 * stats[0]


def test_fit_support_plane_is_deterministic_and_handles_degenerate_input() -> None:
    pts, box, _ = _table_scene(0)
    p1, s1, _ = _fit(pts, box)
    p2, s2, _ = _fit(pts.copy(), box)
    assert np.array_equal(p1, p2) and np.array_equal(s1, s2)
    assert _fit(pts[:2], box)[2] == 0
    same = np.repeat(pts[:1], 50, axis=0)  # all triples degenerate
    plane, stats, inl = _fit(same, box)
    assert inl == 0 and not plane.any()


def test_behind_penalty_prefers_the_support_over_a_larger_face() -> None:
    """The box's front face holds more points than the visible table, but the table
    continues behind it: only the table plane has (almost) nothing behind it."""
    pts, box, truth = _table_scene(3, n_table=500)
    plane, stats, _ = _fit(pts, box)
    assert np.degrees(np.arccos(min(1.0, plane[:3] @ truth[:3]))) < 1.5
    plane0, _, _ = _fit(pts, box, behind_weight=0.0, refine=0)  # without the penalty: the face wins
    assert np.degrees(np.arccos(min(1.0, abs(plane0[:3] @ truth[:3])))) > 20


@pytest.mark.parametrize("seed", range(4))
def test_above_plane_split_gap_run_filter_match_references(seed: int) -> None:
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(500, 3)) * 0.05 + [0, 0, 0.6]
    plane = np.array([0.0, -0.8, -0.6, 0.45])
    plane[:3] /= np.linalg.norm(plane[:3])
    out = np.zeros_like(pts)
    m = above_plane(pts, len(pts), plane, 0.004, out)
    np.testing.assert_array_equal(out[:m], above_plane_np(pts, len(pts), plane, 0.004))
    labels = (pts[:, 0] > 0.01).astype(np.int64)
    cents = np.stack([pts[labels == 0].mean(0), pts[labels == 1].mean(0)])
    assert split_gap(pts, len(pts), labels, cents) == pytest.approx(split_gap_np(pts, len(pts), labels, cents), abs=1e-12)
    for radius, run in [(0.02, 1), (0.05, 2), (0.08, 3), (0.1, 5)]:
        m = run_filter(pts, len(pts), radius, run, out)
        np.testing.assert_array_equal(out[:m], run_filter_np(pts, len(pts), radius, run))
    m = run_filter(pts.copy(), 400, 0.05, 3, pts)  # in place
    assert m <= 400


def test_split_gap_measures_the_empty_slab() -> None:
    a = np.stack([np.linspace(0, 0.1, 50), np.zeros(50), np.ones(50)], 1)
    b = a + [0.14, 0, 0]  # 4 cm gap along x
    pts = np.concatenate([a, b])
    labels = np.r_[np.zeros(50, np.int64), np.ones(50, np.int64)]
    cents = np.stack([a.mean(0), b.mean(0)])
    assert split_gap(pts, 100, labels, cents) == pytest.approx(0.04 + 0.1 / 49 * 0, abs=1e-9)
    assert split_gap(pts, 100, np.zeros(100, np.int64), cents) == -np.inf
    assert split_gap(pts, 100, labels, np.zeros((2, 3))) == -np.inf


def test_run_filter_drops_isolated_points() -> None:
    row = np.stack([np.linspace(0, 0.05, 20), np.zeros(20), np.full(20, 0.6)], 1)
    lone = np.array([[0.3, 0.0, 0.6], [0.5, 0.1, 0.6]])
    pts = np.concatenate([row[:10], lone[:1], row[10:], lone[1:]])
    out = np.zeros_like(pts)
    m = run_filter(pts, len(pts), 0.01, 3, out)
    np.testing.assert_array_equal(out[:m], row)


@pytest.mark.parametrize("seed", range(6))
def test_extents_tails_equal_percentiles(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 3000))
    pts = rng.normal(size=(n, 3))
    a = rng.normal(size=3)
    a /= np.linalg.norm(a)
    o = rng.normal(size=3)
    out = np.zeros(2)
    for lo, hi, step in [(0.5, 99.5, 1), (2.0, 98.0, 1), (0.0, 100.0, 3), (10.0, 90.0, 2), (40.0, 60.0, 1)]:
        _extents_py(pts, n, step, o[0], o[1], o[2], a[0], a[1], a[2], lo, hi, np.zeros(n), np.zeros((2, TAIL)), out)
        s = (pts[::step] - o) @ a
        np.testing.assert_allclose(out, np.percentile(s, [lo, hi]), atol=1e-12)


def _cylinder_cloud(seed: int, r: float = 0.035, h: float = 0.22) -> tuple[np.ndarray, np.ndarray]:
    """Visible surface of an upright cylinder at world (0.1, ., 0.65) on the table."""
    rng = np.random.default_rng(seed)
    R = _rot()
    ang = rng.uniform(np.pi, 2 * np.pi, 800)  # the half facing the camera (-z)
    side = np.stack([0.1 + r * np.cos(ang), 0.45 - rng.uniform(0, h, 800), 0.65 + r * np.sin(ang)], 1)
    rr, aa = r * np.sqrt(rng.uniform(0, 1, 200)), rng.uniform(0, 2 * np.pi, 200)
    top = np.stack([0.1 + rr * np.cos(aa), np.full(200, 0.45 - h), 0.65 + rr * np.sin(aa)], 1)
    pts = np.concatenate([side, top]) @ R.T
    n = R @ np.array([0.0, -1.0, 0.0])
    return np.ascontiguousarray(pts), np.array([*n, -(n @ (R @ np.array([0.0, 0.45, 0.0])))])


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("complete", [False, True])
def test_object_shape_on_plane_matches_reference(seed: int, complete: bool) -> None:
    pts, plane = _cylinder_cloud(seed)
    if seed % 2:
        pts = pts[::3].copy()
    pos, size, axes = np.zeros(3), np.zeros(3), np.zeros((3, 3))
    hidden = object_shape_on_plane(pts, len(pts), plane, 2.0, 98.0, 0.5, 99.5, 0.02, 6, 3, 1024, complete,
                                   np.zeros(len(pts)), np.zeros((2, TAIL)), np.zeros(2), pos, size, axes)
    w_pos, w_size, w_axes, w_hidden = object_shape_on_plane_np(pts, len(pts), plane, 2.0, 98.0, 0.5, 99.5, 0.02, 6, 3,
                                                               1024, complete)
    np.testing.assert_allclose(pos, w_pos, atol=1e-9)
    np.testing.assert_allclose(size, w_size, atol=1e-9)
    np.testing.assert_allclose(axes, w_axes, atol=1e-9)
    assert hidden == pytest.approx(w_hidden, abs=1e-9)
    np.testing.assert_allclose(axes @ axes.T, np.eye(3), atol=1e-9)
    # full height from the plane although the cloud is only the visible surface
    assert size[0] == pytest.approx(0.22 * 0.96, abs=0.01)
    centre = _rot() @ np.array([0.1, 0.45 - 0.11, 0.65])
    assert np.linalg.norm(pos - centre) < 0.012
    empty = object_shape_on_plane(pts, 0, plane, 2.0, 98.0, 0.5, 99.5, 0.02, 6, 3, 1024, complete,
                                  np.zeros(1), np.zeros((2, TAIL)), np.zeros(2), pos, size, axes)
    assert empty == -1.0 and not size.any()


def test_object_shape_on_plane_square_footprint_is_axis_aligned() -> None:
    """Minimum-area footprint: a 3 x 3 cm square footprint is not measured along its
    diagonal whatever the PCA axes say."""
    rng = np.random.default_rng(0)
    R = _rot()
    theta = np.radians(30.0)
    c, s = np.cos(theta), np.sin(theta)
    local = np.stack([rng.uniform(-0.015, 0.015, 600), rng.uniform(0.0, 0.05, 600), rng.uniform(-0.015, 0.015, 600)], 1)
    world = np.stack([c * local[:, 0] - s * local[:, 2], 0.45 - local[:, 1], 0.6 + s * local[:, 0] + c * local[:, 2]], 1)
    pts = np.ascontiguousarray(world @ R.T)
    n = R @ np.array([0.0, -1.0, 0.0])
    plane = np.array([*n, -(n @ (R @ np.array([0.0, 0.45, 0.0])))])
    pos, size, axes = np.zeros(3), np.zeros(3), np.zeros((3, 3))
    object_shape_on_plane(pts, len(pts), plane, 0.0, 100.0, 0.0, 100.0, 0.02, 6, 3, 1024, False,
                          np.zeros(len(pts)), np.zeros((2, TAIL)), np.zeros(2), pos, size, axes)
    np.testing.assert_allclose(np.sort(size), [0.03, 0.03, 0.05], atol=0.0015)


@pytest.mark.parametrize("seed", range(5))
def test_complete_hidden_depth_matches_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    axes = q.T.copy()
    size = np.sort(rng.uniform(0.01, 0.2, 3))[::-1].copy()
    pos = rng.normal(size=3) * 0.1 + [0, 0, 0.7]
    w_pos, w_size, w_hidden = complete_hidden_depth_np(pos, size, axes, 0.25)
    hidden = complete_hidden_depth(pos, size, axes, 0.25)
    np.testing.assert_allclose(pos, w_pos, atol=1e-12)
    np.testing.assert_allclose(size, w_size, atol=1e-12)
    assert hidden == pytest.approx(w_hidden, abs=1e-12)


def test_complete_hidden_depth_pushes_the_centre_away_from_the_camera() -> None:
    axes = np.eye(3)  # rows: x, y, z (z = along the ray)
    pos = np.array([0.0, 0.0, 0.6])
    size = np.array([0.2, 0.07, 0.035])  # a bottle seen from the side: front half visible
    hidden = complete_hidden_depth(pos, size, axes, 0.25)
    assert hidden == pytest.approx(0.035)
    np.testing.assert_allclose(pos, [0.0, 0.0, 0.6175])
    np.testing.assert_allclose(size, [0.2, 0.07, 0.07])
    assert complete_hidden_depth(pos, size, axes, 0.25) == 0.0  # already complete
    flat = np.array([0.2, 0.07, 0.01])  # a card seen face-on: no convex body in view
    assert complete_hidden_depth(pos, flat, axes, 0.25) == 0.0 and flat[2] == 0.01
