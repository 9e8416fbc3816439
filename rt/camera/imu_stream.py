"""The IMU stream of a folder recording: ``imu.csv`` beside ``frames.jsonl``.

One row per motion sample, in the order they arrived, after a header row::

    stream,t_s,x,y,z
    gyro,12.003125,0.0012,-0.0410,0.0005
    accel,12.004000,0.112,-9.794,0.305

``stream`` is ``gyro`` (rad/s) or ``accel`` (m/s^2, specific force); ``t_s`` is on the clock
of the frames' ``timestamp_s``; x, y, z are in the colour camera frame (x right, y down,
z forward), as ``rt.camera.base.ImuSamples`` holds them. The file is optional: a recording
without it plays back with ``Frame.imu = None``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TextIO

import numpy as np

from rt.camera.base import NO_SAMPLES, ImuSamples
from rt.errors import InputError

IMU_FILE = "imu.csv"
HEADER = "stream,t_s,x,y,z"
STREAMS = ("gyro", "accel")


class ImuWriter:
    """Appends ``ImuSamples`` to ``imu.csv`` (created at the first write)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._f: TextIO | None = None
        self.rows = 0

    def write(self, samples: ImuSamples) -> None:
        if self._f is None:
            self._f = open(self.path, "w")  # noqa: SIM115 - closed in close()
            self._f.write(HEADER + "\n")
        lines = []
        for name, arr in (("gyro", samples.gyro), ("accel", samples.accel)):
            for t, x, y, z in np.asarray(arr, dtype=float).reshape(-1, 4):
                lines.append(f"{name},{t:.9f},{x:.7g},{y:.7g},{z:.7g}\n")
        if lines:
            # time order across both streams, as they would arrive
            lines.sort(key=lambda row: float(row.split(",", 2)[1]))
            self._f.writelines(lines)
            self._f.flush()
            self.rows += len(lines)

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None


class ImuLog:
    """All samples of an ``imu.csv``, by stream, sorted by time; ``between(t0, t1)`` gives the
    samples with t0 < t <= t1 (views, no copy)."""

    def __init__(self, gyro: np.ndarray, accel: np.ndarray) -> None:
        self.gyro = gyro[np.argsort(gyro[:, 0], kind="stable")] if len(gyro) else NO_SAMPLES
        self.accel = accel[np.argsort(accel[:, 0], kind="stable")] if len(accel) else NO_SAMPLES

    @classmethod
    def load(cls, path: str | Path) -> ImuLog:
        """Read ``path``; InputError naming the file, line and field when malformed."""
        p = Path(path)
        try:
            text = p.read_text()
        except OSError as exc:
            raise InputError(f"{p}: cannot read the IMU stream ({exc})") from exc
        rows: dict[str, list[tuple[float, float, float, float]]] = {"gyro": [], "accel": []}
        lines = text.splitlines()
        if not lines or lines[0].strip() != HEADER:
            raise InputError(f"{p}:1: expected the header {HEADER!r}, got {lines[0] if lines else ''!r}")
        for lineno, line in enumerate(lines[1:], start=2):
            if not line.strip():
                continue
            parts = line.split(",")
            if len(parts) != 5:
                raise InputError(f"{p}:{lineno}: expected 5 fields (stream,t_s,x,y,z), got {len(parts)}")
            name = parts[0].strip()
            if name not in rows:
                raise InputError(f"{p}:{lineno}: stream = {name!r}: must be one of {', '.join(STREAMS)}")
            try:
                vals = tuple(float(v) for v in parts[1:])
            except ValueError:
                raise InputError(f"{p}:{lineno}: t_s, x, y, z must be numbers, got {','.join(parts[1:])!r}") from None
            if not all(math.isfinite(v) for v in vals):
                raise InputError(f"{p}:{lineno}: t_s, x, y, z must be finite, got {','.join(parts[1:])!r}")
            rows[name].append(vals)  # type: ignore[arg-type]
        return cls(np.array(rows["gyro"], dtype=np.float64).reshape(-1, 4),
                   np.array(rows["accel"], dtype=np.float64).reshape(-1, 4))

    def between(self, t0: float, t1: float) -> ImuSamples:
        """Samples with ``t0 < t <= t1`` of both streams."""
        g, a = self.gyro, self.accel
        gi = np.searchsorted(g[:, 0], [t0, t1], side="right")
        ai = np.searchsorted(a[:, 0], [t0, t1], side="right")
        return ImuSamples(g[gi[0]:gi[1]], a[ai[0]:ai[1]])

    def __len__(self) -> int:
        return int(self.gyro.shape[0] + self.accel.shape[0])
