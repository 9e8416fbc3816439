"""The SIL world as a recordable camera: trial after trial, at a fixed rate, on simulated time.

``SimSceneSource(world, fps)`` is a ``CameraSource`` over ``SimCamera`` on its own
``SimClock``: every frame at ``fps`` is rendered (a sensor-dropped index is a gap, as the SIL
camera always had), with the IMU samples since the previous frame (``Frame.imu``, when the
world has an IMU). When a trial's planned end (reach + hold) has passed, the next trial's
scene is laid out, so a long recording shows reach after reach. ``trials`` lists what each
trial was (ground truth the recording itself does not hold): ``prosthand sim record`` writes
it to ``sim_trials.jsonl``. The arm's fingers stay in the semi-fist (no hand is driven).
"""

from __future__ import annotations

from typing import Any

from rt.camera.base import CameraSource, Frame
from rt.runtime.clock import SimClock
from rt.sim.camera import SimCamera
from rt.sim.world import SimWorld


class SimSceneSource(CameraSource):
    def __init__(self, world: SimWorld, fps: int = 30, chain_trials: bool = True) -> None:
        self.world = world
        self.clock = SimClock()
        self.camera = SimCamera(world, self.clock, fps=fps)
        self.intrinsics = world.intrinsics
        self.fps = int(fps)
        self.chain_trials = bool(chain_trials)
        self.trials: list[dict[str, Any]] = []
        self._end_s = 0.0
        self.last_frame_number = -1

    def _new_trial(self, t_s: float) -> None:
        spec = self.world.new_trial(len(self.trials), t_s)
        self._end_s = spec.start_time_s + spec.end_s
        self.trials.append({
            "index": spec.index, "start_time_s": round(spec.start_time_s, 6), "intended_id": spec.intended_id,
            "intended_class": spec.intended_class, "layout": spec.layout, "spacing_m": spec.spacing_m,
            "onset_s": round(spec.onset_s, 4), "reach_duration_s": round(spec.reach_duration_s, 4),
            "end_s": round(spec.end_s, 4),
            "objects": [{"id": o.id, "class": o.class_name, "xyz": [round(v, 5) for v in o.xyz]} for o in spec.objects],
        })

    def open(self) -> None:
        self.camera.open()
        self.trials = []
        self._new_trial(0.0)

    def read(self, timeout_s: float = 1.0) -> Frame:
        # SimCamera.read waits on the simulated clock for the next capture time (time moves then)
        frame = self.camera.read(max(timeout_s, 1.0))
        self.last_frame_number = frame.index
        if self.chain_trials and frame.timestamp_s >= self._end_s:
            self._new_trial(frame.timestamp_s)  # the next frame shows the next trial's scene
        return frame

    def close(self) -> None:
        self.camera.close()
