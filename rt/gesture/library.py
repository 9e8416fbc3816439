"""The gesture library: entries {class, size, F(D), D range, hand, provenance, cloud}.

File format (JSON, ``docs/gesture-library.md``)::

    {"format": "prosthand-gesture-library", "version": 2,
     "dof_names": ["pinky", "ring", "middle", "index", "thumb_bend", "thumb_rotation"],
     "entries": [{"class": "cup", "size_m": [sx, sy, sz], "hand": "right",
                  "coefficients_deg": [[a0, a1, a2, a3, a4] x 6],
                  "d_range_m": [d_min, d_max], "d_start_m": ..., "d_end_m": ...,
                  "spread": {"d_m": [S numbers], "sd_deg": [[6 numbers] x S],
                             "takes": n, "source": "takes"},
                  "fit": {...}, "provenance": {...}, "cloud_m": [[x, y, z], ...]}]}

``coefficients_deg[j][k]`` is the coefficient of D**k (ascending powers) of DOF j,
with D in **metres** and F in **degrees**; in memory they become radians
(``GestureFunction.coeffs``). ``spread`` (optional, version 2) is the expected RMS
deviation of a new demonstration from F per DOF, sampled at increasing D and
interpolated linearly between (held at the ends); version 1 files (no spread) load
unchanged.

Lookup (``GestureLibrary.lookup``): entries of the requested class (case-insensitive)
and hand; if none exist for that hand, entries of the other hand are used mirrored
(F is unchanged by mirroring; the cloud's x is flipped). One candidate -> it. Several
-> the best by score: with an observed cloud and stored clouds, score = registration
fitness - 0.5 x size mismatch, where fitness is ``RegistrationResult.symmetric_fitness``
of the observed cloud registered onto the stored one (an entry without a cloud has
fitness 0); without a
cloud, score = - size mismatch; without size or cloud, the first entry in file
order. Size mismatch = |sort(size_obs) - sort(size_entry)| / |sort(size_entry)|
(extents sorted, so it does not depend on orientation). No entry of the class -> with
``unknown_class = "nearest_size"`` (a session's, from ``[library] unknown_class``, the
config's default; a library object's own default is ``"power_grasp"``) and an observed size, the entry (this hand's, else mirrored) nearest in size when its mismatch is
at most ``unknown_size_tolerance`` (0.2): a real detector names a small bowl "orange" or
"donut", an orange the library does not know is apple-sized; otherwise, or with
``"power_grasp"``, the built-in default power grasp (:func:`default_power_grasp`). Both
with a warning.
"""

from __future__ import annotations

import datetime as _dt
import json
import logging
import math
import os
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from rt.errors import InputError
from rt.gesture.demo_io import HANDS, _short, write_text_atomic
from rt.gesture.registration import register
from rt.gesture.sggm import DEGREE, DOF_NAMES, N_DOF, GestureFunction

FORMAT = "prosthand-gesture-library"
VERSION = 2  # 2 adds the optional per-entry "spread"; 1 is read as well
READ_VERSIONS = (1, 2)
DEFAULT_CLASS = "default-power-grasp"
SIZE_WEIGHT = 0.5

log = logging.getLogger(__name__)

# The documented default power grasp: a cubic smoothstep in DoC from OPEN (D >= 0.35 m)
# to CLOSED (D <= 0.05 m), alpha in degrees, DOF order pinky..thumb_rotation.
DEFAULT_OPEN_DEG = (10.0, 10.0, 10.0, 10.0, 5.0, 20.0)
DEFAULT_CLOSED_DEG = (70.0, 70.0, 70.0, 70.0, 40.0, 70.0)
DEFAULT_D_RANGE_M = (0.05, 0.35)


@dataclass
class GestureSpread:
    """Expected RMS deviation (rad) of a new demonstration from F, per DOF, against D."""

    d_m: np.ndarray  # [S] strictly increasing distances (m)
    sd_rad: np.ndarray  # [S, 6]
    takes: int = 0  # demonstrations it was estimated from
    source: str = "takes"  # "takes" | "takes+population" | "population"

    def at(self, d: float) -> np.ndarray:
        """sd (rad) [6] at distance d (m), linear between the samples, held at the ends."""
        return np.array([np.interp(d, self.d_m, self.sd_rad[:, j]) for j in range(N_DOF)])

    def many(self, d: np.ndarray) -> np.ndarray:
        """sd (rad) [N, 6] at distances d [N]."""
        x = np.asarray(d, dtype=np.float64)
        return np.column_stack([np.interp(x, self.d_m, self.sd_rad[:, j]) for j in range(N_DOF)])

    def rms_rad(self) -> np.ndarray:
        """Per-DOF RMS of the sd over its samples (rad) [6]."""
        return np.sqrt(np.mean(self.sd_rad**2, axis=0))

    def to_json(self) -> dict[str, Any]:
        return {
            "d_m": [round(float(v), 5) for v in self.d_m],
            "sd_deg": [[round(float(v), 3) for v in row] for row in np.degrees(self.sd_rad)],
            "takes": int(self.takes),
            "source": self.source,
        }


SPREAD_SOURCES = ("takes", "takes+population", "population")


def _spread_from_json(obj: Any, where: str) -> GestureSpread:
    if not isinstance(obj, dict):
        raise InputError(f"{where}: expected an object with 'd_m' and 'sd_deg'")
    d = obj.get("d_m")
    if not (isinstance(d, list) and len(d) >= 1 and all(_num(v) and v >= 0 for v in d)):
        raise InputError(f"{where}.d_m: expected a list of distances >= 0 (metres)")
    if any(b <= a for a, b in zip(d, d[1:], strict=False)):
        raise InputError(f"{where}.d_m: distances must increase strictly")
    sd = obj.get("sd_deg")
    if not (isinstance(sd, list) and len(sd) == len(d) and all(_numbers(r, N_DOF) for r in sd)):
        raise InputError(f"{where}.sd_deg: expected {len(d)} lists of 6 numbers (one per d_m)")
    if any(v < 0 for r in sd for v in r):
        raise InputError(f"{where}.sd_deg: spreads must be >= 0 degrees")
    takes = obj.get("takes", 0)
    if not (isinstance(takes, int) and not isinstance(takes, bool) and takes >= 0):
        raise InputError(f"{where}.takes: expected a count >= 0")
    source = obj.get("source", "takes")
    if source not in SPREAD_SOURCES:
        raise InputError(f"{where}.source: expected one of {list(SPREAD_SOURCES)}, got {source!r}")
    return GestureSpread(np.array(d, dtype=np.float64), np.radians(np.array(sd, dtype=np.float64)), takes, source)


@dataclass
class LibraryEntry:
    class_name: str
    size_m: np.ndarray  # [3]
    function: GestureFunction
    hand: str = "right"
    d_start_m: float | None = None  # DoC reference; default d_max
    d_end_m: float | None = None  # default d_min
    provenance: dict[str, Any] = field(default_factory=dict)
    fit: dict[str, Any] = field(default_factory=dict)
    cloud_m: np.ndarray | None = None
    spread: GestureSpread | None = None  # version 2; None in version 1 files and paper-method entries

    @property
    def d_start(self) -> float:
        return self.function.d_max if self.d_start_m is None else self.d_start_m

    @property
    def d_end(self) -> float:
        return self.function.d_min if self.d_end_m is None else self.d_end_m

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "class": self.class_name,
            "size_m": [round(float(v), 5) for v in self.size_m],
            "hand": self.hand,
            "coefficients_deg": [[float(c) for c in row] for row in np.degrees(self.function.coeffs)],
            "d_range_m": [self.function.d_min, self.function.d_max],
            "d_start_m": self.d_start,
            "d_end_m": self.d_end,
        }
        if self.spread is not None:
            out["spread"] = self.spread.to_json()
        out |= {
            "fit": self.fit,
            "provenance": self.provenance,
        }
        if self.cloud_m is not None:
            out["cloud_m"] = np.round(self.cloud_m, 4).tolist()
        return out


@dataclass
class LookupResult:
    entry: LibraryEntry
    fitness: float | None  # symmetric registration fitness of the chosen entry (None: no cloud)
    warning: str | None  # set when the default power grasp was used
    score: float | None = None
    size_mismatch: float | None = None
    candidates: int = 0

    @property
    def is_default(self) -> bool:
        return self.entry.class_name == DEFAULT_CLASS


def default_power_grasp() -> LibraryEntry:
    """The built-in fallback: smoothstep from DEFAULT_OPEN_DEG to DEFAULT_CLOSED_DEG over D."""
    d_end, d_start = DEFAULT_D_RANGE_M
    P = np.polynomial.Polynomial
    s = P([d_start / (d_start - d_end), -1.0 / (d_start - d_end)])  # DoC as a polynomial of D
    smooth = 3 * s**2 - 2 * s**3
    coeffs = np.zeros((N_DOF, DEGREE + 1))
    for j in range(N_DOF):
        a0, a1 = math.radians(DEFAULT_OPEN_DEG[j]), math.radians(DEFAULT_CLOSED_DEG[j])
        c = (a0 + (a1 - a0) * smooth).coef
        coeffs[j, : c.size] = c
    return LibraryEntry(
        class_name=DEFAULT_CLASS,
        size_m=np.zeros(3),
        function=GestureFunction(coeffs, d_end, d_start),
        hand="right",
        provenance={"builtin": True, "note": "documented default power grasp (rt.gesture.library)"},
    )


def default_library_path() -> Path:
    """Path of the shipped default library (8 objects, synthetic demonstrations)."""
    return Path(str(resources.files("rt.gesture") / "data" / "default_library.json"))


def size_mismatch(observed: np.ndarray, stored: np.ndarray) -> float:
    a = np.sort(np.asarray(observed, dtype=np.float64))
    b = np.sort(np.asarray(stored, dtype=np.float64))
    return float(np.linalg.norm(a - b) / max(float(np.linalg.norm(b)), 1e-9))


# --------------------------------------------------------------------------- validation


def _num(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _numbers(x: Any, n: int) -> bool:
    return isinstance(x, list) and len(x) == n and all(_num(v) for v in x)


MAX_D_M = 10.0  # a hand-object distance beyond this is not a reach
# a class with no entry takes the entry nearest in size when the size mismatch is at most this
# (0.2: the SIL bowl seen as "orange" is 0.05 from the bowl entry; a mouse is 0.32 from the cup)
UNKNOWN_SIZE_TOLERANCE = 0.2
MAX_F_DEG = 1000.0  # |F(D)| beyond this (over its own range) is not a joint angle


def _peak_deg(coeffs: list[list[float]], dr: list[float]) -> float:
    """max |F_j(D)| (deg) over 64 distances of [d_min, d_max] (inf / nan when it overflows)."""
    d = np.linspace(float(dr[0]), float(dr[1]), 64)
    with np.errstate(all="ignore"):
        c = np.asarray(coeffs, dtype=np.float64)
        v = np.stack([np.polynomial.polynomial.polyval(d, row) for row in c])
        peak = float(np.max(np.abs(v)))
    return peak if math.isfinite(peak) else math.inf


def _entry_from_json(obj: Any, where: str) -> LibraryEntry:
    if not isinstance(obj, dict):
        raise InputError(f"{where}: expected an object")
    name = obj.get("class")
    if not isinstance(name, str) or not name.strip():
        raise InputError(f"{where}.class: expected a non-empty string")
    if not _numbers(obj.get("size_m"), 3) or any(v <= 0 for v in obj["size_m"]):
        raise InputError(f"{where}.size_m: expected 3 positive numbers (metres), got {_short(obj.get('size_m'))}")
    hand = obj.get("hand", "right")
    if hand not in HANDS:
        raise InputError(f"{where}.hand: expected 'right' or 'left', got {hand!r}")
    coeffs = obj.get("coefficients_deg")
    if not (isinstance(coeffs, list) and len(coeffs) == N_DOF and all(_numbers(r, DEGREE + 1) for r in coeffs)):
        raise InputError(f"{where}.coefficients_deg: expected 6 lists of 5 numbers, got {_short(coeffs)}")
    dr = obj.get("d_range_m")
    if not _numbers(dr, 2) or not (0 <= dr[0] < dr[1] <= MAX_D_M):
        raise InputError(f"{where}.d_range_m: expected [d_min, d_max] with 0 <= d_min < d_max <= {MAX_D_M:g} "
                         f"(metres), got {_short(dr)}")
    peak = _peak_deg(coeffs, dr)
    if not peak <= MAX_F_DEG:
        raise InputError(f"{where}.coefficients_deg: F(D) reaches {peak:.4g} deg over d_range_m {_short(dr)}; "
                         f"not an angle (|F| <= {MAX_F_DEG:g} deg), got {_short(coeffs)}")
    for key in ("d_start_m", "d_end_m"):
        if key in obj and obj[key] is not None and not _num(obj[key]):
            raise InputError(f"{where}.{key}: expected a number (metres)")
    if obj.get("d_start_m") is not None and obj.get("d_end_m") is not None and obj["d_start_m"] == obj["d_end_m"]:
        raise InputError(f"{where}.d_start_m: must differ from d_end_m")
    prov = obj.get("provenance", {})
    if not isinstance(prov, dict):
        raise InputError(f"{where}.provenance: expected an object")
    fit = obj.get("fit", {})
    if not isinstance(fit, dict):
        raise InputError(f"{where}.fit: expected an object")
    cloud = None
    if obj.get("cloud_m") is not None:
        raw = obj["cloud_m"]
        if not isinstance(raw, list) or len(raw) < 4 or not all(_numbers(p, 3) for p in raw):
            raise InputError(f"{where}.cloud_m: expected a list of at least 4 [x, y, z] points (metres)")
        cloud = np.array(raw, dtype=np.float64)
    spread = None if obj.get("spread") is None else _spread_from_json(obj["spread"], f"{where}.spread")
    return LibraryEntry(
        class_name=name.strip(),
        size_m=np.array(obj["size_m"], dtype=np.float64),
        function=GestureFunction(np.radians(np.array(coeffs, dtype=np.float64)), float(dr[0]), float(dr[1])),
        hand=hand,
        d_start_m=None if obj.get("d_start_m") is None else float(obj["d_start_m"]),
        d_end_m=None if obj.get("d_end_m") is None else float(obj["d_end_m"]),
        provenance=prov,
        fit=fit,
        cloud_m=cloud,
        spread=spread,
    )


def validate_library_json(doc: Any, name: str) -> list[LibraryEntry]:
    """Entries of a parsed library document; InputError naming the field otherwise."""
    if not isinstance(doc, dict):
        raise InputError(f"{name}: not a gesture library (expected a JSON object)")
    if doc.get("format") != FORMAT:
        raise InputError(f"{name}: format: expected {FORMAT!r}, got {doc.get('format')!r} (not a gesture library)")
    if doc.get("version") not in READ_VERSIONS:
        raise InputError(f"{name}: version: expected one of {list(READ_VERSIONS)}, got {doc.get('version')!r}")
    if "dof_names" in doc and doc["dof_names"] != list(DOF_NAMES):
        raise InputError(f"{name}: dof_names: expected {list(DOF_NAMES)}")
    entries = doc.get("entries")
    if not isinstance(entries, list):
        raise InputError(f"{name}: entries: expected a list")
    return [_entry_from_json(e, f"{name}: entries[{i}]") for i, e in enumerate(entries)]


# --------------------------------------------------------------------------- library


class GestureLibrary:
    """A list of entries with lookup by class, size and point-cloud registration."""

    def __init__(self, entries: list[LibraryEntry] | None = None, source: str = "", version: int = VERSION) -> None:
        self.entries: list[LibraryEntry] = list(entries or [])
        self.source = source
        self.version = version  # of the file it was loaded from; save() writes VERSION
        # a class with no entry: "nearest_size" takes the entry whose object is nearest in size
        # (size_mismatch <= unknown_size_tolerance), else the default power grasp;
        # "power_grasp" (the library's own default, so library eval and build keep their
        # figures): always the default power grasp. A session sets it from [library] unknown_class.
        self.unknown_class = "power_grasp"
        self.unknown_size_tolerance = UNKNOWN_SIZE_TOLERANCE

    @classmethod
    def load(cls, path: str | os.PathLike[str] | None = None) -> GestureLibrary:
        """Load and validate a library file (None = the shipped default library)."""
        p = default_library_path() if path is None else Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise InputError(f"{p}: gesture library not found") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise InputError(f"{p}: cannot read gesture library: {exc}") from None
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputError(f"{p}: invalid JSON ({exc.msg} at line {exc.lineno})") from None
        return cls(validate_library_json(doc, str(p)), source=str(p), version=int(doc["version"]))

    def to_json(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "version": VERSION,
            "dof_names": list(DOF_NAMES),
            "angle_unit": "deg",
            "coefficients": "coefficients_deg[j][k] multiplies D**k, D in metres, result in degrees",
            "entries": [e.to_json() for e in self.entries],
        }

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write atomically (temporary file in the same folder + rename)."""
        write_text_atomic(Path(path), json.dumps(self.to_json(), indent=1) + "\n")

    def classes(self) -> list[str]:
        return sorted({e.class_name for e in self.entries})

    def lookup(
        self,
        class_name: str,
        size_m: np.ndarray | None = None,
        cloud: np.ndarray | None = None,
        hand: str = "right",
        seed: int = 0,
    ) -> LookupResult:
        """The entry for an observed object (see the module docstring for the rule)."""
        key = class_name.strip().lower()
        same = [e for e in self.entries if e.class_name.lower() == key and e.hand == hand]
        candidates = same or [_mirrored(e) for e in self.entries if e.class_name.lower() == key]
        if not candidates:
            near = self._nearest_size(size_m, hand)
            if near is not None:
                entry, sm = near
                msg = (f"no gesture library entry for class {class_name!r} ({hand} hand); using the {entry.class_name!r} "
                       f"entry, the object nearest in size (mismatch {sm:.2f} <= {self.unknown_size_tolerance:g})")
                log.warning(msg)
                return LookupResult(entry, None, msg, score=-sm, size_mismatch=sm, candidates=0)
            msg = f"no gesture library entry for class {class_name!r} ({hand} hand); using the default power grasp"
            log.warning(msg)
            return LookupResult(default_power_grasp(), None, msg, candidates=0)
        scores: list[tuple[float, float | None, float | None]] = []
        use_cloud = cloud is not None and len(candidates) > 1 and any(e.cloud_m is not None for e in candidates)
        for e in candidates:
            sm = size_mismatch(size_m, e.size_m) if size_m is not None else None
            fit = None
            if use_cloud:
                fit = register(cloud, e.cloud_m, seed=seed).symmetric_fitness if e.cloud_m is not None else 0.0
            if fit is not None:
                score = fit - SIZE_WEIGHT * (sm or 0.0)
            elif sm is not None:
                score = -sm
            else:
                score = 0.0
            scores.append((score, fit, sm))
        best = max(range(len(candidates)), key=lambda i: (scores[i][0], -i))
        score, fit, sm = scores[best]
        chosen = candidates[best]
        if fit is None and cloud is not None and chosen.cloud_m is not None:
            fit = register(cloud, chosen.cloud_m, seed=seed).symmetric_fitness
        return LookupResult(chosen, fit, None, score=score, size_mismatch=sm, candidates=len(candidates))


    def _nearest_size(self, size_m: np.ndarray | None, hand: str) -> tuple[LibraryEntry, float] | None:
        """The entry (this hand's, else mirrored) whose object is nearest to ``size_m`` within
        the tolerance, with its mismatch; None when the rule is off, no size is known or
        nothing is near enough."""
        if self.unknown_class != "nearest_size" or size_m is None or not np.all(np.isfinite(size_m)):
            return None
        pool = [e for e in self.entries if e.hand == hand] or [_mirrored(e) for e in self.entries]
        best: tuple[LibraryEntry, float] | None = None
        for e in pool:
            sm = size_mismatch(size_m, e.size_m)
            if sm <= self.unknown_size_tolerance and (best is None or sm < best[1]):
                best = (e, sm)
        return best


def _mirrored(e: LibraryEntry) -> LibraryEntry:
    flip = np.array([-1.0, 1.0, 1.0])
    return LibraryEntry(
        e.class_name,
        e.size_m,
        e.function,
        "left" if e.hand == "right" else "right",
        e.d_start_m,
        e.d_end_m,
        {**e.provenance, "mirrored_from": e.hand},
        e.fit,
        None if e.cloud_m is None else e.cloud_m * flip,
        e.spread,
    )


def utc_now_iso() -> str:
    """Current UTC time (or SOURCE_DATE_EPOCH when set, for reproducible files), ISO 8601."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    now = _dt.datetime.fromtimestamp(int(epoch), _dt.UTC) if epoch else _dt.datetime.now(_dt.UTC)
    return now.replace(microsecond=0).isoformat().replace("+00:00", "Z")
