"""sd_notify over a real unix datagram socket, and the systemd unit text / CLI."""

from __future__ import annotations

import json
import os
import socket
import sys
import uuid
from pathlib import Path

import pytest

from rt.cli import main
from rt.runtime.service import Notifier, notify_address, unit_text


def _bound(path_or_abstract: str) -> socket.socket:
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    s.bind(notify_address(path_or_abstract))
    s.settimeout(2.0)
    return s


def test_notify_over_filesystem_socket(tmp_path):
    path = str(tmp_path / "notify.sock")
    server = _bound(path)
    try:
        n = Notifier(socket_path=path, watchdog_usec=2_000_000)
        assert n.enabled and n.watchdog_enabled
        assert n.ready("selftest ok")
        msg = server.recv(4096).decode()
        assert msg.splitlines()[0] == "READY=1"
        assert "STATUS=selftest ok" in msg and f"MAINPID={os.getpid()}" in msg
        assert n.status("trial 1/3")
        assert server.recv(4096) == b"STATUS=trial 1/3"
        # watchdog: at most once per half interval (1 s)
        assert n.watchdog(now_ns=10_000_000_000)
        assert not n.watchdog(now_ns=10_500_000_000)
        assert n.watchdog(now_ns=11_000_000_000)
        assert server.recv(4096) == b"WATCHDOG=1"
        assert server.recv(4096) == b"WATCHDOG=1"
        assert n.stopping()
        assert server.recv(4096) == b"STOPPING=1"
        n.close()
    finally:
        server.close()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="abstract sockets are Linux-only")
def test_notify_over_abstract_socket():
    name = f"@prosthand-test-{uuid.uuid4().hex}"
    server = _bound(name)
    try:
        n = Notifier(socket_path=name, watchdog_usec=0)
        assert n.ready()
        assert server.recv(4096).startswith(b"READY=1")
        assert not n.watchdog_enabled and not n.watchdog()
    finally:
        server.close()


def test_notify_from_environment(tmp_path, monkeypatch):
    path = str(tmp_path / "env.sock")
    server = _bound(path)
    try:
        monkeypatch.setenv("NOTIFY_SOCKET", path)
        monkeypatch.setenv("WATCHDOG_USEC", "4000000")
        monkeypatch.setenv("WATCHDOG_PID", str(os.getpid()))
        n = Notifier()
        assert n.watchdog_interval_ns == 2_000_000_000
        assert n.watchdog()
        assert server.recv(4096) == b"WATCHDOG=1"
    finally:
        server.close()


def test_without_notify_socket_everything_is_a_noop(monkeypatch):
    monkeypatch.delenv("NOTIFY_SOCKET", raising=False)
    n = Notifier()
    assert not n.enabled
    assert not n.ready() and not n.watchdog() and not n.stopping()


def test_send_to_missing_socket_reports_failure(tmp_path, capsys):
    n = Notifier(socket_path=str(tmp_path / "absent.sock"))
    assert not n.ready()
    assert n.failures == 1
    assert "sd_notify" in capsys.readouterr().err


def test_unit_text_has_the_required_settings(tmp_path):
    cfg = tmp_path / "p.toml"
    text = unit_text(cfg, watchdog_s=5.0, nice=-5, cpu_affinity=[1], executable="/opt/pv/bin/prosthand")
    lines = text.splitlines()
    assert "Type=notify" in lines
    assert "WatchdogSec=5s" in lines
    assert "Restart=on-failure" in lines
    assert "Nice=-5" in lines
    assert "CPUAffinity=1" in lines
    assert f"ExecStart=/opt/pv/bin/prosthand run --config {cfg.resolve()} --require-hardware" in lines
    assert "WantedBy=multi-user.target" in lines
    user = unit_text(cfg, watchdog_s=2.5, nice=-5, cpu_affinity=[], executable="/x/prosthand", user=True)
    assert "Nice=0" in user.splitlines() and "WatchdogSec=2.5s" in user.splitlines()
    assert "CPUAffinity" not in user and "WantedBy=default.target" in user


def test_cli_dry_run_prints_unit_with_absolute_paths(tmp_path, capsys):
    cfg = tmp_path / "p.toml"
    cfg.write_text("[service]\nwatchdog_s = 7.0\nnice = 3\ncpu_affinity = [0, 1]\n")
    assert main(["service", "install", "--config", str(cfg), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "WatchdogSec=7s" in out and "Nice=3" in out and "CPUAffinity=0 1" in out
    exec_line = next(line for line in out.splitlines() if line.startswith("ExecStart="))
    exe = exec_line.split("=", 1)[1].split()[0]
    assert Path(exe).is_absolute()
    assert exec_line.endswith(f"run --config {cfg.resolve()} --require-hardware")


def test_cli_install_status_uninstall_user_unit(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "xdg"))
    cfg = tmp_path / "p.toml"
    cfg.write_text("")
    assert main(["service", "install", "--user", "--config", str(cfg), "--no-systemctl", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    unit = Path(info["unit_path"])
    assert info["written"] and unit.exists() and unit.read_text() == info["unit"]
    assert unit == tmp_path / "xdg" / "systemd" / "user" / "prosthand.service"
    assert main(["service", "status", "--user", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["installed"] is True
    assert main(["service", "uninstall", "--user", "--no-systemctl", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["removed"] is True
    assert not unit.exists()


def test_cli_install_needs_config_and_rejects_bad_config(tmp_path, capsys):
    assert main(["service", "install", "--user", "--no-systemctl"]) == 1
    assert "--config" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text("[service]\nwatchdog_s = 0.1\n")
    assert main(["service", "install", "--config", str(bad), "--dry-run"]) == 1
    assert "service.watchdog_s" in capsys.readouterr().err
