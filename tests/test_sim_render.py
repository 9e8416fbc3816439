"""Renderer kernels vs their numpy references, projection geometry, sensor noise."""

from __future__ import annotations

import numpy as np
import pytest

from rt.sim import render, render_reference
from rt.sim.d455 import (
    NoiseTables,
    SensorModel,
    d455_intrinsics,
    look_at,
    sensor_kernel,
    sensor_numpy,
    table_starts,
)
from rt.sim.objects import Primitive, box, capsule, cylinder, sphere
from rt.sim.scene import CAMERA_POS, REST_GAZE, environment_colors, environment_planes

INTR = d455_intrinsics(640, 480)


def _renderer() -> render.SceneRenderer:
    r = render.SceneRenderer(INTR.width, INTR.height, INTR.fx, INTR.fy, INTR.ppx, INTR.ppy,
                             environment_planes(), np.zeros((3, 3)))
    r.env_bgr[:] = environment_colors(r.to_light_world, r.ambient)
    return r


def _rot(axis: np.ndarray, ang: float) -> np.ndarray:
    a = axis / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(ang) * k + (1 - np.cos(ang)) * k @ k


def _scene() -> list[tuple[Primitive, int]]:
    """Every primitive kind, oriented every which way, on the table (world frame)."""
    rb = box(np.array([0.20, -0.05, 0.55]), (0.04, 0.05, 0.03), (30, 200, 90), _rot(np.array([0.3, 1.0, 0.2]), 0.7))
    return [
        (sphere(np.array([0.0, -0.05, 0.45]), 0.05, (40, 40, 200)), 0),
        (cylinder(np.array([-0.15, 0.0, 0.50]), np.array([-0.15, -0.20, 0.52]), 0.035, (110, 170, 60)), 1),
        (capsule(np.array([0.05, -0.02, 0.30]), np.array([0.25, -0.06, 0.25]), 0.02, (20, 120, 235)), 2),
        (rb, 3),
        (cylinder(np.array([0.10, -0.03, 0.70]), np.array([-0.05, -0.04, 0.72]), 0.03, (150, 60, 140)), 4),
        (Primitive(render.SPHERE, np.array([0.12, -0.09, 0.40]), radius=0.012, color_bgr=(255, 255, 255), emissive=True), 100),
    ]


def _pose() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rot_wc = look_at(CAMERA_POS, REST_GAZE)
    rot_cw = np.ascontiguousarray(rot_wc.T)
    return rot_cw, -(rot_cw @ CAMERA_POS), np.ascontiguousarray(rot_wc), CAMERA_POS.copy()


def test_kernels_equal_numpy_reference_rays() -> None:
    r = _renderer()
    r.set_static(_scene())
    rot_cw, t_cw, rot_wc, pos = _pose()
    r.render(rot_cw, t_cw, rot_wc, pos)
    # transform kernel vs numpy
    np.testing.assert_allclose(r.cam[: r.n], render.to_camera_numpy(r.world, r.n, rot_cw, t_cw), atol=1e-12)
    # rays: random pixels plus every pixel of a few rows through the objects (silhouette edges)
    rng = np.random.default_rng(0)
    pix = np.concatenate([
        np.column_stack([rng.integers(0, 640, 300), rng.integers(0, 480, 300)]),
        np.column_stack([np.arange(640), np.full(640, 250)]),
        np.column_stack([np.arange(640), np.full(640, 300)]),
    ])
    hit = r.idbuf[pix[:, 1], pix[:, 0]]
    assert len(set(hit.tolist()) & {0, 1, 2, 3, 4, 100}) >= 5, "the test rays must hit most primitives"
    init = render_reference.background_numpy(rot_wc, pos, INTR.fx, INTR.fy, INTR.ppx, INTR.ppy, r.env, r.env_bgr, pix)
    z, ids, bgr = render_reference.raycast_rays_numpy(r.cam, r.n, pix, INTR.fx, INTR.fy, INTR.ppx, INTR.ppy,
                                            r.to_light_cam, r.ambient, init)
    zk = r.zbuf[pix[:, 1], pix[:, 0]]
    np.testing.assert_array_equal(np.isinf(z), np.isinf(zk))
    fin = np.isfinite(z)
    np.testing.assert_allclose(zk[fin], z[fin], rtol=1e-5)
    np.testing.assert_array_equal(hit, ids)
    assert np.max(np.abs(r.color[pix[:, 1], pix[:, 0]].astype(int) - bgr)) <= 1


def test_visibility_statistics_equal_the_reference() -> None:
    """Per object: silhouette pixels (the object rendered alone) and visible pixels (its
    id in the full render) with their boxes; an occluder in front of object 0 hides part
    of it; the mask is left clear for the next frame."""
    occluder = (box(np.array([0.03, -0.30, 0.18]), (0.012, 0.012, 0.012), (128, 128, 128), np.eye(3)), 100)
    prims = [*_scene(), occluder]
    rot_cw, t_cw, rot_wc, pos = _pose()
    alone = {}
    r = _renderer()
    for p, ident in prims:
        if ident < render.MAX_OBJECTS:
            r.set_static([(p, ident)])
            r.render(rot_cw, t_cw, rot_wc, pos)
            alone[ident] = r.idbuf == ident
    r.set_static(prims)
    r.render(rot_cw, t_cw, rot_wc, pos)
    ref = render.visibility_numpy(r.idbuf, alone)
    np.testing.assert_array_equal(r.stats, ref)
    assert not r.maskbuf.any()
    assert r.stats[0, render.STAT_VISIBLE] < 0.9 * r.stats[0, render.STAT_FULL]  # the occluder hides part of it
    assert all(r.stats[k, render.STAT_FULL] > 0 for k in range(5))
    # a second frame from the same buffers gives the same statistics (nothing carried over)
    r.render(rot_cw, t_cw, rot_wc, pos)
    np.testing.assert_array_equal(r.stats, ref)


def test_culling_rectangles_lose_nothing() -> None:
    r = _renderer()
    r.set_static(_scene())
    rot_cw, t_cw, rot_wc, pos = _pose()
    r.render(rot_cw, t_cw, rot_wc, pos)
    z_culled, id_culled = r.zbuf.copy(), r.idbuf.copy()
    full = np.zeros_like(r.rects)
    full[:, 2], full[:, 3] = INTR.width, INTR.height
    render.background_kernel(rot_wc, pos, INTR.fx, INTR.fy, INTR.ppx, INTR.ppy, r.env, r.env_bgr, r.zbuf, r.idbuf, r.color)
    render.raycast_kernel(r.cam, full, r.n, INTR.fx, INTR.fy, INTR.ppx, INTR.ppy, r.to_light_cam, r.ambient,
                          r.zbuf, r.idbuf, r.color, r.maskbuf, r.stats)
    np.testing.assert_array_equal(id_culled, r.idbuf)
    np.testing.assert_array_equal(z_culled, r.zbuf)


def test_sphere_projects_where_the_pinhole_model_says() -> None:
    """A sphere at a known camera-frame position: its pixels are centred on
    (fx x/z + ppx, fy y/z + ppy) and the depth at the centre pixel is z - r."""
    r = _renderer()
    centre_cam = np.array([0.08, -0.05, 0.70])
    rad = 0.03
    rot_cw, t_cw, rot_wc, pos = _pose()
    centre_world = rot_wc @ centre_cam + pos
    r.set_static([(sphere(centre_world, rad, (40, 40, 200)), 7)])
    r.render(rot_cw, t_cw, rot_wc, pos)
    v, u = np.nonzero(r.idbuf == 7)
    u_exp = INTR.fx * centre_cam[0] / centre_cam[2] + INTR.ppx
    v_exp = INTR.fy * centre_cam[1] / centre_cam[2] + INTR.ppy
    assert abs(u.mean() - u_exp) < 0.5 and abs(v.mean() - v_exp) < 0.5
    # apparent radius ~ f r / sqrt(z^2 - r^2)
    r_px = INTR.fx * rad / np.sqrt(centre_cam[2] ** 2 - rad**2)
    assert abs(np.sqrt(len(u) / np.pi) - r_px) < 1.0
    uc, vc = int(round(u_exp)), int(round(v_exp))
    ray = np.array([(uc - INTR.ppx) / INTR.fx, (vc - INTR.ppy) / INTR.fy, 1.0])
    # exact z of the first hit along that pixel's ray
    b = ray @ centre_cam
    a = ray @ ray
    t = (b - np.sqrt(b * b - a * (centre_cam @ centre_cam - rad * rad))) / a
    assert r.zbuf[vc, uc] == pytest.approx(t, rel=1e-6)
    assert r.zbuf[vc, uc] == pytest.approx(centre_cam[2] - rad, abs=2e-4)


def test_table_plane_depth() -> None:
    """The table top pixel depth equals the ray-plane intersection's z."""
    r = _renderer()
    rot_cw, t_cw, rot_wc, pos = _pose()
    r.set_static([])
    r.render(rot_cw, t_cw, rot_wc, pos)
    p_world = np.array([0.1, 0.0, 0.5])  # on the table top
    pc = rot_cw @ p_world + t_cw
    u, v = INTR.fx * pc[0] / pc[2] + INTR.ppx, INTR.fy * pc[1] / pc[2] + INTR.ppy
    ui, vi = int(round(u)), int(round(v))
    assert r.idbuf[vi, ui] == -2
    d = rot_wc @ np.array([(ui - INTR.ppx) / INTR.fx, (vi - INTR.ppy) / INTR.fy, 1.0])
    assert r.zbuf[vi, ui] == pytest.approx(-pos[1] / d[1], rel=1e-6)


def _flat_zbuf(z: float) -> np.ndarray:
    zb = np.full((480, 640), z, dtype=np.float32)
    zb[200:260, 300:380] = z * 0.8  # a box in front: depth steps around it
    zb[:10, :] = np.inf  # no return
    return zb


def test_sensor_kernel_equals_numpy() -> None:
    tables = NoiseTables(5)
    model = SensorModel.for_width(640)
    zb = _flat_zbuf(0.9)
    color = np.random.default_rng(1).integers(0, 256, (480, 640, 3)).astype(np.uint8)
    offs = table_starts(tables.offsets(12), 480 * 640)
    ref_depth, ref_color = sensor_numpy(zb, color, tables.gauss, tables.unif, offs, model)
    depth = np.zeros((480, 640), np.uint16)
    col = color.copy()
    sensor_kernel(zb, depth, col, tables.gauss, tables.unif, tables.color_noise(model.color_sigma), offs,
                  model.depth_k_per_m, model.min_z_m, model.max_z_m, 0.001, model.drop_base, model.drop_edge,
                  model.edge_step_rel, model.drop_border, model.border_px, True)
    assert np.count_nonzero(depth != ref_depth) == 0
    assert np.count_nonzero(col != ref_color) == 0


@pytest.mark.parametrize("z", [0.6, 1.0, 2.0])
def test_depth_noise_grows_with_distance_squared(z: float) -> None:
    tables = NoiseTables(9)
    model = SensorModel.for_width(640)
    zb = np.full((480, 640), z, dtype=np.float32)
    depth = np.zeros((480, 640), np.uint16)
    col = np.zeros((480, 640, 3), np.uint8)
    samples = []
    for k in range(3):
        sensor_kernel(zb, depth, col, tables.gauss, tables.unif, tables.color_noise(0.0), table_starts(tables.offsets(k), 480 * 640),
                      model.depth_k_per_m, model.min_z_m, model.max_z_m, 0.001, model.drop_base, model.drop_edge,
                      model.edge_step_rel, model.drop_border, model.border_px, False)
        inner = depth[20:-20, 20:-20]
        samples.append(inner[inner > 0].astype(float) * 0.001)
        drop = np.mean(inner == 0)
        assert drop == pytest.approx(model.drop_base, abs=0.002)
    s = np.concatenate(samples)
    sigma = model.depth_k_per_m * z * z
    assert s.mean() == pytest.approx(z, abs=0.05 * sigma + 0.0005)
    # quantisation (1 mm) adds 1/12 mm^2 of variance
    assert s.std() == pytest.approx(np.sqrt(sigma**2 + 1e-6 / 12), rel=0.05)


def test_edges_and_border_drop_more_and_out_of_range_is_invalid() -> None:
    tables = NoiseTables(2)
    model = SensorModel.for_width(640)
    zb = _flat_zbuf(1.0)
    zb[300:320, 100:200] = 0.1  # closer than min-Z
    depth = np.zeros((480, 640), np.uint16)
    col = np.zeros((480, 640, 3), np.uint8)
    sensor_kernel(zb, depth, col, tables.gauss, tables.unif, tables.color_noise(0.0), table_starts(tables.offsets(0), 480 * 640),
                  model.depth_k_per_m, model.min_z_m, model.max_z_m, 0.001, model.drop_base, model.drop_edge,
                  model.edge_step_rel, model.drop_border, model.border_px, False)
    assert np.all(depth[:10] == 0) and np.all(depth[300:320, 100:200] == 0)
    edge = np.concatenate([depth[200:260, 299], depth[200:260, 300], depth[199, 300:380], depth[200, 300:380]])
    assert np.mean(edge == 0) > 0.15
    border = depth[20:400, 640 - model.border_px:]
    assert np.mean(border == 0) > 0.08
    assert np.mean(depth[100:190, 100:290] == 0) < 0.01
