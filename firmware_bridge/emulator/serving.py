"""What the pty and the CAN emulator servers share: the hand model, fault injection,
request statistics and the serving thread's start/stop.

A server subclasses :class:`ServedHand` and provides ``_open()`` (open its transport; may
raise ``TransportError``), ``_close()`` (release it) and ``_serve()`` (the thread body; it
returns once ``self._stop`` is set).
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterable
from typing import Self

from firmware_bridge.emulator.faults import FaultConfig, FaultInjector
from firmware_bridge.emulator.model import HandModel


class ServedHand:
    thread_name = "hand-emulator"

    def __init__(self, model: HandModel | None, hand_id: int, faults: FaultConfig | None, seed: int | None,
                 clock: Callable[[], float] | None, realtime_bytes: bool, stats_keys: Iterable[str]) -> None:
        self.model = model or HandModel(clock=clock, hand_id=hand_id)
        self.model.hand_id = hand_id
        if clock is not None:
            self.model.clock = clock
        self.faults = FaultInjector(faults, seed)
        self.realtime_bytes = realtime_bytes
        self.stats = dict.fromkeys(stats_keys, 0)
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # subclasses: the transport and the thread body
    def _open(self) -> None:
        raise NotImplementedError

    def _close(self) -> None:
        raise NotImplementedError

    def _serve(self) -> None:
        raise NotImplementedError

    def start(self) -> Self:
        if self._thread is not None:
            return self
        self._open()
        self._stop.clear()
        self._thread = threading.Thread(target=self._serve, name=self.thread_name, daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._close()

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def all_stats(self) -> dict:
        f = self.faults
        return {**self.stats, "dropped": f.dropped, "corrupted": f.corrupted, "muted": f.muted,
                "out_of_range_writes": self.model.out_of_range_writes}
