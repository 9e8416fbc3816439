"""The SIL world: scene + reach model + head-mounted D455 + contact, one seed.

Time: every query takes ``t`` in seconds on the session's clock; ``new_trial(index,
start_time_s)`` anchors a trial there (trial time = t - start_time_s). Positions are
returned in the *current* camera frame (RealSense convention, x right, y down,
z forward; it moves with the head) unless a name says ``_world``.

Determinism: everything random in trial ``index`` comes from
``SeedSequence([seed, index])`` (layout, intended object, reach), and the sensor noise
of frame k from ``SeedSequence([seed, ..., k])``, so the same seed gives the same
trials and the same pixels whatever the call order.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from rt.sim import arm, contact, scene
from rt.sim.d455 import (
    NoiseTables,
    SensorModel,
    d455_intrinsics,
    sensor_kernel,
    table_starts,
)
from rt.sim.head import HeadMotion, HeadParams
from rt.sim.imu import STILL_MARGIN_S, ImuParams, SimImu
from rt.sim.objects import CLASSES, approach_frame, grip_point_local, object_size
from rt.sim.reach import (
    HumanReachParams,
    HumanReachPlan,
    ReachParams,
    ReachPlan,
    plan_reach,
    reach_params,
)
from rt.sim.render import MAX_OBJECTS, RC_COLOR, RC_MASK, STAT_COLS, SceneRenderer

try:  # the intent room's type (same fields)
    from rt.intent.base import SceneObject
except ImportError:  # pragma: no cover - only while the intent room is absent

    @dataclass(frozen=True)
    class SceneObject:  # type: ignore[no-redef]
        id: str
        class_name: str
        xyz: tuple[float, float, float]
        size: tuple[float, float, float] | None = None


SEMI_FIST_RAD = np.radians([30.0, 30.0, 30.0, 30.0, 10.0, 30.0])
DEFAULT_IMU = ImuParams()  # the D455's BMI055 (rt.sim.imu); SimWorld(imu=None): a camera without motion streams
VISIBILITY_FRAMES = 256  # renders whose per-object visibility is kept for the detector stage
RENDER_MODES = ("full", "roi")
# "roi": pixels rendered around the marker's screen rectangle (the tracker's depth window
# is 3 px around a centroid inside it)
MARKER_MARGIN_PX = 4
REST_H = np.array([-0.15, 0.0, 1.0])
REST_N = np.array([-0.35, 0.94, 0.0])


@dataclass(frozen=True)
class TrialSpec:
    """One trial: objects (true, world -> camera frame at the trial's start), the
    intended one, layout, reach timing. ``objects[*].xyz`` = bounding-box centre,
    ``size`` = bounding-box extents along the world axes (x width, y height, z depth)."""

    index: int
    layout: str
    spacing_m: float  # 0 for the single-object layout
    objects: list[SceneObject]
    intended_id: str
    intended_class: str
    start_time_s: float
    onset_s: float  # trial time the wrist starts to move
    reach_duration_s: float
    end_s: float  # suggested trial length (reach + hold)
    start_distance_m: float  # horizontal wrist start -> intended object centre


@dataclass
class CameraPose:
    rot_wc: np.ndarray  # camera -> world rotation (columns = camera axes)
    pos: np.ndarray  # camera centre (world)

    @property
    def rot_cw(self) -> np.ndarray:
        return self.rot_wc.T

    @property
    def t_cw(self) -> np.ndarray:
        return -(self.rot_wc.T @ self.pos)

    def to_camera(self, p_world: np.ndarray) -> np.ndarray:
        return self.rot_wc.T @ (np.asarray(p_world, dtype=float) - self.pos)

    def to_world(self, p_cam: np.ndarray) -> np.ndarray:
        return self.rot_wc @ np.asarray(p_cam, dtype=float) + self.pos


@dataclass
class WristPose:
    position: np.ndarray  # wrist joint centre (world)
    h: np.ndarray  # wrist -> fingers
    n: np.ndarray  # palm normal
    forearm: np.ndarray  # wrist -> elbow
    progress: float  # reach progress s in [0, 1]


@dataclass
class _Trial:
    spec: TrialSpec
    placed: list[scene.PlacedObject]
    plan: ReachPlan | HumanReachPlan
    intended: scene.PlacedObject
    h_final: np.ndarray
    n_final: np.ndarray
    grips: list[np.ndarray] = field(default_factory=list)
    centres: list[np.ndarray] = field(default_factory=list)  # bounding-box centres (world)
    gaze_goal: np.ndarray = field(default_factory=lambda: np.zeros(3))  # the intended object's centre


def grow_rect(rect: tuple[int, int, int, int], pad_px: int, intr) -> tuple[int, int, int, int]:  # noqa: ANN001
    """(u0, v0, u1, v1) (u1 / v1 exclusive) grown by ``pad_px`` on every side, clipped to the image."""
    x0, y0, x1, y1 = rect
    return max(x0 - pad_px, 0), max(y0 - pad_px, 0), min(x1 + pad_px, intr.width), min(y1 + pad_px, intr.height)


def grow_box(box, grow: float, pad_px: int, intr) -> tuple[int, int, int, int]:  # noqa: ANN001
    """Pixel rectangle (u0, v0, u1, v1; u1 / v1 exclusive) of a detection box (x1, y1, x2, y2)
    grown by ``grow`` x its larger side + ``pad_px`` on every side, clipped to the image:
    what an object estimate of the box reads (``rt.perception.objects``: the box, its
    support-plane margin and its centre-depth fallback) when ``grow`` >= the estimator's
    ``plane_margin`` and >= 0.5."""
    bx1, by1, bx2, by2 = (float(v) for v in box)
    x0, y0 = math.floor(bx1), math.floor(by1)
    x1, y1 = math.floor(bx2) + 1, math.floor(by2) + 1
    m = int(math.ceil(grow * max(x1 - x0, y1 - y0))) + int(pad_px)
    return grow_rect((x0, y0, x1, y1), m, intr)


class SimWorld:
    """See the module docstring. ``layout`` "multi" (three objects) or "single";
    ``spacing_m`` None = drawn per trial from 0.30/0.25/0.20/0.15 m; ``reach`` the user's
    reach model (None = the "human" model from real reaches, ``HumanReachParams()``;
    ``ReachParams()`` = the straight minimum-jerk one; ``rt.sim.reach``)."""

    def __init__(self, seed: int = 0, layout: str = "multi", spacing_m: float | None = None,
                 camera_width: int = 640, head_turn_gain: float = 0.35, sensor: SensorModel | None = None,
                 reach: ReachParams | HumanReachParams | None = None, hold_s: float = 1.5, min_hold_force_n: float = 1.0,
                 head: HeadParams | None = None, imu: ImuParams | None = DEFAULT_IMU) -> None:
        if layout not in ("multi", "single"):
            raise ValueError(f"layout must be 'multi' or 'single', got {layout!r}")
        if spacing_m is not None and not 0.10 <= spacing_m <= 0.60:
            raise ValueError(f"spacing_m must be in 0.10..0.60 m, got {spacing_m}")
        self.seed = int(seed)
        self.layout = layout
        self.spacing_m = spacing_m
        self.head_turn_gain = float(head_turn_gain)
        # head motion (rt.sim.head; ``head`` None: the gaze turn with head_turn_gain) and the
        # D455's IMU (rt.sim.imu; None: the camera has no motion streams)
        self.head = HeadMotion(head if head is not None else HeadParams(turn_gain=self.head_turn_gain), self.seed)
        self.imu = SimImu(imu, self.seed) if imu is not None else None
        self.intrinsics = d455_intrinsics(camera_width, 480)
        self.sensor = sensor or SensorModel.for_width(camera_width)
        self.reach_params = reach or HumanReachParams()
        self.hold_s = float(hold_s)
        self.min_hold_force_n = float(min_hold_force_n)
        self.noise = NoiseTables(self.seed)
        i = self.intrinsics
        self._renderer = SceneRenderer(i.width, i.height, i.fx, i.fy, i.ppx, i.ppy, scene.environment_planes(),
                                       np.zeros((3, 3)))
        self._renderer.env_bgr[:] = scene.environment_colors(self._renderer.to_light_world, self._renderer.ambient)
        self.depth = np.zeros((i.height, i.width), dtype=np.uint16)
        self.hand_alpha = SEMI_FIST_RAD.copy()
        self.dropped_frames = 0
        self._trial: _Trial | None = None
        self._contact: contact.Contact | None = None
        self._onset_alpha = SEMI_FIST_RAD.copy()
        self.pushed = np.zeros(6, dtype=bool)
        self.touched = np.zeros(6, dtype=bool)
        self._applied = False
        self._sent: np.ndarray | None = None
        self._stale = False
        self.last_render: tuple[float, int] = (0.0, 0)
        # per-object visibility of the last VISIBILITY_FRAMES renders (rt.sim.render stats),
        # keyed by (trial serial, frame index): the detector stage runs on a worker thread,
        # frames behind the renderer
        self._trial_serial = 0
        self._vis = np.zeros((VISIBILITY_FRAMES, MAX_OBJECTS, STAT_COLS), dtype=np.int32)
        self._vis_key = np.full((VISIBILITY_FRAMES, 2), -1, dtype=np.int64)
        # render mode (docs/sim.md, "Render modes"): "full" every pixel; "roi" only the pixels
        # the pipeline reads (SilRig chooses it for --fast sessions)
        self._render_mode = "full"
        self.marker_margin_px = MARKER_MARGIN_PX
        self._dirty: list[tuple[int, int, int, int]] = []  # "roi": rectangles written since the last blank
        self._frame_key: tuple[int, int] = (-1, -1)  # (trial serial, frame index) of the last render
        self._stats_done = False
        self._starts = np.zeros(3, dtype=np.int64)
        self.render_counts = {"frames": 0, "pixels": 0, "stats_pixels": 0, "depth_pixels": 0, "stale_depth_reads": 0,
                              "grid_pixels": 0}
        self._grid_renderers: dict[int, SceneRenderer] = {}  # render_grid's coarse renderers, by step
        self._grid_depth: dict[int, np.ndarray] = {}
        self._wrist_memo: tuple[tuple[int, float], WristPose] | None = None
        self._arm_key: np.ndarray | None = None  # the arm pose whose primitives the renderer holds
        self._arm_serial = -1
        contact.warm_kernels()  # never compiled inside a frame

    @classmethod
    def from_config(cls, cfg, seed: int | None = None, layout: str | None = None) -> SimWorld:  # noqa: ANN001 - rt.config.Config
        """A world from the [sim] and [camera] sections (``seed`` overrides sim.seed,
        ``layout`` sim.layout; ``sim.reach_model`` / ``sim.reach_slowdown`` pick the reach
        model). Every SIL rig builds its world here (``run --sim``, ``profile --sim``,
        ``record --source sim``)."""
        sim = cfg.sim
        width = int(cfg.camera.width)
        sensor = dataclasses.replace(SensorModel.for_width(width), depth_k_per_m=float(sim.depth_noise_k),
                                     frame_drop_p=float(sim.frame_drop_p))
        return cls(seed=int(sim.seed if seed is None else seed), layout=sim.layout if layout is None else layout,
                   spacing_m=float(sim.spacing_m) or None, camera_width=width, head_turn_gain=float(sim.head_turn_gain),
                   sensor=sensor, reach=reach_params(sim.reach_model, sim.reach_slowdown), hold_s=float(sim.hold_s),
                   min_hold_force_n=float(sim.min_hold_force_n), head=HeadParams.from_config(sim),
                   imu=ImuParams.from_config(sim) if bool(sim.imu) else None)

    @property
    def render_mode(self) -> str:
        """"full" (every pixel of every frame) or "roi" (only what the pipeline reads: the
        marker's surroundings each frame, the objects' visibility and a detection's depth
        when asked for; docs/sim.md, "Render modes")."""
        return self._render_mode

    @render_mode.setter
    def render_mode(self, mode: str) -> None:
        if mode not in RENDER_MODES:
            raise ValueError(f"SimWorld.render_mode must be one of {', '.join(RENDER_MODES)}, got {mode!r}")
        if mode != self._render_mode:
            self._render_mode = mode
            self._dirty = [(0, 0, self.intrinsics.width, self.intrinsics.height)]  # blank everything once
            self._frame_key = (-1, -1)

    # ------------------------------------------------------------------ trials

    def new_trial(self, index: int, start_time_s: float = 0.0, hand_model=None,  # noqa: ANN001
                  reach_to: str | None = None) -> TrialSpec:
        """Lay out trial ``index`` (deterministic given the seed) starting at ``start_time_s``.
        With ``hand_model`` (the emulator's ``HandModel``) the previous trial's object is
        taken out of the hand at once; otherwise the next ``apply_contact`` does it.
        ``reach_to``: an object id the wrist reaches for instead of the intended one (the
        scene and the intended object stay what the seed gives: a test of the wrong-object
        rule)."""
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, int(index)]))
        placed, spacing = scene.layout_objects(self.layout, self.spacing_m, rng)
        intended = placed[int(rng.integers(len(placed)))]
        goal = intended
        if reach_to is not None:
            goal = next((o for o in placed if o.id == reach_to), None)
            if goal is None:
                raise ValueError(f"reach_to {reach_to!r}: no such object (trial has {[o.id for o in placed]})")
        h_f, n_f = approach_frame(goal.class_name)
        grip = goal.base + grip_point_local(goal.class_name)
        target = contact.nominal_wrist(goal.class_name, grip, h_f, n_f)
        plan = plan_reach(scene.WRIST_START, target, rng, self.reach_params)
        centre = intended.centre_world()
        d0 = float(math.hypot(centre[0] - plan.start[0], centre[2] - plan.start[2]))
        self._trial = _Trial(
            spec=TrialSpec(index=int(index), layout=self.layout, spacing_m=spacing, objects=[], intended_id=intended.id,
                           intended_class=intended.class_name, start_time_s=float(start_time_s), onset_s=plan.onset_s,
                           reach_duration_s=plan.duration_s, end_s=plan.end_s + self.hold_s, start_distance_m=d0),
            placed=placed, plan=plan, intended=intended, h_final=h_f, n_final=n_f,
            grips=[o.base + grip_point_local(o.class_name) for o in placed],
            centres=[o.centre_world() for o in placed], gaze_goal=centre.copy(),
        )
        objs = self.objects_in_camera(start_time_s)
        spec = self._trial.spec
        self._trial.spec = TrialSpec(**{**spec.__dict__, "objects": objs})
        prims: list = []
        for k, o in enumerate(placed):
            prims += [(p, k) for p in o.primitives_world()]
        self._renderer.set_static(prims)
        self._trial_serial += 1
        self._contact = None
        self._stale = True  # the emulator may still hold the previous trial's object
        self._applied = False
        self.hand_alpha = SEMI_FIST_RAD.copy()
        if hand_model is not None:
            self.reset_contact(hand_model)
        return self._trial.spec

    @property
    def trial(self) -> TrialSpec:
        return self._t().spec

    def _t(self) -> _Trial:
        if self._trial is None:
            raise RuntimeError("SimWorld: call new_trial() first")
        return self._trial

    def _local(self, t: float) -> float:
        return float(t) - self._t().spec.start_time_s

    # ------------------------------------------------------------------ kinematics

    def wrist_pose_at(self, t: float) -> WristPose:
        """The wrist's pose at t (world); the last one is kept (a frame asks for it from the
        render and from the contact): do not modify the returned arrays."""
        key = (self._trial_serial, float(t))
        if self._wrist_memo is not None and self._wrist_memo[0] == key:
            return self._wrist_memo[1]
        pose = self._wrist_pose(t)
        self._wrist_memo = (key, pose)
        return pose

    def _wrist_pose(self, t: float) -> WristPose:
        tr = self._t()
        tl = self._local(t)
        pos = tr.plan.position(tl)
        s = tr.plan.progress(tl)
        h = (1 - s) * REST_H / np.linalg.norm(REST_H) + s * tr.h_final
        h /= np.linalg.norm(h)
        n = (1 - s) * REST_N / np.linalg.norm(REST_N) + s * tr.n_final
        n = n - (n @ h) * h
        n /= np.linalg.norm(n)
        f = -h + np.array([0.35, 0.05, 0.0])
        return WristPose(pos, h, n, f / np.linalg.norm(f), s)

    def wrist_world(self, t: float) -> np.ndarray:
        return self._t().plan.position(self._local(t))

    def camera_pose_at(self, t: float) -> CameraPose:
        """Head pose (``rt.sim.head``, ``[sim] head_motion``): by default the gaze point moves
        from the rest point toward the intended object (gain ``head_turn_gain``) on a
        min-jerk profile that starts 0.15 s before the reach and lasts 0.8 s (gaze leads
        the hand)."""
        tr = self._t()
        rot, pos = self.head.pose(self._local(t), tr.plan.onset_s, tr.plan.duration_s, tr.gaze_goal,
                                  tr.spec.index, self._trial_serial)
        return CameraPose(rot, pos)

    def imu_between(self, t0: float, t1: float):  # noqa: ANN201 - rt.camera.base.ImuSamples | None
        """The IMU samples (``rt.sim.imu``) with t0 < t <= t1 (session time), or None without an IMU."""
        if self.imu is None or self._trial is None:
            return None

        def pose_at(t: float) -> tuple[np.ndarray, np.ndarray]:
            pose = self.camera_pose_at(t)
            return pose.rot_wc, pose.pos

        tr = self._t()
        # the samples' times (t0, t1] (t0 = -inf: the latest of each stream, < 0.02 s before t1)
        lo = (t0 if math.isfinite(t0) else t1 - 0.02) - STILL_MARGIN_S
        still = self.head.still_between(self._local(lo), self._local(t1 + STILL_MARGIN_S), tr.plan.onset_s,
                                        tr.plan.duration_s)
        return self.imu.samples(pose_at, t0, t1, still=still)

    def wrist_at(self, t: float) -> np.ndarray:
        """Wrist joint centre in the current camera frame (m)."""
        return self.camera_pose_at(t).to_camera(self.wrist_world(t))

    def marker_at(self, t: float) -> np.ndarray:
        """Centre of the white wrist marker in the current camera frame (m); a tracker
        that deprojects the marker's pixels measures its visible surface, about
        ``arm.MARKER_R`` closer to the camera."""
        return self.camera_pose_at(t).to_camera(arm.marker_centre(self.wrist_world(t)))

    def objects_in_camera(self, t: float) -> list[SceneObject]:
        pose = self.camera_pose_at(t)
        out = []
        tr = self._t()
        for o, centre in zip(tr.placed, tr.centres, strict=True):
            c = pose.to_camera(centre)
            out.append(SceneObject(o.id, o.class_name, tuple(float(v) for v in c),
                                   tuple(float(v) for v in object_size(o.class_name))))
        return out

    # ------------------------------------------------------------------ rendering

    def set_hand_angles(self, alpha_rad: np.ndarray) -> None:
        """The hand's actual angles (read back over the bus) for rendering its fingers."""
        self.hand_alpha[:] = np.asarray(alpha_rad, dtype=float).reshape(6)

    def render(self, t: float, frame_index: int) -> tuple[np.ndarray, np.ndarray]:
        """Render the RGB-D frame at time t into the world's buffers: (bgr uint8
        [H, W, 3], depth uint16 [H, W]); valid until the next call.

        ``render_mode`` "full": every pixel. "roi": only the pixels around the white marker
        (colour and depth; ``marker_region``); every other pixel is black with depth 0 (and
        z inf, id -1). The objects' visibility (``visibility``) and the depth a detection
        reads (``render_depth``) are rendered when they are asked for, for this frame only.
        A rendered pixel is the same in both modes (docs/sim.md, "Render modes")."""
        self.last_render = (float(t), int(frame_index))
        pose = self.camera_pose_at(t)
        wp = self.wrist_pose_at(t)
        r = self._renderer
        arm_key = np.concatenate([wp.position, wp.h, wp.n, wp.forearm, self.hand_alpha])
        if self._arm_key is None or self._arm_serial != self._trial_serial or not np.array_equal(arm_key, self._arm_key):
            # the arm moved (else its packed primitives from the last frame are still right)
            r.set_dynamic([(p, 100) for p in arm.hand_primitives(wp.position, wp.h, wp.n, wp.forearm, self.hand_alpha)])
            self._arm_key, self._arm_serial = arm_key, self._trial_serial
        rot_cw = np.ascontiguousarray(pose.rot_cw)
        rot_wc = np.ascontiguousarray(pose.rot_wc)
        s = self.sensor
        self._starts = table_starts(self.noise.offsets(frame_index), self.depth.size)
        slot = int(frame_index) % VISIBILITY_FRAMES
        self._frame_key = (self._trial_serial, int(frame_index))
        self.render_counts["frames"] += 1
        if self.render_mode == "full":
            r.render(rot_cw, pose.t_cw, rot_wc, pose.pos)
            self._sensor(0, 0, self.intrinsics.width, self.intrinsics.height, s.color_sigma > 0)
            self._dirty.clear()
            self._store_visibility(slot, int(frame_index))
            self.render_counts["pixels"] += self.depth.size
            return r.color, self.depth
        self._blank_dirty()
        r.begin(rot_cw, pose.t_cw, rot_wc, pose.pos)
        self._vis_key[slot] = -1  # this frame's visibility: rendered when asked for
        self._stats_done = False
        rect = r.rect_of(emissive=True)
        if rect is not None:
            self._render_rect(grow_rect(rect, self.marker_margin_px, self.intrinsics), color=True)
        return r.color, self.depth

    # ------------------------------------------------------------------ "roi" render mode

    def _sensor(self, x0: int, y0: int, x1: int, y1: int, color: bool, renderer: SceneRenderer | None = None,
                out: np.ndarray | None = None, step: int = 1) -> None:
        """The D455 model over a region of ``renderer``'s z (default: the image's renderer,
        into the world's depth); ``step`` > 1: a coarse renderer of the image's grid pixels."""
        s, r = self.sensor, renderer if renderer is not None else self._renderer
        full_w, full_h = (-1, -1) if step == 1 else (self.intrinsics.width, self.intrinsics.height)
        sensor_kernel(r.zbuf, self.depth if out is None else out, r.color, self.noise.gauss, self.noise.unif,
                      self.noise.color_noise(s.color_sigma), self._starts, s.depth_k_per_m, s.min_z_m, s.max_z_m,
                      self.intrinsics.depth_scale, s.drop_base, s.drop_edge, s.edge_step_rel, s.drop_border,
                      s.border_px, bool(color), int(x0), int(y0), int(x1), int(y1), int(step), int(full_w),
                      int(full_h))  # every argument: one compiled signature

    def _render_rect(self, rect: tuple[int, int, int, int], color: bool) -> None:
        """Depth (and with ``color`` the colour) of the pixels of ``rect`` (clipped), as the
        full render gives them: z one pixel around it too (the depth-step rule reads it)."""
        x0, y0, x1, y1 = rect
        if x1 <= x0 or y1 <= y0:
            return
        intr = self.intrinsics
        zx0, zy0, zx1, zy1 = max(x0 - 1, 0), max(y0 - 1, 0), min(x1 + 1, intr.width), min(y1 + 1, intr.height)
        r = self._renderer
        r.render_region(zx0, zy0, zx1, zy1, RC_COLOR if color else 0)
        if color:  # the one-pixel apron is z only: no colour outside the rectangle
            c = r.color
            c[zy0:y0, zx0:zx1] = 0
            c[y1:zy1, zx0:zx1] = 0
            c[zy0:zy1, zx0:x0] = 0
            c[zy0:zy1, x1:zx1] = 0
        self._dirty.append((zx0, zy0, zx1, zy1))
        self._sensor(x0, y0, x1, y1, color and self.sensor.color_sigma > 0)
        self.render_counts["pixels"] += (x1 - x0) * (y1 - y0)

    def _blank_dirty(self) -> None:
        """Clear what the last frame rendered (black, depth 0, z inf, id -1)."""
        r = self._renderer
        for x0, y0, x1, y1 in self._dirty:
            r.zbuf[y0:y1, x0:x1] = np.inf
            r.idbuf[y0:y1, x0:x1] = -1
            r.color[y0:y1, x0:x1] = 0
            self.depth[y0:y1, x0:x1] = 0
        self._dirty.clear()

    def _store_visibility(self, slot: int, frame_index: int) -> None:
        self._vis[slot] = self._renderer.stats
        self._vis_key[slot, 0] = self._trial_serial
        self._vis_key[slot, 1] = int(frame_index)

    def _current(self, frame_index: int) -> bool:
        """True when ``frame_index`` is the last render, in the current trial."""
        return self._frame_key == (self._trial_serial, int(frame_index))

    def _render_visibility(self) -> None:
        """"roi": cast the objects' rectangles (z, ids, silhouette mask) and count their
        visibility for the last render."""
        r = self._renderer
        n_obj = min(len(self._t().placed), MAX_OBJECTS)
        for k in range(n_obj):
            rect = r.rect_of(np.array([k], dtype=np.float64))
            if rect is None:
                continue
            r.render_region(*rect, RC_MASK)
            self._dirty.append(rect)
            self.render_counts["stats_pixels"] += (rect[2] - rect[0]) * (rect[3] - rect[1])
        r.stats_pass()
        self._stats_done = True
        self._store_visibility(self._frame_key[1] % VISIBILITY_FRAMES, self._frame_key[1])

    def render_depth(self, frame, boxes, grow: float = 0.5, pad_px: int = 2) -> int:  # noqa: ANN001 - rt.camera.base.Frame
        """"roi" render mode: render the depth that an object estimate of each box reads
        (the box grown by ``grow`` x its larger side + ``pad_px`` on every side, clipped)
        for the last render, into the world's depth and into ``frame.depth`` (a copy of it,
        e.g. a frame ring's slot); colour is not rendered. Returns the pixels rendered; 0
        in "full" mode (everything is rendered). A frame that is not the last render cannot
        be completed any more: counted in ``render_counts["stale_depth_reads"]``."""
        if self.render_mode == "full" or not boxes:
            return 0
        if not self._current(frame.index):
            self.render_counts["stale_depth_reads"] += 1
            return 0
        done = 0
        for rect in dict.fromkeys(grow_box(b, grow, pad_px, self.intrinsics) for b in boxes):  # a confusion repeats a box
            self._render_rect(rect, color=False)
            x0, y0, x1, y1 = rect
            if frame.depth is not self.depth and x1 > x0 and y1 > y0:
                frame.depth[y0:y1, x0:x1] = self.depth[y0:y1, x0:x1]
            done += max(x1 - x0, 0) * max(y1 - y0, 0)
        self.render_counts["depth_pixels"] += done
        return done

    def render_grid(self, frame, step: int) -> np.ndarray | None:  # noqa: ANN001 - rt.camera.base.Frame
        """The depth of every ``step``-th pixel of ``frame`` from (0, 0) (uint16 [ceil(H /
        step), ceil(W / step)], the shape of ``frame.depth[::step, ::step]``): what the
        depth proposals read (``rt.perception.depth_proposals``). For the last render, in
        either render mode, a coarse renderer casts the image's grid pixels with their own
        noise and drop draws: each equals the full render's pixel except where the
        depth-step drop rule differs (it reads the grid's neighbours; docs/sim.md), and
        both modes give the same grid. An older frame (a real-time SIL's detector thread
        reads frames the camera has moved past): "full" mode takes that view of the
        frame's own depth; "roi" cannot, and returns None (counted in ``render_counts
        ["stale_depth_reads"]``). The coarse grid is the world's buffer, valid until the
        next call."""
        step = int(step)
        if not self._current(frame.index):
            if self.render_mode == "full":
                return frame.depth[::step, ::step]
            self.render_counts["stale_depth_reads"] += 1
            return None
        g = self._grid_renderers.get(step)
        intr = self.intrinsics
        if g is None:
            gw, gh = -(-intr.width // step), -(-intr.height // step)
            r = self._renderer
            g = SceneRenderer(gw, gh, intr.fx / step, intr.fy / step, intr.ppx / step, intr.ppy / step, r.env,
                              r.env_bgr)
            g.world = r.world  # the same primitives (shared: set once per trial, the arm per frame)
            self._grid_renderers[step] = g
            self._grid_depth[step] = np.zeros((gh, gw), dtype=np.uint16)
        g.n_static, g.n = self._renderer.n_static, self._renderer.n
        pose = self.camera_pose_at(self.last_render[0])
        g.begin(np.ascontiguousarray(pose.rot_cw), pose.t_cw, np.ascontiguousarray(pose.rot_wc), pose.pos)
        g.render_region(0, 0, g.width, g.height, 0)
        out = self._grid_depth[step]
        self._sensor(0, 0, g.width, g.height, False, renderer=g, out=out, step=step)
        self.render_counts["grid_pixels"] += out.size
        return out

    def visibility(self, frame_index: int) -> np.ndarray | None:
        """Per-object visibility of the render of ``frame_index`` in the current trial, or
        None when it was not rendered (or is more than ``VISIBILITY_FRAMES`` renders old):
        int32 [n_objects, STAT_COLS], row k = the trial's object k, columns
        ``rt.sim.render.STAT_*`` (silhouette pixels, visible pixels, visible and silhouette
        pixel boxes). A copy. In "roi" render mode the last render's is computed here, when
        first asked for."""
        slot = int(frame_index) % VISIBILITY_FRAMES
        if self._vis_key[slot, 0] != self._trial_serial or self._vis_key[slot, 1] != int(frame_index):
            if self.render_mode == "full" or not self._current(frame_index) or self._stats_done:
                return None
            self._render_visibility()
        return self._vis[slot, : len(self._t().placed)].copy()

    @property
    def id_buffer(self) -> np.ndarray:
        """Per-pixel object index of the last render (index into the trial's objects;
        100 = the arm; -1 none; -2/-3/-4 table/floor/wall)."""
        return self._renderer.idbuf

    def frame_dropped(self, frame_index: int) -> bool:
        return self.noise.frame_dropped(frame_index, self.sensor.frame_drop_p)

    # ------------------------------------------------------------------ contact

    def contact_for_hand(self, t: float, angles_rad: np.ndarray | None = None) -> contact.Contact | None:
        """Where the digits meet the object the hand is around at time t (None: the
        hand is not around any object; see ``contact.CAPTURE_*``).

        Per DOF, while it has not touched, its contact angle follows the geometry of
        the current hand placement; once the digit reaches it (the hand's actual angle,
        ``set_hand_angles`` or ``angles_rad``), it is frozen: the object now moves with
        the hand at that digit. A digit that had already closed past the object when the
        hand got around it, or when the object first came into its plane later, is
        ``pushed``: the object rests against it (its contact is its angle then; see
        ``apply_contact``)."""
        if angles_rad is not None:
            self.set_hand_angles(angles_rad)
        tr = self._t()
        wp = self.wrist_pose_at(t)
        keep = self._contact.object_id if self._contact is not None else None
        best: tuple[float, str, str, np.ndarray] | None = None
        for o, g in zip(tr.placed, tr.grips, strict=True):
            where = contact.placement(g, wp.position, wp.h, wp.n)
            alpha = contact.contact_alpha(o.class_name, where)
            if alpha is None:
                continue
            geo = contact.GEOMETRY[o.class_name]
            err = abs(where.c - geo.c_nom) + abs(where.depth - geo.g_nom - CLASSES[o.class_name].grip_radius_m)
            if o.id == keep:
                err = -1.0  # the object in the hand stays the one in the hand
            if best is None or err < best[0]:
                best = (err, o.id, o.class_name, alpha)
        if best is None:
            self._contact = None
            return None
        _, oid, name, geo_alpha = best
        geo_alpha = geo_alpha.copy()
        geo_alpha[contact.THUMB_ROT] = np.nan
        if self._contact is None or self._contact.object_id != oid:
            # onset: every digit's contact is new
            self.pushed = np.zeros(6, dtype=bool)
            self.touched = np.zeros(6, dtype=bool)
            alpha = geo_alpha
            new = np.ones(6, dtype=bool)
        else:
            prev = self._contact.alpha_rad
            alpha = np.where(self.touched, prev, geo_alpha)
            new = ~self.touched & np.isnan(prev)  # the object first comes into this digit's plane
        # a new contact behind a digit already closed past it (at onset, or a handle entering
        # a curled finger later): the object cannot pass through the digit, it rests against it
        past = new & np.isfinite(geo_alpha) & (self.hand_alpha > geo_alpha + math.radians(0.5))
        if np.any(past):
            self.pushed = self.pushed | past
            self.touched = self.touched | past
            alpha = np.where(past, self.hand_alpha, alpha)
        reached = np.isfinite(alpha) & (self.hand_alpha >= alpha - math.radians(0.2))
        self.touched = self.touched | reached
        self._contact = contact.make_contact(oid, name, alpha)
        return self._contact

    def apply_contact(self, hand_model, t: float, angle_map) -> contact.Contact | None:  # noqa: ANN001
        """Compute the contact at t and hand it to the emulator's ``HandModel``
        (``set_contact``) when it changed (object, or > 0.5 register units).

        Squeeze: the object is held between the thumb bend and the fingers, and is free to
        move between them, so it settles where the thumb's push equals the sum of the
        fingers' (Newton's third law for the squeezed object). With each digit's
        compression c (register units past where it meets the object; a digit that had
        closed past the object before the hand arrived, ``pushed``, meets it where it was)
        and the class's one contact stiffness, the object shifts by
        s = (c_thumb - sum c_finger) / (n + 1) toward the fingers: the thumb reads
        k (c_thumb - s), finger i k (c_i + s), over the n fingers still pressed (a digit
        that the shift frees reads 0). Only while the thumb and at least one finger press;
        otherwise each digit reads its own compression (the table holds the object). The
        shift is taken in register units for every digit (their strokes differ by < 2x): an
        approximation of the geometry that keeps the balance exact in force. Each digit's
        contact is set where that force is its spring force."""
        prev = self._contact
        with hand_model.lock:
            update = getattr(hand_model, "update", None)
            if callable(update):
                update()  # the emulator's physics up to now (a bus read does it otherwise)
            angle_raw = np.asarray(hand_model.angle, dtype=float).copy()
        angles_ok = bool(np.all(np.isfinite(angle_raw)))
        if angles_ok:
            # the object meets the fingers where they are: the emulator's angles, not the
            # bus read-back (up to a cycle old: ~3 deg at full speed, which on a stiff
            # object is a force far past the actuator's stall and latches OVER_CURRENT)
            self.set_hand_angles(angle_map.to_rad(angle_raw))
        c = self.contact_for_hand(t)
        if c is None:
            if prev is not None or self._stale:
                hand_model.set_contact(None)  # released, or the last trial's object
                self._stale = False
            self._applied = False
            return None
        self._stale = False
        raw, k = c.to_emulator(angle_map)
        if angles_ok:
            shift = squeeze_shift(raw - angle_raw, np.isfinite(raw) & (k > 0))
            if shift != 0.0:
                thumb = contact.THUMB_BEND
                raw[thumb] -= shift
                for i in contact.FINGERS:
                    if np.isfinite(raw[i]):
                        raw[i] += shift
        # a digit cannot be pressed harder than its actuator's stall force (it would give
        # way): the contact is never set more than stall_force / k past the finger
        stall_raw = float(getattr(getattr(hand_model, "params", None), "stall_force_raw", 1000.0))
        if angles_ok:
            deep = np.isfinite(raw) & (k > 0)
            cap = angle_raw + stall_raw / np.where(deep, k, 1.0)
            raw = np.where(deep, np.minimum(raw, cap), raw)
        if prev is not None and prev.object_id == c.object_id and self._applied and self._sent is not None:
            praw = self._sent
            same = np.all((np.isnan(raw) & np.isnan(praw)) | (np.abs(np.nan_to_num(raw - praw, nan=1e9)) <= 0.5))
            if same:
                return c
        hand_model.set_contact(raw, k)
        self._sent = raw.copy()
        self._applied = True
        return c

    def reset_contact(self, hand_model) -> None:  # noqa: ANN001 - firmware_bridge.emulator.HandModel
        """Take any object out of the emulated hand (call at a trial's start)."""
        hand_model.set_contact(None)
        self._contact = None
        self._stale = False
        self._applied = False

    def grasp_success(self, forces_n: np.ndarray, angles_rad: np.ndarray | None = None,
                      t: float | None = None, min_force_n: float | None = None) -> tuple[bool, str]:
        """The success rule (``rt.sim.contact.grasp_success``) for the trial's intended
        object, with the contact at ``t`` (None: the last computed contact)."""
        c = self.contact_for_hand(t) if t is not None else self._contact
        f_min = self.min_hold_force_n if min_force_n is None else float(min_force_n)
        return contact.grasp_success(c, self._t().spec.intended_id, forces_n, angles_rad, f_min)


def squeeze_shift(compression: np.ndarray, touching: np.ndarray) -> float:
    """The shift s (register units, toward the fingers) of an object squeezed between the
    thumb bend and the fingers that balances the thumb's push against the fingers' sum
    (``SimWorld.apply_contact``); 0 while the thumb or every finger is off the object.

    compression  [6] register units each digit is past its contact (<= 0: not pressing)
    touching     [6] bool: the digit has a contact with the object at all"""
    thumb = contact.THUMB_BEND
    if not touching[thumb]:
        return 0.0
    active = [i for i in contact.FINGERS if touching[i]]
    while active:
        s = (float(compression[thumb]) - sum(float(compression[i]) for i in active)) / (len(active) + 1)
        if not compression[thumb] - s > 0.0:
            return 0.0  # the fingers do not reach the thumb through the object: the table holds it
        still = [i for i in active if compression[i] + s > 0.0]
        if len(still) == len(active):
            return s
        active = still
    return 0.0
