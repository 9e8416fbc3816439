"""Boot-time launch: the systemd unit text and the sd_notify protocol (no extra dependency).

``unit_text(...)`` builds a ``Type=notify`` unit with ``WatchdogSec=`` (config
``service.watchdog_s``), ``Restart=on-failure``, ``Nice=`` and ``CPUAffinity=`` (config
``service.nice`` / ``service.cpu_affinity``) and ``ExecStart=`` running the absolute path
of ``prosthand run --config FILE --require-hardware`` (no SIL fallback: without camera or
hand it exits 1 and systemd retries every 5 s, without a start limit).

``Notifier`` speaks the sd_notify datagram protocol over ``$NOTIFY_SOCKET`` (a filesystem
path, or an abstract socket written with a leading ``@``): ``ready()``, ``watchdog()``
(rate limited to half of ``$WATCHDOG_USEC``), ``status(text)``, ``stopping()``. Without
``$NOTIFY_SOCKET`` every call is a no-op that returns False.
"""

from __future__ import annotations

import os
import shlex
import shutil
import socket
import sys
import time
from pathlib import Path

UNIT_NAME = "prosthand.service"


def notify_address(raw: str) -> str | bytes:
    """The socket address for a $NOTIFY_SOCKET value ('@name' = abstract namespace)."""
    if raw.startswith("@"):
        return b"\0" + raw[1:].encode()
    return raw


class Notifier:
    def __init__(self, socket_path: str | None = None, watchdog_usec: int | None = None) -> None:
        raw = socket_path if socket_path is not None else os.environ.get("NOTIFY_SOCKET", "")
        self.address = notify_address(raw) if raw else None
        if watchdog_usec is None:
            env = os.environ.get("WATCHDOG_USEC", "")
            pid = os.environ.get("WATCHDOG_PID", "")
            watchdog_usec = int(env) if env.isdigit() and (not pid or pid == str(os.getpid())) else 0
        self.watchdog_interval_ns = int(watchdog_usec) * 1000 // 2 if watchdog_usec else 0
        self._sock: socket.socket | None = None
        self._last_watchdog = 0
        self.sent = 0
        self.failures = 0

    @property
    def enabled(self) -> bool:
        return self.address is not None

    @property
    def watchdog_enabled(self) -> bool:
        return self.enabled and self.watchdog_interval_ns > 0

    def send(self, message: str) -> bool:
        if self.address is None:
            return False
        try:
            if self._sock is None:
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
            self._sock.sendto(message.encode(), self.address)
        except OSError as exc:
            self.failures += 1
            if self.failures <= 3:
                print(f"prosthand: sd_notify to {os.environ.get('NOTIFY_SOCKET', '')} failed: {exc}", file=sys.stderr)
            return False
        self.sent += 1
        return True

    def ready(self, status: str = "") -> bool:
        msg = "READY=1" + (f"\nSTATUS={status}" if status else "") + f"\nMAINPID={os.getpid()}"
        return self.send(msg)

    def status(self, text: str) -> bool:
        return self.send(f"STATUS={text}")

    def watchdog(self, now_ns: int | None = None) -> bool:
        """Send WATCHDOG=1 if half the watchdog interval passed since the last one."""
        if not self.watchdog_enabled:
            return False
        now = time.monotonic_ns() if now_ns is None else now_ns
        if now - self._last_watchdog < self.watchdog_interval_ns:
            return False
        self._last_watchdog = now
        return self.send("WATCHDOG=1")

    def stopping(self) -> bool:
        return self.send("STOPPING=1")

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None


def prosthand_executable() -> str:
    """Absolute path of the ``prosthand`` console script of this installation."""
    candidate = Path(sys.executable).with_name("prosthand")
    if candidate.exists():
        return str(candidate.resolve())
    found = shutil.which("prosthand")
    if found:
        return str(Path(found).resolve())
    return f"{Path(sys.executable).resolve()} -m rt"


def unit_path(user: bool) -> Path:
    if user:
        base = Path(os.environ.get("XDG_CONFIG_HOME", Path.home() / ".config"))
        return base / "systemd" / "user" / UNIT_NAME
    return Path("/etc/systemd/system") / UNIT_NAME


def unit_text(
    config_path: str | Path,
    watchdog_s: float,
    nice: int,
    cpu_affinity: list[int],
    user: bool = False,
    executable: str | None = None,
    working_directory: str | Path | None = None,
) -> str:
    exe = executable or prosthand_executable()
    cfg = str(Path(config_path).resolve())
    exec_start = f"{exe} run --config {shlex.quote(cfg)} --require-hardware"
    watchdog = f"{watchdog_s:g}s"
    lines = [
        "# Written by `prosthand service install`; remove with `prosthand service uninstall`.",
        "[Unit]",
        "Description=prosthand vision-driven prosthetic hand controller",
        "Documentation=file://" + str(Path(__file__).resolve().parents[2] / "docs" / "runtime.md"),
        "StartLimitIntervalSec=0",
    ]
    if not user:
        lines += ["After=local-fs.target"]
    lines += [
        "",
        "[Service]",
        "Type=notify",
        "NotifyAccess=main",
        f"ExecStart={exec_start}",
        f"WatchdogSec={watchdog}",
        "Restart=on-failure",
        "RestartSec=5s",
        "TimeoutStartSec=60s",
        "TimeoutStopSec=10s",
        "KillSignal=SIGTERM",
        "Environment=PYTHONUNBUFFERED=1",
    ]
    if user and nice < 0:
        lines.append(f"# service.nice = {int(nice)} needs privileges a user unit lacks: using 0")
        lines.append("Nice=0")
    else:
        lines.append(f"Nice={int(nice)}")
    if working_directory is not None:
        lines.append(f"WorkingDirectory={Path(working_directory).resolve()}")
    if cpu_affinity:
        lines.append("CPUAffinity=" + " ".join(str(int(c)) for c in cpu_affinity))
    lines += ["", "[Install]", "WantedBy=" + ("default.target" if user else "multi-user.target"), ""]
    return "\n".join(lines)
