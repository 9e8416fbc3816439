"""Human grasp demonstrations: the JSONL file format, its loader and writer.

One file = one grasp. Line 1 is a header object, every further line one frame
(camera frame, metres; angles in degrees in the file, radians in memory)::

    {"class": "cup", "size_m": [0.08, 0.1, 0.08], "hand": "right"}
    {"t": 0.000, "wrist": [x, y, z], "object": [x, y, z], "alpha_deg": [p, r, m, i, tb, tr]}
    ...

Header keys: ``class`` (str, required), ``size_m`` (3 positive numbers, required),
``hand`` ("right" | "left", default "right"), ``cloud_m`` (optional reference point
cloud of the object, a list of [x, y, z] in metres, any frame). Other header keys
are kept in ``Demonstration.extra`` and otherwise ignored. Frame keys: ``t`` (s,
strictly increasing), ``wrist``, ``object`` (3 numbers or null), ``alpha_deg``
(6 numbers or null). A frame whose wrist, object or alpha is null (the hand or the
object was not seen) is dropped and counted in ``frames_dropped``. Blank lines are
ignored. At least ``MIN_FRAMES`` usable frames. With a list of known classes
(``library build --classes FILE``) a class outside it is an error. Every error names
the file, the line number and the field (NaN and Infinity are not finite numbers).
"""

from __future__ import annotations

import difflib
import hashlib
import json
import math
import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rt.errors import InputError

HANDS = ("right", "left")
MIN_FRAMES = 10


@dataclass
class Demonstration:
    """One grasp demonstration in SI units (angles in radians)."""

    class_name: str
    size_m: np.ndarray  # [3]
    hand: str
    t: np.ndarray  # [N] seconds
    wrist: np.ndarray  # [N, 3] metres, camera frame
    obj: np.ndarray  # [N, 3] metres, camera frame
    alpha_rad: np.ndarray  # [N, 6] DOF order pinky, ring, middle, index, thumb_bend, thumb_rotation
    cloud_m: np.ndarray | None = None  # [M, 3] reference point cloud of the object
    source: str = ""  # file it came from ("" = built in memory)
    sha256: str = ""  # of the file's bytes
    frames_dropped: int = 0
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return int(self.t.shape[0])


def _is_num(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


MAX_POSITION_M = 100.0  # camera-frame coordinates beyond this are not a table-top grasp
MAX_ANGLE_DEG = 360.0


def _vector(value: Any, n: int, where: str, limit: float | None = None, unit: str = "") -> list[float]:
    if not isinstance(value, list) or len(value) != n or not all(_is_num(v) for v in value):
        raise InputError(f"{where}: expected a list of {n} finite numbers, got {_short(value)}")
    if limit is not None and any(abs(v) > limit for v in value):
        raise InputError(f"{where}: values must be within +-{limit:g} {unit}, got {_short(value)}")
    return [float(v) for v in value]


def _short(value: Any) -> str:
    text = json.dumps(value) if not isinstance(value, float) or math.isfinite(value) else repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _parse_header(obj: Any, where: str) -> dict[str, Any]:
    if not isinstance(obj, dict):
        raise InputError(f"{where}: the header must be a JSON object with 'class' and 'size_m'")
    if "t" in obj and "class" not in obj:
        raise InputError(f"{where}: first line is a frame; a header line with 'class' and 'size_m' must come first")
    name = obj.get("class")
    if not isinstance(name, str) or not name.strip():
        raise InputError(f"{where}: field 'class': expected a non-empty string, got {_short(name)}")
    if "size_m" not in obj:
        raise InputError(f"{where}: field 'size_m': missing (3 numbers, metres)")
    size = _vector(obj["size_m"], 3, f"{where}: field 'size_m'", MAX_POSITION_M, "m")
    if any(s <= 0 for s in size):
        raise InputError(f"{where}: field 'size_m': sizes must be > 0 m, got {size}")
    hand = obj.get("hand", "right")
    if hand not in HANDS:
        raise InputError(f"{where}: field 'hand': expected 'right' or 'left', got {_short(hand)}")
    cloud = None
    if obj.get("cloud_m") is not None:
        raw = obj["cloud_m"]
        if not isinstance(raw, list) or len(raw) < 3:
            raise InputError(f"{where}: field 'cloud_m': expected a list of at least 3 [x, y, z] points")
        cloud = np.array([_vector(p, 3, f"{where}: field 'cloud_m[{i}]'") for i, p in enumerate(raw)])
    extra = {k: v for k, v in obj.items() if k not in ("class", "size_m", "hand", "cloud_m")}
    return {"class": name.strip(), "size": size, "hand": hand, "cloud": cloud, "extra": extra}


def load_class_list(path: str | os.PathLike[str]) -> list[str]:
    """Class names of a text file, one per line (blank lines and ``#`` comments ignored),
    e.g. a detector's class file (``models/coco_classes.txt``)."""
    p = Path(path)
    try:
        lines = p.read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        raise InputError(f"{p}: class list not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{p}: cannot read class list: {exc}") from None
    names = [ln.split("#", 1)[0].strip() for ln in lines]
    names = [n for n in names if n]
    if not names:
        raise InputError(f"{p}: class list is empty")
    return names


def _check_class(name: str, classes: Sequence[str], where: str) -> None:
    known = {c.lower(): c for c in classes}
    if name.lower() in known:
        return
    close = difflib.get_close_matches(name.lower(), list(known), n=1)
    hint = f"; did you mean {known[close[0]]!r}?" if close else ""
    raise InputError(f"{where}: field 'class': unknown class {name!r} (not one of the {len(known)} known classes{hint})")


def load_demonstration(path: str | os.PathLike[str], classes: Sequence[str] | None = None) -> Demonstration:
    """Read a demonstration JSONL file; raise InputError naming file, line and field.

    ``classes``: the known class names (case-insensitive); a header class outside them is
    an error. None accepts any non-empty class name.
    """
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{p}: demonstration file not found") from None
    except OSError as exc:
        raise InputError(f"{p}: cannot read demonstration: {exc.strerror}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{p}: not a UTF-8 text file (expected JSONL)") from None
    header: dict[str, Any] | None = None
    t: list[float] = []
    wrist: list[list[float]] = []
    obj: list[list[float]] = []
    alpha: list[list[float]] = []
    dropped = 0
    last_t = -math.inf
    last_line = 0
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        last_line = lineno
        where = f"{p}:{lineno}"
        try:
            item = json.loads(line)
        except json.JSONDecodeError as exc:
            raise InputError(f"{where}: invalid JSON ({exc.msg} at column {exc.colno})") from None
        if header is None:
            header = _parse_header(item, where)
            if classes is not None:
                _check_class(header["class"], classes, where)
            continue
        if not isinstance(item, dict):
            raise InputError(f"{where}: a frame must be a JSON object, got {_short(item)}")
        for key in ("t", "wrist", "object", "alpha_deg"):
            if key not in item:
                raise InputError(f"{where}: field '{key}': missing")
        ti = item["t"]
        if not _is_num(ti):
            raise InputError(f"{where}: field 't': expected a finite number (s), got {_short(ti)}")
        if ti <= last_t:
            raise InputError(f"{where}: field 't': times must increase strictly ({ti} after {last_t})")
        last_t = float(ti)
        if item["wrist"] is None or item["object"] is None or item["alpha_deg"] is None:
            dropped += 1
            continue
        w = _vector(item["wrist"], 3, f"{where}: field 'wrist'", MAX_POSITION_M, "m")
        o = _vector(item["object"], 3, f"{where}: field 'object'", MAX_POSITION_M, "m")
        a = _vector(item["alpha_deg"], 6, f"{where}: field 'alpha_deg'", MAX_ANGLE_DEG, "deg")
        t.append(float(ti))
        wrist.append(w)
        obj.append(o)
        alpha.append(a)
    if header is None:
        raise InputError(f"{p}: empty demonstration file (expected a header line and frames)")
    if len(t) < MIN_FRAMES:
        dropped_note = f", {dropped} dropped for null fields" if dropped else ""
        raise InputError(
            f"{p}:{last_line}: field 't': only {len(t)} usable frames (lines 2-{last_line}{dropped_note}); "
            f"a demonstration needs at least {MIN_FRAMES}"
        )
    return Demonstration(
        class_name=header["class"],
        size_m=np.array(header["size"], dtype=np.float64),
        hand=header["hand"],
        t=np.array(t, dtype=np.float64),
        wrist=np.array(wrist, dtype=np.float64),
        obj=np.array(obj, dtype=np.float64),
        alpha_rad=np.radians(np.array(alpha, dtype=np.float64)),
        cloud_m=header["cloud"],
        source=str(p),
        sha256=hashlib.sha256(data).hexdigest(),
        frames_dropped=dropped,
        extra=header["extra"],
    )


def demonstration_lines(demo: Demonstration, decimals: int = 5) -> list[str]:
    """The JSONL lines of a demonstration (header first), angles written in degrees."""
    header: dict[str, Any] = {
        "class": demo.class_name,
        "size_m": [round(float(v), decimals) for v in demo.size_m],
        "hand": demo.hand,
    }
    header.update(demo.extra)
    if demo.cloud_m is not None:
        header["cloud_m"] = np.round(demo.cloud_m, decimals).tolist()
    lines = [json.dumps(header)]
    alpha_deg = np.degrees(demo.alpha_rad)
    for k in range(demo.n_frames):
        lines.append(
            json.dumps(
                {
                    "t": round(float(demo.t[k]), 6),
                    "wrist": [round(float(v), decimals) for v in demo.wrist[k]],
                    "object": [round(float(v), decimals) for v in demo.obj[k]],
                    "alpha_deg": [round(float(v), 3) for v in alpha_deg[k]],
                }
            )
        )
    return lines


def save_demonstration(demo: Demonstration, path: str | os.PathLike[str]) -> None:
    """Write a demonstration JSONL file atomically (temporary file + rename)."""
    write_text_atomic(Path(path), "\n".join(demonstration_lines(demo)) + "\n")


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
