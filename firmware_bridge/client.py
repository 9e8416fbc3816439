"""``InspireHand``: the host-side client of an Inspire RH56 hand over any link.

Every request is checked before anything is written (values 0..1000; -1 allowed in
ANGLE_SET only), sent with a per-request timeout and bounded retries, and its reply must
match it (id, command, address, length). Arrays are numpy [6] in DOF order.
"""

from __future__ import annotations

import threading
import time
from typing import TYPE_CHECKING

import numpy as np

from firmware_bridge import registers as R
from firmware_bridge.codec import Reply, Request
from firmware_bridge.errors import BridgeError, HandTimeoutError, HandValueError, ProtocolError

if TYPE_CHECKING:
    from calib.angle_map import AngleMap

RTT_WINDOW = 4096


def _angle_map(calibration: AngleMap | str | None) -> AngleMap:
    from calib.angle_map import AngleMap  # calib imports firmware_bridge.errors: import late

    return calibration if isinstance(calibration, AngleMap) else AngleMap.load(calibration)


def _as_int_vector(values: object, what: str, lo: int, hi: int, keep_ok: bool) -> np.ndarray:
    a = np.asarray(values, dtype=float).reshape(-1)
    if a.shape != (R.N_DOF,):
        raise HandValueError(f"{what}: need {R.N_DOF} values, got {a.size}")
    if not np.all(np.isfinite(a)):
        i = int(np.flatnonzero(~np.isfinite(a))[0])
        raise HandValueError(f"{what}: value {a[i]} for {R.DOF_NAMES[i]} is not finite")
    bad = (a < lo) | (a > hi)
    if keep_ok:
        bad &= a != R.ANGLE_KEEP  # exactly -1; -0.6 is an error, not "leave"
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        extra = " or -1 (leave)" if keep_ok else ""
        raise HandValueError(f"{what}: value {a[i]:g} for {R.DOF_NAMES[i]} is outside {lo}..{hi}{extra}")
    return np.rint(a).astype(np.int64)


class InspireHand:
    """Client of one hand on one link (see ``firmware_bridge.open_hand``)."""

    def __init__(self, link, hand_id: int = 1, calibration: AngleMap | None = None,
                 timeout_s: float = 0.05, retries: int = 2) -> None:
        if not 0 <= hand_id <= 254:
            raise HandValueError(f"hand id {hand_id} is outside 0..254")
        if timeout_s <= 0:
            raise HandValueError(f"timeout_s={timeout_s} must be positive")
        if retries < 0:
            raise HandValueError(f"retries={retries} must be >= 0")
        self.link = link
        self.hand_id = hand_id
        self.calibration = _angle_map(calibration)
        self.timeout_s = float(timeout_s)
        self.retries = int(retries)
        self._rtt = np.zeros(RTT_WINDOW)
        self._rtt_n = 0
        self._lock = threading.Lock()  # one transaction on the bus at a time
        self._c = {"transactions": 0, "frames": 0, "replies": 0, "retries": 0, "errors": 0,
                   "timeouts": 0, "rejected_writes": 0}

    # ------------------------------------------------------------------ core

    def _transact(self, req: Request) -> Reply:
        with self._lock:
            return self._transact_locked(req)

    def _transact_locked(self, req: Request) -> Reply:
        c = self._c
        c["transactions"] += 1
        last: BridgeError | None = None
        for attempt in range(self.retries + 1):
            if attempt:
                c["retries"] += 1
            c["frames"] += 1
            t0 = time.perf_counter()
            try:
                rep = self.link.transact(req, self.timeout_s)
            except HandTimeoutError as exc:
                c["timeouts"] += 1
                last = exc
                continue
            except ProtocolError as exc:
                last = exc
                continue
            self._rtt[self._rtt_n % RTT_WINDOW] = time.perf_counter() - t0
            self._rtt_n += 1
            c["replies"] += 1
            return rep
        c["errors"] += 1
        assert last is not None
        if isinstance(last, HandTimeoutError) and self.retries:
            raise HandTimeoutError(f"{last} ({self.retries + 1} attempts)") from None
        raise last

    def read_bytes(self, reg: R.Register) -> bytes:
        rep = self._transact(Request.read(self.hand_id, reg.addr, reg.nbytes))
        if not rep.ok:
            raise ProtocolError(f"hand id {self.hand_id} rejected reading {reg.name} ({reg.addr})")
        if len(rep.data) < reg.nbytes:
            raise ProtocolError(f"hand id {self.hand_id}: {reg.name} reply has {len(rep.data)} bytes, expected {reg.nbytes}")
        return rep.data[: reg.nbytes]

    def read_register(self, reg: R.Register) -> np.ndarray:
        data = self.read_bytes(reg)
        if reg.width == 2:
            return np.frombuffer(data, dtype="<i2" if reg.signed else "<u2").astype(np.int64)
        return np.frombuffer(data, dtype=np.uint8).astype(np.int64)

    def write_bytes(self, reg: R.Register, data: bytes) -> None:
        rep = self._transact(Request.write(self.hand_id, reg.addr, data))
        if not rep.ok:
            self._c["rejected_writes"] += 1
            raise HandValueError(f"hand id {self.hand_id} rejected the write to {reg.name} ({reg.addr})")

    def _write6(self, reg: R.Register, values: np.ndarray) -> None:
        self.write_bytes(reg, values.astype("<i2").tobytes())

    # ------------------------------------------------------------------ API

    def ping(self) -> float:
        """Read HAND_ID; returns the round-trip time (s). Raises if no or a wrong answer."""
        t0 = time.perf_counter()
        v = self.read_register(R.HAND_ID)
        if int(v[0]) != self.hand_id:
            raise ProtocolError(f"hand on {self.describe()} reports id {int(v[0])}, expected {self.hand_id}")
        return time.perf_counter() - t0

    def set_angles_raw(self, r6) -> None:
        """ANGLE_SET in register units 0..1000 (1000 = open); -1 leaves a DOF."""
        self._write6(R.ANGLE_SET, _as_int_vector(r6, "ANGLE_SET", R.RAW_MIN, R.RAW_MAX, keep_ok=True))

    def set_angles_rad(self, a6, clip: bool = False) -> np.ndarray:
        """alpha (rad) through the calibration; returns the raw values written."""
        raw = self.calibration.to_raw(a6, clip=clip)
        self.set_angles_raw(raw)
        return raw

    def set_angles_deg(self, a6, clip: bool = False) -> np.ndarray:
        return self.set_angles_rad(np.radians(np.asarray(a6, dtype=float)), clip=clip)

    def set_speeds_raw(self, r6) -> None:
        self._write6(R.SPEED_SET, _as_int_vector(r6, "SPEED_SET", R.RAW_MIN, R.RAW_MAX, keep_ok=False))

    def set_force_limits_raw(self, r6) -> None:
        self._write6(R.FORCE_SET, _as_int_vector(r6, "FORCE_SET", R.RAW_MIN, R.RAW_MAX, keep_ok=False))

    def set_force_limits_n(self, f6) -> np.ndarray:
        """Force thresholds in newtons through the calibration's N/unit; returns raw written."""
        raw = self.calibration.force_raw(f6)
        r = _as_int_vector(raw, "FORCE_SET (from newtons)", R.RAW_MIN, R.RAW_MAX, keep_ok=False)
        self._write6(R.FORCE_SET, r)
        return r

    def read_angles_raw(self) -> np.ndarray:
        return self.read_register(R.ANGLE_ACT).astype(np.float64)

    def read_angles_rad(self) -> np.ndarray:
        return self.calibration.to_rad(self.read_register(R.ANGLE_ACT))

    def read_angles_deg(self) -> np.ndarray:
        return np.degrees(self.read_angles_rad())

    def read_forces_raw(self) -> np.ndarray:
        return self.read_register(R.FORCE_ACT).astype(np.float64)

    def read_forces_n(self) -> np.ndarray:
        return self.calibration.forces_n(self.read_register(R.FORCE_ACT))

    def read_status(self) -> np.ndarray:
        """STATUS codes (``registers.StatusCode``) as int64[6]."""
        return self.read_register(R.STATUS)

    def read_errors(self) -> np.ndarray:
        """ERROR bit sets (``registers.ErrorBit``) as int64[6]."""
        return self.read_register(R.ERROR)

    def read_temperatures_c(self) -> np.ndarray:
        return self.read_register(R.TEMP).astype(np.float64)

    def read_health(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ERROR bits, STATUS codes, TEMP deg C) as int64[6] each, in one bus read."""
        data = np.frombuffer(self.read_bytes(R.HEALTH), dtype=np.uint8).astype(np.int64)
        n = R.N_DOF
        return data[:n], data[n:2 * n], data[2 * n:3 * n]

    def clear_errors(self) -> None:
        self.write_bytes(R.CLEAR_ERROR, b"\x01")

    def read_state(self) -> dict:
        """Everything ``prosthand hand state`` prints (degrees at this edge)."""
        raw = self.read_register(R.ANGLE_ACT)
        status = self.read_status()
        errors = self.read_errors()
        return {
            "angles_deg": [round(float(x), 3) for x in np.degrees(self.calibration.to_rad(raw))],
            "angles_raw": [int(x) for x in raw],
            "forces_n": [round(float(x), 4) for x in self.read_forces_n()],
            "status": [int(x) for x in status],
            "status_names": [R.status_name(x) for x in status],
            "errors": [int(x) for x in errors],
            "error_names": [R.error_names(x) for x in errors],
            "temperatures_c": [float(x) for x in self.read_temperatures_c()],
        }

    def describe(self) -> str:
        return self.link.describe()

    @property
    def stats(self) -> dict:
        """frames (requests sent, retries included), replies, transactions, retries, errors
        (transactions that failed after all retries), timeouts (attempts), checksum_errors
        (frames the parser rejected), mismatched (valid replies to another request),
        stale_bytes (flushed before a request), rtt_ms {p50, p99, max, n}."""
        n = min(self._rtt_n, RTT_WINDOW)
        if n:
            w = self._rtt[:n] * 1000.0
            p50, p99, mx = (float(x) for x in (np.percentile(w, 50), np.percentile(w, 99), w.max()))
        else:
            p50 = p99 = mx = float("nan")
        return {**self._c, "checksum_errors": int(self.link.checksum_errors),
                "mismatched": int(self.link.mismatched), "stale_bytes": int(self.link.stale_bytes),
                "rtt_ms": {"p50": p50, "p99": p99, "max": mx, "n": int(self._rtt_n)},
                "rtt_ms_p50": p50, "rtt_ms_p99": p99}

    def close(self) -> None:
        self.link.close()

    def __enter__(self) -> InspireHand:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_hand(port: str, protocol: str = "native", transport: str = "serial", baud: int = 115200,
              hand_id: int = 1, calibration: AngleMap | str | None = None, timeout_s: float = 0.05,
              retries: int = 2, can_interface: str = "socketcan", can_map=None,
              can_bitrate: int | None = None) -> InspireHand:
    """Open a hand. ``port``: serial device (or link path), or the CAN channel for
    transport="can"; ``calibration``: an AngleMap, a per-hand file, or None (RH56 default)."""
    from firmware_bridge.transport import CanLink, SerialLink

    cal = _angle_map(calibration)
    if transport == "serial":
        link = SerialLink(port, protocol=protocol, baud=baud)
    elif transport == "can":
        link = CanLink(port, interface=can_interface, bitrate=can_bitrate, can_map=can_map)
    else:
        raise HandValueError(f"unknown transport {transport!r} (serial | can)")
    try:
        return InspireHand(link, hand_id=hand_id, calibration=cal, timeout_s=timeout_s, retries=retries)
    except BridgeError:
        link.close()
        raise
