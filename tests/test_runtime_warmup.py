"""rt.runtime.warmup: the cold-cache warm-up children compile exactly what the session will call."""

from __future__ import annotations

import os
import subprocess
import time
from typing import Any

import numba
import pytest

import rt.geometry.plane_box as plane_box
import rt.perception.objects as objects
from rt.runtime import warmup


def _recorder(calls: list[tuple[Any, ...]]):
    def record(*args: Any) -> None:
        calls.append(tuple(numba.typeof(a) for a in args))

    return record


def test_shape_child_compiles_the_signature_estimate_uses(monkeypatch: pytest.MonkeyPatch) -> None:
    seen_by_estimate: list[tuple[Any, ...]] = []
    monkeypatch.setattr(objects, "object_shape_on_plane", _recorder(seen_by_estimate))
    warmup.warm_object_estimator()
    assert len(seen_by_estimate) == 1, "the synthetic frame must take the support-plane path"

    seen_by_child: list[tuple[Any, ...]] = []
    monkeypatch.setattr(plane_box, "object_shape_on_plane", _recorder(seen_by_child))
    warmup.warm_shape_kernel()
    assert seen_by_child == seen_by_estimate  # same numba types: the child's cache entry is the one used


def test_estimator_child_covers_both_paths_and_leaves_the_shape_kernel(monkeypatch: pytest.MonkeyPatch) -> None:
    on_plane: list[tuple[Any, ...]] = []
    plain: list[tuple[Any, ...]] = []
    monkeypatch.setattr(objects, "object_shape_on_plane", _recorder(on_plane))
    monkeypatch.setattr(objects, "object_shape", _recorder(plain))
    recorder = objects.object_shape_on_plane
    warmup.warm_object_estimator(skip_shape_kernel=True)
    assert on_plane == [], "left to the shape child"
    assert len(plain) == 1, "the wall frame must take the plain k-means path"
    assert objects.object_shape_on_plane is recorder, "restored after the run"


def test_no_children_with_a_warm_cache(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(warmup, "cache_is_cold", lambda dispatchers=None: False)
    assert warmup.start_background_warmup() == []
    warmup.wait_for([])  # nothing to wait for


def test_every_job_is_a_known_child() -> None:
    assert set(warmup.JOBS) == {"estimator", "shape", "loop-blob", "loop-depth"}
    assert all(callable(fn) for fn in warmup.JOBS.values())


def test_forked_child_runs_its_job_and_reports_its_exit(tmp_path) -> None:
    mark = tmp_path / "ran"
    child = warmup.ForkedChild("t", lambda: mark.write_text("yes"))
    assert child.wait(10.0) == 0 and mark.read_text() == "yes"

    def fail() -> None:
        raise RuntimeError("compile failed")

    assert warmup.ForkedChild("f", fail).wait(10.0) == 1  # an error in the job is its exit code


def test_forked_child_wait_times_out_and_kill_reaps(tmp_path) -> None:
    child = warmup.ForkedChild("slow", lambda: time.sleep(30))
    with pytest.raises(subprocess.TimeoutExpired):
        child.wait(0.1)
    warmup.stop_children([child])
    assert child.returncode is not None and child.returncode < 0  # killed


def test_deferred_detector_path_is_ready_once_the_children_exit(monkeypatch: pytest.MonkeyPatch) -> None:
    loaded: list[int] = []
    monkeypatch.setattr(warmup, "warm_object_estimator", lambda: loaded.append(1))
    child = warmup.ForkedChild("estimator", lambda: time.sleep(0.3))
    gate = warmup.DeferredDetectorPath([child])
    assert not gate.ready() and loaded == []
    child.wait(10.0)
    assert gate.ready() and loaded == [1] and gate.ready_boottime_s is not None
    assert gate.ready() and loaded == [1]  # loaded once


def test_renderer_children_split_the_kernels_of_one_render(monkeypatch: pytest.MonkeyPatch) -> None:
    import rt.sim.render as render
    import rt.sim.world as world_mod

    kernels = [(render, "background_kernel"), (render, "to_camera_kernel"), (render, "raycast_kernel"),
               (world_mod, "sensor_kernel")]
    seen: dict[str, list[str]] = {}
    monkeypatch.setattr(warmup, "warm_marker_tracker", lambda w, h: None)
    for part in (*warmup.RENDER_PARTS, "all"):
        calls: list[str] = []
        for m, n in kernels:
            monkeypatch.setattr(m, n, (lambda name, out: (lambda *a: out.append(name)))(n, calls))
        warmup.warm_renderer(640, part)
        seen[part] = calls
        for m, n in kernels:  # the skipped kernels are put back
            assert getattr(m, n).__name__ == "<lambda>"
    assert seen["raycast"] == ["raycast_kernel"]
    assert sorted(seen["frame"]) == ["background_kernel", "sensor_kernel", "to_camera_kernel"]
    assert sorted(seen["raycast"] + seen["frame"]) == sorted(seen["all"])  # together: every kernel, once


def test_cold_start_forks_renderer_and_detector_children(monkeypatch: pytest.MonkeyPatch) -> None:
    made: list[tuple[str, int]] = []

    class Rec:
        def __init__(self, job, fn, nice=0):  # noqa: ANN001
            made.append((job, nice))
            self.job = job

    monkeypatch.setattr(warmup, "ForkedChild", Rec)
    monkeypatch.setattr(warmup, "cache_is_cold", lambda dispatchers=None: True)
    monkeypatch.setattr(warmup.threading, "active_count", lambda: 1)
    children = warmup.start_background_warmup(sil_camera_width=640)
    assert made == [("render-raycast", 0), ("render-frame", 0), ("estimator", warmup.NICE), ("shape", warmup.NICE)]
    render, detector = warmup.split_children(children)
    assert [c.job for c in render] == ["render-raycast", "render-frame"]
    assert [c.job for c in detector] == ["estimator", "shape"]
    made.clear()
    children = warmup.start_background_warmup(sil_camera_width=None)  # a real session: no renderer
    assert made == [("loop-blob", 0), ("loop-depth", 0), ("estimator", warmup.NICE), ("shape", warmup.NICE)]
    first, detector = warmup.split_children(children)
    assert [c.job for c in first] == ["loop-blob", "loop-depth"]  # the loop's kernels: waited for before the loop
    assert [c.job for c in detector] == ["estimator", "shape"]


def _niceness_of(pid: int) -> int | None:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return int(fh.read().rsplit(")", 1)[1].split()[16])  # field 19: nice
    except (OSError, IndexError, ValueError):
        return None


def test_spawned_child_fallback_runs_a_job_at_its_niceness() -> None:
    # the fallback when the process already runs threads: a fresh ``python -m rt.runtime.warmup JOB NICE``
    base = os.nice(0)
    child = warmup.SpawnedChild("shape", nice=5)
    assert child.job == "shape" and child.args[-2:] == ["shape", "5"]
    seen: set[int] = set()
    while child.poll() is None:  # the child renices itself before its job (numba import: > 0.3 s)
        n = _niceness_of(child.pid)
        if n is not None:
            seen.add(n)
        time.sleep(0.005)
    assert child.returncode == 0
    assert min(base + 5, 19) in seen, f"the child never ran at nice {min(base + 5, 19)} (seen {sorted(seen)})"
    assert seen <= {base, min(base + 5, 19)}


def test_forked_children_run_at_the_niceness_they_are_given(tmp_path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The real cold-start set: the detector path's children yield the CPU (nice +NICE over
    the session), the renderer's run at the session's own niceness."""
    base = os.nice(0)

    def record(name: str):  # noqa: ANN202
        return lambda *a: (tmp_path / name).write_text(str(os.nice(0)))

    monkeypatch.setattr(warmup, "cache_is_cold", lambda dispatchers=None: True)
    monkeypatch.setattr(warmup.threading, "active_count", lambda: 1)
    monkeypatch.setattr(warmup, "_init_numba_target", lambda: None)
    monkeypatch.setattr(warmup, "JOBS", {"estimator": record("estimator"), "shape": record("shape")})
    monkeypatch.setattr(warmup, "warm_renderer", lambda width, part: record(f"render-{part}")())
    children = warmup.start_background_warmup(sil_camera_width=640)
    assert all(isinstance(c, warmup.ForkedChild) for c in children)
    for c in children:
        assert c.wait(20) == 0, c.job
    got = {c.job: int((tmp_path / c.job).read_text()) for c in children}
    detector_nice = min(base + warmup.NICE, 19)
    assert got == {"render-raycast": base, "render-frame": base, "estimator": detector_nice, "shape": detector_nice}
