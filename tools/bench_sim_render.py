"""Benchmark of the SIL renderer (one core): per-stage time of one RGB-D frame.

    .venv/bin/python tools/bench_sim_render.py [--frames 200] [--width 640] [--seed 0]

Renders a multi-object trial through its whole reach (the arm moves, the head turns)
and prints a table of min / p50 / p95 / max milliseconds per stage: background planes,
world->camera transform + culling, primitive ray casting, sensor model (noise,
drops), and the whole ``SimWorld.render`` call (which also builds the arm primitives),
in wall time and in CPU time of the rendering thread ("render CPU": what one core spends,
not inflated when other processes share the machine).
Numba kernels run single-threaded (no parallel loops), so this is the one-core figure.

The "roi" rows are the render mode of ``--fast`` sessions (docs/sim.md, "Render modes"): a
second world renders the same frames with ``render_mode = "roi"`` (the marker's
surroundings), and on every ``--detector-every``-th frame (the lockstep detector's 5 Hz at
30 fps) what the detector stage asks for: the objects' visibility and the depth of its
boxes (``roi detection`` = those two on that frame; ``roi per frame`` = the mean over
all frames, in CPU time).
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--width", type=int, default=640, choices=(640, 848))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--detector-every", type=int, default=6, help="roi: a detection every N-th frame (default 6)")
    args = ap.parse_args()

    from rt.camera.base import Frame
    from rt.sim import SimWorld, arm
    from rt.sim.d455 import sensor_kernel, table_starts
    from rt.sim.detector import SimDetector
    from rt.sim.render import RC_ALL, background_kernel, raycast_kernel, to_camera_kernel

    w = SimWorld(seed=args.seed, camera_width=args.width)
    spec = w.new_trial(0)
    w.render(0.0, 0)  # compile / load the numba cache
    r = w._renderer
    s = w.sensor
    times: dict[str, list[float]] = {k: [] for k in ("background", "transform+cull", "raycast", "sensor", "render total",
                                                     "render CPU", "roi render CPU", "roi detection CPU",
                                                     "roi per frame CPU")}
    wr = SimWorld(seed=args.seed, camera_width=args.width)
    wr.render_mode = "roi"
    wr.new_trial(0)
    det = SimDetector(wr)
    wr.render(0.0, 0)
    for k in range(args.frames):
        t = spec.end_s * k / max(args.frames - 1, 1)
        t0 = time.perf_counter()
        c0 = time.thread_time()
        w.render(t, k)
        times["render CPU"].append(time.thread_time() - c0)
        times["render total"].append(time.perf_counter() - t0)
        c0 = time.thread_time()
        color, depth = wr.render(t, k)
        roi = time.thread_time() - c0
        times["roi render CPU"].append(roi)
        if k % args.detector_every == 0:
            frame = Frame(k, t, color, depth, wr.intrinsics)
            c0 = time.thread_time()
            wr.visibility(k)  # what the detector stage asks for first (rendered now, kept for the frame)
            extra = time.thread_time() - c0
            boxes = [d.box for d in det.detect_frame(frame)]  # the stage itself: not a render, not timed
            c0 = time.thread_time()
            wr.render_depth(frame, boxes)
            extra += time.thread_time() - c0
            times["roi detection CPU"].append(extra)
            roi += extra
        times["roi per frame CPU"].append(roi)
        pose = w.camera_pose_at(t)
        wp = w.wrist_pose_at(t)
        r.set_dynamic([(p, 100) for p in arm.hand_primitives(wp.position, wp.h, wp.n, wp.forearm, w.hand_alpha)])
        rot_cw, rot_wc = np.ascontiguousarray(pose.rot_cw), np.ascontiguousarray(pose.rot_wc)
        t_cw = pose.t_cw
        r.to_light_cam[:] = rot_cw @ r.to_light_world
        a = time.perf_counter()
        full = (0, 0, r.width, r.height)  # the region arguments the world passes
        background_kernel(rot_wc, pose.pos, r.fx, r.fy, r.cx, r.cy, r.env, r.env_bgr, r.zbuf, r.idbuf, r.color, *full, True)
        b = time.perf_counter()
        to_camera_kernel(r.world, r.n, rot_cw, t_cw, r.fx, r.fy, r.cx, r.cy, r.width, r.height, r.cam, r.rects)
        c = time.perf_counter()
        raycast_kernel(r.cam, r.rects, r.n, r.fx, r.fy, r.cx, r.cy, r.to_light_cam, r.ambient, r.zbuf, r.idbuf, r.color,
                       r.maskbuf, r.stats, *full, RC_ALL)
        d = time.perf_counter()
        sensor_kernel(r.zbuf, w.depth, r.color, w.noise.gauss, w.noise.unif, w.noise.color_noise(s.color_sigma),
                      table_starts(w.noise.offsets(k), w.depth.size), s.depth_k_per_m, s.min_z_m, s.max_z_m, 0.001, s.drop_base, s.drop_edge,
                      s.edge_step_rel, s.drop_border, s.border_px, s.color_sigma > 0, *full)
        e = time.perf_counter()
        times["background"].append(b - a)
        times["transform+cull"].append(c - b)
        times["raycast"].append(d - c)
        times["sensor"].append(e - d)
    print(f"SIL renderer, {args.width}x480, {args.frames} frames, {r.n} primitives, "
          f"CPU {platform.processor() or platform.machine()}, {os.cpu_count()} cores (kernels single-threaded)")
    print(f"load average at the end: {os.getloadavg()[0]:.2f} (min = least disturbed by other processes)")
    print(f"{'stage':<16}{'min ms':>9}{'p50 ms':>9}{'p95 ms':>9}{'max ms':>9}")
    for name, v in times.items():
        a = np.array(v) * 1e3
        print(f"{name:<16}{a.min():>9.2f}{np.percentile(a, 50):>9.2f}{np.percentile(a, 95):>9.2f}{a.max():>9.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
