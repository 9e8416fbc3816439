"""SimWorld: layouts, determinism, camera-frame positions vs rendered pixels, head turn."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rt.config import load_config
from rt.sim import SimWorld, scene
from rt.sim.objects import OBJECT_CLASSES, object_bounds
from rt.sim.reach import HumanReachParams, ReachParams


def _project(world: SimWorld, p: np.ndarray) -> tuple[int, int]:
    i = world.intrinsics
    return int(round(i.fx * p[0] / p[2] + i.ppx)), int(round(i.fy * p[1] / p[2] + i.ppy))


def test_single_layout_is_045_m_from_the_wrist_start() -> None:
    xz = scene.single_object_xz()
    assert math.hypot(xz[0] - scene.WRIST_START[0], xz[1] - scene.WRIST_START[2]) == pytest.approx(0.45)
    w = SimWorld(seed=1, layout="single", reach=ReachParams())
    names = set()
    for k in range(30):
        spec = w.new_trial(k)
        assert len(spec.objects) == 1 and spec.intended_id == spec.objects[0].id
        assert spec.start_distance_m == pytest.approx(0.45, abs=0.04)  # start variation, 1 cm sigma
        assert 2.2 <= spec.reach_duration_s <= 3.0  # ReachParams.duration_range_s
        names.add(spec.intended_class)
    assert len(names) >= 6


def test_default_reach_model_is_the_human_one_with_its_ranges() -> None:
    w = SimWorld(seed=1, layout="single")
    p = HumanReachParams()
    assert isinstance(w.reach_params, HumanReachParams)
    starts, durations = [], []
    for k in range(40):
        spec = w.new_trial(k)
        starts.append(spec.start_distance_m)
        durations.append(spec.reach_duration_s)
        assert p.duration_range_s[0] * p.slowdown - 1e-9 <= spec.reach_duration_s <= p.duration_range_s[1] * p.slowdown + 1e-9
    # kinesis' start scatter (3-4 cm sd), centred on the rest point
    assert np.mean(starts) == pytest.approx(0.45, abs=0.03) and 0.015 < np.std(starts) < 0.07
    assert np.mean(durations) == pytest.approx(p.duration_s[0] * p.slowdown, abs=0.25)


def test_reach_model_from_config(tmp_path) -> None:
    cfg_file = tmp_path / "c.toml"
    cfg_file.write_text('[sim]\nreach_model = "minjerk"\n')
    assert isinstance(SimWorld.from_config(load_config(cfg_file)).reach_params, ReachParams)
    cfg_file.write_text('[sim]\nreach_slowdown = 2.0\n')
    w = SimWorld.from_config(load_config(cfg_file))
    assert isinstance(w.reach_params, HumanReachParams) and w.reach_params.slowdown == 2.0


@pytest.mark.parametrize("spacing", scene.SPACINGS_M)
def test_multi_layout_spacing_and_no_overlap(spacing: float) -> None:
    w = SimWorld(seed=2, layout="multi", spacing_m=spacing)
    for k in range(10):
        spec = w.new_trial(k)
        placed = w._t().placed
        assert len({o.class_name for o in placed}) == 3
        xs = [o.base[0] for o in placed]
        np.testing.assert_allclose(np.diff(xs), spacing)
        for a, b in zip(placed, placed[1:], strict=False):
            assert a.bounds_world()[1][0] < b.bounds_world()[0][0]
        assert spec.spacing_m == spacing and spec.intended_id in {o.id for o in spec.objects}


def test_spacing_drawn_from_the_papers_set() -> None:
    w = SimWorld(seed=3)
    assert {w.new_trial(k).spacing_m for k in range(40)} == set(scene.SPACINGS_M)


def test_same_seed_same_trials_and_pixels() -> None:
    a, b, c = SimWorld(seed=11), SimWorld(seed=11), SimWorld(seed=12)
    sa, sb = a.new_trial(3), b.new_trial(3)
    assert sa == sb or (sa.intended_id == sb.intended_id and sa.objects == sb.objects and sa.reach_duration_s == sb.reach_duration_s)
    ca, da = (x.copy() for x in a.render(1.0, 30))
    cb, db = b.render(1.0, 30)
    np.testing.assert_array_equal(ca, cb)
    np.testing.assert_array_equal(da, db)
    sc = c.new_trial(3)
    assert (sc.objects, sc.reach_duration_s) != (sa.objects, sa.reach_duration_s)
    # a trial does not depend on which trials were laid out before it
    d = SimWorld(seed=11)
    d.new_trial(0)
    assert d.new_trial(3).reach_duration_s == sa.reach_duration_s


def test_objects_and_marker_in_camera_frame_match_the_rendered_pixels() -> None:
    w = SimWorld(seed=5, layout="multi", spacing_m=0.25)
    for k in range(3):
        spec = w.new_trial(k, start_time_s=10.0)
        for tl in (0.0, spec.onset_s + 0.5 * spec.reach_duration_s, spec.end_s):
            t = 10.0 + tl
            color, depth = w.render(t, int(t * 30))
            ids = w.id_buffer
            for j, o in enumerate(w.objects_in_camera(t)):
                v, u = np.nonzero(ids == j)
                assert len(u) > 50, f"{o.class_name} not visible"
                pu, pv = _project(w, np.array(o.xyz))
                assert u.min() - 2 <= pu <= u.max() + 2 and v.min() - 2 <= pv <= v.max() + 2
            m = w.marker_at(t)
            mu, mv = _project(w, m)
            assert ids[mv, mu] == 100
            assert color[mv, mu].min() >= 240  # the white marker
            if depth[mv, mu]:
                assert depth[mv, mu] * 0.001 == pytest.approx(m[2] - 0.012, abs=0.012)
    assert w.dropped_frames == 0


def test_marker_is_the_only_near_white_thing() -> None:
    w = SimWorld(seed=6)
    w.new_trial(0)
    color, _ = w.render(0.0, 0)
    white = np.all(color >= 240, axis=2)
    assert np.all(w.id_buffer[white] == 100)
    assert white.sum() > 30


def test_head_turns_toward_the_intended_object() -> None:
    w = SimWorld(seed=8, head_turn_gain=0.5)
    spec = w.new_trial(0)
    intended = next(o for o in w._t().placed if o.id == spec.intended_id)

    def off_axis(t: float) -> float:
        p = w.camera_pose_at(t).to_camera(intended.centre_world())
        return math.atan2(math.hypot(p[0], p[1]), p[2])

    assert off_axis(spec.end_s) < off_axis(0.0) - math.radians(1.0)
    # the head moves, so the same world point has different camera coordinates
    assert not np.allclose(w.objects_in_camera(0.0)[0].xyz, w.objects_in_camera(spec.end_s)[0].xyz)
    still = SimWorld(seed=8, head_turn_gain=0.0)
    still.new_trial(0)
    np.testing.assert_allclose(still.objects_in_camera(0.0)[0].xyz, still.objects_in_camera(spec.end_s)[0].xyz)


def test_wrist_reaches_to_the_right_of_the_intended_object() -> None:
    w = SimWorld(seed=9)
    for k in range(12):
        spec = w.new_trial(k)
        o = next(o for o in w._t().placed if o.id == spec.intended_id)
        end = w.wrist_world(spec.end_s)
        assert end[0] > o.centre_world()[0] + 0.02, f"{o.class_name}: wrist not on the right"
        np.testing.assert_allclose(w.wrist_world(0.0), w._t().plan.start)
        # wrist in the camera frame is consistent with the world position and the pose
        pose = w.camera_pose_at(spec.end_s)
        np.testing.assert_allclose(pose.to_world(w.wrist_at(spec.end_s)), end, atol=1e-12)


def test_object_sizes_are_real_world() -> None:
    size = {n: object_bounds(n)[1] - object_bounds(n)[0] for n in OBJECT_CLASSES}
    assert size["bottle"][1] == pytest.approx(0.22)
    assert size["apple"][0] == pytest.approx(0.08)
    assert size["pitcher"][1] == pytest.approx(0.20)
    assert size["carrot"][0] == pytest.approx(0.18, abs=0.02)
    assert size["fork"][0] == pytest.approx(0.19, abs=0.01)


def test_bad_arguments_are_named() -> None:
    with pytest.raises(ValueError, match="layout"):
        SimWorld(layout="pile")
    with pytest.raises(ValueError, match="spacing_m"):
        SimWorld(spacing_m=0.01)
    with pytest.raises(ValueError, match="640x480"):
        SimWorld(camera_width=1280)
    with pytest.raises(RuntimeError, match="new_trial"):
        SimWorld().wrist_at(0.0)


def test_848_wide_camera_renders() -> None:
    w = SimWorld(seed=1, camera_width=848)
    w.new_trial(0)
    color, depth = w.render(0.0, 0)
    assert color.shape == (480, 848, 3) and depth.shape == (480, 848)
    assert w.intrinsics.fx == pytest.approx(425.0)
    assert np.any(w.id_buffer == 100)


def test_from_config_reads_the_sim_section() -> None:
    from rt.config import load_config

    cfg = load_config(overrides={"sim": {"seed": 4, "layout": "single", "depth_noise_k": 0.002, "frame_drop_p": 0.0,
                                         "head_turn_gain": 0.0}, "camera": {"width": 848}})
    w = SimWorld.from_config(cfg)
    assert (w.seed, w.layout, w.spacing_m, w.head_turn_gain) == (4, "single", None, 0.0)
    assert w.sensor.depth_k_per_m == 0.002 and w.sensor.frame_drop_p == 0.0 and w.intrinsics.width == 848
    assert SimWorld.from_config(cfg, seed=9).seed == 9
    multi = SimWorld.from_config(load_config(overrides={"sim": {"spacing_m": 0.2}}))
    assert multi.new_trial(0).spacing_m == 0.2
