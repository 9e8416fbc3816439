"""Parallel JIT warm-up for cold starts (empty numba cache).

With an empty numba cache (first start after an install or update) the session's kernels
are compiled by child processes that ``start_background_warmup`` forks at the top of
``Session.run``, before the session starts any thread (a forked child inherits the
imported interpreter; where ``os.fork`` is not usable, ``python -m rt.runtime.warmup JOB``):

- ``render-raycast`` / ``render-frame`` (SIL only): one SIL frame rendered with the other
  half of the renderer's kernels skipped, so each child compiles half (``warm_renderer``),
  plus the marker tracker (``warm_marker_tracker``). The session waits for them before its
  first frame.
- ``loop-blob`` / ``loop-depth`` (a rig that renders nothing: the hardware rig): the loop's
  own kernels, half each: the marker tracker and the gesture function's ``eval_poly6_into``
  (~4 s of compiling that would otherwise run in the session itself, before its first
  command). The session waits for them before its first frame, as for the renderer's.
- ``estimator`` (nice +19): ``ObjectEstimator.estimate`` on two synthetic depth frames,
  one per path of the estimator (support plane; plain k-means when no plane is found),
  leaving out ``object_shape_on_plane``;
- ``shape`` (nice +19): that largest kernel, ``object_shape_on_plane``, compiled directly
  with the estimator's own buffers (the same numba types, which a test checks).

Everything lands in the shared numba cache. The detector path is then loaded by
``warm_object_estimator`` in the session: before the loop in lockstep mode, or, in real
time (``loop.defer_detector_warmup``), on the detector thread once the children exit
(``DeferredDetectorPath``), while the loop already commands the hand. Either way no
kernel is compiled later inside a budgeted stage. With a warm cache (the usual case) no
child is started.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from rt.camera.base import Intrinsics


def _detector_path_dispatchers() -> list:
    from rt.geometry import deproject, kmeans, object_shape, plane_box, support_plane

    names = [
        (plane_box, "object_shape_on_plane"), (support_plane, "fit_support_plane"),
        (kmeans, "kmeans2"), (object_shape, "object_shape"), (deproject, "deproject_box"),
    ]
    return [getattr(m, n) for m, n in names if hasattr(m, n)]


def _loop_dispatchers() -> list:
    from rt.geometry import deproject, marker
    from rt.gesture import sggm

    names = [(marker, "marker_mask"), (marker, "largest_blob"), (deproject, "robust_depth"), (sggm, "eval_poly6_into")]
    return [getattr(m, n) for m, n in names if hasattr(m, n)]


def _render_dispatchers() -> list:
    from rt.sim import d455, render

    return [render.raycast_kernel, render.to_camera_kernel, render.background_kernel, d455.sensor_kernel]


def cache_is_cold(dispatchers: list | None = None) -> bool:
    """True when one of ``dispatchers`` (default: the detector path's) has no numba cache
    index yet (numba internals, guarded: any surprise counts as warm, i.e. no child)."""
    try:
        for d in _detector_path_dispatchers() if dispatchers is None else dispatchers:
            index = d._cache._cache_file._index_path
            if not os.path.exists(index):
                return True
    except (AttributeError, ImportError):
        return False
    return False


def _intrinsics(width: int, height: int) -> Intrinsics:
    """D455-like intrinsics of the synthetic warm-up frames."""
    from rt.camera.base import Intrinsics

    return Intrinsics(width, height, 385.0, 385.0, width / 2, height / 2)


@contextmanager
def _skipped(attrs: list[tuple[object, str]]) -> Iterator[None]:
    """Replace each ``(module, name)`` by a no-op while the block runs (a warm-up child
    leaves those kernels to another child; their outputs are not used), then put it back."""

    def skip(*args: object) -> None:
        return None

    saved = [(m, n, getattr(m, n)) for m, n in attrs]
    try:
        for m, n, _ in saved:
            setattr(m, n, skip)
        yield
    finally:
        for m, n, fn in saved:
            setattr(m, n, fn)


def _estimator_frames(width: int, height: int) -> tuple[Intrinsics, list[np.ndarray]]:
    """Intrinsics and two synthetic depth frames: an object on a farther plane (the
    support-plane path) and a flat wall (no plane under the box: the plain k-means path)."""
    intr = _intrinsics(width, height)
    on_plane = np.full((height, width), 1200, dtype=np.uint16)
    yy, xx = np.mgrid[0:height, 0:width]
    on_plane[(xx - width // 2) ** 2 + (yy - height // 2) ** 2 < 40**2] = 1000
    wall = np.full((height, width), 1000, dtype=np.uint16)
    return intr, [on_plane, wall]


WARM_BOX = (280.5, 200.5, 360.5, 280.5)


def warm_object_estimator(width: int = 640, height: int = 480, skip_shape_kernel: bool = False) -> None:
    """Run ``ObjectEstimator.estimate`` with the session's argument types on both of its
    paths (support plane, and plain k-means when no plane is found). ``skip_shape_kernel``:
    leave ``object_shape_on_plane`` to the ``shape`` child running beside this one (its
    outputs are not used here), so the two children never compile it both."""
    import rt.perception.objects as objects

    intr, frames = _estimator_frames(width, height)
    est = objects.ObjectEstimator()
    with _skipped([(objects, "object_shape_on_plane")] if skip_shape_kernel else []):
        for depth in frames:
            est.estimate(depth, intr, WARM_BOX)


def warm_shape_kernel() -> None:
    """Compile ``object_shape_on_plane`` with exactly the argument types ``estimate`` passes
    (the estimator's own buffers and settings; a horizontal plane under a small box)."""
    from rt.geometry.plane_box import object_shape_on_plane
    from rt.perception.objects import ObjectEstimator

    est = ObjectEstimator()
    rng = np.random.default_rng(0)
    n = min(400, est._obj.shape[0])
    est._obj[:n] = rng.uniform((-0.03, -0.05, 0.6), (0.03, 0.05, 0.66), (n, 3))
    est._plane[:] = (0.0, -1.0, 0.0, 0.05)
    object_shape_on_plane(
        est._obj, n, est._plane, est.lo_pct, est.hi_pct, est.footprint_lo_pct, est.footprint_hi_pct,
        est.rest_gap_m, est.footprint_angles, est.footprint_refine,
        est.footprint_search_points, est.complete_depth, est._scratch, est._tails, est._ext,
        est._position, est._size, est._axes,
    )


def warm_marker_tracker(width: int = 640, height: int = 480) -> None:
    """Track a synthetic white marker 0.6 m away (every kernel of the marker tracker,
    depth and deprojection included)."""
    from rt.camera.base import Frame
    from rt.geometry.marker import MarkerTracker

    intr = _intrinsics(width, height)
    color = np.zeros((height, width, 3), np.uint8)
    yy, xx = np.mgrid[0:height, 0:width]
    color[(xx - width // 2) ** 2 + (yy - height // 2) ** 2 < 12**2] = 255
    depth = np.full((height, width), 600, np.uint16)
    MarkerTracker(width, height).update(Frame(0, 0.0, color, depth, intr))


def warm_gesture_function() -> None:
    """Compile the gesture function's evaluation (``eval_poly6_into``, the types the
    controller passes)."""
    from rt.gesture.sggm import DEGREE, N_DOF, eval_poly6_into

    eval_poly6_into(np.zeros((N_DOF, DEGREE + 1)), 0.0, 1.0, 0.5, np.empty(N_DOF))


LOOP_PARTS = ("blob", "depth")


def warm_loop_kernels(part: str = "all", width: int = 640, height: int = 480) -> None:
    """The ``loop-*`` jobs, half each: ``blob`` the marker's mask and blob kernels (the depth
    kernels skipped: their outputs are not used), ``depth`` its depth and deprojection kernels
    and the gesture function; ``all`` everything."""
    import rt.geometry.marker as marker

    skipped = {"blob": [(marker, "robust_depth"), (marker, "deproject_pixel")],
               "depth": [(marker, "marker_mask"), (marker, "largest_blob")], "all": []}[part]
    with _skipped(skipped):
        warm_marker_tracker(width, height)
    if part in ("depth", "all"):
        warm_gesture_function()


RENDER_PARTS = ("raycast", "frame")


def warm_renderer(camera_width: int = 640, part: str = "all") -> None:
    """Render one SIL frame with the session's buffers. ``part`` splits the renderer's
    kernels between two children: ``raycast`` compiles the ray caster (the other kernels
    are skipped: their outputs are not used) and the marker tracker; ``frame`` the
    background, camera transform and D455 sensor model kernels; ``all`` everything."""
    import rt.sim.render as render
    import rt.sim.world as world_mod

    skipped = {"raycast": [(render, "background_kernel"), (render, "to_camera_kernel"), (world_mod, "sensor_kernel")],
               "frame": [(render, "raycast_kernel")], "all": []}[part]
    with _skipped(skipped):
        world = world_mod.SimWorld(seed=0, camera_width=int(camera_width))
        world.new_trial(0, 0.0)
        world.render(0.5, 0)
    if part in ("raycast", "all"):
        warm_marker_tracker(world.intrinsics.width, world.intrinsics.height)
    if part in ("frame", "all"):
        warm_gesture_function()


JOBS = {"estimator": lambda: warm_object_estimator(skip_shape_kernel=True), "shape": warm_shape_kernel,
        "loop-blob": partial(warm_loop_kernels, "blob"), "loop-depth": partial(warm_loop_kernels, "depth")}
DETECTOR_JOBS = ("estimator", "shape")  # what the detector path needs
NICE = 19  # the detector-path children yield the CPU to the session (and to the renderer child)


def init_numba_target() -> None:
    """Load numba's typing and lowering registries (~0.7 s, otherwise done by the first
    compile or cache load of every process); guarded: numba internals."""
    try:
        from numba.core.registry import cpu_target

        cpu_target.target_context.refresh()
    except (ImportError, AttributeError):
        pass


class ForkedChild:
    """A warm-up child made with ``os.fork``: it inherits the interpreter with numpy, numba
    and the project already imported (a fresh ``python -m rt.runtime.warmup`` pays ~1 s of imports
    and numba set-up first). Same ``poll`` / ``wait`` / ``kill`` as ``subprocess.Popen``."""

    def __init__(self, job: str, fn: Callable[[], None], nice: int = 0) -> None:
        self.job = job
        self.returncode: int | None = None
        pid = os.fork()
        if pid == 0:  # pragma: no cover - the child (coverage does not follow a fork)
            code = 1
            try:
                null = os.open(os.devnull, os.O_RDWR)
                os.dup2(null, 1)
                os.dup2(null, 2)
                if nice:
                    os.nice(nice)
                fn()
                code = 0
            finally:
                os._exit(code)
        self.pid = pid

    def poll(self) -> int | None:
        if self.returncode is None:
            pid, status = os.waitpid(self.pid, os.WNOHANG)
            if pid == self.pid:
                self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            if deadline is not None and time.monotonic() >= deadline:
                raise subprocess.TimeoutExpired(f"rt.runtime.warmup {self.job}", timeout)
            time.sleep(0.01)
        return int(self.returncode)

    def kill(self) -> None:
        if self.returncode is None:
            try:
                os.kill(self.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


class SpawnedChild(subprocess.Popen):
    """A warm-up child started as ``python -m rt.runtime.warmup JOB`` (no ``os.fork``, or threads
    already running)."""

    def __init__(self, job: str, nice: int = 0) -> None:
        self.job = job
        root = str(Path(__file__).resolve().parents[2])
        # the child renices itself (no preexec_fn: not safe once threads run)
        super().__init__([sys.executable, "-m", "rt.runtime.warmup", job, str(int(nice))], cwd=root,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


Child = ForkedChild | SpawnedChild


def start_background_warmup(sil_camera_width: int | None = None) -> list[Child]:
    """Start the children that compile, with an empty numba cache, the detector path's
    kernels (``estimator`` and ``shape``, at nice +19) and, for a SIL session
    (``sil_camera_width``), the renderer's (``render-raycast``, ``render-frame``); none
    when the cache is warm.

    Forked while the process has a single thread (the session calls this before it starts
    any); otherwise, or without ``os.fork``, fresh ``python -m rt.runtime.warmup JOB`` processes
    (no renderer children then: the session compiles the renderer itself)."""
    jobs: list[tuple[str, Callable[[], None], int]] = []
    if cache_is_cold():
        jobs += [(job, JOBS[job], NICE) for job in DETECTOR_JOBS]
    fork = hasattr(os, "fork") and threading.active_count() == 1
    if fork and sil_camera_width is not None and cache_is_cold(_render_dispatchers()):
        width = int(sil_camera_width)
        jobs[:0] = [(f"render-{part}", partial(warm_renderer, width, part), 0) for part in RENDER_PARTS]
    elif fork and sil_camera_width is None and cache_is_cold(_loop_dispatchers()):
        jobs[:0] = [(f"loop-{part}", partial(warm_loop_kernels, part), 0) for part in LOOP_PARTS]
    if not jobs:
        return []
    if fork:
        _init_numba_target()  # once here, not once per child (the session needs it anyway)
        return [ForkedChild(job, fn, nice) for job, fn, nice in jobs]
    return [SpawnedChild(job, nice) for job, _, nice in jobs]


_init_numba_target = init_numba_target


def split_children(children: list[Child]) -> tuple[list[Child], list[Child]]:
    """(the children the first frame waits for: the renderer's and the loop's, the detector
    path's children)."""
    render = [c for c in children if c.job.startswith(("render", "loop"))]
    return render, [c for c in children if c not in render]


class DeferredDetectorPath:
    """Gate of the detector thread while the detector path's children still compile (cold
    cache, real-time session): the loop already runs, the detector waits. ``ready()``
    (called on the detector thread) turns True once the children have exited and
    ``warm_object_estimator`` has loaded their kernels from the cache (or compiled what a
    failed child left out)."""

    def __init__(self, children: list[Child]) -> None:
        self.children = children
        self.ready_boottime_s: float | None = None  # set once ready

    def ready(self) -> bool:
        if self.ready_boottime_s is not None:
            return True
        if any(c.poll() is None for c in self.children):
            return False
        warm_object_estimator()
        from rt.runtime.host import boottime_s

        self.ready_boottime_s = boottime_s()
        return True


def wait_for(children: list[Child], timeout_s: float = 120.0) -> None:
    """Wait for the warm-up children; one that is still running after ``timeout_s`` is
    killed (the session then compiles what is missing itself)."""
    for child in children:
        try:
            child.wait(timeout_s)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()


def stop_children(children: list[Child]) -> None:
    """Kill and reap the children still running (a session that failed while they ran)."""
    for child in children:
        if child.poll() is None:
            child.kill()
            child.wait()


if __name__ == "__main__":  # pragma: no cover - the children
    if len(sys.argv) > 2 and int(sys.argv[2]) and hasattr(os, "nice"):
        os.nice(int(sys.argv[2]))
    JOBS[sys.argv[1] if len(sys.argv) > 1 else "estimator"]()
