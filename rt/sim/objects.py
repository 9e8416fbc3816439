"""The paper's eight table objects as ray-castable primitives, at real-world sizes.

Each object class gives its primitives in an object-local frame whose origin is the
centre of the object's footprint on the table top, with the world's axes (x right,
y DOWN, z forward; so the object stands at y <= 0). Sizes are typical household
items (metres); masses are for the grasp-hold check in ``rt.sim.contact``.

Primitive kinds (the renderer's vocabulary, ``rt.sim.render``):

- ``SPHERE``   p0 = centre, radius
- ``CAPSULE``  segment p0 -> p1, radius
- ``CYLINDER`` axis p0 -> p1 with flat caps, radius
- ``BOX``      p0 = centre, half extents, rotation (rows = box axes in the parent frame)

Colours are BGR uint8 and kept below 235 so that only the wrist marker is near white.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

SPHERE, CAPSULE, CYLINDER, BOX = 0, 1, 2, 3

OBJECT_CLASSES = ("apple", "bottle", "bowl", "carrot", "cup", "fork", "mouse", "pitcher")


@dataclass
class Primitive:
    """One shape in some frame (object-local, world or camera)."""

    kind: int
    p0: np.ndarray
    p1: np.ndarray = field(default_factory=lambda: np.zeros(3))
    radius: float = 0.0
    half: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rot: np.ndarray = field(default_factory=lambda: np.eye(3))
    color_bgr: tuple[int, int, int] = (128, 128, 128)
    emissive: bool = False

    def transformed(self, rot: np.ndarray, trans: np.ndarray) -> Primitive:
        """This primitive under x' = rot @ x + trans."""
        return Primitive(
            kind=self.kind,
            p0=rot @ self.p0 + trans,
            p1=rot @ self.p1 + trans,
            radius=self.radius,
            half=self.half.copy(),
            rot=self.rot @ rot.T,  # rows: box axes expressed in the new frame
            color_bgr=self.color_bgr,
            emissive=self.emissive,
        )

    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        """(centre, radius) of a sphere holding the primitive (the renderer culls with it)."""
        if self.kind == SPHERE:
            return self.p0.copy(), self.radius
        if self.kind in (CAPSULE, CYLINDER):
            c = 0.5 * (self.p0 + self.p1)
            return c, 0.5 * _norm3(self.p1 - self.p0) + self.radius
        return self.p0.copy(), _norm3(self.half)


def _norm3(v: np.ndarray) -> float:
    x, y, z = float(v[0]), float(v[1]), float(v[2])
    return math.sqrt(x * x + y * y + z * z)


def _v(x: float, y: float, z: float) -> np.ndarray:
    return np.array([x, y, z], dtype=np.float64)


def sphere(c: np.ndarray, r: float, color: tuple[int, int, int]) -> Primitive:
    return Primitive(SPHERE, c, radius=r, color_bgr=color)


def cylinder(a: np.ndarray, b: np.ndarray, r: float, color: tuple[int, int, int]) -> Primitive:
    return Primitive(CYLINDER, a, b, radius=r, color_bgr=color)


def capsule(a: np.ndarray, b: np.ndarray, r: float, color: tuple[int, int, int]) -> Primitive:
    return Primitive(CAPSULE, a, b, radius=r, color_bgr=color)


def box(
    c: np.ndarray, half: tuple[float, float, float], color: tuple[int, int, int], rot: np.ndarray | None = None
) -> Primitive:
    return Primitive(BOX, c, half=np.array(half, dtype=np.float64), rot=np.eye(3) if rot is None else rot, color_bgr=color)


@dataclass(frozen=True)
class ObjectClass:
    """Real-world description of one object class.

    ``grip_radius_m``: half-width of the cross-section the hand closes on (the body of
    a bottle, the handle bar of a pitcher or mug, the wall of a bowl's rim ...);
    ``grip_height_m``: height above the table where the hand holds it; ``grasp``:
    "power" (>= 3 fingers + thumb), "tripod" (thumb + index + middle) or "pinch"
    (thumb + index); ``approach``: "side" (palm facing left, thumb up) or "top"
    (palm down, fingers pointing forward-left).
    """

    name: str
    color_bgr: tuple[int, int, int]
    mass_kg: float
    grasp: str
    approach: str
    grip_radius_m: float
    grip_height_m: float
    stiffness_n_per_unit: float  # contact stiffness in newtons per register unit
    friction: float  # silicone-fingertip-on-object friction coefficient
    source: str


# Sizes: apple ~80 mm; 500 ml water bottle 65 x 220 mm; cereal bowl 150 x 60 mm;
# carrot 180 x 30 mm lying along x; mug 80 x 95 mm + handle on +x (110 mm wide);
# table fork 190 x 25 mm along x, handle to the right (bent profile ~12 mm high lying on the table);
# computer mouse 60 x 38 x 110 mm; 1 l pitcher 120 x 200 mm + spout + handle on +x.
# (The same orientation and sizes as rt.gesture.shapes.REAL_SIZES_M.) Masses: typical
# filled/solid items.
CLASSES: dict[str, ObjectClass] = {
    "apple": ObjectClass("apple", (40, 40, 200), 0.20, "power", "side", 0.040, 0.040, 0.25, 0.6, "80 mm apple"),
    "bottle": ObjectClass("bottle", (110, 170, 60), 0.55, "power", "side", 0.0325, 0.090, 0.60, 0.5, "500 ml PET bottle, 65 x 220 mm"),
    "bowl": ObjectClass("bowl", (190, 120, 40), 0.30, "tripod", "top", 0.010, 0.055, 0.80, 0.5, "cereal bowl 150 x 60 mm, rim grasp"),
    "carrot": ObjectClass("carrot", (20, 120, 235), 0.07, "tripod", "top", 0.015, 0.015, 0.40, 0.6, "carrot 180 x 30 mm lying"),
    "cup": ObjectClass("cup", (40, 200, 225), 0.30, "tripod", "side", 0.008, 0.050, 0.70, 0.5, "mug 80 x 95 mm, handle grasp"),
    "fork": ObjectClass("fork", (165, 165, 170), 0.04, "pinch", "top", 0.008, 0.005, 1.00, 0.4, "table fork 190 x 25 mm"),
    "mouse": ObjectClass("mouse", (70, 60, 60), 0.10, "tripod", "top", 0.025, 0.020, 0.80, 0.5, "computer mouse 60 x 38 x 110 mm"),
    "pitcher": ObjectClass("pitcher", (150, 60, 140), 0.90, "power", "side", 0.012, 0.110, 0.90, 0.5, "1 l pitcher 120 x 200 mm, handle grasp"),
}


def approach_frame(name: str) -> tuple[np.ndarray, np.ndarray]:
    """(h, n) of the right hand at the pre-grasp pose of this class (world axes)."""
    if CLASSES[name].approach == "side":
        return _v(0.0, 0.0, 1.0), _v(-1.0, 0.0, 0.0)
    h = _v(-0.45, 0.0, 0.9)
    return h / np.linalg.norm(h), _v(0.0, 1.0, 0.0)


def object_primitives(name: str) -> list[Primitive]:
    """Primitives of one object in its local frame (origin on the table, y down).

    Orientation matches ``rt.gesture.shapes.REAL_SIZES_M`` (x width, y height, z depth):
    carrot and fork lie along x, the mouse along z, cup and pitcher handles on +x."""
    if name not in CLASSES:
        raise KeyError(f"unknown object class {name!r} (known: {', '.join(OBJECT_CLASSES)})")
    col = CLASSES[name].color_bgr
    if name == "apple":
        return [sphere(_v(0, -0.040, 0), 0.040, col), capsule(_v(0, -0.074, 0), _v(0.002, -0.080, 0), 0.0025, (30, 60, 90))]
    if name == "bottle":
        return [
            cylinder(_v(0, 0, 0), _v(0, -0.165, 0), 0.0325, col),
            cylinder(_v(0, -0.165, 0), _v(0, -0.205, 0), 0.016, col),
            cylinder(_v(0, -0.205, 0), _v(0, -0.220, 0), 0.014, (200, 90, 30)),
        ]
    if name == "bowl":
        return [cylinder(_v(0, 0, 0), _v(0, -0.015, 0), 0.040, col), cylinder(_v(0, -0.015, 0), _v(0, -0.060, 0), 0.075, col)]
    if name == "carrot":
        return [
            capsule(_v(-0.060, -0.015, 0), _v(0.050, -0.013, 0), 0.015, col),
            capsule(_v(0.050, -0.013, 0), _v(0.075, -0.010, 0), 0.009, col),
            capsule(_v(-0.060, -0.015, 0), _v(-0.080, -0.020, 0), 0.006, (40, 150, 40)),
        ]
    if name == "cup":
        return [
            cylinder(_v(0, 0, 0), _v(0, -0.095, 0), 0.040, col),
            box(_v(0.064, -0.050, 0), (0.006, 0.032, 0.008), col),  # handle bar on +x
            box(_v(0.050, -0.078, 0), (0.012, 0.005, 0.008), col),
            box(_v(0.050, -0.022, 0), (0.012, 0.005, 0.008), col),
        ]
    if name == "fork":
        return [
            box(_v(0.035, -0.005, 0), (0.060, 0.004, 0.008), col),  # handle on the right (grasped)
            box(_v(-0.060, -0.006, 0), (0.035, 0.004, 0.0125), col),  # neck + tines
        ]
    if name == "mouse":
        return [
            box(_v(0, -0.012, 0), (0.030, 0.012, 0.055), col),
            capsule(_v(0, -0.025, -0.035), _v(0, -0.025, 0.035), 0.014, col),
        ]
    # pitcher: body + spout (-x) + handle on the right (+x) side where the right hand holds it
    return [
        cylinder(_v(0, 0, 0), _v(0, -0.200, 0), 0.060, col),
        box(_v(-0.064, -0.190, 0), (0.012, 0.010, 0.020), col),
        box(_v(0.086, -0.110, 0), (0.008, 0.060, 0.012), col),  # vertical handle bar
        box(_v(0.070, -0.165, 0), (0.012, 0.008, 0.010), col),
        box(_v(0.070, -0.055, 0), (0.012, 0.008, 0.010), col),
    ]


def object_bounds(name: str) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned (lo, hi) corners of the object in its local frame."""
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    for p in object_primitives(name):
        if p.kind == SPHERE:
            a, b = p.p0 - p.radius, p.p0 + p.radius
        elif p.kind in (CAPSULE, CYLINDER):
            a = np.minimum(p.p0, p.p1) - p.radius
            b = np.maximum(p.p0, p.p1) + p.radius
            if p.kind == CYLINDER:  # flat caps: no overhang along the (vertical) axis
                axis = np.argmax(np.abs(p.p1 - p.p0))
                a[axis] = min(p.p0[axis], p.p1[axis])
                b[axis] = max(p.p0[axis], p.p1[axis])
        else:
            ext = np.abs(p.rot.T) @ p.half
            a, b = p.p0 - ext, p.p0 + ext
        lo = np.minimum(lo, a)
        hi = np.maximum(hi, b)
    return lo, hi


def object_size(name: str) -> np.ndarray:
    """True size [x, y, z] extents (metres) of the object's bounding box."""
    lo, hi = object_bounds(name)
    return hi - lo


def grip_point_local(name: str) -> np.ndarray:
    """Centre of the part the hand closes on (local frame): body axis, handle bar, rim."""
    c = CLASSES[name]
    if name == "pitcher":
        return _v(0.086, -c.grip_height_m, 0.0)
    if name == "cup":
        return _v(0.064, -c.grip_height_m, 0.0)
    if name == "bowl":
        return _v(0.075 - c.grip_radius_m, -c.grip_height_m, 0.0)  # right rim wall
    if name == "fork":
        return _v(0.035, -c.grip_height_m, 0.0)  # middle of the handle
    return _v(0.0, -c.grip_height_m, 0.0)
