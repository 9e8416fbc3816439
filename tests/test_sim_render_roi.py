"""The SIL's "roi" render (``[sim] render``; docs/sim.md, "Render modes") gives the pipeline
the same outputs as the full render.

Tolerance: **zero** (bit-identical), for every pixel the pipeline reads and for everything it
derives from them: marker pixel and wrist xyz of every frame, every detection (class, box,
score) and its object estimate (position, size), and each trial's decided object, success,
duration, R² and RMSE. Why zero and not a few millimetres: the cheap path runs the same
kernels on the same pixels (a pixel's ray, z-buffer order, shading and sensor noise, read from
the seeded tables at its own index, do not depend on the region it is rendered in), so any
difference at all means a pixel was read that was not rendered, i.e. a bug, not noise.
Measured before choosing it: 0 differences over `prosthand run --sim --fast --trials 12
--seed 3` (2678 frames, 2650 with a tracked wrist, 450 detector runs, 720 objects) and the
frame-level sweep below.

The sweep's precondition is checked too: in full renders no pixel outside the marker's
screen rectangle passes the tracker's marker mask (only the emissive marker is near white),
which is what lets the tracker's whole-image search on a "roi" frame find what it finds on
the full one. ``test_a_too_small_region_is_caught`` shows the comparison fails when the cheap
path leaves out pixels the pipeline reads (a depth region smaller than the estimator's
support-plane margin; a marker region smaller than the marker).
"""

from __future__ import annotations

import numpy as np
import pytest

from rt.camera.base import Frame
from rt.config import load_config
from rt.errors import ConfigError
from rt.geometry.marker import MarkerTracker
from rt.perception.objects import ObjectEstimator
from rt.rigs import rig_for
from rt.session import RunOptions, Session
from rt.session.listeners import PipelineListener
from rt.sim.detector import SimDetector
from rt.sim.world import SimWorld, grow_rect


def _marker_like(color: np.ndarray) -> np.ndarray:
    t = MarkerTracker(color.shape[1], color.shape[0])
    lo, hi = color.min(axis=2).astype(int), color.max(axis=2).astype(int)
    return (lo >= t.v_min) & (hi - lo <= t.sat_max)


def _sweep(seed: int, layout: str, trials: int, step: int, grow: float = 0.5, marker_margin: int | None = None) -> dict:
    """Full and "roi" worlds side by side over whole trials: the pipeline's readers (marker
    tracker, SIL detector stage, object estimator) on ring-like copies of each frame.
    Returns the counts of frames and of differences."""
    full, roi = SimWorld(seed=seed, layout=layout), SimWorld(seed=seed, layout=layout)
    roi.render_mode = "roi"
    if marker_margin is not None:
        roi.marker_margin_px = marker_margin
    det_f, det_r = SimDetector(full), SimDetector(roi)
    trk_f, trk_r = MarkerTracker(640, 480), MarkerTracker(640, 480)
    est_f, est_r = ObjectEstimator(), ObjectEstimator()
    out = {"frames": 0, "detections": 0, "estimates": 0, "pixel_diff": 0, "outside_not_blank": 0,
           "marker_like_outside": 0, "wrist_diff": 0, "vis_diff": 0, "det_diff": 0, "est_diff": 0, "max_est_m": 0.0}
    for i in range(trials):
        spec = full.new_trial(i, 0.0)
        roi.new_trial(i, 0.0)
        trk_f.reset()
        trk_r.reset()
        for k in range(0, int(spec.end_s * 30), step):
            t = k / 30.0
            cf, zf = full.render(t, k)
            cr, zr = roi.render(t, k)
            ff = Frame(k, t, cf.copy(), zf.copy(), full.intrinsics)  # what the frame ring holds
            fr = Frame(k, t, cr.copy(), zr.copy(), roi.intrinsics)
            out["frames"] += 1
            rect = roi._renderer.rect_of(emissive=True)
            inside = np.zeros(cf.shape[:2], bool)
            if rect is not None:
                x0, y0, x1, y1 = grow_rect(rect, roi.marker_margin_px, roi.intrinsics)
                inside[y0:y1, x0:x1] = True
            out["pixel_diff"] += int(np.count_nonzero(np.any(cf != cr, axis=2)[inside]) + np.count_nonzero((zf != zr)[inside]))
            out["outside_not_blank"] += int(np.count_nonzero(cr[~inside]) + np.count_nonzero(zr[~inside]))
            out["marker_like_outside"] += int(np.count_nonzero(_marker_like(cf)[~inside]))
            wf, wr = trk_f.update(ff), trk_r.update(fr)
            if (wf is None) != (wr is None) or (wf is not None and not np.array_equal(wf, wr)) or trk_f.pixel != trk_r.pixel:
                out["wrist_diff"] += 1
            if not np.array_equal(full.visibility(k), roi.visibility(k)):
                out["vis_diff"] += 1
            df, dr = det_f.detect_frame(ff), det_r.detect_frame(fr)
            if df != dr:
                out["det_diff"] += 1
                continue
            out["detections"] += len(dr)
            roi.render_depth(fr, [d.box for d in dr], grow=grow)
            for d in dr:
                a, b = est_f.estimate(ff.depth, ff.intrinsics, d.box), est_r.estimate(fr.depth, fr.intrinsics, d.box)
                if a is None or b is None:
                    out["est_diff"] += int((a is None) != (b is None))
                    continue
                out["estimates"] += 1
                err = max(float(np.max(np.abs(a.position - b.position))), float(np.max(np.abs(a.size - b.size))))
                out["max_est_m"] = max(out["max_est_m"], err)
                out["est_diff"] += int(err != 0.0)
    return out


@pytest.mark.parametrize(("seed", "layout"), [(3, "multi"), (5, "single")])
def test_roi_frames_give_the_readers_the_same_outputs(seed: int, layout: str) -> None:
    r = _sweep(seed, layout, trials=3, step=3)
    assert r["frames"] > 120 and r["detections"] > 80 and r["estimates"] > 80, r
    assert r["marker_like_outside"] == 0, r  # the precondition: only the marker is near white
    assert r["outside_not_blank"] == 0, r  # what is not rendered is black, depth 0
    for key in ("pixel_diff", "wrist_diff", "vis_diff", "det_diff", "est_diff"):
        assert r[key] == 0, (key, r)
    assert r["max_est_m"] == 0.0, r


def test_a_too_small_region_is_caught() -> None:
    """The comparison can fail: a depth region smaller than the estimator's support-plane
    margin (0.5 x the box) changes the estimates; a marker region 3 px inside the marker's
    screen rectangle cuts the blob the tracker finds (its pixels that are rendered are
    still the full render's)."""
    small = _sweep(3, "multi", trials=1, step=3, grow=0.1)
    assert small["est_diff"] > 0, small
    cut = _sweep(3, "multi", trials=1, step=3, marker_margin=-3)
    assert cut["pixel_diff"] == 0 and cut["wrist_diff"] > 0, cut


class _Outputs(PipelineListener):
    """The pipeline's outputs per frame (wrist) and per detector run (objects)."""

    reads_frames = False

    def __init__(self) -> None:
        self.wrist: list[tuple[int, bool, tuple[float, ...]]] = []
        self.found: list[tuple[int, list[tuple]]] = []

    def on_frame(self, pipe, snap) -> None:  # noqa: ANN001
        self.wrist.append((snap.frame_time_ns, snap.wrist_ok, tuple(snap.wrist.tolist()) if snap.wrist_ok else ()))

    def on_detections(self, pipe, result) -> None:  # noqa: ANN001
        self.found.append((result.frame_seq, [(f.class_name, tuple(f.xyz.tolist()), tuple(f.size.tolist()), f.box, f.score)
                                              for f in result.value]))


def _session(render: str, trials: int = 2, seed: int = 3) -> tuple[dict, _Outputs, str]:
    cfg = load_config(None, overrides={"sim": {"render": render}})
    rec = _Outputs()
    s = Session(cfg, RunOptions(sim=True, fast=True, trials=trials, seed=seed, progress=False), listeners=[rec])
    rep = s.run()
    return rep, rec, s.rig.world.render_mode


def test_a_fast_session_decides_and_grasps_the_same_with_either_render() -> None:
    (rf, of, mf), (rr, orr, mr) = _session("full"), _session("auto")
    assert (mf, mr) == ("full", "roi")
    keep = ("intended", "decided", "success", "outcome", "duration_s", "r2", "rmse_deg", "decision_doc", "frames")
    assert [{k: t[k] for k in keep} for t in rf["trials"]] == [{k: t[k] for k in keep} for t in rr["trials"]]
    assert len(of.wrist) > 200 and sum(w[1] for w in of.wrist) > 200
    assert of.wrist == orr.wrist  # every frame's tracked wrist, to the bit
    assert len(of.found) > 20 and of.found == orr.found  # every detector run's objects
    assert any("SIL render 'roi'" in n for n in rr["notes"]) and any("SIL render 'full'" in n for n in rf["notes"])


class _FrameReader(PipelineListener):
    """A listener that does not say whether it reads frames (a recorder would)."""


def test_the_render_mode_follows_config_clock_and_listeners() -> None:
    from rt.bench.shadow import ShadowIntent
    from rt.runtime.events import EventLog
    from rt.session.pipeline import Pipeline

    def mode(render: str, fast: bool, listeners: list) -> str:
        cfg = load_config(None, overrides={"sim": {"render": render}})
        rig = rig_for(cfg, sim=True, fast=fast, rate_hz=30, seed=0)
        rig.open()
        try:
            Pipeline(cfg=cfg, opts=RunOptions(sim=True, fast=fast), rig=rig, events=EventLog(), rate_hz=30,
                     listeners=listeners)
            return rig.world.render_mode
        finally:
            rig.close()

    cfg = load_config(None)
    shadow = ShadowIntent(cfg.intent, ["mtr-gie"])
    assert mode("auto", True, []) == "roi"
    assert mode("auto", True, [shadow]) == "roi"  # says it reads no frames
    assert mode("auto", True, [_FrameReader()]) == "full"  # may read whole frames: the full render
    assert mode("full", True, []) == "full"
    assert mode("auto", False, []) == "full"  # real time: the detector thread reads older frames
    with pytest.raises(ConfigError, match="sim.render = 'roi' needs --fast"):
        mode("roi", False, [])
    with pytest.raises(ConfigError, match="_FrameReader read whole frames"):
        mode("roi", True, [_FrameReader()])
    # a world built from the config alone (``record --source sim``) renders every pixel
    roi_cfg = load_config(None, overrides={"sim": {"render": "roi"}})
    assert SimWorld.from_config(roi_cfg).render_mode == "full"


def test_a_stale_frame_is_counted_not_completed() -> None:
    w = SimWorld(seed=1)
    w.render_mode = "roi"
    w.new_trial(0, 0.0)
    c, z = w.render(0.0, 0)
    old = Frame(0, 0.0, c.copy(), z.copy(), w.intrinsics)
    w.render(1 / 30, 1)
    assert w.visibility(0) is None  # not rendered for that frame, and too late now
    before = old.depth.copy()
    assert w.render_depth(old, [(200.0, 200.0, 260.0, 260.0)]) == 0 and w.render_counts["stale_depth_reads"] == 1
    assert np.array_equal(old.depth, before)  # nothing written into it
    with pytest.raises(ValueError, match="render_mode"):
        w.render_mode = "half"


def test_the_depth_grid_is_the_full_renders_grid_but_for_edge_drops() -> None:
    """``render_grid`` (the depth proposals' coarse grid): a coarse renderer casts the
    image's grid pixels, the same in both render modes; a grid pixel differs from the full
    render's own pixel only where the depth-step drop rule (read on the grid's
    neighbours) drops one of the two."""
    full, roi = SimWorld(seed=3, layout="multi"), SimWorld(seed=3, layout="multi")
    roi.render_mode = "roi"
    total = differ = 0
    for i in range(2):
        spec = full.new_trial(i, 0.0)
        roi.new_trial(i, 0.0)
        for k in range(0, int(spec.end_s * 30), 9):
            t = k / 30.0
            cf, zf = full.render(t, k)
            cr, zr = roi.render(t, k)
            pixels = zf[::8, ::8].copy()
            a = full.render_grid(Frame(k, t, cf.copy(), zf.copy(), full.intrinsics), 8).copy()
            b = roi.render_grid(Frame(k, t, cr.copy(), zr.copy(), roi.intrinsics), 8)
            assert a.shape == b.shape == (60, 80) and np.array_equal(a, b)
            d = a != pixels
            assert np.all((a[d] == 0) | (pixels[d] == 0))  # a drop, never another depth
            total, differ = total + a.size, differ + int(np.count_nonzero(d))
    assert total > 50_000 and differ < 0.03 * total
    assert roi.render_counts["grid_pixels"] == total
    old_roi = Frame(0, 0.0, cr.copy(), zr.copy(), roi.intrinsics)
    old_full = Frame(0, 0.0, cf.copy(), zf.copy(), full.intrinsics)
    roi.render(99 / 30.0, 99)
    full.render(99 / 30.0, 99)
    n = roi.render_counts["stale_depth_reads"]
    assert roi.render_grid(old_roi, 8) is None and roi.render_counts["stale_depth_reads"] == n + 1
    assert np.array_equal(full.render_grid(old_full, 8), old_full.depth[::8, ::8])  # an older frame: its own depth
