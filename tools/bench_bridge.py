"""Benchmark: the hand bridge against the emulator through a real pty, two tables.

1. Throughput: full hand control cycles per second. One cycle = write 6 angles (ANGLE_SET) +
   read 6 angles (ANGLE_ACT) + read 6 forces (FORCE_ACT), exactly what the controller's
   hand thread does. The emulator runs as a separate process (``prosthand hand emulate
   --ideal``: no firmware reply latency, so the result is bounded by the bus and the two
   processes) with wire-realistic byte timing; the wire limit is ``baud / (10 * bytes per
   cycle)``. One row per protocol also runs on the realistic hand (its firmware answers
   3-4 ms late, as the published RH56DFX does).
2. Firmware (``--section firmware``): the realistic emulator (``prosthand hand emulate``,
   default model) measured the way the published RH56DFX figures were measured
   (correlllab/rh56_controller README; docs/protocol.md), through the real pty and the real
   ``InspireHand`` client, against the targets of issue 13, with the idealised hand
   (``--ideal``) beside it:
   - read transaction: one 12-byte read (ANGLE_ACT), request to reply (target 4-9 ms);
   - command-to-motion: write ANGLE_SET 1000 -> 700 at SPEED_SET 1000, then poll ANGLE_ACT
     until it moved 10 units (target 45-100 ms);
   - rise time: step from open to ANGLE_SET 500 at SPEED_SET 1000, 10 -> 90 % of the step on
     the polled read-back, per DOF (target 0.12-0.40 s);
   - force stop: FORCE_SET 500 on the middle finger against a rigid obstacle at 500
     (``--obstacle middle=500``), the finger starting 40 units before it, closing at SPEED_SET
     1000 and 25; peak FORCE_ACT / 500 (targets 1.8-4.0x at 1000, 0.9-1.25x at 25).

    .venv/bin/python tools/bench_bridge.py [--section all|throughput|firmware] [--baud 115200]
        [--cycles 500] [--protocol both] [--repeats 20] [--json]

Timings are wall-clock on this machine (shared cores: load adds to them); the firmware
figures are the emulator's modelled delays plus the host's pty and Python time.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from firmware_bridge import open_hand  # noqa: E402
from firmware_bridge import registers as R  # noqa: E402
from firmware_bridge.codec import Request, get_codec  # noqa: E402


def cycle_bytes(protocol: str) -> int:
    codec = get_codec(protocol)
    reqs = [Request.write(1, R.ANGLE_SET.addr, bytes(12)), Request.read(1, R.ANGLE_ACT.addr, 12),
            Request.read(1, R.FORCE_ACT.addr, 12)]
    return sum(codec.request_size(r) + codec.reply_size(r) for r in reqs)


class Emulator:
    """``prosthand hand emulate`` in its own process on a temporary link (context manager)."""

    def __init__(self, protocol: str = "native", baud: int = 115200, ideal: bool = False,
                 extra: list[str] | None = None) -> None:
        self.args = ["--protocol", protocol, "--baud", str(baud)] + (["--ideal"] if ideal else []) + (extra or [])

    def __enter__(self) -> str:
        self._tmp = tempfile.TemporaryDirectory()
        link = Path(self._tmp.name) / "hand"
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        self.proc = subprocess.Popen([sys.executable, "-m", "rt", "hand", "emulate", "--link", str(link), *self.args],
                                     cwd=ROOT, env=env, stdout=subprocess.PIPE, text=True)
        ready = json.loads(self.proc.stdout.readline() or "{}")
        if ready.get("event") != "ready":
            self.__exit__()
            raise RuntimeError(f"emulator did not start: {ready}")
        return str(link)

    def __exit__(self, *exc: object) -> None:
        self.proc.send_signal(signal.SIGTERM)
        self.proc.wait(timeout=5)
        self._tmp.cleanup()


def run(protocol: str, baud: int, cycles: int, ideal: bool = True) -> dict:
    with Emulator(protocol, baud, ideal) as link:
        with open_hand(link, protocol=protocol, baud=baud, timeout_s=0.1) as hand:
            rng = np.random.default_rng(0)
            targets = rng.integers(0, 1001, (cycles, 6))
            for i in range(20):  # warm-up
                hand.set_angles_raw(targets[i])
                hand.read_angles_raw()
                hand.read_forces_n()
            per_cycle = np.empty(cycles)
            t_start = time.perf_counter()
            for i in range(cycles):
                t0 = time.perf_counter()
                hand.set_angles_raw(targets[i])
                hand.read_angles_raw()
                hand.read_forces_n()
                per_cycle[i] = time.perf_counter() - t0
            elapsed = time.perf_counter() - t_start
            stats = hand.stats
    nbytes = cycle_bytes(protocol)
    wire_s = nbytes * 10 / baud
    rate = cycles / elapsed
    return {
        "protocol": protocol, "hand_model": "ideal" if ideal else "realistic", "baud": baud, "cycles": cycles,
        "bytes_per_cycle": nbytes,
        "wire_limit_hz": 1.0 / wire_s, "cycles_per_s": rate, "fraction_of_wire_limit": rate / (1.0 / wire_s),
        "cycle_ms_p50": float(np.percentile(per_cycle, 50) * 1000), "cycle_ms_p99": float(np.percentile(per_cycle, 99) * 1000),
        "overhead_ms_per_cycle": (elapsed / cycles - wire_s) * 1000, "rtt_ms_p50": stats["rtt_ms_p50"],
        "rtt_ms_p99": stats["rtt_ms_p99"], "retries": stats["retries"], "errors": stats["errors"],
    }



# --------------------------------------------------------------------------- firmware figures

TARGETS = {"read_ms": (4.0, 9.0), "command_to_motion_ms": (45.0, 100.0), "rise_s": (0.12, 0.40),
           "peak_ratio_1000": (1.8, 4.0), "peak_ratio_25": (0.9, 1.25)}
PUBLISHED = {"read_ms": "6", "command_to_motion_ms": "p50 66, p95 70", "rise_s": "0.18-0.30",
             "peak_ratio_1000": "3.11", "peak_ratio_25": "1.05"}


def _wait_still(hand, timeout_s: float = 3.0) -> np.ndarray:
    """Poll ANGLE_ACT until two reads 50 ms apart agree."""
    t_end = time.perf_counter() + timeout_s
    last = hand.read_angles_raw()
    while time.perf_counter() < t_end:
        time.sleep(0.05)
        a = hand.read_angles_raw()
        if np.array_equal(a, last):
            return a
        last = a
    return last


def read_transaction_ms(hand, n: int) -> np.ndarray:
    out = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter()
        hand.read_angles_raw()
        out[i] = time.perf_counter() - t0
    return out * 1e3


def command_to_motion_ms(hand, repeats: int, eps: int = 10) -> np.ndarray:
    """Write ANGLE_SET open -> 700 (|delta| 300, SPEED_SET 1000); poll until moved ``eps``."""
    out = []
    hand.set_speeds_raw([1000] * 6)
    for _ in range(repeats):
        hand.set_angles_raw([1000] * 6)
        base = _wait_still(hand)
        t0 = time.perf_counter()
        hand.set_angles_raw([700] * 6)
        while time.perf_counter() - t0 < 1.0:
            a = hand.read_angles_raw()
            if np.max(np.abs(a - base)) >= eps:
                out.append(time.perf_counter() - t0)
                break
    return np.asarray(out) * 1e3


def rise_times_s(hand, target: int = 500, repeats: int = 5) -> np.ndarray:
    """Median over ``repeats`` steps (a stalled poll on a busy machine spoils one)."""
    return np.nanmedian(np.array([_rise_once(hand, target) for _ in range(repeats)]), axis=0)


def _rise_once(hand, target: int) -> np.ndarray:
    """Step from open to ``target`` at SPEED_SET 1000; 10 -> 90 % rise per DOF (interpolated)."""
    hand.set_speeds_raw([1000] * 6)
    hand.set_angles_raw([1000] * 6)
    base = _wait_still(hand)
    ts, angles = [], []
    t0 = time.perf_counter()
    hand.set_angles_raw([target] * 6)
    while time.perf_counter() - t0 < 1.5:
        angles.append(hand.read_angles_raw())
        ts.append(time.perf_counter() - t0)
    t, a = np.asarray(ts), np.asarray(angles)
    frac = (base - a) / (base - target)
    rise = np.full(6, np.nan)
    for j in range(6):
        f = frac[:, j]
        if f.max() < 0.9:
            continue
        t10, t90 = (float(np.interp(x, np.maximum.accumulate(f), t)) for x in (0.1, 0.9))
        rise[j] = t90 - t10
    return rise


def force_peak_ratio(protocol: str, baud: int, ideal: bool, speed: int, limit: int = 500, contact: int = 500) -> float:
    """Peak FORCE_ACT / FORCE_SET of the middle finger closing into a rigid obstacle."""
    with Emulator(protocol, baud, ideal, ["--obstacle", f"middle={contact}"]) as link, \
            open_hand(link, protocol=protocol, baud=baud, timeout_s=0.1) as hand:
        hand.set_force_limits_raw([limit] * 6)
        hand.set_speeds_raw([1000] * 6)
        hand.set_angles_raw([1000, 1000, contact + 40, 1000, 1000, 1000])  # 40 units before the obstacle
        _wait_still(hand)
        hand.set_speeds_raw([speed] * 6)
        hand.set_angles_raw([1000, 1000, 0, 1000, 1000, 1000])
        peak, t0, still = 0.0, time.perf_counter(), 0
        while time.perf_counter() - t0 < 6.0:
            f = float(hand.read_register(R.FORCE_ACT)[2])
            still = still + 1 if f <= peak and f > 0 else 0
            peak = max(peak, f)
            if still >= 40:  # the force has stopped rising for ~40 reads
                break
        return peak / limit


def firmware(protocol: str, baud: int, ideal: bool, repeats: int) -> dict:
    with Emulator(protocol, baud, ideal) as link, open_hand(link, protocol=protocol, baud=baud, timeout_s=0.2) as hand:
        reads = read_transaction_ms(hand, 200)
        c2m = command_to_motion_ms(hand, repeats)
        rise = rise_times_s(hand)
    return {
        "hand_model": "ideal" if ideal else "realistic", "protocol": protocol, "baud": baud,
        "read_ms": {"p50": float(np.median(reads)), "p95": float(np.percentile(reads, 95)), "n": int(reads.size)},
        "command_to_motion_ms": {"p50": float(np.median(c2m)), "p95": float(np.percentile(c2m, 95)), "n": int(c2m.size)},
        "rise_s": {"min": float(np.nanmin(rise)), "max": float(np.nanmax(rise)),
                   "per_dof": [None if not np.isfinite(x) else round(float(x), 4) for x in rise]},
        "peak_ratio_1000": force_peak_ratio(protocol, baud, ideal, 1000),
        "peak_ratio_25": force_peak_ratio(protocol, baud, ideal, 25),
    }


def _ok(value: float, key: str) -> str:
    lo, hi = TARGETS[key]
    return "ok" if lo <= value <= hi else "OUT"


def print_firmware(rows: list[dict]) -> None:
    print("firmware figures vs the published RH56DFX (correlllab/rh56_controller) and the targets of issue 13;")
    print("measured through the pty with the InspireHand client, emulator in its own process (wall clock)")
    print(f"{'figure':<34} {'published':>15} {'target':>12} " + " ".join(f"{r['hand_model']:>22}" for r in rows))

    def line(label: str, key: str, fmt) -> None:  # noqa: ANN001
        lo, hi = TARGETS[key]
        cells = []
        for r in rows:
            v, shown = fmt(r)
            cells.append(f"{shown} {_ok(v, key) if r['hand_model'] == 'realistic' else '':>3}".rjust(22))
        print(f"{label:<34} {PUBLISHED[key]:>15} {f'{lo:g}-{hi:g}':>12} " + " ".join(cells))

    line("read transaction, ms (p50 / p95)", "read_ms",
         lambda r: (r["read_ms"]["p50"], f"{r['read_ms']['p50']:.2f} / {r['read_ms']['p95']:.2f}"))
    line("command-to-motion, ms (p50 / p95)", "command_to_motion_ms",
         lambda r: (r["command_to_motion_ms"]["p50"],
                    f"{r['command_to_motion_ms']['p50']:.1f} / {r['command_to_motion_ms']['p95']:.1f}"))
    line("rise 10-90 % at 1000, s (min-max)", "rise_s",
         lambda r: (r["rise_s"]["max"], f"{r['rise_s']['min']:.3f}-{r['rise_s']['max']:.3f}"))
    line("force peak / limit at speed 1000", "peak_ratio_1000", lambda r: (r["peak_ratio_1000"], f"{r['peak_ratio_1000']:.2f}"))
    line("force peak / limit at speed 25", "peak_ratio_25", lambda r: (r["peak_ratio_25"], f"{r['peak_ratio_25']:.2f}"))

def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--section", choices=("all", "throughput", "firmware"), default="all")
    ap.add_argument("--baud", type=int, default=115200)
    ap.add_argument("--cycles", type=int, default=500)
    ap.add_argument("--protocol", choices=("native", "modbus", "both"), default="both")
    ap.add_argument("--repeat", type=int, default=3,
                    help="throughput runs per protocol; the table shows the median run and the best rate "
                    "(a shared machine's load shows up as run-to-run spread)")
    ap.add_argument("--repeats", type=int, default=20, help="command-to-motion steps of the firmware section")
    ap.add_argument("--rt-priority", type=int, default=0,
                    help="run host and emulator under SCHED_FIFO at this priority (needs privileges; "
                    "shows the bridge without scheduler contention, as a deployed controller would run)")
    ap.add_argument("--json", action="store_true",
                    help="print one JSON object per row: throughput rows {protocol, hand_model, cycles_per_s, ...}, "
                    "firmware rows {section: firmware, hand_model, read_ms, command_to_motion_ms, rise_s, "
                    "peak_ratio_1000, peak_ratio_25}")
    args = ap.parse_args(argv)
    if args.rt_priority:
        try:  # inherited by the emulator subprocess
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.rt_priority))
        except (PermissionError, AttributeError, OSError) as exc:
            print(f"bench_bridge: --rt-priority {args.rt_priority}: {exc}", file=sys.stderr)
            return 1
    protocols = ("native", "modbus") if args.protocol == "both" else (args.protocol,)
    if args.section in ("all", "throughput"):
        rows = []
        for p in protocols:
            runs = sorted((run(p, args.baud, args.cycles) for _ in range(max(1, args.repeat))),
                          key=lambda r: r["cycles_per_s"])
            row = dict(runs[len(runs) // 2])
            row["runs"] = len(runs)
            row["cycles_per_s_all"] = [round(r["cycles_per_s"], 1) for r in runs]
            row["best_cycles_per_s"] = runs[-1]["cycles_per_s"]
            row["best_fraction_of_wire_limit"] = runs[-1]["fraction_of_wire_limit"]
            rows.append(row)
            real = run(p, args.baud, args.cycles, ideal=False)
            real.update(runs=1, cycles_per_s_all=[round(real["cycles_per_s"], 1)], best_cycles_per_s=real["cycles_per_s"],
                        best_fraction_of_wire_limit=real["fraction_of_wire_limit"])
            rows.append(real)
        if args.json:
            for r in rows:
                print(json.dumps({"section": "throughput", **r}))
        else:
            print(f"hand control cycle (write 6 angles + read 6 angles + read 6 forces), {args.baud} baud, emulator via pty")
            sched = f", SCHED_FIFO {args.rt_priority}" if args.rt_priority else ""
            print(f"ideal hand: median of {args.repeat} runs of {args.cycles} cycles{sched}; 'best' = fastest run; "
                  "realistic hand: one run")
            print(f"{'protocol':<8} {'hand':<9} {'bytes':>5} {'wire limit/s':>12} {'cycles/s':>9} {'of limit':>8} "
                  f"{'best':>7} {'p50 ms':>7} {'p99 ms':>7} {'overhead ms':>11} {'retries':>7}")
            for r in rows:
                print(f"{r['protocol']:<8} {r['hand_model']:<9} {r['bytes_per_cycle']:>5} {r['wire_limit_hz']:>12.1f} "
                      f"{r['cycles_per_s']:>9.1f} {r['fraction_of_wire_limit'] * 100:>7.1f}% "
                      f"{r['best_fraction_of_wire_limit'] * 100:>6.1f}% {r['cycle_ms_p50']:>7.2f} {r['cycle_ms_p99']:>7.2f} "
                      f"{r['overhead_ms_per_cycle']:>11.3f} {r['retries']:>7}")
            print("overhead = measured cycle time - wire time: process wake-ups (host -> emulator -> host), "
                  "Python work per transaction and, on the realistic hand, the firmware's reply latency")
    if args.section in ("all", "firmware"):
        frows = [firmware(protocols[0], args.baud, ideal, args.repeats) for ideal in (False, True)]
        if args.json:
            for r in frows:
                print(json.dumps({"section": "firmware", **r}))
        else:
            if args.section == "all":
                print()
            print_firmware(frows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
