"""CAN variant of the emulator: serves a :class:`HandModel` on a python-can bus, with the
frame layout of :class:`firmware_bridge.can_map.CanFrameMap`."""

from __future__ import annotations

import time
from collections.abc import Callable

from firmware_bridge.can_map import DEFAULT_CAN_MAP, CanFrameMap
from firmware_bridge.codec import Request
from firmware_bridge.emulator.faults import FaultConfig
from firmware_bridge.emulator.model import HandModel
from firmware_bridge.emulator.server import handle_request
from firmware_bridge.emulator.serving import ServedHand
from firmware_bridge.errors import TransportError


class CanEmulatorServer(ServedHand):
    """Serve the model on ``interface:channel`` (e.g. ``virtual``/``vcan0`` via socketcan).
    Reply timing: request plus reply frame bits at ``bitrate`` (no bit stuffing) plus the
    firmware's reply latency (``HandModel.reply_latency()``)."""

    thread_name = "hand-emulator-can"

    def __init__(self, model: HandModel | None = None, channel: str = "prosthand", interface: str = "virtual",
                 hand_id: int = 1, faults: FaultConfig | None = None, seed: int | None = 0,
                 clock: Callable[[], float] | None = None, bitrate: int = 1_000_000,
                 realtime_bytes: bool = True, can_map: CanFrameMap | None = None) -> None:
        super().__init__(model, hand_id, faults, seed, clock, realtime_bytes,
                         ("requests", "replies", "ignored_other_id", "rejected", "bad_frames"))
        self.channel = channel
        self.interface = interface
        self.bitrate = bitrate
        self.map = can_map or DEFAULT_CAN_MAP
        self.bus = None
        self.port = f"{interface}:{channel}"

    def _open(self) -> None:
        import can

        try:
            self.bus = can.Bus(channel=self.channel, interface=self.interface)
        except Exception as exc:
            raise TransportError(f"cannot open CAN bus {self.interface}:{self.channel}: {exc}") from exc
        self._can = can

    def _close(self) -> None:
        if self.bus is not None:
            self.bus.shutdown()
            self.bus = None

    def _serve(self) -> None:
        m = self.map
        try:
            while not self._stop.is_set():
                msg = self.bus.recv(timeout=0.05)
                if msg is None or msg.is_error_frame or msg.is_remote_frame:
                    continue
                t0 = time.monotonic()
                write, reply, addr, hand_id = m.split_id(msg.arbitration_id)
                if reply or msg.is_extended_id != m.extended_id:
                    continue
                self.stats["requests"] += 1
                if hand_id != self.model.hand_id:
                    self.stats["ignored_other_id"] += 1
                    continue
                if write:
                    req = Request.write(hand_id, addr, bytes(msg.data))
                else:
                    if len(msg.data) != 1 or not 1 <= msg.data[0] <= m.max_data:
                        self.stats["bad_frames"] += 1
                        continue
                    req = Request.read(hand_id, addr, msg.data[0])
                data, ok = handle_request(self.model, req)
                if not ok:
                    self.stats["rejected"] += 1
                    if not write:
                        continue
                payload = bytes(data) if not write else bytes((m.write_ack if ok else m.write_nak,))
                due = t0 + (m.frame_bits(len(msg.data)) + m.frame_bits(len(payload))) / self.bitrate
                due += self.faults.config.extra_latency_ms / 1000.0
                if self.realtime_bytes:
                    due += self.model.reply_latency()  # the firmware's processing time
                # corruption on CAN is caught by the controller's CRC: the frame is lost
                out = self.faults.apply(payload)
                if out is None or out != payload:
                    continue
                if self.realtime_bytes:
                    delay = due - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
                rep = self._can.Message(arbitration_id=m.arbitration_id(write, addr, hand_id, reply=True),
                                        is_extended_id=m.extended_id, data=payload)
                self.bus.send(rep)
                self.stats["replies"] += 1
        except BaseException as exc:  # pragma: no cover - reported through .error
            self.error = exc
