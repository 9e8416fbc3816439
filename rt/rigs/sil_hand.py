"""The emulated hand of a real-time SIL session, in its own process.

A real hand is separate hardware: its firmware never competes with the controller for the
host's CPU or Python's GIL. ``HandProcess`` gives the SIL emulator the same property: a
child process (``python -m rt.rigs.sil_hand``) runs ``firmware_bridge.emulator.HandModel`` +
``EmulatorServer`` on a pty whose symlink the parent opens with the real ``InspireHand``
bridge. Both processes read the same ``CLOCK_MONOTONIC`` (the model's default clock).

The SIL world's contact (``HandModel.set_contact``) crosses the process boundary as JSON
lines on the child's stdin: ``HandProcess.model`` is a proxy whose
``set_contact(raw, stiffness)`` forwards the call (the only ``HandModel`` method the world
uses). The child answers ``{"ready": PORT}`` (or ``{"error": ...}``) on stdout once serving.
``--fast`` runs keep the emulator in process (a ``SimClock`` cannot be shared).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

import numpy as np

from rt.errors import ProsthandError
from rt.rigs.hand_link import ReadBackModel


def child_main(argv: list[str] | None = None) -> int:  # pragma: no cover - runs in the child
    ap = argparse.ArgumentParser(prog="python -m rt.rigs.sil_hand")
    ap.add_argument("--link", required=True)
    ap.add_argument("--protocol", default="native")
    ap.add_argument("--baud", type=int, default=115200)
    ap.add_argument("--hand-id", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--hand-model", default="realistic", choices=("realistic", "ideal"))
    args = ap.parse_args(argv)
    from firmware_bridge.emulator import EmulatorServer, HandModel, HandModelParams

    model = HandModel(HandModelParams.named(args.hand_model), hand_id=args.hand_id, seed=args.seed)
    server = EmulatorServer(model, args.link, protocol=args.protocol, baud=args.baud, hand_id=args.hand_id,
                            faults=None, seed=args.seed)
    try:
        server.start()
    except Exception as exc:  # noqa: BLE001 - reported to the parent, which raises
        print(json.dumps({"error": f"{type(exc).__name__}: {exc}"}), flush=True)
        return 1
    print(json.dumps({"ready": server.port}), flush=True)
    try:
        for line in sys.stdin:
            msg = json.loads(line)
            if msg.get("op") == "contact":
                if msg["raw"] is None:
                    model.set_contact(None)
                else:
                    raw = np.array([np.nan if v is None else v for v in msg["raw"]], dtype=float)
                    model.set_contact(raw, np.asarray(msg["k"], dtype=float))
            elif msg.get("op") == "stop":
                break
    finally:
        server.stop()
    return 0


class ModelProxy(ReadBackModel):
    """Forwards ``set_contact`` to the child's ``HandModel`` (NaN = no contact for a DOF).

    The world also reads the model's ``angle`` and ``force`` (register units) under its
    ``lock``; across the process boundary these come from the latest read-back over the bus
    (``state_source() -> (angle_raw[6], force_raw[6])``, set by the session), at most one bus
    cycle old (``ReadBackModel``).
    """

    def __init__(self, proc: subprocess.Popen) -> None:
        super().__init__()
        self._proc = proc
        self._lock = threading.Lock()
        self.sent = 0

    def _send(self, msg: dict) -> None:
        with self._lock:
            try:
                self._proc.stdin.write(json.dumps(msg) + "\n")
                self._proc.stdin.flush()
            except (OSError, ValueError):
                return
            self.sent += 1

    def set_contact(self, contact_raw: Any, stiffness_n_per_unit: Any = 2.0) -> None:
        if contact_raw is None:
            self._send({"op": "contact", "raw": None, "k": None})
            return
        raw = np.asarray(contact_raw, dtype=float).reshape(-1)
        k = np.broadcast_to(np.asarray(stiffness_n_per_unit, dtype=float), raw.shape)
        self._send({"op": "contact", "raw": [None if np.isnan(v) else float(v) for v in raw],
                    "k": [float(v) for v in k]})


class HandProcess:
    def __init__(self, link: str | Path, protocol: str = "native", baud: int = 115200, hand_id: int = 1,
                 seed: int = 0, start_timeout_s: float = 30.0, hand_model: str = "realistic") -> None:
        self.cmd = [sys.executable, "-m", "rt.rigs.sil_hand", "--link", str(link), "--protocol", protocol,
                    "--baud", str(int(baud)), "--hand-id", str(int(hand_id)), "--seed", str(int(seed)),
                    "--hand-model", hand_model]
        self.start_timeout_s = start_timeout_s
        self._proc: subprocess.Popen | None = None
        self.model: ModelProxy | None = None
        self.port: str | None = None

    def start(self) -> HandProcess:
        self._proc = subprocess.Popen(self.cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                                      cwd=str(Path(__file__).resolve().parents[2]))
        box: list[str] = []
        reader = threading.Thread(target=lambda: box.append(self._proc.stdout.readline()), daemon=True)
        reader.start()
        reader.join(self.start_timeout_s)
        line = box[0] if box else ""
        try:
            msg = json.loads(line) if line else {}
        except json.JSONDecodeError:
            msg = {"error": line.strip()}
        if "ready" not in msg:
            self.stop()
            why = msg.get("error", f"no answer within {self.start_timeout_s:g} s")
            raise ProsthandError(f"SIL hand emulator process failed to start: {why}")
        self.port = msg["ready"]
        self.model = ModelProxy(self._proc)
        return self

    def stop(self) -> None:
        proc = self._proc
        if proc is None:
            return
        try:
            if proc.stdin is not None:
                proc.stdin.write(json.dumps({"op": "stop"}) + "\n")
                proc.stdin.flush()
                proc.stdin.close()
        except (OSError, ValueError):
            pass
        try:
            proc.wait(3.0)
        except subprocess.TimeoutExpired:
            proc.terminate()
            try:
                proc.wait(2.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        self._proc = None


if __name__ == "__main__":  # pragma: no cover
    sys.exit(child_main())
