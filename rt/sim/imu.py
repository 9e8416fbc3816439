"""IMU model of the head-mounted D455 (its motion module: a Bosch BMI055).

What the SIL camera's gyro and accelerometer report (``rt.camera.base.ImuSamples``, colour
camera axes, x right, y down, z forward):

    gyro(t)  = q_g( omega_cam(t) + b_g + n_g )          rad/s
    accel(t) = q_a( R_cw(t) (a_world(t) - g_world) + b_a + n_a )   m/s^2 (specific force)

- ``omega_cam``: the head's angular velocity in the camera frame, from the world's camera
  pose (``SimWorld.camera_pose_at``) by central differences over +-1 ms: vee(R(t-h)^T R(t+h)) / 2h.
- ``a_world``: the camera's linear acceleration (second difference of its position: zero
  unless the head turns about a neck pivot, ``head_pivot_m``); ``g_world = (0, 9.80665, 0)``
  (world y is down), so a level camera at rest reads (0, -9.81, 0), as a D455 does.
- Rates: gyro 200 Hz, accelerometer 62.5 Hz (the D435i / D455 BMI055 rates, librealsense
  PR #2777: accel 62.5 / 250 Hz, gyro 200 / 400 Hz; D455 units made after mid 2022 run the
  accelerometer at 100 / 200 Hz, librealsense issue #13129). Sample k of a stream is at
  t = k / rate on the session clock.
- White noise ``n``: per sample sigma = noise density x sqrt(rate). BMI055 data sheet
  (BST-BMI055-DS000-08) figures, as tabulated in vendors' comparisons: gyro rate noise
  density 0.014 deg/s/sqrt(Hz) (0.20 deg/s a sample at 200 Hz), accelerometer noise density
  150 ug/sqrt(Hz) (0.018 m/s^2 a sample at 62.5 Hz).
- Bias ``b``: constant per axis for a session (a seed), N(0, sigma): gyro zero-rate offset
  +-1 deg/s typical (+-3 max) -> sigma 1 deg/s; accelerometer zero-g offset +-60 mg typical ->
  sigma 60 mg. The gyro's in-run bias stability (~1.6 deg/h) is negligible over a session
  and not modelled; temperature drift neither.
- Quantisation ``q``: the D455's ranges, gyro +-1000 deg/s in 16 bit (0.0305 deg/s =
  0.000532 rad/s an LSB, the step real D455 gyro data shows, librealsense issue #13139),
  accelerometer +-4 g in 12 bit (1.95 mg an LSB).

Everything is deterministic for (seed, sample index): noise comes from seeded tables indexed
by sample number, whatever the call order. ``ImuParams.ideal()`` is the noise-free IMU.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from rt.camera.base import ImuSamples

G = 9.80665
TABLE = 1 << 16  # noise rows per stream (5.5 min of gyro at 200 Hz before the table repeats)


@dataclass(frozen=True)
class ImuParams:
    gyro_hz: float = 200.0
    accel_hz: float = 62.5
    gyro_noise_density: float = math.radians(0.014)  # rad/s/sqrt(Hz)
    accel_noise_density: float = 150e-6 * G  # m/s^2/sqrt(Hz)
    gyro_bias_sigma: float = math.radians(1.0)  # rad/s, per axis
    accel_bias_sigma: float = 0.060 * G  # m/s^2, per axis
    gyro_lsb: float = math.radians(1000.0 / 32768.0)  # rad/s (0 = no quantisation)
    accel_lsb: float = 8.0 * G / 4096.0  # m/s^2

    @classmethod
    def ideal(cls) -> ImuParams:
        return cls(gyro_noise_density=0.0, accel_noise_density=0.0, gyro_bias_sigma=0.0, accel_bias_sigma=0.0,
                   gyro_lsb=0.0, accel_lsb=0.0)

    @classmethod
    def from_config(cls, sim) -> ImuParams:  # noqa: ANN001 - the [sim] Section
        """[sim] imu_gyro_hz, imu_accel_hz, imu_noise_scale (x the noise densities), imu_bias_scale
        (x the bias sigmas)."""
        base = cls()
        ns, bs = float(sim.imu_noise_scale), float(sim.imu_bias_scale)
        return replace(base, gyro_hz=float(sim.imu_gyro_hz), accel_hz=float(sim.imu_accel_hz),
                       gyro_noise_density=base.gyro_noise_density * ns, accel_noise_density=base.accel_noise_density * ns,
                       gyro_bias_sigma=base.gyro_bias_sigma * bs, accel_bias_sigma=base.accel_bias_sigma * bs)


def rotation_vector(r: np.ndarray) -> np.ndarray:
    """The rotation vector (axis x angle, rad) of a rotation matrix (log map)."""
    c = max(-1.0, min(1.0, (float(np.trace(r)) - 1.0) / 2.0))
    angle = math.acos(c)
    v = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    if angle < 1e-9:
        return v / 2.0
    return v * (angle / (2.0 * math.sin(angle)))


STILL_MARGIN_S = 0.02  # samples' truth reads the pose this far around them, at most (h = 1 ms, 5 ms)


def _quantise(x: np.ndarray, lsb: float) -> np.ndarray:
    return x if lsb <= 0.0 else np.round(x / lsb) * lsb


class SimImu:
    """Samples of the model above. ``pose_at(t) -> (rot_wc, position)`` is the camera pose on
    the session clock (the world's, ``SimWorld.camera_pose_at``)."""

    def __init__(self, params: ImuParams | None = None, seed: int = 0) -> None:
        self.params = params or ImuParams()
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), 4711]))
        p = self.params
        self.gyro_bias = rng.standard_normal(3) * p.gyro_bias_sigma
        self.accel_bias = rng.standard_normal(3) * p.accel_bias_sigma
        self._gyro_noise = rng.standard_normal((TABLE, 3)) * (p.gyro_noise_density * math.sqrt(p.gyro_hz))
        self._accel_noise = rng.standard_normal((TABLE, 3)) * (p.accel_noise_density * math.sqrt(p.accel_hz))

    @staticmethod
    def _indices(t0: float, t1: float, rate: float) -> np.ndarray:
        """Sample numbers k with t0 < k / rate <= t1."""
        k1 = math.floor(t1 * rate + 1e-9)
        k0 = math.floor(t0 * rate + 1e-9) + 1 if math.isfinite(t0) else k1  # -inf: the latest sample only
        return np.arange(max(k0, 0), k1 + 1, dtype=np.int64)

    def angular_velocity(self, pose_at: Callable[[float], tuple[np.ndarray, np.ndarray]], t: float,
                         h: float = 1e-3) -> np.ndarray:
        """The camera's angular velocity in its own frame at t (rad/s)."""
        r0, _ = pose_at(t - h)
        r1, _ = pose_at(t + h)
        return rotation_vector(r0.T @ r1) / (2.0 * h)

    def specific_force(self, pose_at: Callable[[float], tuple[np.ndarray, np.ndarray]], t: float,
                       h: float = 5e-3) -> np.ndarray:
        """Specific force in the camera frame at t (m/s^2)."""
        r, p = pose_at(t)
        _, pm = pose_at(t - h)
        _, pp = pose_at(t + h)
        acc = (pp - 2.0 * p + pm) / (h * h)
        return r.T @ (acc - np.array([0.0, G, 0.0]))

    def samples(self, pose_at: Callable[[float], tuple[np.ndarray, np.ndarray]], t0: float, t1: float,
                still: bool = False) -> ImuSamples:
        """The samples with ``t0 < t <= t1`` (session time, s); ``t0 = -inf``: only the latest
        of each stream up to ``t1`` (a camera's first frame). ``still``: the caller knows that
        ``pose_at`` gives the same bits at every time the samples need (their times +-
        ``STILL_MARGIN_S``): the truth is then computed once, from that one pose, with the
        same arithmetic as per sample (so the samples are the same bits either way)."""
        p = self.params
        out = []
        fixed: tuple[np.ndarray, np.ndarray] | None = None  # (gyro, accel) truth of a still head
        if still:
            r, pos = pose_at(t1)
            h = 5e-3
            fixed = (rotation_vector(r.T @ r) / (2.0 * 1e-3),
                     r.T @ ((pos - 2.0 * pos + pos) / (h * h) - np.array([0.0, G, 0.0])))
        for stream, (rate, truth, bias, noise, lsb) in enumerate((
            (p.gyro_hz, self.angular_velocity, self.gyro_bias, self._gyro_noise, p.gyro_lsb),
            (p.accel_hz, self.specific_force, self.accel_bias, self._accel_noise, p.accel_lsb),
        )):
            ks = self._indices(t0, t1, rate)
            arr = np.empty((len(ks), 4))
            for j, k in enumerate(ks):
                t = k / rate
                arr[j, 0] = t
                value = truth(pose_at, t) if fixed is None else fixed[stream]
                arr[j, 1:] = _quantise(value + bias + noise[k % TABLE], lsb)
            out.append(arr)
        return ImuSamples(out[0], out[1])
