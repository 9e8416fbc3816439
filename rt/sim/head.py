"""Head motion of the SIL user: where the head-mounted D455 points, over a trial.

Motions (``[sim] head_motion``):

- ``gaze`` (default, the SIL's motion since the start): the gaze point moves from the rest
  point toward the intended object by ``head_turn_gain`` on a min-jerk profile that starts
  0.15 s before the reach and lasts 0.8 s (gaze leads the hand; the paper's subjects turn
  their heads toward the target). No roll.
- ``look_around``: the gaze turn, plus a glance away during the reach: the viewing direction
  turns by ``head_look_deg`` of yaw (side drawn per trial) and ``head_look_pitch_deg`` of
  pitch (up) and back, on a min-jerk out-and-back profile of ``head_look_s`` starting at
  ``head_look_at`` of the reach (peak rate 3.75 x amplitude / duration: 75 deg/s for the
  defaults 20 deg in 1.0 s; the issue's example was a 60 deg/s turn). Someone who checks a
  door or talks to a person while reaching.
- ``still``: the head does not move (``head_turn_gain`` is ignored).

``head_sway_deg`` adds a small continuous sway to any of them (yaw and pitch, each a sum of
two sines at 0.3-1.1 Hz with seeded phases, amplitude ``head_sway_deg``): a head is never
perfectly still, and the IMU's bias estimator must live with it.

``head_pivot_m``: the head turns about a neck pivot this far behind the camera (horizontally,
at the camera's height), so the camera also translates (a 20 deg turn with 0.10 m moves it
3.5 cm). 0 (default) = about the camera centre, as the SIL always did; the IMU compensation
(``rt.perception.head_motion``) corrects rotation only, so a pivot is what it cannot fix.

These motions are SYNTHETIC (no head-motion recording of prosthesis users was at hand; the
kinesis data in ../shared/data has fixed eye positions). Amplitudes and rates are chosen to
be ordinary head movements, not fitted to data.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rt.sim import scene
from rt.sim.d455 import direction_of, look_at, yaw_pitch_of
from rt.sim.reach import min_jerk

MOTIONS = ("still", "gaze", "look_around")
GAZE_LEAD_S = 0.15
GAZE_TURN_S = 0.8


@dataclass(frozen=True)
class HeadParams:
    motion: str = "gaze"
    turn_gain: float = 0.35  # gaze turn toward the intended object (fraction of the way)
    look_deg: float = 20.0  # glance: yaw amplitude (deg)
    look_pitch_deg: float = 5.0  # glance: pitch amplitude, up (deg)
    look_s: float = 1.0  # glance: out-and-back duration (s)
    look_at: float = 0.25  # glance starts at this fraction of the reach
    sway_deg: float = 0.0  # continuous sway amplitude (deg)
    pivot_m: float = 0.0  # neck pivot behind the camera (m)

    def __post_init__(self) -> None:
        if self.motion not in MOTIONS:
            raise ValueError(f"head motion must be one of {', '.join(MOTIONS)}, got {self.motion!r}")
        if self.look_s <= 0:
            raise ValueError(f"head_look_s must be > 0, got {self.look_s}")

    @classmethod
    def from_config(cls, sim) -> HeadParams:  # noqa: ANN001 - the [sim] Section
        return cls(motion=str(sim.head_motion), turn_gain=float(sim.head_turn_gain), look_deg=float(sim.head_look_deg),
                   look_pitch_deg=float(sim.head_look_pitch_deg), look_s=float(sim.head_look_s),
                   look_at=float(sim.head_look_at), sway_deg=float(sim.head_sway_deg), pivot_m=float(sim.head_pivot_m))


def out_and_back(tau: float) -> float:
    """0 -> 1 -> 0 over tau in [0, 1] (two min-jerk halves; 0 outside)."""
    if tau <= 0.0 or tau >= 1.0:
        return 0.0
    s, _, _ = min_jerk(2.0 * tau if tau < 0.5 else 2.0 - 2.0 * tau)
    return s


class HeadMotion:
    """Camera pose over a trial: ``pose(tl, trial)`` -> (rot_wc camera -> world, camera centre
    in the world). ``trial``: the world's current trial (onset, reach duration, intended
    object, index); per-trial draws come from ``SeedSequence([seed, index, 4710])``."""

    def __init__(self, params: HeadParams | None = None, seed: int = 0) -> None:
        self.params = params or HeadParams()
        self.seed = int(seed)
        self._key: tuple[int, int] | None = None
        self._side = 1.0
        self._phases = np.zeros(4)
        rest = scene.REST_GAZE - scene.CAMERA_POS
        fwd = np.array([rest[0], 0.0, rest[2]])
        self._back = -fwd / np.linalg.norm(fwd)  # horizontal, from the camera toward the neck
        # the last pose and what it was computed from: (gaze point bytes, yaw, pitch), rot, pos
        self._pose_cache: tuple[tuple[bytes, float, float] | None, np.ndarray, np.ndarray] = (
            None, np.eye(3), scene.CAMERA_POS.copy())

    def _draws(self, index: int, serial: int) -> None:
        if self._key == (index, serial):
            return
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, int(index), 4710]))
        self._side = 1.0 if rng.random() < 0.5 else -1.0
        self._phases = rng.uniform(0.0, 2.0 * math.pi, 4)
        self._key = (index, serial)

    def gaze_point(self, tl: float, onset_s: float, goal_world: np.ndarray) -> np.ndarray:
        """The ``gaze`` motion's gaze point at trial time ``tl``."""
        p = self.params
        if p.motion == "still":
            return scene.REST_GAZE.copy()
        s, _, _ = min_jerk((tl - (onset_s - GAZE_LEAD_S)) / GAZE_TURN_S)
        return scene.REST_GAZE + p.turn_gain * s * (goal_world - scene.REST_GAZE)

    def offsets_rad(self, tl: float, onset_s: float, duration_s: float, index: int, serial: int = 0) -> tuple[float, float]:
        """(yaw, pitch) added to the gaze direction at trial time ``tl`` (rad; pitch > 0 = down)."""
        p = self.params
        yaw = pitch = 0.0
        if p.motion == "look_around":
            self._draws(index, serial)
            b = out_and_back((tl - (onset_s + p.look_at * duration_s)) / p.look_s)
            yaw += self._side * math.radians(p.look_deg) * b
            pitch -= math.radians(p.look_pitch_deg) * b
        if p.sway_deg > 0.0:
            self._draws(index, serial)
            a = math.radians(p.sway_deg) / 2.0
            ph = self._phases
            yaw += a * (math.sin(2 * math.pi * 0.31 * tl + ph[0]) + math.sin(2 * math.pi * 0.83 * tl + ph[1]))
            pitch += a * (math.sin(2 * math.pi * 0.47 * tl + ph[2]) + math.sin(2 * math.pi * 1.07 * tl + ph[3]))
        return yaw, pitch

    def still_between(self, tl0: float, tl1: float, onset_s: float, duration_s: float) -> bool:
        """True when ``pose`` gives the same bits at every trial time in [tl0, tl1]: no sway,
        and the interval lies wholly before, or wholly after, the gaze turn and outside the
        glance (min-jerk and out-and-back profiles are exactly 0 or 1 there)."""
        p = self.params
        if p.sway_deg > 0.0:
            return False
        if p.motion == "still":
            return True
        g0 = onset_s - GAZE_LEAD_S
        if not (tl1 <= g0 or tl0 >= g0 + GAZE_TURN_S):
            return False
        if p.motion == "look_around":
            l0 = onset_s + p.look_at * duration_s
            if not (tl1 <= l0 or tl0 >= l0 + p.look_s):
                return False
        return True

    def pose(self, tl: float, onset_s: float, duration_s: float, goal_world: np.ndarray, index: int,
             serial: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """(rot_wc, camera centre) at trial time ``tl``."""
        gaze = self.gaze_point(tl, onset_s, goal_world)
        dyaw, dpitch = self.offsets_rad(tl, onset_s, duration_s, index, serial)
        key = (gaze.tobytes(), dyaw, dpitch)
        cached = self._pose_cache  # one attribute, swapped whole: the camera and loop threads both call this
        if cached[0] == key:  # the head holds still (most of a trial): the same pose, bit for bit
            return cached[1].copy(), cached[2].copy()
        d = gaze - scene.CAMERA_POS
        pos = scene.CAMERA_POS.copy()
        if dyaw != 0.0 or dpitch != 0.0:
            yaw, pitch = yaw_pitch_of(d / np.linalg.norm(d))
            d = direction_of(yaw + dyaw, pitch + dpitch)
        rot = look_at(scene.CAMERA_POS, scene.CAMERA_POS + d)
        if self.params.pivot_m > 0.0:
            # the camera swings about the neck pivot with the head's rotation from rest
            rest = look_at(scene.CAMERA_POS, scene.REST_GAZE)
            pivot = scene.CAMERA_POS + self.params.pivot_m * self._back
            pos = pivot + rot @ (rest.T @ (scene.CAMERA_POS - pivot))
        self._pose_cache = (key, rot.copy(), pos.copy())
        return rot, pos
