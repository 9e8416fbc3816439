"""Synthetic multi-object reach trials for the intent estimators (paper III.B set-up).

Each trial: three objects in a row on a table at a given centre spacing, one of them
intended; the right wrist starts 0.45 m (horizontal) from the intended object and
moves along a minimum-jerk path, bowed sideways and lifted, to a pre-grasp point on
the right of the intended object (right of the travel direction, seen from above);
samples at ``rate_hz`` with Gaussian measurement noise. Head-camera frame (x right,
y down, z forward), metres; the camera is taken as level (y vertical).

Variation per trial (uniform unless noted): table height y 0.40..0.50 m below the
camera, object row depth z 0.55..0.70 m, row centre x -0.05..0.05 m, row yaw
-10..10 deg, object centre 0.04..0.10 m above the table; start direction
-15..40 deg from straight towards the user (positive = start to the right), wrist
0.03..0.06 m above the table; pre-grasp 0.05..0.09 m right of and 0..0.04 m short of
the object centre, at its height -0.03..+0.01 m; sideways bow -0.03..+0.05 m (positive
= to the right), lift 0.02..0.08 m; movement 0.9..1.6 s; rest 0..0.3 s before and
0.1..0.3 s after; noise sigma 2 mm in x, y and 4 mm in z (depth).

``style="diagonal"`` (the issue's "other synthetic reaches"): the hand comes in
diagonally from the right and in front (start direction 20..50 deg), with a bow of
-0.04..+0.04 m shaped 4 s (1 - s) (zero slope at both ends, as the SIL reach model), and
stops *beside* the object: 0.04..0.08 m to its right, -0.02..+0.02 m along the approach
(not short of it). The extended line of such a path runs past the object it stops
beside, toward the neighbour beyond it.

Importable (``generate_trials``) and a CLI::

    python -m tools.synth_trials --out trials.jsonl --per-spacing 50 --seed 0
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

SPACINGS = (0.30, 0.25, 0.20, 0.15)
CLASSES = ("apple", "bottle", "bowl", "carrot", "cup", "fork", "mouse", "pitcher")
START_DISTANCE_M = 0.45
STYLES = ("paper", "diagonal")


def min_jerk(tau: np.ndarray) -> np.ndarray:
    """Minimum-jerk progress s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 on [0, 1]."""
    tau = np.clip(tau, 0.0, 1.0)
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)


def make_trial(
    rng: np.random.Generator,
    spacing_m: float,
    rate_hz: float = 30.0,
    noise_xy_m: float = 0.002,
    noise_z_m: float = 0.004,
    curvature_scale: float = 1.0,
    start_distance_m: float = START_DISTANCE_M,
    style: str = "paper",
) -> dict[str, Any]:
    if style not in STYLES:
        raise ValueError(f"style must be one of {STYLES}, got {style!r}")
    y_table = rng.uniform(0.40, 0.50)
    z_row = rng.uniform(0.55, 0.70)
    x_row = rng.uniform(-0.05, 0.05)
    yaw = math.radians(rng.uniform(-10.0, 10.0))
    row_dir = np.array([math.cos(yaw), 0.0, math.sin(yaw)])
    classes = rng.choice(len(CLASSES), size=3, replace=False)
    objects = []
    centres = []
    for k in range(3):
        height = rng.uniform(0.04, 0.10)
        c = np.array([x_row, y_table - height, z_row]) + (k - 1) * spacing_m * row_dir
        centres.append(c)
        objects.append({"id": f"o{k}", "class": CLASSES[int(classes[k])], "xyz": [round(float(v), 6) for v in c]})
    target = int(rng.integers(3))
    obj = centres[target]
    diagonal = style == "diagonal"
    theta = math.radians(rng.uniform(20.0, 50.0) if diagonal else rng.uniform(-15.0, 40.0))
    start = np.array([
        obj[0] + start_distance_m * math.sin(theta),
        y_table - rng.uniform(0.03, 0.06),
        obj[2] - start_distance_m * math.cos(theta),
    ])
    a = np.array([obj[0] - start[0], 0.0, obj[2] - start[2]])
    a /= np.linalg.norm(a)
    right = np.array([a[2], 0.0, -a[0]])  # y_hat x a: right of the travel direction
    if diagonal:  # beside the object: across the approach, not short of it
        pre = obj + rng.uniform(0.04, 0.08) * right + rng.uniform(-0.02, 0.02) * a
    else:
        pre = obj + rng.uniform(0.05, 0.09) * right - rng.uniform(0.0, 0.04) * a
    pre[1] = obj[1] + rng.uniform(-0.03, 0.01)
    bow = (rng.uniform(-0.04, 0.04) if diagonal else rng.uniform(-0.03, 0.05)) * curvature_scale
    lift = rng.uniform(0.02, 0.08)
    duration = rng.uniform(0.9, 1.6)
    rest0 = rng.uniform(0.0, 0.3)
    rest1 = rng.uniform(0.1, 0.3)
    dt = 1.0 / rate_hz
    n = int(math.floor((rest0 + duration + rest1) / dt)) + 1
    t = np.arange(n) * dt
    tau = (t - rest0) / duration
    s = min_jerk(tau)
    # paper: a sine bow (its slope at the ends is not zero); diagonal: 4 s (1 - s), the
    # minimum-jerk boundary conditions of the SIL reach model
    hump = 4.0 * s * (1.0 - s) if diagonal else np.sin(math.pi * np.clip(tau, 0.0, 1.0))
    path = start + s[:, None] * (pre - start)
    path += bow * hump[:, None] * right
    path[:, 1] -= lift * hump
    noise = rng.normal(0.0, 1.0, size=path.shape) * np.array([noise_xy_m, noise_xy_m, noise_z_m])
    path += noise
    t0 = rng.uniform(0.0, 100.0)  # trials need not start at t = 0
    wrist = [[round(t0 + float(t[i]), 6)] + [round(float(v), 6) for v in path[i]] for i in range(n)]
    return {"objects": objects, "intended": f"o{target}", "spacing_m": spacing_m, "wrist": wrist}


def generate_trials(
    per_spacing: int = 50,
    spacings: Sequence[float] = SPACINGS,
    seed: int = 0,
    rate_hz: float = 30.0,
    noise_xy_m: float = 0.002,
    noise_z_m: float = 0.004,
    curvature_scale: float = 1.0,
    start_distance_m: float = START_DISTANCE_M,
    style: str = "paper",
) -> list[dict[str, Any]]:
    """``per_spacing`` trials at each spacing, deterministic for a seed (JSON-ready dicts)."""
    rng = np.random.default_rng(seed)
    return [
        make_trial(rng, float(s), rate_hz, noise_xy_m, noise_z_m, curvature_scale, start_distance_m, style)
        for s in spacings
        for _ in range(per_spacing)
    ]


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="Write synthetic reach trials (JSONL, docs/intent.md format).")
    p.add_argument("--out", required=True, help="output JSONL file ('-' = stdout)")
    p.add_argument("--per-spacing", type=int, default=50)
    p.add_argument("--spacings", type=float, nargs="+", default=list(SPACINGS))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--rate-hz", type=float, default=30.0)
    p.add_argument("--noise-xy-m", type=float, default=0.002)
    p.add_argument("--noise-z-m", type=float, default=0.004)
    p.add_argument("--curvature-scale", type=float, default=1.0, help="scale of the sideways bow")
    p.add_argument("--start-distance-m", type=float, default=START_DISTANCE_M,
                   help="horizontal start distance from the intended object (paper: 0.45)")
    p.add_argument("--style", choices=STYLES, default="paper",
                   help="paper: the set-up above; diagonal: from the right and in front (20..50 deg), bowed "
                        "-0.04..+0.04 m, stopping beside the object (0.04..0.08 m across, +-0.02 m along)")
    a = p.parse_args(argv)
    trials = generate_trials(a.per_spacing, a.spacings, a.seed, a.rate_hz, a.noise_xy_m, a.noise_z_m,
                             a.curvature_scale, a.start_distance_m, a.style)
    lines = "".join(json.dumps(tr) + "\n" for tr in trials)
    if a.out == "-":
        sys.stdout.write(lines)
    else:
        with open(a.out, "w", encoding="utf-8") as fh:
            fh.write(lines)
    return 0


if __name__ == "__main__":
    sys.exit(main())
