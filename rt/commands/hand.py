"""``prosthand hand emulate|ping|state|set|clear-errors``: the hand emulator and a small
tool for people with a real Inspire RH56 hand."""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading

PROTOCOLS = ("native", "modbus")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("hand", help="talk to an Inspire RH56 hand, or emulate one")
    hsub = p.add_subparsers(dest="hand_command", metavar="ACTION", required=True)

    emu = hsub.add_parser(
        "emulate",
        help="serve an emulated hand on a pty (or a CAN bus) until SIGTERM/SIGINT",
        description="Open a pty, make --link a symlink to its slave end and serve an emulated RH56 "
        "(physical model, wire-realistic byte timing). The hand is the realistic RH56DFX by default "
        "(published firmware latencies, rise times and speed-dependent force-stop overshoot; "
        "docs/protocol.md); --ideal serves the idealised hand (commands act at once, no overshoot) "
        "for throughput tests. Prints one JSON line on stdout: "
        '{"event": "ready", "port": pty slave device (or CAN "interface:channel"), "link": --link, '
        '"protocol", "transport", "baud", "id", "pid", "hand_model": "realistic" | "ideal", '
        '"obstacle": {DOF name: register value} }; on SIGTERM/SIGINT it removes the link, '
        'prints {"event": "stopped", "stats": {requests, replies, dropped, corrupted, muted, '
        "bad_frames, ...}} and exits 0.",
    )
    emu.add_argument("--link", required=True, help="symlink path to create (serial) or CAN channel (can)")
    emu.add_argument("--protocol", choices=PROTOCOLS, default="native")
    emu.add_argument("--transport", choices=("serial", "can"), default="serial")
    emu.add_argument("--can-interface", default="socketcan", help="python-can interface for --transport can")
    emu.add_argument("--baud", type=int, default=115200, help="serial rate used for byte timing (bit/s)")
    emu.add_argument("--can-bitrate", type=int, default=1_000_000, help="CAN bit rate used for frame timing")
    emu.add_argument("--id", type=int, default=1, help="hand bus id")
    emu.add_argument("--drop-rate", type=float, default=0.0, help="probability of not answering a request")
    emu.add_argument("--corrupt-rate", type=float, default=0.0, help="probability of flipping one bit of a reply")
    emu.add_argument("--extra-latency-ms", type=float, default=0.0, help="added to every reply")
    emu.add_argument("--mute-after", type=int, default=None, help="stop answering after N replies")
    emu.add_argument("--seed", type=int, default=0, help="seed of the fault injection")
    emu.add_argument("--no-realtime-bytes", action="store_true", help="answer at once (no byte timing)")
    emu.add_argument("--ideal", action="store_true",
                     help="the idealised hand (no firmware latencies, no force-stop overshoot, 0.9 s stroke)")
    emu.add_argument("--obstacle", default=None, metavar="DOF=RAW[,DOF=RAW...]",
                     help="a rigid object in a finger's way: DOF (name, e.g. middle, or index 0..5) touches it "
                     "at register value RAW (0..1000, 1000 = open); e.g. middle=500,index=450")
    emu.set_defaults(func=_emulate)

    def common(q: argparse.ArgumentParser) -> None:
        q.add_argument("--port", required=True, help="serial device or emulator link (CAN: channel)")
        q.add_argument("--protocol", choices=PROTOCOLS, default="native")
        q.add_argument("--transport", choices=("serial", "can"), default="serial")
        q.add_argument("--can-interface", default="socketcan")
        q.add_argument("--id", type=int, default=1, help="hand bus id")
        q.add_argument("--baud", type=int, default=115200)
        q.add_argument("--timeout-s", type=float, default=0.05, help="reply timeout per request")
        q.add_argument("--retries", type=int, default=2)
        q.add_argument("--calibration", default=None, help="per-hand angle-map TOML (default: RH56)")
        q.add_argument("--json", action="store_true", help="print JSON")

    ping = hsub.add_parser("ping", help="check that the hand answers",
                           description='Read the hand id. --json: {"ok": true, "id", "port", "rtt_ms"}.')
    common(ping)
    ping.set_defaults(func=_ping)
    state = hsub.add_parser(
        "state", help="print the hand state as JSON",
        description="Print one JSON object: angles_deg[6], angles_raw[6], forces_n[6], status[6] "
        "(STATUS codes), status_names[6], errors[6] (ERROR bits), error_names[6], temperatures_c[6]; "
        "DOF order pinky, ring, middle, index, thumb_bend, thumb_rotation.")
    common(state)
    state.set_defaults(func=_state)
    st = hsub.add_parser("set", help="move the hand to angles in degrees",
                         description='Write ANGLE_SET through the angle map. --json: {"ok": true, "angles_deg", "angles_raw"}.')
    common(st)
    st.add_argument("--angles", required=True, help="six angles in degrees: a,b,c,d,e,f (DOF order)")
    st.add_argument("--speed", type=int, default=None, help="also write SPEED_SET 0..1000 for all DOFs")
    st.add_argument("--force-limit", type=int, default=None, help="also write FORCE_SET 0..1000 for all DOFs")
    st.set_defaults(func=_set)
    ce = hsub.add_parser("clear-errors", help="clear latched errors",
                         description='Write CLEAR_ERROR = 1. --json: {"ok": true, "errors": ERROR bytes after clearing}.')
    common(ce)
    ce.set_defaults(func=_clear)


def _open(args: argparse.Namespace):
    from firmware_bridge import open_hand

    return open_hand(args.port, protocol=args.protocol, transport=args.transport, baud=args.baud,
                     hand_id=args.id, calibration=args.calibration, timeout_s=args.timeout_s,
                     retries=args.retries, can_interface=args.can_interface)


def _ping(args: argparse.Namespace) -> int:
    with _open(args) as hand:
        rtt = hand.ping()
    if args.json:
        print(json.dumps({"ok": True, "id": args.id, "port": args.port, "rtt_ms": round(rtt * 1000, 3)}))
    else:
        print(f"hand id {args.id} on {args.port}: ok ({rtt * 1000:.2f} ms)")
    return 0


def _state(args: argparse.Namespace) -> int:
    with _open(args) as hand:
        state = hand.read_state()
    print(json.dumps(state) if args.json else json.dumps(state, indent=1))
    return 0


def _parse_angles(text: str) -> list[float]:
    from rt.errors import InputError

    parts = [p.strip() for p in text.split(",")]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise InputError(f"--angles {text!r}: not six comma-separated numbers") from None
    if len(values) != 6:
        raise InputError(f"--angles {text!r}: need 6 values, got {len(values)}")
    return values


def _set(args: argparse.Namespace) -> int:
    angles = _parse_angles(args.angles)
    with _open(args) as hand:
        raw = hand.calibration.to_raw_deg(angles)  # validates before anything is written
        if args.speed is not None:
            hand.set_speeds_raw([args.speed] * 6)
        if args.force_limit is not None:
            hand.set_force_limits_raw([args.force_limit] * 6)
        hand.set_angles_raw(raw)
    out = {"ok": True, "angles_deg": angles, "angles_raw": [int(x) for x in raw]}
    print(json.dumps(out) if args.json else f"set {angles} deg -> raw {out['angles_raw']}")
    return 0


def _clear(args: argparse.Namespace) -> int:
    with _open(args) as hand:
        hand.clear_errors()
        errors = [int(x) for x in hand.read_errors()]
    print(json.dumps({"ok": True, "errors": errors}) if args.json else f"errors after clearing: {errors}")
    return 0


def parse_obstacle(text: str) -> dict[int, float]:
    """``"middle=500,3=450"`` -> {2: 500.0, 3: 450.0}; raises ProsthandError naming the bad part."""
    from firmware_bridge.registers import DOF_NAMES, RAW_MAX, RAW_MIN
    from rt.errors import ProsthandError

    out: dict[int, float] = {}
    for part in (p.strip() for p in text.split(",")):
        name, sep, value = part.partition("=")
        name = name.strip().lower().replace("-", "_")
        if not sep or not name:
            raise ProsthandError(f"--obstacle: {part!r} is not DOF=RAW (e.g. middle=500)")
        if name.isdigit() and int(name) < len(DOF_NAMES):
            j = int(name)
        elif name in DOF_NAMES:
            j = DOF_NAMES.index(name)
        else:
            raise ProsthandError(f"--obstacle: unknown DOF {name!r} in {part!r} (DOFs: {', '.join(DOF_NAMES)} or 0..5)")
        try:
            raw = float(value)
        except ValueError:
            raise ProsthandError(f"--obstacle: {value.strip()!r} in {part!r} is not a number") from None
        if not RAW_MIN <= raw <= RAW_MAX:
            raise ProsthandError(f"--obstacle: {part!r}: register value {raw:g} is outside {RAW_MIN}..{RAW_MAX}")
        if j in out:
            raise ProsthandError(f"--obstacle: {DOF_NAMES[j]} is given twice")
        out[j] = raw
    return out


def _emulate(args: argparse.Namespace) -> int:
    from firmware_bridge.emulator import (
        CanEmulatorServer,
        EmulatorServer,
        FaultConfig,
        HandModel,
        HandModelParams,
    )
    from firmware_bridge.registers import DOF_NAMES

    obstacle = parse_obstacle(args.obstacle) if args.obstacle else {}
    faults = FaultConfig(args.drop_rate, args.corrupt_rate, args.extra_latency_ms, args.mute_after)
    kind = "ideal" if args.ideal else "realistic"
    model = HandModel(HandModelParams.named(kind), hand_id=args.id, seed=args.seed)
    if obstacle:
        model.set_obstacle(obstacle)
    if args.transport == "serial":
        server = EmulatorServer(model, link_path=args.link, protocol=args.protocol, baud=args.baud, hand_id=args.id,
                                faults=faults, seed=args.seed, realtime_bytes=not args.no_realtime_bytes)
    else:
        server = CanEmulatorServer(model, channel=args.link, interface=args.can_interface, hand_id=args.id,
                                   faults=faults, seed=args.seed, bitrate=args.can_bitrate,
                                   realtime_bytes=not args.no_realtime_bytes)
    stop = threading.Event()

    def on_signal(signum, frame):  # noqa: ARG001
        stop.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
    server.start()
    try:
        import os

        print(json.dumps({"event": "ready", "port": server.port, "link": args.link, "protocol": args.protocol,
                          "transport": args.transport, "baud": args.baud, "id": args.id, "pid": os.getpid(),
                          "hand_model": kind, "obstacle": {DOF_NAMES[j]: v for j, v in sorted(obstacle.items())}}),
              flush=True)
        while not stop.wait(0.2):
            if server.error is not None:
                raise server.error
    finally:
        server.stop()
        for s, h in old.items():
            signal.signal(s, h)
    print(json.dumps({"event": "stopped", "stats": server.all_stats()}), flush=True)
    sys.stdout.flush()
    return 0
