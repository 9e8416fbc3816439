"""The hand a rig drives: the ``InspireHand`` client on its link, and the emulator behind it
when the hand is emulated.

Three ways to get one, all speaking the hand's real wire protocol through the real bridge:

- ``HandLink.emulated_in_process``: ``firmware_bridge.emulator`` on a pty in this process
  (lockstep SIL on a ``SimClock``: the emulator's physics run on the session's clock, the
  bytes are not paced; a recording profiled without ``hand.port``: real time);
- ``HandLink.emulated_process``: the emulator in its own process (real-time SIL,
  ``rt.rigs.sil_hand``), like separate hardware;
- ``HandLink.configured``: the hand on ``[hand] port`` (serial or CAN): a real hand, or an
  emulator some other process serves (``prosthand hand emulate --link PATH``). In a SIL
  session (``run --sim`` with ``hand.port`` set) the world sees it through
  ``ReadBackModel``: its angles and forces come from the bus read-back, and the world's
  contact cannot be applied to it (a real object, or the emulator's ``--obstacle``, stops
  its fingers).

Fault injection (``rt.rigs.faults``) wraps ``hand.link`` (the client's transport) after the
link is open, the same way for all three.
"""

from __future__ import annotations

import tempfile
import threading
from pathlib import Path
from typing import Any

import numpy as np

from rt.errors import ProsthandError


class HandLink:
    def __init__(self, hand: Any, description: str, emulated: bool, model: Any = None, server: Any = None,
                 tmp: str | None = None) -> None:
        self.hand = hand
        self.description = description
        self.emulated = emulated
        self.model = model  # the emulator's HandModel (or its proxy); None for a real hand
        self.server = server
        self.tmp = tmp

    @classmethod
    def emulated_in_process(cls, hand_cfg: Any, angle_map: Any, seed: int = 0, clock: Any = None,
                            timeout_s: float | None = None, hand_model: str = "realistic") -> HandLink:
        """The emulator on a pty in this process. ``clock``: a simulated clock (lockstep):
        the emulator's physics run on it and the bytes are not paced in real time.
        ``hand_model``: ``realistic`` (the RH56DFX as published) | ``ideal``."""
        from firmware_bridge.emulator import EmulatorServer, HandModel, HandModelParams

        tmp = tempfile.mkdtemp(prefix="prosthand-hand-")
        link = Path(tmp) / "hand"
        hand_id = int(hand_cfg.id)
        params = HandModelParams.named(hand_model)
        if clock is not None:
            def clock_s() -> float:
                return clock.now_ns() * 1e-9

            model = HandModel(params, clock=clock_s, hand_id=hand_id, seed=seed)
            server = EmulatorServer(model, link, protocol=hand_cfg.protocol, baud=int(hand_cfg.baud), hand_id=hand_id,
                                    faults=None, seed=seed, clock=clock_s, realtime_bytes=False)
        else:
            model = HandModel(params, hand_id=hand_id, seed=seed)
            server = EmulatorServer(model, link, protocol=hand_cfg.protocol, baud=int(hand_cfg.baud), hand_id=hand_id,
                                    seed=seed)
        server.start()
        hand = _open_served(server, link, hand_cfg, angle_map, timeout_s)
        return cls(hand, f"EMULATED RH56 ({hand_model}; firmware_bridge.emulator, in process) on a pty, "
                   f"{hand_cfg.protocol} protocol", True, model, server, tmp)

    @classmethod
    def emulated_process(cls, hand_cfg: Any, angle_map: Any, seed: int = 0, hand_model: str = "realistic") -> HandLink:
        """The emulator in its own process (``rt.rigs.sil_hand``): it never competes with the
        controller for the GIL, like a real hand's firmware."""
        from rt.rigs.sil_hand import HandProcess

        tmp = tempfile.mkdtemp(prefix="prosthand-hand-")
        link = Path(tmp) / "hand"
        server = HandProcess(link, protocol=hand_cfg.protocol, baud=int(hand_cfg.baud), hand_id=int(hand_cfg.id),
                             seed=seed, hand_model=hand_model).start()
        hand = _open_served(server, link, hand_cfg, angle_map, None)
        return cls(hand, f"EMULATED RH56 ({hand_model}; firmware_bridge.emulator, own process) on a pty, "
                   f"{hand_cfg.protocol} protocol", True, server.model, server, tmp)

    @classmethod
    def configured(cls, hand_cfg: Any, angle_map: Any, source: str = "<config>", sil: bool = False) -> HandLink:
        """The hand on ``[hand] port``; ``sil``: for the SIL world (``model`` = a ``ReadBackModel``)."""
        if not hand_cfg.port:
            raise ProsthandError(f"{source}: hand.port is empty: configure the hand's serial port (or use --sim)")
        hand = _open(hand_cfg.port, hand_cfg, angle_map, hand_cfg.transport, None)
        what = "hand on hand.port (a real RH56 or an external emulator)" if sil else "RH56"
        return cls(hand, f"{what} {hand_cfg.port} ({hand_cfg.transport}, {hand_cfg.protocol} protocol)", False,
                   ReadBackModel() if sil else None)

    def close(self) -> None:
        """Close the client, stop the emulator, remove the link folder (never raises)."""
        try:
            self.hand.close()
        except Exception:  # noqa: BLE001 - closing must not mask the session's outcome
            pass
        if self.server is not None:
            self.server.stop()
            self.server = None
        if self.tmp:
            for p in Path(self.tmp).glob("*"):
                try:
                    p.unlink()
                except OSError:
                    pass
            try:
                Path(self.tmp).rmdir()
            except OSError:
                pass
            self.tmp = None


class _Params:
    stall_force_raw = 1000.0  # HandModelParams default: the motor cannot push harder


class ReadBackModel:
    """The SIL world's view of a hand it does not own (``hand.port``): ``angle`` / ``force``
    (register units) from the latest bus read-back (``state_source() -> (angle_raw[6],
    force_raw[6])``, set by the rig); ``set_contact`` cannot reach that hand: it is counted
    (``contact_updates``) and otherwise ignored."""

    params = _Params()

    def __init__(self) -> None:
        self.lock = threading.RLock()
        self.state_source: Any = None
        self.contact_updates = 0

    def _state(self) -> tuple[np.ndarray, np.ndarray]:
        if self.state_source is None:
            return np.full(6, 1000.0), np.zeros(6)
        return self.state_source()

    @property
    def angle(self) -> np.ndarray:
        return self._state()[0]

    @property
    def force(self) -> np.ndarray:
        return self._state()[1]

    def set_contact(self, contact_raw: Any, stiffness_n_per_unit: Any = 2.0) -> None:
        self.contact_updates += 1


def _open_served(server: Any, link: Path, hand_cfg: Any, angle_map: Any, timeout_s: float | None) -> Any:
    """The client on a running emulator's pty; the emulator is stopped if that fails."""
    try:
        return _open(str(link), hand_cfg, angle_map, "serial", timeout_s)
    except BaseException:
        server.stop()
        raise


def _open(port: str, hand_cfg: Any, angle_map: Any, transport: str, timeout_s: float | None) -> Any:
    from firmware_bridge import open_hand

    kwargs: dict[str, Any] = {}
    if transport == "can":
        kwargs["can_interface"] = hand_cfg.can_interface
    return open_hand(port, protocol=hand_cfg.protocol, transport=transport, baud=int(hand_cfg.baud),
                     hand_id=int(hand_cfg.id), calibration=angle_map,
                     timeout_s=float(hand_cfg.timeout_s) if timeout_s is None else timeout_s,
                     retries=int(hand_cfg.retries), **kwargs)
