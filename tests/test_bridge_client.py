"""InspireHand client against the emulator through a real pty opened with pyserial."""

from __future__ import annotations

import os

import numpy as np
import pytest

from firmware_bridge import open_hand
from firmware_bridge.emulator import EmulatorServer, FaultConfig, HandModel, HandModelParams
from firmware_bridge.errors import HandTimeoutError, HandValueError
from firmware_bridge.registers import ErrorBit, StatusCode


class ManualClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t

    def advance(self, dt: float) -> None:
        self.t += dt


@pytest.fixture(params=["native", "modbus"])
def rig(request, tmp_path):
    clock = ManualClock()
    server = EmulatorServer(HandModel(HandModelParams.ideal(), clock=clock), tmp_path / "hand", protocol=request.param,
                            clock=clock, realtime_bytes=False).start()
    hand = open_hand(str(tmp_path / "hand"), protocol=request.param, timeout_s=0.5)
    yield hand, server, clock
    hand.close()
    server.stop()


def test_link_is_a_symlink_to_a_pty(rig):
    _, server, _ = rig
    assert os.path.islink(server.device) and os.readlink(server.device) == server.port


def test_ping_and_motion_over_time(rig):
    hand, server, clock = rig
    hand.ping()
    hand.set_speeds_raw([1000] * 6)
    hand.set_angles_deg([45, 45, 45, 45, 20, 30])
    target = hand.calibration.to_raw_deg([45, 45, 45, 45, 20, 30])
    seen = []
    for _ in range(4):
        clock.advance(0.15)
        seen.append(hand.read_angles_raw())
    seen = np.array(seen)
    assert np.all(np.diff(seen, axis=0) <= 0)  # closing, monotonically
    assert np.all(seen[0] < 1000)
    clock.advance(2.0)
    assert np.allclose(hand.read_angles_raw(), target, atol=1)
    assert np.allclose(hand.read_angles_deg(), [45, 45, 45, 45, 20, 30], atol=0.2)
    assert list(hand.read_status()) == [StatusCode.POSITION_REACHED] * 6
    assert list(hand.read_errors()) == [0] * 6
    assert np.all(hand.read_temperatures_c() > 0)


def test_out_of_range_values_raise_before_anything_is_written(rig):
    hand, server, _ = rig
    before = server.stats["requests"]
    for bad in ([0, 0, 0, 0, 0, 1001], [0, 0, 0, 0, 0, -2], [0, 0, 0, 0, 0, -0.6], [0, 0, 0, 0, 0, 1000.2],
                [0, 0, 0, 0, 0, float("nan")], [0] * 5):
        with pytest.raises(HandValueError):
            hand.set_angles_raw(bad)
    with pytest.raises(HandValueError):
        hand.set_speeds_raw([-1] * 6)  # -1 only means "leave" in ANGLE_SET
    with pytest.raises(HandValueError):
        hand.set_force_limits_raw([2000] * 6)
    with pytest.raises(HandValueError, match="thumb_rotation"):
        hand.set_angles_deg([0, 0, 0, 0, 0, 120])
    with pytest.raises(HandValueError):
        hand.set_force_limits_n([100.0] * 6)  # 100 N is far beyond 1000 raw units
    assert server.stats["requests"] == before
    hand.set_angles_deg([0, 0, 0, 0, 0, 120], clip=True)
    assert server.model.target[5] == 0


def test_object_in_the_hand_reaches_the_force_limit(rig):
    hand, server, clock = rig
    server.model.set_contact([500] * 6, stiffness_n_per_unit=[0.01] * 6)  # 1 N per 100 units
    raw = hand.set_force_limits_n([2.0] * 6)
    hand.set_angles_raw([0] * 6)
    clock.advance(3.0)
    forces = hand.read_forces_n()
    assert np.allclose(forces, 2.0, atol=0.05)
    assert np.allclose(hand.read_forces_raw(), raw, atol=2)
    assert list(hand.read_status()) == [StatusCode.FORCE_REACHED] * 6


def test_clear_errors_and_state(rig):
    hand, server, clock = rig
    server.model.set_contact([np.nan, np.nan, np.nan, 400, np.nan, np.nan], stiffness_n_per_unit=0.5)
    hand.set_force_limits_raw([1000] * 6)
    hand.set_angles_raw([0] * 6)
    clock.advance(2.0)
    state = hand.read_state()
    assert state["status"][3] == StatusCode.STALL_STOP and state["errors"][3] & ErrorBit.STALL
    assert "stall" in state["error_names"][3]
    assert set(state) >= {"angles_deg", "angles_raw", "forces_n", "status", "errors", "temperatures_c"}
    hand.clear_errors()
    assert hand.read_errors()[3] == 0


def test_stats_report_frames_and_round_trip_times(rig):
    hand, _, _ = rig
    for _ in range(10):
        hand.read_angles_raw()
    s = hand.stats
    assert s["frames"] >= 10 and s["replies"] >= 10 and s["errors"] == 0 and s["timeouts"] == 0
    assert 0 < s["rtt_ms"]["p50"] <= s["rtt_ms"]["p99"]


def test_stale_bytes_are_flushed_before_a_request(rig):
    hand, server, _ = rig
    os.write(server._master, b"\x90\xeb\x01\x07garbage\xff")  # noise on the line
    import time

    time.sleep(0.05)
    hand.read_angles_raw()
    assert hand.stats["stale_bytes"] > 0 and hand.stats["errors"] == 0


@pytest.mark.parametrize("protocol", ["native", "modbus"])
def test_corrupted_replies_are_retried_and_reported(tmp_path, protocol):
    clock = ManualClock()
    faults = FaultConfig(corrupt_rate=0.05)
    with EmulatorServer(HandModel(HandModelParams.ideal(), clock=clock), tmp_path / "hand", protocol=protocol, faults=faults, seed=7,
                        clock=clock, realtime_bytes=False) as server:
        with open_hand(str(tmp_path / "hand"), protocol=protocol, timeout_s=0.03, retries=3) as hand:
            rng = np.random.default_rng(1)
            for _ in range(150):
                hand.set_angles_raw(rng.integers(0, 1001, 6))
                hand.read_angles_raw()
                clock.advance(0.01)
            s = hand.stats
        assert server.faults.corrupted > 0
        assert s["retries"] > 0 and s["errors"] == 0
        assert s["checksum_errors"] + s["timeouts"] > 0
        assert server.model.out_of_range_writes == 0
        written = [v for name, v in server.model.writes if name == "ANGLE_SET"]
        assert written and all(0 <= x <= 1000 for v in written for x in v)


def test_muted_hand_times_out_within_the_configured_time(tmp_path):
    import time

    with EmulatorServer(None, tmp_path / "hand", faults=FaultConfig(mute_after=3), realtime_bytes=False):
        with open_hand(str(tmp_path / "hand"), timeout_s=0.05, retries=1) as hand:
            for _ in range(3):
                hand.read_angles_raw()
            t0 = time.monotonic()
            with pytest.raises(HandTimeoutError, match="no reply from hand id 1 .* within 0.05 s"):
                hand.read_angles_raw()
            elapsed = time.monotonic() - t0
            assert 0.1 <= elapsed < 1.0  # two attempts of 0.05 s each: no early give-up, no hang
            assert hand.stats["timeouts"] == 2 and hand.stats["errors"] == 1


def test_wrong_id_is_a_timeout(tmp_path):
    with EmulatorServer(None, tmp_path / "hand", hand_id=5, realtime_bytes=False):
        with open_hand(str(tmp_path / "hand"), hand_id=5, timeout_s=0.05) as hand:
            hand.ping()
        with open_hand(str(tmp_path / "hand"), hand_id=1, timeout_s=0.02, retries=0) as other:
            with pytest.raises(HandTimeoutError):
                other.ping()


def test_dropped_replies_are_retried(tmp_path):
    with EmulatorServer(None, tmp_path / "hand", faults=FaultConfig(drop_rate=0.2), seed=3, realtime_bytes=False) as server:
        with open_hand(str(tmp_path / "hand"), timeout_s=0.02, retries=4) as hand:
            for _ in range(60):
                hand.read_forces_n()
            s = hand.stats
    assert server.faults.dropped > 0 and s["timeouts"] == server.faults.dropped
    assert s["errors"] == 0 and s["retries"] == s["timeouts"]


def test_extra_latency_beyond_the_timeout_is_a_timeout(tmp_path):
    with EmulatorServer(None, tmp_path / "hand", faults=FaultConfig(extra_latency_ms=60)):
        with open_hand(str(tmp_path / "hand"), timeout_s=0.02, retries=0) as hand:
            with pytest.raises(HandTimeoutError):
                hand.read_angles_raw()
        with open_hand(str(tmp_path / "hand"), timeout_s=0.5, retries=0) as hand:
            hand.read_angles_raw()  # the late reply of the first request is flushed or skipped
            assert hand.stats["errors"] == 0


def test_reply_to_another_request_is_skipped(tmp_path):
    """The test plays the hand on the master side of a real pty: it first answers with a
    reply for another register (a late answer), then with the right one."""
    import threading

    from firmware_bridge.codec import NativeCodec, Request
    from firmware_bridge.transport import SerialLink

    master, slave = os.openpty()
    link = SerialLink(os.ttyname(slave))

    def device():
        parser = NativeCodec.request_parser()
        reqs = []
        while not reqs:
            reqs = parser.feed(os.read(master, 100))
        req = reqs[0]
        late = NativeCodec.encode_reply(Request.read(1, 1582, 12), bytes(12))
        os.write(master, late + NativeCodec.encode_reply(req, bytes(range(12))))

    t = threading.Thread(target=device)
    t.start()
    rep = link.transact(Request.read(1, 1546, 12), 1.0)
    t.join()
    link.close()
    os.close(master)
    os.close(slave)
    assert rep.addr == 1546 and rep.data == bytes(range(12))
    assert link.mismatched == 1


class _RecordingLink:
    """Stands in for the bus in a property test of the client's value checks."""

    mismatched = stale_bytes = checksum_errors = 0

    def __init__(self) -> None:
        self.sent = []

    def transact(self, req, timeout_s):
        from firmware_bridge.codec import Reply

        self.sent.append(req)
        return Reply("write", req.hand_id, req.addr, b"", True, 0)

    def describe(self) -> str:
        return "recording"

    def close(self) -> None:
        pass


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=300, derandomize=True, deadline=None)
@given(values=st.lists(st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-5000, 5000)),
                       min_size=5, max_size=7),
       which=st.sampled_from(["angles", "speeds", "forces"]))
def test_never_writes_a_value_outside_the_range(values, which):
    from firmware_bridge.client import InspireHand

    link = _RecordingLink()
    hand = InspireHand(link)
    setter = {"angles": hand.set_angles_raw, "speeds": hand.set_speeds_raw, "forces": hand.set_force_limits_raw}[which]
    try:
        setter(values)
    except HandValueError:
        assert link.sent == []
        return
    (req,) = link.sent
    written = np.frombuffer(req.data, dtype="<i2")
    ok = (written >= 0) & (written <= 1000)
    if which == "angles":
        ok |= written == -1
    assert len(written) == 6 and np.all(ok)
