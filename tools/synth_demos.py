"""Synthetic grasp demonstrations from a documented human-closure model, and the default library.

The model (nothing here is a polynomial, so a 4th-order fit is a real approximation):

* D is the distance from the wrist's visible (dorsal) surface point to the object's
  bounding-box centre, as the perception measures it (the hand pipeline's wrist
  landmark from depth in a demonstration, the white marker's visible surface on the
  prosthesis); ``d_end_m`` per class is where a wrist ends at the hold of that grasp
  (docs/gesture-library.md, "Shipped default library": the wrist is a palm length
  behind the grip and above it, and rim/handle/pinch grips hold a part away from the
  object centre), matched to the SIL hand's hold distances.
* Reach: the wrist rests for ``rest_s`` at D_start from the object, moves to D_end
  along a slightly curved path (2 cm lateral sine bow) with a minimum-jerk time
  profile s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 over ``reach_s`` (about the human
  1.36-1.69 s of the paper's Table 1), then holds for ``hold_s``.
* Closure: with c = the DoC of the *true* distance D against the object's nominal
  start and end (eq. 16 with D_start = 0.45 m and D_end = the grasp type's d_end,
  clipped to [0, 1]; so the closure is a function of D itself, the premise of F(D)),
  DOF j follows alpha_j(c) = open_j + (final_j - open_j) g_j(c) - bump_j(c), where
  g_j is a normalised logistic sigmoid (centre c0_j, steepness k_j; g(0) = 0,
  g(1) = 1) for the fingers and a cosine ramp 0.5 (1 - cos(pi c^p_j)) for the thumb,
  and bump_j(c) = A_j exp(-((c - 0.4) / 0.18)^2) the pre-shaping aperture (the
  fingers open a little before they close; only for the power and spherical grasps).
* Per-object grasp types and final angles (degrees, DOF order pinky, ring, middle,
  index, thumb_bend, thumb_rotation): power grasp for bottle, pitcher, cup;
  spherical for apple; a wide rim grasp for bowl; pinch/precision for fork and
  carrot (index and thumb meet, ring and pinky tuck in); a palm-over grip for mouse.
* Variation between demonstrations (seeded): D_start +-0.03 m, D_end +-4 mm, reach
  time +-0.1 s, approach direction +-10 deg, final angles +-1 deg, sigmoid centres
  +-0.015 (uniform). Measurement noise: wrist 2 mm and object 1.5 mm per axis (Gaussian),
  angles ``noise_deg`` (default 1 deg); outliers: 2 % of frames get a 20-40 deg spike
  on one angle, 1 % a 5-10 cm wrist jump (a detector glitch).

Usage::

    python tools/synth_demos.py --out-dir DIR [--per-object 3] [--seed 0]
    python tools/synth_demos.py --default-library rt/gesture/data/default_library.json

The second form writes 3 demonstrations per object to a temporary folder and runs
``prosthand library build --method paper`` on them (the same code path as any user library;
the paper's SG-GM fit, so the shipped library reproduces the paper's method).
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rt.gesture.demo_io import Demonstration, save_demonstration
from rt.gesture.shapes import REAL_SIZES_M, object_cloud

GENERATOR = "tools/synth_demos.py closure-model v2"
NOMINAL_D_START_M = 0.45  # the paper's layout: the object 0.45 m from the start
OBJECTS = ("apple", "bottle", "bowl", "carrot", "cup", "fork", "mouse", "pitcher")


@dataclass(frozen=True)
class GraspType:
    open_deg: tuple[float, ...]
    final_deg: tuple[float, ...]
    centre: tuple[float, ...]  # sigmoid centres (fingers) / cosine exponents (thumb) per DOF
    steep: float  # sigmoid steepness
    bump_deg: float  # pre-shaping aperture amplitude on the four fingers
    d_end_m: float  # wrist (visible surface) -> object centre distance at the hold


POWER = dict(centre=(0.62, 0.6, 0.58, 0.56, 1.3, 0.8), steep=6.5, bump_deg=4.0)
PRECISION = dict(centre=(0.45, 0.48, 0.58, 0.62, 1.1, 0.7), steep=6.0, bump_deg=0.0)

CLOSURES: dict[str, GraspType] = {
    "bottle": GraspType((8, 8, 8, 8, 5, 15), (76, 75, 72, 70, 45, 70), d_end_m=0.099, **POWER),
    "pitcher": GraspType((8, 8, 8, 8, 5, 15), (80, 80, 78, 75, 40, 62), d_end_m=0.148, **POWER),
    "cup": GraspType((8, 8, 8, 8, 5, 15), (70, 70, 68, 66, 40, 66), d_end_m=0.128, **POWER),
    "apple": GraspType((6, 6, 6, 6, 5, 20), (55, 56, 52, 50, 35, 75), d_end_m=0.117, centre=(0.6, 0.6, 0.6, 0.6, 1.2, 0.8), steep=6.5, bump_deg=4.0),
    "bowl": GraspType((5, 5, 5, 5, 5, 20), (45, 46, 44, 42, 32, 80), d_end_m=0.170, centre=(0.55, 0.55, 0.55, 0.55, 1.0, 0.9), steep=6.0, bump_deg=0.0),
    "carrot": GraspType((10, 10, 8, 6, 5, 20), (85, 84, 62, 46, 42, 56), d_end_m=0.127, **PRECISION),
    "fork": GraspType((10, 10, 8, 6, 5, 20), (90, 88, 56, 44, 46, 52), d_end_m=0.139, **PRECISION),
    "mouse": GraspType((5, 5, 5, 5, 5, 10), (38, 38, 35, 33, 28, 45), d_end_m=0.137, centre=(0.6, 0.6, 0.6, 0.6, 1.2, 1.0), steep=6.0, bump_deg=0.0),
}


def _sigmoid_ramp(c: np.ndarray, centre: float, k: float) -> np.ndarray:
    s = 1.0 / (1.0 + np.exp(-k * (c - centre)))
    s0 = 1.0 / (1.0 + math.exp(k * centre))
    s1 = 1.0 / (1.0 + math.exp(-k * (1.0 - centre)))
    return (s - s0) / (s1 - s0)


def closure_deg(g: GraspType, c: np.ndarray, final_deg: np.ndarray | None = None, centres: np.ndarray | None = None) -> np.ndarray:
    """alpha (deg) [n, 6] of the closure model at DoC values c [n] (clipped to [0, 1])."""
    c = np.clip(np.asarray(c, dtype=np.float64), 0.0, 1.0)
    final = np.asarray(g.final_deg if final_deg is None else final_deg, dtype=np.float64)
    cen = np.asarray(g.centre if centres is None else centres, dtype=np.float64)
    out = np.empty((c.size, 6))
    bump = g.bump_deg * np.exp(-(((c - 0.4) / 0.18) ** 2))
    for j in range(6):
        if j < 4:
            ramp = _sigmoid_ramp(c, cen[j], g.steep)
        else:
            ramp = 0.5 * (1.0 - np.cos(np.pi * c ** cen[j]))
        out[:, j] = g.open_deg[j] + (final[j] - g.open_deg[j]) * ramp - (bump if j < 4 else 0.0)
    return out


def synth_demonstration(
    class_name: str,
    seed: int,
    *,
    noise_deg: float = 1.0,
    outliers: bool = True,
    hand: str = "right",
    fps: float = 30.0,
    with_cloud: bool = True,
) -> Demonstration:
    """One synthetic demonstration of ``class_name`` (see the module docstring)."""
    g = CLOSURES[class_name]
    rng = np.random.default_rng(seed)
    size = np.array(REAL_SIZES_M[class_name])
    d_start = NOMINAL_D_START_M + rng.uniform(-0.03, 0.03)
    d_end = g.d_end_m + rng.uniform(-0.004, 0.004)
    reach_s = 1.45 + rng.uniform(-0.1, 0.1)
    rest_s, hold_s = 0.4 + rng.uniform(0, 0.1), 0.6
    final = np.array(g.final_deg) + rng.uniform(-1.0, 1.0, 6)
    centres = np.array(g.centre) + np.r_[rng.uniform(-0.015, 0.015, 4), np.zeros(2)]
    obj = np.array([0.05, 0.12, 0.55]) + rng.uniform(-0.05, 0.05, 3)
    # approach from the right-hand side, near, above (camera frame: x right, y down, z forward)
    base = np.array([0.45, 0.35, -0.82])
    yaw = math.radians(rng.uniform(-10, 10))
    rot = np.array([[math.cos(yaw), 0, math.sin(yaw)], [0, 1, 0], [-math.sin(yaw), 0, math.cos(yaw)]])
    u = rot @ (base / np.linalg.norm(base))
    side = np.cross(u, [0.0, 1.0, 0.0])
    side /= np.linalg.norm(side)
    t = np.arange(0.0, rest_s + reach_s + hold_s, 1.0 / fps)
    tau = np.clip((t - rest_s) / reach_s, 0.0, 1.0)
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    dist = d_start + (d_end - d_start) * s
    wrist_true = obj + dist[:, None] * u + 0.02 * np.sin(np.pi * s)[:, None] * side
    d_true = np.linalg.norm(wrist_true - obj, axis=1)
    doc = (NOMINAL_D_START_M - d_true) / (NOMINAL_D_START_M - g.d_end_m)
    alpha = closure_deg(g, doc, final, centres)
    n = t.size
    wrist = wrist_true + rng.normal(0, 0.002, (n, 3))
    objs = obj + rng.normal(0, 0.0015, (n, 3))
    alpha = alpha + rng.normal(0, noise_deg, (n, 6))
    if outliers:
        for k in np.flatnonzero(rng.uniform(size=n) < 0.02):
            alpha[k, rng.integers(6)] += rng.choice([-1, 1]) * rng.uniform(20, 40)
        for k in np.flatnonzero(rng.uniform(size=n) < 0.01):
            wrist[k] += rng.normal(0, 1, 3) / math.sqrt(3) * rng.uniform(0.05, 0.10)
    demo = Demonstration(
        class_name=class_name,
        size_m=size,
        hand="right",
        t=t,
        wrist=wrist,
        obj=objs,
        alpha_rad=np.radians(alpha),
        cloud_m=object_cloud(class_name, size, 300, seed) + obj if with_cloud else None,
        extra={"synthetic": True, "generator": GENERATOR, "seed": seed},
    )
    if hand == "left":
        from rt.gesture.sggm import mirror_demonstration

        demo = mirror_demonstration(demo)
        demo.extra.pop("mirrored_from", None)
    return demo


def write_demos(out_dir: Path, per_object: int, seed: int, noise_deg: float) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for i, name in enumerate(OBJECTS):
        for r in range(per_object):
            p = out_dir / f"{name}_{r:02d}.jsonl"
            save_demonstration(synth_demonstration(name, seed * 1000 + i * 100 + r, noise_deg=noise_deg), p)
            paths.append(p)
    return paths


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out-dir", type=Path, help="write demonstrations (JSONL) here")
    ap.add_argument("--default-library", type=Path, help="build a library from fresh demonstrations into this file")
    ap.add_argument("--per-object", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--noise-deg", type=float, default=1.0)
    args = ap.parse_args(argv)
    if not args.out_dir and not args.default_library:
        ap.error("give --out-dir and/or --default-library")
    from rt.cli import main as cli_main

    with tempfile.TemporaryDirectory() as tmp:
        out_dir = args.out_dir or Path(tmp)
        paths = write_demos(out_dir, args.per_object, args.seed, args.noise_deg)
        print(f"wrote {len(paths)} demonstrations to {out_dir}")
        if args.default_library:
            # the paper's method: the shipped library is the paper's SG-GM fit of the synthetic demos
            argv2 = ["library", "build", "--method", "paper", "--out", str(args.default_library), "--force"]
            for p in paths:
                argv2 += ["--demo", str(p)]
            return cli_main(argv2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
