"""Published bench figures of a real Inspire RH56DFX and the emulator parameters calibrated
to them (the realistic hand, ``HandModelParams()``; ``HandModelParams.ideal()`` is the
idealised hand without them).

Source of every published figure: the public repository correlllab/rh56_controller,
README, sections "Note on Poll Rate", "2025-11-04 Calibration & Benchmarks" (step
response, force-limit overshoot vs speed, command-to-motion latency) and "Force Mapping
to Newtons". Measured there on one RH56DFX at 115200 baud ("our hand is damaged so the
results might not be accurate", its authors note). docs/protocol.md ("Realistic
emulator") lists each figure beside what the emulator reproduces and how it is measured.
"""

from __future__ import annotations

# --------------------------------------------------------------------------- published

#: one read transaction (request + reply) at 115200 baud, seconds ("each read operation
#: takes 0.006 s")
PUBLISHED_READ_TRANSACTION_S = 0.006
#: command publish -> first detected motion (|delta| >= 10 units), seconds
PUBLISHED_COMMAND_TO_MOTION_S = {"p50": 0.066, "p90": 0.069, "p95": 0.070, "p99": 0.070}
PUBLISHED_COMMAND_TO_MOTION_EPS = 10  # register units of motion that count as "moved"
#: step from the open hand to ANGLE_SET 500 at SPEED_SET 1000 (index, middle, thumb joints)
PUBLISHED_RISE_S = (0.18, 0.30)
PUBLISHED_SETTLE_S = (0.27, 0.43)
PUBLISHED_STEP_TARGET = 500
#: FORCE_SET 500 on the middle finger against an object: peak FORCE_ACT per SPEED_SET
PUBLISHED_FORCE_LIMIT_RAW = 500
PUBLISHED_OVERSHOOT_SPEED = (10.0, 25.0, 50.0, 100.0, 250.0, 500.0, 1000.0)
PUBLISHED_OVERSHOOT_PEAK_RAW = (478.0, 524.0, 825.0, 996.0, 1073.0, 1246.0, 1556.0)
#: linear force fits F[N] = a * raw + b (a N/unit, b N); valid raw ranges 102-980 (index),
#: 112-990 (middle), 91-1000 (thumb bend)
PUBLISHED_FORCE_FIT = {"index": (0.007478, -0.414), "middle": (0.006452, 0.018), "thumb_bend": (0.012547, 0.384)}

# --------------------------------------------------------------------------- calibrated

#: peak / FORCE_SET against SPEED_SET at contact (the table above / 500)
OVERSHOOT_RATIO = tuple(p / PUBLISHED_FORCE_LIMIT_RAW for p in PUBLISHED_OVERSHOOT_PEAK_RAW)
OVERSHOOT_SPEED = PUBLISHED_OVERSHOOT_SPEED

#: register units per second at SPEED_SET 1000 per DOF (pinky, ring, middle, index, thumb
#: bend, thumb rotation). A rate-limited step of 500 units rises (10 -> 90 %) in 400 / v:
#: 0.20 s for the fingers, 0.25 s thumb bend, 0.29 s thumb rotation, inside the published
#: 0.18-0.30 s; it settles (within 10 units) after the command latency + 490 / v =
#: 0.30-0.42 s, inside 0.27-0.43 s. The split between the joints is an assumption (the
#: source gives one range for index, middle and the thumb joints).
FULL_SPEED_UNITS_S = (2000.0, 2000.0, 2000.0, 2000.0, 1600.0, 1380.0)

#: firmware delay from a motion command (ANGLE_SET, POS_SET, SPEED_SET, FORCE_SET written)
#: to its effect, uniform in this range (s). The published 66 ms (p50) is measured from
#: the command to the first read-back that moved 10 units: that adds the 5 ms the finger
#: needs for 10 units at full speed and about half a read transaction of polling, so the
#: firmware's own share is ~58 ms; the p50-p99 spread of 4 ms sets the width.
COMMAND_LATENCY_S = (0.0540, 0.0625)

#: firmware time between the end of a request and the start of its reply (s), uniform in
#: this range: the published 6 ms read transaction minus its 2.5 ms of wire time (29 bytes
#: at 115200 baud) leaves ~3.5 ms; the spread is an assumption.
REPLY_LATENCY_S = (0.0030, 0.0040)

#: the actuator cannot push harder than this (raw force units): above the largest
#: published peak (1556); an assumption
MAX_FORCE_RAW = 1600.0

#: amperes per raw force unit of actuator load: the published 1556-raw peak must stay under
#: the 1500 mA default current limit (the source reports no fault); an assumption
K_FORCE_A_PER_RAW = 0.00075

#: stiffness of a rigid obstacle (``--obstacle``): raw force units per register unit
#: (FORCE_SET 500 is reached 50 units, ~4.6 deg of a finger, past the touch)
OBSTACLE_STIFFNESS_RAW_PER_UNIT = 10.0
