"""Where the emulated hand's fingers meet the grasped object, and the success rule.

Geometry (see ``rt.sim.arm`` for the hand frame): each finger closes in its own plane
(x along the finger direction h, y along the palm normal n) as a two-link chain with
proximal angle theta = alpha. The object's grip part is a circle of radius r_i in that
plane, centred at (c, g + r_i) from the finger's MCP joint on the palm surface, where
c (along the finger) and g (palm gap) follow from the hand's actual position relative
to the object. The contact angle of DOF i is the first theta at which either link
reaches the circle; a finger that closes fully without touching has no contact (NaN).
r_i depends on the shape across the palm: a cylinder (bottle, cup body, pitcher
handle) has the same r for every finger whose plane cuts it, a sphere (apple) has
r_i = sqrt(r^2 - d_i^2) for a finger plane d_i from its centre. Tripod and pinch
grasps use only the fingers that take part. The thumb bend closes the same way in
its own plane from the opposite side: pushing the object deeper toward the palm
brings it nearer the thumb. Thumb rotation never touches.

So bigger objects are met earlier (smaller alpha), and a hand that stops too far, too
high or beside the object touches late, with fewer fingers or not at all (``None``).
How contacts evolve over a reach (digits freezing where they touch, "pushed" digits
and the squeeze between thumb and fingers) is ``SimWorld.contact_for_hand`` /
``apply_contact``.

The emulator takes contacts in register units (``HandModel.set_contact``): NaN = no
contact for that DOF; stiffness in raw force units per register unit, converted from
the object's N per register unit with the calibration's ``force_n_per_unit``.

Success rule (``grasp_success``): the hand is at an object, it is the intended one,
every required DOF pushes with at least ``min_force_n``, at least the class's number
of fingers do, and friction of the grip (friction coefficient x the summed normal
forces) carries the object's weight.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from firmware_bridge.registers import FINGERS, INDEX, MIDDLE, N_DOF, THUMB_BEND, THUMB_ROT  # noqa: F401 (contact.THUMB_ROT)
from rt.geometry.vectors import cross3
from rt.jit import helper, kernel
from rt.sim import arm
from rt.sim.objects import CLASSES

FINGER_THETA_MAX = math.radians(92.82)  # RH56 proximal joint range (calib default)
THUMB_THETA_MAX = math.radians(38.96)
G = 9.81


@dataclass(frozen=True)
class GraspGeometry:
    """Nominal hand placement of one class (metres, hand frame at the pre-grasp pose)."""

    fingers: tuple[int, ...]  # finger DOFs that take part
    shape: str  # "cylinder" | "sphere"
    extent: tuple[float, float]  # grip part's extent across the palm (along s), relative to its centre
    c_nom: float  # object centre along h from the MCP line
    g_nom: float  # palm surface -> object surface gap
    thumb_c_nom: float  # object centre along the thumb from its base
    thumb_g_nom: float  # thumb line -> object surface gap
    min_fingers: int  # fingers (excluding thumb) that must push


# c_nom / thumb_g_nom were first solved so that the nominal contact angles sit ~10-15 deg
# below the final angles of a human grasp of each class (thumb bend 18-26 deg of the
# RH56's 39 deg range). Pre-grasp distance (docs/sim.md): the object now sits as deep
# in the hand as the library's gestures allow. c_nom is the smallest (object nearest
# the wrist) and the palm gap 3 mm, such that the shipped library's F(D) at the
# simulated hold distance D (marker surface -> object centre) still closes >= 8 deg
# past every required finger's nominal contact (>= 5 deg with the 3 mm reach-stop
# scatter; the force margin of the grip).
GEOMETRY: dict[str, GraspGeometry] = {
    "apple": GraspGeometry((0, 1, 2, 3), "sphere", (-0.04, 0.04), -0.0010, 0.003, 0.040, 0.0298, 3),
    "bottle": GraspGeometry((0, 1, 2, 3), "cylinder", (-0.090, 0.075), -0.0120, 0.003, 0.040, 0.0321, 3),
    "bowl": GraspGeometry((2, 3), "cylinder", (-0.05, 0.05), 0.0070, 0.003, 0.040, 0.0207, 2),
    "carrot": GraspGeometry((2, 3), "cylinder", (-0.08, 0.08), 0.0060, 0.003, 0.040, 0.0280, 2),
    "cup": GraspGeometry((2, 3), "cylinder", (-0.032, 0.032), -0.0008, 0.003, 0.040, 0.0256, 2),
    "fork": GraspGeometry((3,), "cylinder", (-0.06, 0.06), 0.0090, 0.003, 0.040, 0.0256, 1),
    "mouse": GraspGeometry((2, 3), "cylinder", (-0.055, 0.055), 0.0100, 0.003, 0.040, 0.0180, 2),
    "pitcher": GraspGeometry((0, 1, 2, 3), "cylinder", (-0.060, 0.060), -0.0042, 0.003, 0.040, 0.0270, 3),
}

CAPTURE_ALONG_M = 0.035  # |c - c_nom| beyond this: the hand is not around the object
CAPTURE_DEPTH_M = 0.035  # |(g + r) - (g_nom + r)| beyond this: too far / too close


def required_dofs(class_name: str) -> tuple[int, ...]:
    """DOFs that must push for a hold: the thumb bend plus the class's fingers."""
    geo = GEOMETRY[class_name]
    if CLASSES[class_name].grasp == "pinch":
        return (THUMB_BEND, INDEX)
    if CLASSES[class_name].grasp == "tripod":
        return (THUMB_BEND, INDEX, MIDDLE)
    return (THUMB_BEND,) + geo.fingers[-geo.min_fingers:]  # power: thumb + >= 3 fingers


def _seg_dist(px: np.ndarray, py: np.ndarray, ax: np.ndarray, ay: np.ndarray, bx: np.ndarray, by: np.ndarray) -> np.ndarray:
    ux, uy = bx - ax, by - ay
    ll = ux * ux + uy * uy
    t = np.clip(((px - ax) * ux + (py - ay) * uy) / np.maximum(ll, 1e-18), 0.0, 1.0)
    dx, dy = px - (ax + t * ux), py - (ay + t * uy)
    return np.sqrt(dx * dx + dy * dy)


def _links_dist(theta: np.ndarray, cx: float, cy: float, l1: float, l2: float, coupling: float) -> np.ndarray:
    kx, ky = l1 * np.cos(theta), l1 * np.sin(theta)
    a2 = theta * (1.0 + coupling)
    tx, ty = kx + l2 * np.cos(a2), ky + l2 * np.sin(a2)
    z = np.zeros_like(theta)
    return np.minimum(_seg_dist(cx, cy, z, z, kx, ky), _seg_dist(cx, cy, kx, ky, tx, ty))


def first_contact_angle(cx: float, cy: float, r: float, l1: float, l2: float, coupling: float,
                        theta_max: float, steps: int = 180) -> float:
    """Smallest theta in [0, theta_max] where a two-link finger touches the circle
    (centre (cx, cy), radius r) in its plane; NaN if it never does. A grid of ``steps``
    intervals finds the first touching angle, 30 bisections refine it
    (``first_contact_kernel``; ``first_contact_angle_np`` is its numpy reference)."""
    if not (r > 0.0):
        return math.nan
    return float(first_contact_kernel(float(cx), float(cy), float(r), float(l1), float(l2), float(coupling),
                                      float(theta_max), int(steps)))


def first_contact_angle_np(cx: float, cy: float, r: float, l1: float, l2: float, coupling: float,
                           theta_max: float, steps: int = 180) -> float:
    """Numpy reference of ``first_contact_angle``."""
    if not (r > 0.0):
        return math.nan
    grid = np.linspace(0.0, theta_max, steps + 1)
    d = _links_dist(grid, cx, cy, l1, l2, coupling)
    hit = np.flatnonzero(d <= r)
    if hit.size == 0:
        return math.nan
    j = int(hit[0])
    if j == 0:
        return 0.0
    lo, hi = grid[j - 1], grid[j]
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        if _links_dist(np.array([mid]), cx, cy, l1, l2, coupling)[0] <= r:
            hi = mid
        else:
            lo = mid
    return float(hi)


@helper
def _seg_dist_s(px, py, ax, ay, bx, by):  # pragma: no cover - numba
    ux = bx - ax
    uy = by - ay
    ll = ux * ux + uy * uy
    t = ((px - ax) * ux + (py - ay) * uy) / max(ll, 1e-18)
    t = min(max(t, 0.0), 1.0)
    dx = px - (ax + t * ux)
    dy = py - (ay + t * uy)
    return math.sqrt(dx * dx + dy * dy)


@helper
def _links_dist_s(theta, cx, cy, l1, l2, coupling):  # pragma: no cover - numba
    kx = l1 * math.cos(theta)
    ky = l1 * math.sin(theta)
    a2 = theta * (1.0 + coupling)
    tx = kx + l2 * math.cos(a2)
    ty = ky + l2 * math.sin(a2)
    return min(_seg_dist_s(cx, cy, 0.0, 0.0, kx, ky), _seg_dist_s(cx, cy, kx, ky, tx, ty))


@kernel
def first_contact_kernel(cx, cy, r, l1, l2, coupling, theta_max, steps):  # pragma: no cover - numba
    """``first_contact_angle`` for r > 0: the same grid (theta_max * j / steps) and
    bisection as the numpy reference, in scalar arithmetic."""
    for j in range(steps + 1):
        th = theta_max * j / steps
        if _links_dist_s(th, cx, cy, l1, l2, coupling) <= r:
            if j == 0:
                return 0.0
            lo = theta_max * (j - 1) / steps
            hi = th
            for _ in range(30):
                mid = 0.5 * (lo + hi)
                if _links_dist_s(mid, cx, cy, l1, l2, coupling) <= r:
                    hi = mid
                else:
                    lo = mid
            return hi
    return math.nan


def warm_kernels() -> None:
    """Load (or, with an empty numba cache, compile) the contact kernel now, not at the
    first contact inside a frame (``SimWorld`` calls it when built)."""
    first_contact_kernel(0.02, 0.04, 0.03, arm.FINGER_L1, arm.FINGER_L2, arm.FINGER_COUPLING, FINGER_THETA_MAX, 180)


@dataclass(frozen=True)
class HandPlacement:
    """The grip part's centre in the hand frame: along the fingers from the MCP line
    (c), from the palm surface along the normal (depth = g + r) and across the palm (e)."""

    c: float
    depth: float
    e: float


def placement(grip_world: np.ndarray, wrist: np.ndarray, h: np.ndarray, n: np.ndarray) -> HandPlacement:
    s = cross3(h, n)
    mcp = wrist + h * arm.PALM_LENGTH + n * arm.PALM_HALF_THICK
    rel = grip_world - mcp
    return HandPlacement(float(rel @ h), float(rel @ n), float(rel @ s))


def nominal_wrist(class_name: str, grip_world: np.ndarray, h: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Wrist position of the nominal pre-grasp pose (grip part at its nominal place)."""
    geo = GEOMETRY[class_name]
    r = CLASSES[class_name].grip_radius_m
    return grip_world - h * (arm.PALM_LENGTH + geo.c_nom) - n * (arm.PALM_HALF_THICK + geo.g_nom + r)


def contact_alpha(class_name: str, where: HandPlacement) -> np.ndarray | None:
    """Per-DOF contact angle alpha (radians, NaN = that DOF does not touch) for the hand
    placed at ``where`` relative to the grip part; None if the hand is not around it."""
    geo = GEOMETRY[class_name]
    r = CLASSES[class_name].grip_radius_m
    depth_nom = geo.g_nom + r
    if abs(where.c - geo.c_nom) > CAPTURE_ALONG_M or abs(where.depth - depth_nom) > CAPTURE_DEPTH_M:
        return None
    out = np.full(N_DOF, np.nan)
    any_finger = False
    for i in geo.fingers:
        d = arm.FINGER_SPREAD[i] - where.e  # finger plane offset from the grip centre
        if geo.shape == "sphere":
            ri = math.sqrt(max(r * r - d * d, 0.0))
        else:
            ri = r if geo.extent[0] <= d <= geo.extent[1] else 0.0
        if ri <= 0.0:
            continue
        cy = max(where.depth - r, 0.0) + ri
        sc = arm.FINGER_SCALE[i]
        a = first_contact_angle(where.c, cy, ri, arm.FINGER_L1 * sc, arm.FINGER_L2 * sc, arm.FINGER_COUPLING, FINGER_THETA_MAX)
        out[i] = a
        any_finger = any_finger or not math.isnan(a)
    if not any_finger:
        return None
    tc = geo.thumb_c_nom + (where.c - geo.c_nom)
    tg = max(geo.thumb_g_nom - (where.depth - depth_nom), 0.0)
    inside = geo.extent[0] <= arm.THUMB_BASE_SIDE - where.e + 0.01 or geo.shape == "sphere"
    if inside:
        out[THUMB_BEND] = first_contact_angle(tc, tg + r, r, arm.THUMB_L1, arm.THUMB_L2, arm.THUMB_COUPLING, THUMB_THETA_MAX)
    return out


def nominal_contact_alpha(class_name: str) -> np.ndarray:
    """Contact angles (rad, NaN = no contact) of the nominal pre-grasp pose: a gesture
    library's final angles must close past these on the required DOFs."""
    geo = GEOMETRY[class_name]
    r = CLASSES[class_name].grip_radius_m
    a = contact_alpha(class_name, HandPlacement(geo.c_nom, geo.g_nom + r, 0.0))
    assert a is not None
    return a


@dataclass(frozen=True)
class Contact:
    """The object in the hand: which one and where each DOF meets it."""

    object_id: str
    class_name: str
    alpha_rad: np.ndarray  # [6], NaN = no contact
    stiffness_n_per_unit: np.ndarray  # [6], 0 where no contact

    def to_emulator(self, angle_map) -> tuple[np.ndarray, np.ndarray]:  # noqa: ANN001 - calib.angle_map.AngleMap
        """(contact_raw [6] float, NaN = none; stiffness [6] in raw force units per
        register unit) for ``HandModel.set_contact``."""
        a = self.alpha_rad
        finite = np.isfinite(a)
        raw = angle_map.to_raw_float(np.where(finite, a, 0.0), clip=True)
        raw = np.where(finite, raw, np.nan)
        k_raw = np.where(finite, self.stiffness_n_per_unit / np.asarray(angle_map.force_n_per_unit, dtype=float), 0.0)
        return raw, k_raw


def make_contact(object_id: str, class_name: str, alpha: np.ndarray) -> Contact:
    k = np.where(np.isfinite(alpha), CLASSES[class_name].stiffness_n_per_unit, 0.0)
    return Contact(object_id, class_name, alpha, k)


def grasp_success(contact: Contact | None, intended_id: str | None, forces_n: np.ndarray,
                  angles_rad: np.ndarray | None = None, min_force_n: float = 1.0,
                  angle_tol_rad: float = math.radians(8.0)) -> tuple[bool, str]:
    """The success rule at lift time (see the module docstring); returns (ok, reason)."""
    f = np.asarray(forces_n, dtype=float).reshape(-1)
    if f.shape != (N_DOF,):
        raise ValueError(f"forces_n must have {N_DOF} values, got {f.size}")
    if contact is None:
        return False, "hand is not around any object"
    if intended_id is not None and contact.object_id != intended_id:
        return False, f"hand is at {contact.object_id} ({contact.class_name}), not the intended {intended_id}"
    name = contact.class_name
    req = required_dofs(name)
    from firmware_bridge.registers import DOF_NAMES

    for i in req:
        if not np.isfinite(contact.alpha_rad[i]):
            return False, f"{DOF_NAMES[i]} cannot reach the {name} from this hand position"
        if f[i] < min_force_n:
            return False, f"{DOF_NAMES[i]} pushes {f[i]:.2f} N < {min_force_n:.2f} N on the {name}"
        if angles_rad is not None:
            a = float(np.asarray(angles_rad, dtype=float).reshape(-1)[i])
            if a + angle_tol_rad < contact.alpha_rad[i]:
                return False, f"{DOF_NAMES[i]} at {math.degrees(a):.1f} deg has not reached the {name} ({math.degrees(contact.alpha_rad[i]):.1f} deg)"
    geo = GEOMETRY[name]
    pushing = [i for i in FINGERS if f[i] >= min_force_n and np.isfinite(contact.alpha_rad[i])]
    if len(pushing) < geo.min_fingers:
        return False, f"{len(pushing)} finger(s) push on the {name}, {geo.min_fingers} needed"
    cls = CLASSES[name]
    grip = cls.friction * float(np.sum(np.where(np.isfinite(contact.alpha_rad), f, 0.0)[:5]))
    weight = cls.mass_kg * G
    if grip < weight:
        return False, f"grip friction {grip:.2f} N < weight {weight:.2f} N of the {name}"
    return True, f"held the {name}: {len(pushing)} finger(s) + thumb, grip {grip:.1f} N >= weight {weight:.1f} N"


def grasp_success_forces(class_name: str, forces_n: np.ndarray, min_force_n: float = 1.0) -> tuple[bool, str]:
    """The force part of the success rule, for a real hand (no contact geometry): the thumb
    bend and at least the class's number of fingers push >= ``min_force_n``, and their
    friction grip carries the class's typical weight. Returns (ok, reason)."""
    from firmware_bridge.registers import DOF_NAMES

    f = np.asarray(forces_n, dtype=float).reshape(-1)
    if f.shape != (N_DOF,):
        raise ValueError(f"forces_n must have {N_DOF} values, got {f.size}")
    if class_name not in CLASSES:
        return False, f"no hold rule for class {class_name!r}"
    if not np.all(np.isfinite(f[:5])):
        return False, "no force read back from the hand"
    if f[THUMB_BEND] < min_force_n:
        return False, f"{DOF_NAMES[THUMB_BEND]} pushes {f[THUMB_BEND]:.2f} N < {min_force_n:.2f} N"
    pushing = [i for i in FINGERS if f[i] >= min_force_n]
    need = GEOMETRY[class_name].min_fingers
    if len(pushing) < need:
        return False, f"{len(pushing)} finger(s) push on the {class_name}, {need} needed"
    cls = CLASSES[class_name]
    grip = cls.friction * float(f[THUMB_BEND] + sum(f[i] for i in pushing))
    weight = cls.mass_kg * G
    if grip < weight:
        return False, f"grip friction {grip:.2f} N < typical weight {weight:.2f} N of a {class_name}"
    return True, f"held a {class_name}: {len(pushing)} finger(s) + thumb, grip {grip:.1f} N >= typical weight {weight:.1f} N"
