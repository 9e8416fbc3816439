"""Property tests: MTR-GIE against a direct geometric reference, rotation and mirror symmetry."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from rt.intent import MtrGie, SceneObject


def reference_target(p0, d, objs, side=1.0):
    """Eq. 9 directly: left of the line (n_s = d x y_hat), nearest to the line; a lone
    object on either side."""
    d = d / np.linalg.norm(d)
    ns = np.cross(d, [0.0, 1.0, 0.0])
    best, best_dist, margins = None, math.inf, []
    for i, o in enumerate(objs):
        q = o - p0
        s = float(ns @ q) * side
        dist = float(np.linalg.norm(q - (q @ d) * d))
        margins.append((abs(s), dist))
        if s > 0 and dist < best_dist:
            best, best_dist = i, dist
    if best is None and len(objs) == 1:
        best = 0  # a lone object is the target on either side (MtrGie, objects confirmed)
    return best, margins


def rot_y(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


scene = st.fixed_dictionaries({
    "yaw": st.floats(-1.2, 1.2),
    "pitch": st.floats(-0.3, 0.3),
    "start": st.tuples(st.floats(-0.3, 0.3), st.floats(0.2, 0.5), st.floats(0.1, 0.4)),
    "objs": st.lists(st.tuples(st.floats(-0.3, 0.3), st.floats(-0.1, 0.1), st.floats(0.15, 0.5)), min_size=1, max_size=4),
    "rot": st.floats(-math.pi, math.pi),
    "shift": st.tuples(st.floats(-1, 1), st.floats(-0.5, 0.5), st.floats(-1, 1)),
})


def track_and_objects(sc):
    d = np.array([math.sin(sc["yaw"]) * math.cos(sc["pitch"]), math.sin(sc["pitch"]), math.cos(sc["yaw"]) * math.cos(sc["pitch"])])
    p0 = np.array(sc["start"])
    s = np.linspace(0.0, 0.3, 15)
    pts = p0 + s[:, None] * d
    # objects ahead along the line, spread sideways (o[0]) and in height (o[1])
    side = np.cross(d, [0, 1, 0])
    side /= np.linalg.norm(side)
    objs = [p0 + d * o[2] * 1.5 + side * o[0] + np.array([0, o[1], 0]) for o in sc["objs"]]
    return p0, d, pts, objs


def run(pts, objs, side="right"):
    est = MtrGie(hand_side=side, commit_frames=1, min_travel_m=0.0, forget_s=0.0)
    est.reset([SceneObject(f"o{i}", "cup", tuple(o)) for i, o in enumerate(objs)])
    e = None
    for i, p in enumerate(pts):
        e = est.update(i / 30, p)
    return None if e.running is None else int(e.running[1:])


@settings(max_examples=60, deadline=None, derandomize=True)
@given(scene)
def test_matches_reference_and_is_rotation_invariant(sc):
    p0, d, pts, objs = track_and_objects(sc)
    want, margins = reference_target(p0, d, objs)
    assume(all(m[0] > 0.01 for m in margins))  # no object on the separation plane
    dists = sorted(m[1] for m in margins)
    assume(len(dists) < 2 or all(b - a > 0.005 for a, b in zip(dists, dists[1:], strict=False)))
    assert run(pts, objs) == want
    r, t = rot_y(sc["rot"]), np.array(sc["shift"])
    assert run(pts @ r.T + t, [r @ o + t for o in objs]) == want


@settings(max_examples=40, deadline=None, derandomize=True)
@given(scene)
def test_mirror_scene_with_left_hand_gives_the_same_target(sc):
    p0, d, pts, objs = track_and_objects(sc)
    _, margins = reference_target(p0, d, objs)
    assume(all(m[0] > 0.01 for m in margins))
    m = np.array([-1.0, 1.0, 1.0])
    assert run(pts * m, [o * m for o in objs], side="left") == run(pts, objs, side="right")
