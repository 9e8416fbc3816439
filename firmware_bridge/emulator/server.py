"""Serial (pty) server of the emulated hand: any host program can open ``link_path``.

Byte timing: a reply is written when the request, the firmware's reply latency
(``HandModel.reply_latency()``: 3-4 ms on the realistic hand, 0 on the ideal one) and the
reply would have crossed the bus, i.e. ``t_first_request_byte + n_request * 10 / baud +
reply_latency + n_reply * 10 / baud`` (+ extra latency), so a host sees realistic
throughput and latency. Requests are served in order; the bus is busy until the previous
reply has been sent.
"""

from __future__ import annotations

import os
import select
import time
import tty
from collections.abc import Callable
from pathlib import Path

from firmware_bridge.codec import Request, get_codec
from firmware_bridge.emulator.faults import FaultConfig
from firmware_bridge.emulator.model import HandModel
from firmware_bridge.emulator.serving import ServedHand
from firmware_bridge.errors import TransportError

BITS_PER_BYTE = 10  # start + 8 data + stop
SPIN_S = 0.0002  # sleep until this close to the deadline, then spin (sleep overshoots ~0.1 ms)


def _sleep_until(due: float) -> None:
    delay = due - time.monotonic()
    if delay > SPIN_S:
        time.sleep(delay - SPIN_S)
    while time.monotonic() < due:
        pass


def handle_request(model: HandModel, req: Request) -> tuple[bytes | None, bool]:
    """Apply one request to the model -> (read data or None, ok)."""
    if req.op == "read":
        data = model.read_memory(req.addr, req.nbytes)
        return data, data is not None
    return None, model.write_memory(req.addr, req.data)


class EmulatorServer(ServedHand):
    """Serve a :class:`HandModel` on a pseudo-terminal.

    ``clock``: time source of the physics (default: the model's clock, time.monotonic);
    ``realtime_bytes=False`` skips the byte-timing sleeps (faster-than-real-time SIL runs).
    """

    def __init__(self, model: HandModel | None = None, link_path: str | os.PathLike | None = None,
                 protocol: str = "native", baud: int = 115200, hand_id: int = 1,
                 faults: FaultConfig | None = None, seed: int | None = 0,
                 clock: Callable[[], float] | None = None, realtime_bytes: bool = True) -> None:
        self.codec = get_codec(protocol)
        self.protocol = protocol
        if baud <= 0:
            raise TransportError(f"baud rate {baud} must be positive")
        self.baud = int(baud)
        super().__init__(model, hand_id, faults, seed, clock, realtime_bytes,
                         ("requests", "replies", "ignored_other_id", "rejected", "bad_frames", "discarded_bytes"))
        self.link_path = Path(link_path) if link_path is not None else None
        self.port: str | None = None
        self._master = -1
        self._slave = -1

    # ------------------------------------------------------------------ lifecycle

    def _open(self) -> None:
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.port = os.ttyname(self._slave)
        if self.link_path is not None:
            if self.link_path.is_symlink():
                self.link_path.unlink()
            elif self.link_path.exists():
                os.close(self._master)
                os.close(self._slave)
                raise TransportError(f"link path {self.link_path} exists and is not a symlink")
            self.link_path.symlink_to(self.port)

    def _close(self) -> None:
        for fd in (self._master, self._slave):
            if fd >= 0:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master = self._slave = -1
        if self.link_path is not None and self.link_path.is_symlink():
            self.link_path.unlink()

    @property
    def device(self) -> str:
        """What a host opens: the link path if any, else the pty slave."""
        return str(self.link_path) if self.link_path is not None else str(self.port)

    # ------------------------------------------------------------------ serving

    def _serve(self) -> None:
        parser = self.codec.request_parser()
        byte_s = BITS_PER_BYTE / self.baud
        idle_gap = max(0.002, 30 * byte_s)
        bus_free = 0.0
        last_rx = 0.0
        try:
            while not self._stop.is_set():
                r, _, _ = select.select([self._master], [], [], idle_gap if parser.pending else 0.05)
                now = time.monotonic()
                if not r:
                    if parser.pending and now - last_rx >= idle_gap:
                        parser.expire()
                        frames = parser.feed(b"")
                        bus_free = self._serve_frames(frames, now, byte_s, bus_free)
                    continue
                try:
                    data = os.read(self._master, 4096)
                except OSError:
                    if self._stop.is_set():
                        return
                    time.sleep(0.01)
                    continue
                if not data:
                    continue
                # a pty delivers the host's write at once: the request started on the bus now
                # (or when its first, earlier chunk arrived)
                t_first = now if parser.pending == 0 else last_rx
                last_rx = now
                frames = parser.feed(data)
                bus_free = self._serve_frames(frames, max(t_first, bus_free), byte_s, bus_free)
                self.stats["bad_frames"] = parser.bad_frames
                self.stats["discarded_bytes"] = parser.discarded_bytes
        except BaseException as exc:  # pragma: no cover - reported through .error
            self.error = exc

    def _serve_frames(self, frames: list, t_start: float, byte_s: float, bus_free: float) -> float:
        extra = self.faults.config.extra_latency_ms / 1000.0
        for req in frames:
            self.stats["requests"] += 1
            if req.hand_id != self.model.hand_id:
                self.stats["ignored_other_id"] += 1
                continue
            data, ok = handle_request(self.model, req)
            if req.op == "read" and not ok and self.protocol == "native":
                self.stats["rejected"] += 1
                continue  # the native protocol has no error reply for reads
            if not ok:
                self.stats["rejected"] += 1
            reply = self.codec.encode_reply(req, data, ok)
            n_req = self.codec.request_size(req)
            firmware = self.model.reply_latency() if self.realtime_bytes else 0.0
            due = max(t_start, bus_free) + (n_req + len(reply)) * byte_s + firmware + extra
            out = self.faults.apply(reply)
            bus_free = due
            t_start = due
            if out is None:
                continue
            if self.realtime_bytes:
                _sleep_until(due)
            try:
                os.write(self._master, out)
            except OSError:
                return bus_free
            self.stats["replies"] += 1
        return bus_free
