"""Register map of the Inspire RH56 hands (native RS485 protocol byte addresses).

Addresses are *byte* addresses of the hand's register memory. Per-DOF values are
little-endian int16 (two bytes per DOF, 12 bytes per block) except ERROR, STATUS and
TEMP, which hold one byte per DOF. DOF order everywhere: ``DOF_NAMES``.
Sources: see docs/protocol.md (RH56 user manual register table as reproduced by public
drivers).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum, IntFlag

DOF_NAMES: tuple[str, ...] = ("pinky", "ring", "middle", "index", "thumb_bend", "thumb_rotation")
N_DOF = 6
# DOF indices in that order
FINGERS: tuple[int, ...] = (0, 1, 2, 3)  # pinky, ring, middle, index
MIDDLE, INDEX, THUMB_BEND, THUMB_ROT = 2, 3, 4, 5

RAW_MIN = 0
RAW_MAX = 1000
ANGLE_KEEP = -1  # in ANGLE_SET: leave this DOF where it is


@dataclass(frozen=True)
class Register:
    """One register block: ``count`` items of ``width`` bytes starting at byte ``addr``."""

    name: str
    addr: int
    count: int
    width: int  # bytes per item: 1 or 2
    signed: bool
    writable: bool
    doc: str

    @property
    def nbytes(self) -> int:
        return self.count * self.width

    @property
    def end(self) -> int:
        return self.addr + self.nbytes


def _r(name: str, addr: int, count: int, width: int, signed: bool, writable: bool, doc: str) -> Register:
    return Register(name, addr, count, width, signed, writable, doc)


HAND_ID = _r("HAND_ID", 1000, 1, 1, False, True, "bus id of the hand (1..254)")
BAUD_RATE = _r("BAUD_RATE", 1001, 1, 1, False, True, "baud-rate code (0: 115200, 1: 57600, 2: 19200, 3: 921600)")
CLEAR_ERROR = _r("CLEAR_ERROR", 1004, 1, 1, False, True, "write 1: clear the latched errors")
SAVE = _r("SAVE", 1005, 1, 1, False, True, "write 1: save parameters to flash")
RESET_PARA = _r("RESET_PARA", 1006, 1, 1, False, True, "write 1: restore factory parameters")
GESTURE_FORCE_CLB = _r("GESTURE_FORCE_CLB", 1009, 1, 1, False, True, "write 1: force-sensor calibration (hand open, unloaded)")
CURRENT_LIMIT = _r("CURRENT_LIMIT", 1020, 6, 2, False, True, "actuator current limit per DOF (mA)")
DEFAULT_SPEED_SET = _r("DEFAULT_SPEED_SET", 1032, 6, 2, False, True, "power-on SPEED_SET")
DEFAULT_FORCE_SET = _r("DEFAULT_FORCE_SET", 1044, 6, 2, False, True, "power-on FORCE_SET")
POS_SET = _r("POS_SET", 1474, 6, 2, True, True, "actuator position set 0..2000")
ANGLE_SET = _r("ANGLE_SET", 1486, 6, 2, True, True, "angle set 0..1000 (1000 = open), -1 = leave")
FORCE_SET = _r("FORCE_SET", 1498, 6, 2, True, True, "force-control threshold 0..1000")
SPEED_SET = _r("SPEED_SET", 1522, 6, 2, True, True, "speed 0..1000 (1000 = full speed)")
POS_ACT = _r("POS_ACT", 1534, 6, 2, True, False, "actuator position 0..2000")
ANGLE_ACT = _r("ANGLE_ACT", 1546, 6, 2, True, False, "actual angle 0..1000")
FORCE_ACT = _r("FORCE_ACT", 1582, 6, 2, True, False, "actual force (signed raw units)")
CURRENT = _r("CURRENT", 1594, 6, 2, False, False, "actuator current (mA)")
ERROR = _r("ERROR", 1606, 6, 1, False, False, "error bits per DOF (ErrorBit)")
STATUS = _r("STATUS", 1612, 6, 1, False, False, "status code per DOF (StatusCode)")
TEMP = _r("TEMP", 1618, 6, 1, False, False, "actuator temperature per DOF (deg C)")
ACTION_SEQ = _r("ACTION_SEQ", 2320, 1, 2, False, True, "action-sequence index")
ACTION_RUN = _r("ACTION_RUN", 2322, 1, 2, False, True, "write 1: run the action sequence")

REGISTERS: tuple[Register, ...] = (
    HAND_ID, BAUD_RATE, CLEAR_ERROR, SAVE, RESET_PARA, GESTURE_FORCE_CLB, CURRENT_LIMIT,
    DEFAULT_SPEED_SET, DEFAULT_FORCE_SET, POS_SET, ANGLE_SET, FORCE_SET, SPEED_SET, POS_ACT,
    ANGLE_ACT, FORCE_ACT, CURRENT, ERROR, STATUS, TEMP, ACTION_SEQ, ACTION_RUN,
)
BY_NAME: dict[str, Register] = {r.name: r for r in REGISTERS}

# ERROR, STATUS and TEMP are adjacent: one bus read gets the hand's health (not in REGISTERS:
# it is a span of three, not a register of its own)
HEALTH = _r("ERROR+STATUS+TEMP", ERROR.addr, ERROR.nbytes + STATUS.nbytes + TEMP.nbytes, 1, False, False,
            "error bits, status codes and temperatures (deg C) of the 6 DOFs in one read")
assert STATUS.addr == ERROR.end and TEMP.addr == STATUS.end

# baud-rate codes of BAUD_RATE
BAUD_CODES: dict[int, int] = {0: 115200, 1: 57600, 2: 19200, 3: 921600}


class StatusCode(IntEnum):
    """Per-DOF STATUS byte, as the RH56 manual defines it."""

    RELEASING = 0  # moving towards open
    GRASPING = 1  # moving towards closed
    POSITION_REACHED = 2
    FORCE_REACHED = 3  # stopped by the force-control threshold (FORCE_SET)
    OVER_CURRENT_STOP = 5
    STALL_STOP = 6
    ACTUATOR_FAULT = 7


class ErrorBit(IntFlag):
    """Per-DOF ERROR byte bits, as the RH56 manual defines them."""

    NONE = 0
    STALL = 1 << 0
    OVER_TEMPERATURE = 1 << 1
    OVER_CURRENT = 1 << 2
    MOTOR_ANOMALY = 1 << 3
    COMMUNICATION = 1 << 4


def status_name(code: int) -> str:
    try:
        return StatusCode(int(code)).name.lower()
    except ValueError:
        return f"unknown_{int(code)}"


def error_names(bits: int) -> list[str]:
    return [b.name.lower() for b in ErrorBit if b and (int(bits) & b)]  # type: ignore[union-attr]
