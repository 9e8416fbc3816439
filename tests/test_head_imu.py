"""The SIL IMU model (rt.sim.imu), the head motions (rt.sim.head) and the head-orientation
estimate (rt.perception.head_motion): compensated positions stay put while the head turns."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rt.camera.base import ImuSamples
from rt.perception.head_motion import G, HeadOrientation, gravity_frame, rotation_exp
from rt.sim.d455 import yaw_pitch_of
from rt.sim.head import HeadParams, out_and_back
from rt.sim.imu import ImuParams, SimImu, rotation_vector
from rt.sim.world import SimWorld


def _world(motion: str = "look_around", imu: ImuParams | None = None, seed: int = 3, **head) -> SimWorld:
    w = SimWorld(seed=seed, head=HeadParams(motion=motion, **head), imu=imu if imu is not None else ImuParams.ideal())
    w.new_trial(0, 0.0)
    return w


def _poses(w: SimWorld):
    def pose_at(t: float):
        p = w.camera_pose_at(t)
        return p.rot_wc, p.pos

    return pose_at


# ------------------------------------------------------------------------------ IMU model
def test_rates_and_times_are_the_d455s():
    w = _world()
    s = w.imu_between(0.0, 1.0)
    assert len(s.gyro) == 200 and len(s.accel) == 62  # 62.5 Hz: samples at k / 62.5 <= 1 s
    np.testing.assert_allclose(s.gyro[:, 0], np.arange(1, 201) / 200.0)
    np.testing.assert_allclose(s.accel[:, 0], np.arange(1, 63) / 62.5)
    # consecutive intervals neither lose nor repeat a sample
    a, b = w.imu_between(0.0, 0.37), w.imu_between(0.37, 1.0)
    np.testing.assert_array_equal(np.concatenate([a.gyro, b.gyro]), s.gyro)
    first = w.imu_between(-math.inf, 0.5)  # a camera's first frame: the latest sample of each stream
    assert len(first.gyro) == 1 and first.gyro[0, 0] == pytest.approx(0.5)


def test_ideal_imu_at_rest_reads_gravity_and_no_rotation():
    w = _world(motion="still")
    s = w.imu_between(0.0, 0.5)
    np.testing.assert_allclose(s.gyro[:, 1:], 0.0, atol=1e-9)
    rot_cw = w.camera_pose_at(0.2).rot_cw
    np.testing.assert_allclose(s.accel[:, 1:], np.tile(rot_cw @ np.array([0.0, -G, 0.0]), (len(s.accel), 1)), atol=1e-6)
    assert s.accel[0, 2] < -5.0  # the camera's y axis points mostly down: a level D455 reads y ~ -9.8


def test_the_gyro_integrates_to_the_head_s_rotation():
    """Sign and frame of the rate: the integrated body rate equals the pose change."""
    w = _world(look_deg=25.0)
    s = w.imu_between(0.0, 3.0)
    r = np.eye(3)
    for k in range(1, len(s.gyro)):
        dt = s.gyro[k, 0] - s.gyro[k - 1, 0]
        wx, wy, wz = 0.5 * (s.gyro[k, 1:] + s.gyro[k - 1, 1:]) * dt
        r = r @ rotation_exp(wx, wy, wz)
    r0, r1 = w.camera_pose_at(s.gyro[0, 0]).rot_wc, w.camera_pose_at(s.gyro[-1, 0]).rot_wc
    err = rotation_vector((r0.T @ r1).T @ r)
    assert np.degrees(np.linalg.norm(err)) < 0.05
    peak = np.degrees(np.max(np.linalg.norm(s.gyro[:, 1:], axis=1)))
    assert 50.0 < peak < 150.0  # a 25 deg glance out and back in 1 s: 3.75 x 25 = 94 deg/s at its peak


def test_noise_bias_and_quantisation_follow_the_data_sheet():
    p = ImuParams()
    imu = SimImu(p, seed=7)
    w = _world(motion="still")
    s = imu.samples(_poses(w), 0.0, 20.0)
    g = s.gyro[:, 1:]
    sigma = p.gyro_noise_density * math.sqrt(p.gyro_hz)  # 0.014 deg/s/sqrt(Hz) x sqrt(200 Hz)
    assert np.std(g, axis=0) == pytest.approx([sigma] * 3, rel=0.1)
    np.testing.assert_allclose(np.mean(g, axis=0), imu.gyro_bias, atol=4 * sigma / math.sqrt(len(g)) + p.gyro_lsb)
    np.testing.assert_allclose(g / p.gyro_lsb, np.round(g / p.gyro_lsb), atol=1e-6)  # whole LSBs
    a = s.accel[:, 1:]
    np.testing.assert_allclose(a / p.accel_lsb, np.round(a / p.accel_lsb), atol=1e-6)
    assert np.std(a - np.mean(a, axis=0), axis=0) == pytest.approx([p.accel_noise_density * math.sqrt(p.accel_hz)] * 3,
                                                                    rel=0.25)
    # a seed fixes the bias; another seed draws another one
    np.testing.assert_array_equal(SimImu(p, seed=7).gyro_bias, imu.gyro_bias)
    assert not np.allclose(SimImu(p, seed=8).gyro_bias, imu.gyro_bias)
    again = SimImu(p, seed=7).samples(_poses(w), 0.0, 20.0)
    np.testing.assert_array_equal(again.gyro, s.gyro)  # deterministic


def test_glance_profile_and_neck_pivot():
    assert out_and_back(0.0) == 0.0 == out_and_back(1.0) and out_and_back(0.5) == pytest.approx(1.0)
    w = _world(look_deg=20.0, look_pitch_deg=0.0)
    tr = w.trial
    t_peak = tr.onset_s + 0.25 * tr.reach_duration_s + 0.5
    still = _world(motion="gaze")
    yaw = abs(yaw_pitch_of(w.camera_pose_at(t_peak).rot_wc[:, 2])[0] - yaw_pitch_of(still.camera_pose_at(t_peak).rot_wc[:, 2])[0])
    assert math.degrees(yaw) == pytest.approx(20.0, abs=0.5)  # the glance's yaw, about the vertical
    np.testing.assert_allclose(w.camera_pose_at(t_peak).pos, still.camera_pose_at(t_peak).pos)  # no pivot: no translation
    piv = _world(look_deg=20.0, look_pitch_deg=0.0, pivot_m=0.10)
    moved = np.linalg.norm(piv.camera_pose_at(t_peak).pos - w.camera_pose_at(t_peak).pos)
    assert 0.005 < moved < 0.06
    with pytest.raises(ValueError, match="head motion must be one of"):
        HeadParams(motion="nod")


# ------------------------------------------------------------------------------ orientation
def _track(w: SimWorld, rate: int = 90, seconds: float = 5.0, imu: SimImu | None = None):
    """Feed the world's IMU into a HeadOrientation frame by frame; (times, R estimates, true rot_wc)."""
    ho = HeadOrientation()
    t_prev = -math.inf
    out = []
    for k in range(int(seconds * rate)):
        t = k / rate
        s = imu.samples(_poses(w), t_prev, t) if imu is not None else w.imu_between(t_prev, t)
        t_prev = t
        if ho.update(s, t):
            out.append((t, ho.R.copy(), w.camera_pose_at(t).rot_wc))
    return ho, out


def _drift_of_a_static_point(out, world_point: np.ndarray, cam_pos: np.ndarray) -> tuple[float, float]:
    """(max move of a static point in the tracking frame, max move in the camera frame), m."""
    track, cam = [], []
    for _, r, rot_wc in out:
        p_cam = rot_wc.T @ (world_point - cam_pos)
        cam.append(p_cam)
        track.append(r @ p_cam)
    track, cam = np.array(track), np.array(cam)
    return float(np.max(np.linalg.norm(track - track[0], axis=1))), float(np.max(np.linalg.norm(cam - cam[0], axis=1)))


def test_compensated_positions_stay_put_through_a_head_turn():
    w = _world(look_deg=20.0)
    obj = w._t().intended.centre_world()
    ho, out = _track(w)
    assert len(out) > 400
    moved_t, moved_c = _drift_of_a_static_point(out, obj, w.camera_pose_at(0.0).pos)
    assert moved_c > 0.10  # in the camera frame the object swings by decimetres ...
    assert moved_t < 0.002  # ... in the tracking frame it stays within 2 mm (ideal IMU)


def test_compensation_with_the_d455_noise_and_bias():
    """BMI055 noise and a +-1 deg/s (1 sigma) bias: the bias is learnt in the still second before
    the reach; the object stays within 1.5 cm at ~0.6 m through the glance."""
    w = _world(look_deg=20.0, seed=3)
    w.new_trial(0, 1.0)  # one second of a still head first
    imu = SimImu(ImuParams(), seed=3)
    assert np.degrees(np.max(np.abs(imu.gyro_bias))) > 1.0  # a real bias to learn
    ho, out = _track(w, imu=imu, seconds=6.0)
    np.testing.assert_allclose(ho.bias, imu.gyro_bias, atol=math.radians(0.1))
    after = [o for o in out if o[0] >= 1.0]
    moved_t, moved_c = _drift_of_a_static_point(after, w._t().intended.centre_world(), w.camera_pose_at(1.0).pos)
    assert moved_t < 0.015 and moved_c > 0.10


def test_gravity_frame_reset_and_no_imu():
    down_cam = np.array([0.0, 0.68, 0.73])
    r = gravity_frame(-G * down_cam / np.linalg.norm(down_cam))
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(r[1], down_cam / np.linalg.norm(down_cam))  # T's y = gravity
    assert abs(r[2] @ (down_cam / np.linalg.norm(down_cam))) < 1e-12  # T's z is horizontal
    ho = HeadOrientation()
    assert not ho.update(None, 0.0)  # no IMU: never valid
    acc = np.array([[0.0, *(-G * down_cam / np.linalg.norm(down_cam))]])
    gyro = np.array([[0.0, 0.0, 0.5, 0.0], [0.1, 0.0, 0.5, 0.0]])
    assert ho.update(ImuSamples(gyro[:1], acc), 0.0)
    ho.update(ImuSamples(gyro[1:], np.zeros((0, 4))), 0.2)
    assert not np.allclose(ho.R, r)  # turned by the gyro
    ho.reset()
    assert ho.update(ImuSamples(np.zeros((0, 4)), np.array([[0.3, *acc[0, 1:]]])), 0.3)
    np.testing.assert_allclose(ho.R, r, atol=1e-12)  # re-anchored at the next accelerometer sample
    assert ho.resets == 1


def test_still_head_imu_fast_path_gives_the_same_bits():
    """A head that holds still: the IMU's truth computed once gives every sample's bits, and
    the world only takes that path where the head really holds still."""
    from rt.geometry.vectors import cross3

    rng = np.random.default_rng(4)
    for _ in range(50):
        a, b = rng.normal(size=3), rng.normal(size=3)
        assert np.array_equal(cross3(a, b), np.cross(a, b))
    for motion in ("gaze", "look_around", "still"):
        w = SimWorld(seed=2, head=HeadParams(motion=motion))
        w.new_trial(0, 0.0)
        tr = w._t()

        def pose_at(t: float, w: SimWorld = w):
            p = w.camera_pose_at(t)
            return p.rot_wc, p.pos

        seen_still = seen_moving = 0
        for k in range(int(tr.spec.start_time_s * 30) + 1, int((tr.spec.start_time_s + 6.0) * 30)):
            t0, t1 = k / 30.0, (k + 1) / 30.0
            loc0, loc1 = w._local(t0) - 0.02, w._local(t1) + 0.02
            still = w.head.still_between(loc0, loc1, tr.plan.onset_s, tr.plan.duration_s)
            slow = w.imu.samples(pose_at, t0, t1)
            if still:
                fast = w.imu.samples(pose_at, t0, t1, still=True)
                assert np.array_equal(fast.gyro, slow.gyro) and np.array_equal(fast.accel, slow.accel)
                seen_still += 1
            else:
                seen_moving += 1
            assert np.array_equal(w.imu_between(t0, t1).gyro, slow.gyro)
        assert seen_still > 0 and (motion == "still" or seen_moving > 0)
