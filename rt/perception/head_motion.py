"""The head-mounted camera's orientation from its IMU: a gravity-aligned frame that does not
turn with the head.

The D455 sits on the user's head, so every object moves in the camera frame when the head
turns, and the wrist path the intent estimator fits is bent by the head's motion.
``HeadOrientation`` integrates the gyro (``rt.camera.base.ImuSamples``, colour camera axes)
into ``R``, the rotation from the camera frame of a frame's capture time into the *tracking
frame* T:

- T's y axis is gravity (down), from the accelerometer; its z axis is the camera's viewing
  direction at the (re)start, made horizontal; x = y x z (right). Its origin is the camera
  centre: only rotation is compensated (the IMU gives no usable position; a head turning
  about the neck also moves the camera a few cm, which stays uncorrected).
- Propagation: ``R <- R exp([w dt]x)`` per gyro sample (body rates, trapezoidal between two
  samples), up to the frame's timestamp with the last rate.
- Tilt correction (complementary filter, Mahony et al. 2008 without the integral term): each
  accelerometer sample whose norm is within ``accel_gate`` of g turns the estimate toward the
  measured gravity by ``dt / tilt_tau_s`` of the error (yaw is unobservable from gravity).
- Gyro bias (the BMI055's zero-rate offset is +-1 deg/s typical, +-3 max: up to 10 deg of
  drift over a 3 s reach):
  - the tilt error also feeds the bias (Mahony's integral term, time constant
    ``tilt_bias_tau_s``): the bias about the two horizontal axes, even while the head moves;
  - while the head is still, the bias follows the measured rate: a *still run* is a stretch
    of gyro samples whose per-axis range (max - min) stays below ``still_range_deg_s`` (a
    steady rate: the bias plus noise; a slow head turn changes its rate and breaks the run);
    once a run lasts ``2 still_s`` the bias moves toward each sample with time constant
    ``bias_tau_s`` (a plain mean over the first seconds of stillness), using only samples
    at least ``still_s`` older than the run's end (the start of a slow turn looks steady). This is the only
    estimate of the bias about the vertical (yaw), which gravity cannot see; a head that is
    never still (a sway) leaves it where it is.

``reset()`` (thread-safe: it is applied at the next ``update``) re-anchors T at the next
accelerometer sample, keeping the bias estimate: a session does it at every new scene, so
T is the gravity frame with the yaw of the trial's start.

Positions: ``p_T = R p_cam``; an object detected in frame k and the wrist seen in frame j
are both in T, whatever the head did in between (``to_tracking``, ``to_camera``).
"""

from __future__ import annotations

import math
import threading
from collections import deque

import numpy as np

from rt.camera.base import ImuSamples
from rt.geometry.vectors import cross3

G = 9.80665


def rotation_exp(wx: float, wy: float, wz: float) -> np.ndarray:
    """exp([w]x) (Rodrigues) of a rotation vector (rad)."""
    th = math.sqrt(wx * wx + wy * wy + wz * wz)
    if th < 1e-12:
        return np.array([[1.0, -wz, wy], [wz, 1.0, -wx], [-wy, wx, 1.0]])
    kx, ky, kz = wx / th, wy / th, wz / th
    c, s = math.cos(th), math.sin(th)
    v = 1.0 - c
    return np.array([
        [c + kx * kx * v, kx * ky * v - kz * s, kx * kz * v + ky * s],
        [ky * kx * v + kz * s, c + ky * ky * v, ky * kz * v - kx * s],
        [kz * kx * v - ky * s, kz * ky * v + kx * s, c + kz * kz * v],
    ])


def gravity_frame(accel: np.ndarray) -> np.ndarray:
    """R (camera -> tracking frame) from one specific-force vector (camera axes): T's y axis
    along gravity, its z axis the camera's z made horizontal."""
    down = -np.asarray(accel, dtype=float)
    down = down / np.linalg.norm(down)
    z = np.array([0.0, 0.0, 1.0]) - down[2] * down
    nz = np.linalg.norm(z)
    if nz < 1e-6:  # looking straight down or up: take the camera's y axis for the heading
        z = np.array([0.0, 1.0, 0.0]) - down[1] * down
        nz = np.linalg.norm(z)
    z = z / nz
    x = cross3(down, z)
    return np.stack([x, down, z])  # rows: T's axes in camera coordinates


class HeadOrientation:
    """See the module docstring. ``R`` is valid once ``valid`` (the first accelerometer sample)."""

    def __init__(self, tilt_tau_s: float = 1.0, accel_gate: float = 0.5, still_range_deg_s: float = 1.5,
                 still_s: float = 0.15, bias_tau_s: float = 2.0, tilt_bias_tau_s: float = 5.0) -> None:
        self.tilt_tau_s = float(tilt_tau_s)
        self.accel_gate = float(accel_gate)  # m/s^2 from g
        self.still_range = math.radians(float(still_range_deg_s))
        self.still_s = float(still_s)
        self.bias_tau_s = float(bias_tau_s)
        self.tilt_bias_tau_s = float(tilt_bias_tau_s)
        self._run_min = np.zeros(3)
        self._run_max = np.zeros(3)
        self.still_total_s = 0.0  # time spent in still runs (s)
        self._lagged: deque = deque()
        self.R = np.eye(3)
        self.valid = False
        self.t = -math.inf  # time R refers to (s, the frames' clock)
        self.bias = np.zeros(3)
        self._w_last = np.zeros(3)  # last gyro sample, bias removed
        self._t_gyro = -math.inf
        self._still_since = math.inf
        self._reset = threading.Event()
        self.resets = 0
        self.samples = 0

    def reset(self) -> None:
        """Re-anchor the tracking frame at the next accelerometer sample (any thread)."""
        self._reset.set()

    def _propagate(self, t: float, w: np.ndarray) -> None:
        dt = t - self.t
        if dt <= 0.0 or not math.isfinite(dt):
            return
        self.R = self.R @ rotation_exp(w[0] * dt, w[1] * dt, w[2] * dt)
        self.t = t

    def _gyro(self, t: float, raw: np.ndarray) -> None:
        w = raw - self.bias
        if self.valid:
            mid = 0.5 * (w + self._w_last) if math.isfinite(self._t_gyro) else w
            self._propagate(t, mid)
        # bias: follow the rate while the head is still (a run of steady rates)
        dt = t - self._t_gyro if math.isfinite(self._t_gyro) else 0.0
        np.minimum(self._run_min, raw, out=self._run_min)
        np.maximum(self._run_max, raw, out=self._run_max)
        if not math.isfinite(self._still_since) or float(np.max(self._run_max - self._run_min)) > self.still_range \
                or not 0.0 < dt < 0.1:
            self._still_since = t  # a new run starts here
            self._run_min[:] = raw
            self._run_max[:] = raw
            self._lagged.clear()
        else:
            self._lagged.append((t, dt, raw.copy()))
            # a still run is only known to have been still up to ``still_s`` before its end (a head
            # that starts to turn slowly still looks steady at first): use the samples that old
            while self._lagged and t - self._lagged[0][0] >= self.still_s and t - self._still_since >= 2 * self.still_s:
                _, dtl, rl = self._lagged.popleft()
                self.still_total_s += dtl
                tau = min(self.bias_tau_s, max(self.still_total_s, dtl))
                self.bias += (rl - self.bias) * (dtl / tau)
        self._w_last[:] = raw - self.bias
        self._t_gyro = t

    def _accel(self, t: float, a: np.ndarray, dt: float) -> None:
        n = float(np.linalg.norm(a))
        if n < 1e-6:
            return
        if not self.valid:
            self.R = gravity_frame(a)
            self.valid = True
            self.t = t
            return
        if abs(n - G) > self.accel_gate or self.tilt_tau_s <= 0.0:
            return
        self._propagate(t, self._w_last)
        v_meas = -a / n  # gravity (down) measured, camera axes
        v_pred = self.R[1]  # T's down in camera axes (row 1 of R)
        k = min(1.0, dt / self.tilt_tau_s)
        e = cross3(v_meas, v_pred)
        self.R = self.R @ rotation_exp(k * e[0], k * e[1], k * e[2])
        if self.tilt_bias_tau_s > 0.0:
            # steady state: e = -bias x tilt_tau (the part of the bias gravity can see)
            self.bias -= e * (min(dt, 0.1) / (self.tilt_tau_s * self.tilt_bias_tau_s))

    def update(self, imu: ImuSamples | None, t_frame: float) -> bool:
        """Take a frame's samples and bring ``R`` to its timestamp ``t_frame``; True when ``R`` is valid."""
        if self._reset.is_set():
            self._reset.clear()
            self.valid = False
            self.resets += 1
        if imu is None:
            return self.valid
        g, a = imu.gyro, imu.accel
        self.samples += len(g) + len(a)
        i = j = 0
        ng, na = len(g), len(a)
        t_acc_prev = a[0, 0] - 1.0 / 62.5 if na else 0.0
        while i < ng or j < na:
            if j >= na or (i < ng and g[i, 0] <= a[j, 0]):
                self._gyro(float(g[i, 0]), g[i, 1:])
                i += 1
            else:
                t = float(a[j, 0])
                self._accel(t, a[j, 1:], t - t_acc_prev)
                t_acc_prev = t
                j += 1
        if self.valid:
            self._propagate(t_frame, self._w_last)
        return self.valid

    # ---------------------------------------------------------------- positions
    @staticmethod
    def to_tracking(rot: np.ndarray, p_cam: np.ndarray) -> np.ndarray:
        """A camera-frame position of the frame whose rotation is ``rot`` in the tracking frame."""
        return rot @ np.asarray(p_cam, dtype=float)

    @staticmethod
    def to_camera(rot: np.ndarray, p_track: np.ndarray) -> np.ndarray:
        """A tracking-frame position in the camera frame of the frame whose rotation is ``rot``."""
        return rot.T @ np.asarray(p_track, dtype=float)
