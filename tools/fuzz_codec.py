"""Fuzz the hand protocol parsers and the client with random, truncated, mutated and
concatenated frames.

    .venv/bin/python tools/fuzz_codec.py [--frames 1000000] [--seed 0] [--client-frames N] [--json]

Targets (each gets its share of ``--frames``):

* the four streaming parsers ``NativeParser`` / ``ModbusParser`` (requests and replies):
  streams of 1-4 frames, each clean or mutated (truncated, bits flipped, bytes replaced,
  inserted or deleted, garbage around it, pure noise), fed in random chunk sizes with
  occasional ``expire()`` (a line gone idle);
* the client: ``InspireHand`` over a real ``SerialLink`` on a pty, whose "hand" is this
  script: each request is answered with a fuzzed stream (a mutated version of the right
  reply, a reply to another request, noise, or nothing), ``--client-frames`` of them
  (default: 1 % of ``--frames``, at most 20000; each costs a pty round trip).

Oracle: an independent reference scanner (this file; the frame rules of docs/protocol.md)
lists every checksum/CRC-valid, well-formed frame in a stream. A frame a parser returns
that is not one of them, or a value the client returns that no valid matching reply in
its stream carries, counts in ``accepted_invalid``. ``exceptions``: anything a parser's
``feed`` raised or swallowed (``internal_errors``), and any exception of the client that
is not a ``BridgeError`` (timeouts, protocol errors and rejected writes are expected).
``missed_clean``: clean frames fed alone that the parser did not return (must be 0 too).

Prints a summary, or with ``--json`` one object: {"frames", "exceptions",
"accepted_invalid", "missed_clean", "frames_per_s", "seed", "per_target": {...},
"examples": [...]} (up to 5 offending streams, hex). Exit status 0 when exceptions,
accepted_invalid and missed_clean are all 0, else 1.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import sys
import tempfile
import time
import tty
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from firmware_bridge import registers as R  # noqa: E402
from firmware_bridge.client import InspireHand  # noqa: E402
from firmware_bridge.codec import ModbusCodec, NativeCodec, Reply, Request  # noqa: E402
from firmware_bridge.errors import BridgeError  # noqa: E402
from firmware_bridge.transport import SerialLink  # noqa: E402

# ----------------------------------------------------------------------------- reference


def _sum8(b: bytes) -> int:
    return sum(b) & 0xFF


def _crc(b: bytes) -> int:
    crc = 0xFFFF
    for x in b:
        crc ^= x
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
    return crc


def _swap(b: bytes) -> bytes:
    out = bytearray(len(b))
    out[0::2], out[1::2] = b[1::2], b[0::2]
    return bytes(out)


def ref_native(stream: bytes, reply: bool) -> set:
    """Decoded keys of every valid native frame anywhere in ``stream``."""
    head = b"\x90\xeb" if reply else b"\xeb\x90"
    out = set()
    i = stream.find(head)
    while i >= 0:
        if i + 5 <= len(stream):
            ln, cmd = stream[i + 3], stream[i + 4]
            total = ln + 5
            if ln >= 4 and cmd in (0x11, 0x12) and i + total <= len(stream):
                body = stream[i + 2 : i + total - 1]
                if _sum8(body) == stream[i + total - 1]:
                    hid, addr, payload = body[0], body[3] | (body[4] << 8), body[5:]
                    if reply:
                        if cmd == 0x11:
                            out.add(("read", hid, addr, payload, True, len(payload)))
                        elif ln == 4:
                            out.add(("write", hid, addr, b"", payload[0] == 1, 0))
                    elif cmd == 0x11:
                        if ln == 4 and payload[0]:
                            out.add(("read", hid, addr, payload[0], b""))
                    else:
                        out.add(("write", hid, addr, len(payload), payload))
        i = stream.find(head, i + 1)
    return out


def ref_modbus(stream: bytes, reply: bool) -> set:
    out = set()
    n = len(stream)
    for i in range(n - 1):
        slave, fc = stream[i], stream[i + 1]
        if not 1 <= slave <= 247:
            continue
        if reply:
            if fc & 0x80 and (fc & 0x7F) in (3, 6, 16):
                total = 5
            elif fc == 3 and i + 2 < n and stream[i + 2] and stream[i + 2] % 2 == 0:
                total = 5 + stream[i + 2]
            elif fc in (6, 16):
                total = 8
            else:
                continue
        elif fc in (3, 6):
            total = 8
        elif fc == 16 and i + 6 < n and stream[i + 6] and stream[i + 6] % 2 == 0:
            total = 9 + stream[i + 6]
        else:
            continue
        if i + total > n:
            continue
        f = stream[i : i + total]
        c = _crc(f[:-2])
        if f[-2] != c & 0xFF or f[-1] != c >> 8:
            continue
        f = f[:-2]
        if reply:
            if fc & 0x80:
                out.add(("read" if (fc & 0x7F) == 3 else "write", slave, None, b"", False, 0))
            elif fc == 3:
                mem = _swap(f[3:])
                out.add(("read", slave, None, mem, True, len(mem)))
            else:
                out.add(("write", slave, (f[2] << 8) | f[3], b"", True, 0))
            continue
        addr = (f[2] << 8) | f[3]
        if fc == 3:
            nreg = (f[4] << 8) | f[5]
            if 1 <= nreg <= 125:
                out.add(("read", slave, addr, 2 * nreg, b""))
        elif fc == 6:
            out.add(("write", slave, addr, 2, _swap(f[4:6])))
        else:
            nreg = (f[4] << 8) | f[5]
            if f[6] == 2 * nreg:
                out.add(("write", slave, addr, 2 * nreg, _swap(f[7:])))
    return out


def key(frame: Request | Reply) -> tuple:
    if isinstance(frame, Request):
        return (frame.op, frame.hand_id, frame.addr, frame.nbytes, frame.data)
    return (frame.op, frame.hand_id, frame.addr, frame.data, frame.ok, frame.nbytes)


# ----------------------------------------------------------------------------- generation

ADDRS = [r.addr for r in R.REGISTERS] + [R.HEALTH.addr]


def random_request(rng: random.Random, codec) -> Request:  # noqa: ANN001
    hid = rng.choice((1, 1, 1, 2, 247 if codec is ModbusCodec else 254, rng.randrange(1, 248)))
    addr = rng.choice(ADDRS) if rng.random() < 0.7 else rng.randrange(0, 0x10000)
    if codec is ModbusCodec:
        nbytes = 2 * rng.randrange(1, 60) if rng.random() < 0.9 else rng.randrange(1, 240)
    else:
        nbytes = rng.choice((1, 2, 12, 18)) if rng.random() < 0.7 else rng.randrange(1, 253)
    if rng.random() < 0.5:
        return Request.read(hid, addr, nbytes)
    return Request.write(hid, addr, rng.randbytes(min(nbytes, 240)))


def random_frame(rng: random.Random, codec, reply: bool) -> bytes:  # noqa: ANN001
    req = random_request(rng, codec)
    if not reply:
        return codec.encode_request(req)
    if req.op == "read":
        return codec.encode_reply(req, rng.randbytes(req.nbytes), ok=rng.random() < 0.95)
    return codec.encode_reply(req, None, ok=rng.random() < 0.9)


def mutate(rng: random.Random, frame: bytes) -> bytes:
    b = bytearray(frame)
    kind = rng.randrange(9)
    if kind == 0 and len(b) > 1:  # truncated
        del b[rng.randrange(1, len(b)):]
    elif kind == 1:  # bits flipped
        for _ in range(rng.randrange(1, 4)):
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
    elif kind == 2:  # a byte replaced
        b[rng.randrange(len(b))] = rng.randrange(256)
    elif kind == 3:  # a byte inserted
        b.insert(rng.randrange(len(b) + 1), rng.randrange(256))
    elif kind == 4 and len(b) > 1:  # a byte deleted
        del b[rng.randrange(len(b))]
    elif kind == 5:  # garbage before
        b[0:0] = rng.randbytes(rng.randrange(1, 12))
    elif kind == 6:  # garbage after
        b += rng.randbytes(rng.randrange(1, 12))
    elif kind == 7:  # the length / byte-count byte changed
        if len(b) > 6:
            b[rng.choice((2, 3, 6))] = rng.randrange(256)
    else:  # pure noise, sometimes with a header in it
        b = bytearray(rng.randbytes(rng.randrange(1, 40)))
        if rng.random() < 0.5:
            p = rng.randrange(len(b) + 1)
            b[p:p] = rng.choice((b"\x90\xeb", b"\xeb\x90", b"\x01\x03", b"\x01\x10"))
    return bytes(b)


# ----------------------------------------------------------------------------- targets


class Result:
    def __init__(self) -> None:
        self.frames = self.exceptions = self.accepted_invalid = self.missed_clean = 0
        self.examples: list[dict] = []

    def example(self, target: str, what: str, stream: bytes) -> None:
        if len(self.examples) < 5:
            self.examples.append({"target": target, "what": what, "stream_hex": stream.hex()})

    def as_dict(self) -> dict:
        return {"frames": self.frames, "exceptions": self.exceptions, "accepted_invalid": self.accepted_invalid,
                "missed_clean": self.missed_clean}


def fuzz_parser(name: str, codec, reply: bool, frames: int, rng: random.Random, res: Result) -> None:  # noqa: ANN001
    reference = ref_native if codec is NativeCodec else ref_modbus
    parser = codec.reply_parser() if reply else codec.request_parser()
    done = 0
    while done < frames:
        k = rng.randrange(1, 5)
        parts, clean_alone = [], None
        for _ in range(k):
            f = random_frame(rng, codec, reply)
            parts.append(f if rng.random() < 0.25 else mutate(rng, f))
            if k == 1 and parts[-1] is f:
                clean_alone = f
        stream = b"".join(parts)
        done += k
        parser.reset()
        errors_before = parser.internal_errors
        got = []
        gaps = False  # an idle gap inside the stream may legitimately lose a frame
        try:
            i = 0
            while i < len(stream):
                j = min(len(stream), i + rng.randrange(1, 48))
                got += parser.feed(stream[i:j])
                i = j
                if rng.random() < 0.05 and i < len(stream):
                    gaps = True
                    parser.expire()
                    got += parser.feed(b"")
            if rng.random() < 0.5:  # the line goes idle at the end: pending partial frames expire
                while parser.pending:
                    parser.expire()
                    got += parser.feed(b"")
        except Exception as exc:  # noqa: BLE001 - the finding
            res.exceptions += 1
            res.example(name, f"feed raised {type(exc).__name__}: {exc}", stream)
            parser = codec.reply_parser() if reply else codec.request_parser()
            continue
        if parser.internal_errors != errors_before:
            res.exceptions += parser.internal_errors - errors_before
            res.example(name, "feed swallowed an internal error", stream)
        valid = reference(stream, reply)
        for fr in got:
            if key(fr) not in valid:
                res.accepted_invalid += 1
                res.example(name, f"accepted a frame no valid frame in the stream carries: {fr}", stream)
        if clean_alone is not None and not gaps and not got:
            res.missed_clean += 1
            res.example(name, "a clean frame fed alone was not returned", stream)
    res.frames += done


class FuzzHandLink(SerialLink):
    """The real SerialLink on a pty; the "hand" is a callback that answers each request
    with bytes written into the pty's master end right after the request went out."""

    def __init__(self, port: str, master: int, protocol: str, answer) -> None:  # noqa: ANN001
        super().__init__(port, protocol=protocol)
        self._master = master
        self._answer = answer
        self.last_stream = b""

    def _write_all(self, frame: bytes) -> None:
        super()._write_all(frame)
        os.read(self._master, 4096)  # the request, as the hand would receive it
        self.last_stream = self._answer(frame)
        if self.last_stream:
            os.write(self._master, self.last_stream)


def fuzz_client(protocol: str, frames: int, rng: random.Random, res: Result) -> None:
    codec = NativeCodec if protocol == "native" else ModbusCodec
    reference = ref_native if protocol == "native" else ref_modbus
    master, slave = os.openpty()
    tty.setraw(slave)
    port = os.ttyname(slave)
    current: dict = {}

    def answer(frame: bytes) -> bytes:
        req = current["req"]
        right = codec.encode_reply(req, rng.randbytes(req.nbytes) if req.op == "read" else None, ok=rng.random() < 0.9)
        pick = rng.random()
        if pick < 0.2:
            stream = right
        elif pick < 0.75:
            stream = mutate(rng, right)
        elif pick < 0.85:
            stream = random_frame(rng, codec, True) + (mutate(rng, right) if rng.random() < 0.5 else b"")
        elif pick < 0.95:
            stream = rng.randbytes(rng.randrange(1, 40))
        else:
            stream = b""
        return stream

    link = FuzzHandLink(port, master, protocol, answer)
    hand = InspireHand(link, hand_id=1, timeout_s=0.003, retries=0)
    regs = [R.ANGLE_ACT, R.FORCE_ACT, R.STATUS, R.HEALTH, R.HAND_ID]
    try:
        for _ in range(frames):
            if rng.random() < 0.6:
                reg = rng.choice(regs)
                req = Request.read(1, reg.addr, reg.nbytes)
                current["req"] = req
                try:
                    data = hand.read_bytes(reg)
                except BridgeError:
                    continue
                except Exception as exc:  # noqa: BLE001 - the finding
                    res.exceptions += 1
                    res.example(f"client-{protocol}", f"read raised {type(exc).__name__}: {exc}", link.last_stream)
                    continue
                valid = reference(link.last_stream, True)
                backed = any(k[0] == "read" and k[1] == 1 and k[4] and k[3][: reg.nbytes] == data
                             and (protocol == "modbus" or k[2] == reg.addr) for k in valid)
                if not backed:
                    res.accepted_invalid += 1
                    res.example(f"client-{protocol}", f"read returned {data.hex()} without a valid reply", link.last_stream)
            else:
                values = [rng.randrange(0, 1001) for _ in range(6)]
                req = Request.write(1, R.ANGLE_SET.addr, bytes(bytearray().join(int(v).to_bytes(2, "little", signed=True) for v in values)))
                current["req"] = req
                try:
                    hand.set_angles_raw(values)
                except BridgeError:
                    continue
                except Exception as exc:  # noqa: BLE001
                    res.exceptions += 1
                    res.example(f"client-{protocol}", f"write raised {type(exc).__name__}: {exc}", link.last_stream)
                    continue
                valid = reference(link.last_stream, True)
                if not any(k[0] == "write" and k[1] == 1 and k[4] for k in valid):
                    res.accepted_invalid += 1
                    res.example(f"client-{protocol}", "write acknowledged without a valid reply", link.last_stream)
    finally:
        hand.close()
        for fd in (master, slave):
            try:
                os.close(fd)
            except OSError:
                pass
    res.frames += frames


def run(frames: int, seed: int, client_frames: int | None = None, progress: bool = False) -> dict:
    rng = random.Random(seed)
    if client_frames is None:
        client_frames = min(frames // 100, 20000)
    client_frames = min(client_frames, frames)
    parser_frames = frames - client_frames
    targets = [("native-request", NativeCodec, False), ("native-reply", NativeCodec, True),
               ("modbus-request", ModbusCodec, False), ("modbus-reply", ModbusCodec, True)]
    per: dict[str, dict] = {}
    total = Result()
    t0 = time.perf_counter()
    for i, (name, codec, reply) in enumerate(targets):
        share = parser_frames // len(targets) + (1 if i < parser_frames % len(targets) else 0)
        r = Result()
        fuzz_parser(name, codec, reply, share, random.Random(rng.random()), r)
        per[name] = r.as_dict()
        _add(total, r)
        if progress:
            print(f"fuzz_codec: {name}: {r.as_dict()}", file=sys.stderr, flush=True)
    for i, protocol in enumerate(("native", "modbus")):
        share = client_frames // 2 + (1 if i < client_frames % 2 else 0)
        r = Result()
        if share:
            with tempfile.TemporaryDirectory():
                fuzz_client(protocol, share, random.Random(rng.random()), r)
        per[f"client-{protocol}"] = r.as_dict()
        _add(total, r)
        if progress:
            print(f"fuzz_codec: client-{protocol}: {r.as_dict()}", file=sys.stderr, flush=True)
    elapsed = time.perf_counter() - t0
    return {**total.as_dict(), "frames_per_s": round(total.frames / elapsed, 1) if elapsed > 0 else None,
            "seed": seed, "per_target": per, "examples": total.examples}


def _add(total: Result, r: Result) -> None:
    total.frames += r.frames
    total.exceptions += r.exceptions
    total.accepted_invalid += r.accepted_invalid
    total.missed_clean += r.missed_clean
    for e in r.examples:
        if len(total.examples) < 5:
            total.examples.append(e)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=1_000_000, help="frames in all (>= 1)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--client-frames", type=int, default=None,
                    help="of them, frames answered to the real client over a pty (default 1 %%, at most 20000)")
    ap.add_argument("--json", action="store_true", help="print one JSON object (keys in the module docstring)")
    args = ap.parse_args(argv)
    if args.frames < 1 or (args.client_frames is not None and args.client_frames < 0):
        print("fuzz_codec: --frames must be >= 1 and --client-frames >= 0", file=sys.stderr)
        return 2
    out = run(args.frames, args.seed, args.client_frames, progress=not args.json)
    if args.json:
        print(json.dumps(out))
    else:
        print(f"frames {out['frames']}  exceptions {out['exceptions']}  accepted_invalid {out['accepted_invalid']}  "
              f"missed_clean {out['missed_clean']}  {out['frames_per_s']:.0f} frames/s  (seed {args.seed})")
        for e in out["examples"]:
            print(f"  {e['target']}: {e['what']}\n    {e['stream_hex']}")
    return 0 if out["exceptions"] == out["accepted_invalid"] == out["missed_clean"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
