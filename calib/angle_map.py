"""RH56 angle map: paper angle vector alpha (radians) <-> register units 0..1000 per DOF,
and the force map FORCE_ACT raw <-> newtons.

Linear per DOF between (raw_open, angle_open) and (raw_closed, angle_closed); the data
lives in a TOML file (``rh56_default.toml`` by default). A per-hand file overrides any
subset of the default's keys. Out-of-range angles raise :class:`HandValueError` unless
``clip=True``.

Forces: the published linear fits ``F = force_n_per_unit * raw + force_offset_n`` hold for a
pushing finger (raw > 0; the fits were made over raw 91..1000), never below 0 N; raw <= 0
(an unloaded or pulled sensor) maps with the slope alone, so an idle finger reads 0 N.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from firmware_bridge.errors import CalibrationError, HandValueError
from firmware_bridge.registers import DOF_NAMES, N_DOF, RAW_MAX, RAW_MIN

DEFAULT_PATH = Path(__file__).with_name("rh56_default.toml")
DOF_KEYS = ("raw_open", "raw_closed", "angle_open_deg", "angle_closed_deg", "force_n_per_unit", "force_offset_n")
TOL_RAD = 1e-9
# what a value can be at all (the register range, a joint angle, a force sensor's N per unit:
# FORCE_ACT is at most 1000, so 1 N/unit is 1 kN); the checks after the merge say the rest
LIMITS = {"raw_open": (-1e6, 1e6), "raw_closed": (-1e6, 1e6), "angle_open_deg": (-360.0, 360.0),
          "angle_closed_deg": (-360.0, 360.0), "force_n_per_unit": (-1.0, 1.0), "force_offset_n": (-1e6, 1e6)}


def _read_toml(path: Path) -> dict:
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError as exc:
        raise CalibrationError(f"calibration file {path} not found") from exc
    except tomllib.TOMLDecodeError as exc:
        raise CalibrationError(f"calibration file {path}: invalid TOML: {exc}") from exc
    except UnicodeDecodeError as exc:
        raise CalibrationError(f"calibration file {path}: not UTF-8 text (byte {exc.object[exc.start]:#04x} at "
                               f"offset {exc.start})") from None
    except OSError as exc:
        raise CalibrationError(f"calibration file {path}: cannot read it: {exc.strerror or exc}") from None


def _merge(base: dict[str, dict[str, float]], doc: dict, path: Path) -> None:
    bad_top = sorted(set(doc) - {"schema", "dof"})
    if bad_top:
        raise CalibrationError(f"{path}: unknown key(s) {bad_top} (allowed: schema, dof)")
    if doc.get("schema", 1) != 1:
        raise CalibrationError(f"{path}: schema = {doc.get('schema')!r} is not supported (1)")
    dofs = doc.get("dof", {})
    if not isinstance(dofs, dict):
        raise CalibrationError(f"{path}: 'dof' must be a table")
    for name, entry in dofs.items():
        if name not in DOF_NAMES:
            raise CalibrationError(f"{path}: unknown DOF 'dof.{name}' (DOFs: {', '.join(DOF_NAMES)})")
        if not isinstance(entry, dict):
            raise CalibrationError(f"{path}: 'dof.{name}' must be a table")
        for key, value in entry.items():
            if key not in DOF_KEYS:
                raise CalibrationError(f"{path}: unknown key 'dof.{name}.{key}' (keys: {', '.join(DOF_KEYS)})")
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise CalibrationError(f"{path}: 'dof.{name}.{key}' = {value!r} is not a finite number")
            lo, hi = LIMITS[key]
            if not lo <= value <= hi:
                raise CalibrationError(f"{path}: 'dof.{name}.{key}' = {value!r} is outside {lo:g}..{hi:g}")
            base.setdefault(name, {})[key] = float(value)


@dataclass(frozen=True)
class AngleMap:
    """Per-DOF linear map; arrays in DOF order (``DOF_NAMES``)."""

    raw_open: np.ndarray
    raw_closed: np.ndarray
    angle_open_rad: np.ndarray
    angle_closed_rad: np.ndarray
    force_n_per_unit: np.ndarray
    source: str = "default"
    force_offset_n: np.ndarray | None = None  # None = zeros

    @classmethod
    def load(cls, path: str | Path | None = None) -> AngleMap:
        """The RH56 default (path=None), or the default overridden by the file at ``path``."""
        table: dict[str, dict[str, float]] = {}
        _merge(table, _read_toml(DEFAULT_PATH), DEFAULT_PATH)
        source = str(DEFAULT_PATH)
        if path is not None and str(path) != "":
            p = Path(path)
            _merge(table, _read_toml(p), p)
            source = str(p)
        for name in DOF_NAMES:
            missing = [k for k in DOF_KEYS if k not in table.get(name, {})]
            if missing:
                raise CalibrationError(f"{source}: 'dof.{name}' lacks {missing}")
        col = {k: np.array([table[n][k] for n in DOF_NAMES]) for k in DOF_KEYS}
        for i, name in enumerate(DOF_NAMES):
            for k in ("raw_open", "raw_closed"):
                v = col[k][i]
                if not RAW_MIN <= v <= RAW_MAX:
                    raise CalibrationError(f"{source}: 'dof.{name}.{k}' = {v:g} is outside {RAW_MIN}..{RAW_MAX}")
            if col["raw_open"][i] == col["raw_closed"][i]:
                raise CalibrationError(f"{source}: 'dof.{name}': raw_open equals raw_closed")
            if col["angle_open_deg"][i] == col["angle_closed_deg"][i]:
                raise CalibrationError(f"{source}: 'dof.{name}': angle_open_deg equals angle_closed_deg")
            if col["force_n_per_unit"][i] <= 0:
                raise CalibrationError(f"{source}: 'dof.{name}.force_n_per_unit' must be > 0")
            if abs(col["force_offset_n"][i]) > 5.0:
                raise CalibrationError(f"{source}: 'dof.{name}.force_offset_n' = {col['force_offset_n'][i]:g} "
                                       "is outside -5..5 N")
        return cls(col["raw_open"], col["raw_closed"], np.radians(col["angle_open_deg"]),
                   np.radians(col["angle_closed_deg"]), col["force_n_per_unit"], source, col["force_offset_n"])

    # --------------------------------------------------------------------- ranges

    @property
    def alpha_min_rad(self) -> np.ndarray:
        return np.minimum(self.angle_open_rad, self.angle_closed_rad)

    @property
    def alpha_max_rad(self) -> np.ndarray:
        return np.maximum(self.angle_open_rad, self.angle_closed_rad)

    # --------------------------------------------------------------------- maps

    def to_raw_float(self, alpha_rad: np.ndarray, clip: bool = False) -> np.ndarray:
        a = np.asarray(alpha_rad, dtype=float).reshape(-1)
        if a.shape != (N_DOF,):
            raise HandValueError(f"angle vector must have {N_DOF} values, got {a.size}")
        if not np.all(np.isfinite(a)):
            bad = [DOF_NAMES[i] for i in np.flatnonzero(~np.isfinite(a))]
            raise HandValueError(f"angle is not finite for {', '.join(bad)}")
        lo, hi = self.alpha_min_rad, self.alpha_max_rad
        if clip:
            a = np.clip(a, lo, hi)
        else:
            out = (a < lo - TOL_RAD) | (a > hi + TOL_RAD)
            if np.any(out):
                i = int(np.flatnonzero(out)[0])
                raise HandValueError(
                    f"angle {math.degrees(a[i]):.2f} deg for {DOF_NAMES[i]} is outside "
                    f"{math.degrees(lo[i]):.2f}..{math.degrees(hi[i]):.2f} deg ({self.source})")
            a = np.clip(a, lo, hi)
        frac = (a - self.angle_open_rad) / (self.angle_closed_rad - self.angle_open_rad)
        return self.raw_open + frac * (self.raw_closed - self.raw_open)

    def to_raw(self, alpha_rad: np.ndarray, clip: bool = False) -> np.ndarray:
        """alpha (rad)[6] -> register ints[6] in 0..1000."""
        return np.clip(np.rint(self.to_raw_float(alpha_rad, clip)), RAW_MIN, RAW_MAX).astype(np.int64)

    def to_rad(self, raw: np.ndarray) -> np.ndarray:
        """register values[6] -> alpha (rad)[6] (values outside the calibrated raw range
        extrapolate linearly)."""
        r = np.asarray(raw, dtype=float).reshape(-1)
        if r.shape != (N_DOF,):
            raise HandValueError(f"register vector must have {N_DOF} values, got {r.size}")
        frac = (r - self.raw_open) / (self.raw_closed - self.raw_open)
        return self.angle_open_rad + frac * (self.angle_closed_rad - self.angle_open_rad)

    def to_raw_deg(self, alpha_deg: np.ndarray, clip: bool = False) -> np.ndarray:
        return self.to_raw(np.radians(np.asarray(alpha_deg, dtype=float)), clip)

    def to_deg(self, raw: np.ndarray) -> np.ndarray:
        return np.degrees(self.to_rad(raw))

    @property
    def offsets_n(self) -> np.ndarray:
        return np.zeros(N_DOF) if self.force_offset_n is None else self.force_offset_n

    def forces_n(self, force_raw: np.ndarray) -> np.ndarray:
        """FORCE_ACT raw[6] -> newtons[6]: ``max(a * raw + b, 0)`` for raw > 0, ``a * raw``
        otherwise (a = force_n_per_unit, b = force_offset_n)."""
        r = np.asarray(force_raw, dtype=float).reshape(-1)
        a = self.force_n_per_unit
        return np.where(r > 0, np.maximum(a * r + self.offsets_n, 0.0), a * r)

    def force_raw(self, force_n: np.ndarray) -> np.ndarray:
        """newtons[6] -> raw force units (float, not rounded or range-checked): the inverse
        of :meth:`forces_n`, ``max((F - b) / a, 0)`` for F > 0 and ``F / a`` otherwise."""
        f = np.asarray(force_n, dtype=float).reshape(-1)
        a = self.force_n_per_unit
        return np.where(f > 0, np.maximum((f - self.offsets_n) / a, 0.0), f / a)
