"""``prosthand hand ping|state|set|clear-errors`` against an in-process emulator."""

from __future__ import annotations

import json

import numpy as np
import pytest

from firmware_bridge import registers as R
from firmware_bridge.emulator import EmulatorServer, FaultConfig
from rt.cli import main


@pytest.fixture
def link(tmp_path):
    with EmulatorServer(None, tmp_path / "hand", realtime_bytes=False) as server:
        yield str(server.device), server


def test_state_prints_json(link, capsys):
    port, _ = link
    assert main(["hand", "state", "--port", port, "--json"]) == 0
    state = json.loads(capsys.readouterr().out)
    assert state["angles_raw"] == [1000] * 6 and state["angles_deg"] == [0.0] * 6
    assert set(state) >= {"angles_deg", "angles_raw", "forces_n", "status", "errors", "temperatures_c"}


def test_set_and_ping(link, capsys):
    port, server = link
    assert main(["hand", "set", "--port", port, "--angles", "10,20,30,40,10,20", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["ok"] and len(out["angles_raw"]) == 6
    # the register holds the command at once (the realistic firmware moves ~60 ms later)
    angle_set = np.frombuffer(server.model.read_memory(R.ANGLE_SET.addr, R.ANGLE_SET.nbytes), dtype="<i2")
    assert [int(x) for x in angle_set] == out["angles_raw"]
    assert main(["hand", "ping", "--port", port, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["ok"]
    assert main(["hand", "clear-errors", "--port", port, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["errors"] == [0] * 6


def test_bad_angles_are_one_line_errors(link, capsys):
    port, server = link
    before = server.stats["requests"]
    assert main(["hand", "set", "--port", port, "--angles", "10,20,30,40,10,200"]) == 1
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "thumb_rotation" in err
    assert main(["hand", "set", "--port", port, "--angles", "10,20"]) == 1
    assert "need 6 values" in capsys.readouterr().err
    assert server.stats["requests"] == before


def test_timeout_message(tmp_path, capsys):
    with EmulatorServer(None, tmp_path / "hand", faults=FaultConfig(mute_after=0), realtime_bytes=False) as server:
        code = main(["hand", "ping", "--port", server.device, "--retries", "0"])
    assert code == 1
    err = capsys.readouterr().err.strip()
    assert err.endswith(f"no reply from hand id 1 on {server.device} within 0.05 s")


def test_missing_port(capsys):
    assert main(["hand", "ping", "--port", "/nonexistent/tty"]) == 1
    assert "/nonexistent/tty" in capsys.readouterr().err
