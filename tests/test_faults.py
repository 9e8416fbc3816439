"""Fault injection on a rig (rt.rigs.faults): the flags, the fault-injecting link on the real
bridge and emulator, the camera and detector wrappers, and the session's safety figures."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from firmware_bridge import InspireHand, open_hand
from firmware_bridge import registers as R
from firmware_bridge.codec import get_codec
from firmware_bridge.emulator import EmulatorServer, HandModel
from firmware_bridge.errors import HandTimeoutError, HandValueError
from rt.camera.base import Frame, Intrinsics
from rt.cli import main
from rt.errors import CameraError, ProsthandError
from rt.rigs.faults import (
    BusFaults,
    CameraFaults,
    DetectorFaults,
    FaultInjector,
    FaultPlan,
    FaultyCamera,
    FaultyDetect,
    FaultyLink,
    parse_bus_faults,
    parse_camera_faults,
    parse_detector_faults,
    plan_from_flags,
)
from rt.runtime.clock import SimClock
from rt.runtime.hand_io import HandCommand, HandIO
from rt.runtime.safety import CameraHoldMeter


class ManualClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _armed(plan: FaultPlan, clock, seed: int = 1) -> FaultInjector:
    inj = FaultInjector(plan, clock, seed)
    inj.arm(clock.now_ns())
    return inj


# ----------------------------------------------------------------------------- the flags


def test_fault_specs_parse():
    assert parse_bus_faults("corrupt=0.05,drop=0.01") == BusFaults(corrupt=0.05, drop=0.01)
    assert parse_bus_faults("latency-ms=12, mute-after-s=3").mute_after_s == 3.0
    c = parse_camera_faults("drop=0.1,blackout-after-s=2,blackout-s=0.5,blackout-every-s=300")
    assert c == CameraFaults(drop=0.1, blackout_after_s=2.0, blackout_s=0.5, blackout_every_s=300.0)
    assert parse_detector_faults("error=0.2,stall-ms=40") == DetectorFaults(error=0.2, stall_ms=40.0)
    assert plan_from_flags(None, None, None) is None
    assert plan_from_flags("drop=0.1", None, None).describe() == "bus: drop=0.1"


@pytest.mark.parametrize(("fn", "text", "message"), [
    (parse_bus_faults, "corrupt=1.5", "--bus-faults: corrupt=1.5 is outside 0 <= P < 1"),
    (parse_bus_faults, "corrupt=abc", "--bus-faults: corrupt='abc' is not a number"),
    (parse_bus_faults, "currupt=0.1", "--bus-faults: unknown key 'currupt' (keys: corrupt, drop, latency-ms, mute-after-s)"),
    (parse_bus_faults, "drop", "--bus-faults: 'drop' is not KEY=VALUE"),
    (parse_bus_faults, "corrupt=0.6,drop=0.5", "corrupt + drop = 1.1: must be < 1"),
    (parse_bus_faults, "latency-ms=nan", "latency-ms='nan' is not a finite number"),
    (parse_bus_faults, "", "--bus-faults: empty"),
    (parse_camera_faults, "blackout-after-s=3", "a blackout needs both blackout-after-s=T and blackout-s=D"),
    (parse_camera_faults, "blackout-after-s=3,blackout-s=5,blackout-every-s=4", "must be longer than blackout-s=5"),
    (parse_detector_faults, "stall-p=0.5", "stall-p needs stall-ms"),
    (parse_detector_faults, "error=-0.1", "error=-0.1 is outside 0..1"),
])
def test_bad_fault_specs_are_one_line_errors_naming_key_and_value(fn, text, message):
    with pytest.raises(ProsthandError) as exc:
        fn(text)
    assert message in str(exc.value) and "\n" not in str(exc.value)


def test_the_cli_refuses_bad_fault_flags_with_one_line(capsys):
    assert main(["run", "--sim", "--fast", "--bus-faults", "drop=2"]) == 1
    err = capsys.readouterr().err.strip()
    assert err == "prosthand run: error: --bus-faults: drop=2 is outside 0 <= P < 1"
    assert main(["run", "--sim", "--fast", "--detector-faults", "stall-ms=20"]) == 1
    assert "needs the real clock" in capsys.readouterr().err
    assert main(["bench", "paper", "--out", "/tmp/unused-bench", "--detector-faults", "stall-ms=20"]) == 1
    assert "needs the real clock" in capsys.readouterr().err


# ----------------------------------------------------------------------------- the link


@pytest.fixture(params=["native", "modbus"])
def emulated(request, tmp_path):
    mclock = ManualClock()
    server = EmulatorServer(HandModel(clock=mclock), tmp_path / "hand", protocol=request.param, clock=mclock,
                            realtime_bytes=False).start()
    hand = open_hand(str(tmp_path / "hand"), protocol=request.param, timeout_s=0.5, retries=12)
    yield hand, server, request.param
    hand.close()
    server.stop()


def test_corrupted_replies_are_rejected_by_the_checksum_and_never_returned(emulated):
    """Every reply a corrupted frame would have carried is refused: what the client returns
    is always the hand's true reply (here: the register memory of the emulator)."""
    hand, server, protocol = emulated
    clock = SimClock()
    inj = _armed(FaultPlan(bus=BusFaults(corrupt=0.4)), clock, seed=5)
    link = FaultyLink(hand.link, inj.plan.bus, clock, 5, inj)
    hand.link = link
    clean = InspireHand(link.inner, hand_id=1, timeout_s=0.5, retries=0)  # the same link, no faults
    rng = np.random.default_rng(0)
    for _ in range(80):
        target = rng.integers(0, 1001, 6)
        hand.set_angles_raw(target)
        server.model.clock.t += 0.05  # the emulated fingers move (the clock stands still while reading)
        got = hand.read_angles_raw()
        assert np.array_equal(got, clean.read_angles_raw())
        assert np.array_equal(hand.read_forces_raw(), clean.read_forces_raw())
        assert np.array_equal(hand.read_register(R.ANGLE_SET), target)
    c = link.counts
    assert c["corrupted"] > 40 and c["corrupt_accepted"] == 0 and c["corrupt_rejected"] == c["corrupted"]
    assert hand.stats["checksum_errors"] > 0 and hand.stats["errors"] == 0
    assert len(link.tainted) > 10  # payload bytes were flipped, and refused
    codec = get_codec(protocol)
    assert codec.name == protocol


def test_a_dropped_reply_is_a_timeout_after_the_write_took_effect(emulated):
    hand, server, _ = emulated
    clock = SimClock()
    inj = _armed(FaultPlan(bus=BusFaults(drop=0.5)), clock, seed=2)
    hand.link = FaultyLink(hand.link, inj.plan.bus, clock, 2, inj)
    hand.retries = 0
    outcomes = []
    for v in range(100, 700, 50):
        try:
            hand.set_angles_raw([v] * 6)
            outcomes.append("ok")
        except HandTimeoutError as exc:
            assert "injected: reply dropped" in str(exc)
            outcomes.append("dropped")
        assert [n for n, _ in server.model.writes if n == "ANGLE_SET"] and server.model.writes[-1][1] == (v,) * 6
    assert "ok" in outcomes and "dropped" in outcomes and hand.stats["timeouts"] == outcomes.count("dropped")


def test_latency_delays_replies_and_beyond_the_timeout_is_a_timeout(tmp_path):
    from rt.runtime.clock import MonotonicClock

    clock = MonotonicClock()
    with EmulatorServer(HandModel(), tmp_path / "hand", realtime_bytes=False):
        with open_hand(str(tmp_path / "hand"), timeout_s=0.2, retries=0) as hand:
            inj = _armed(FaultPlan(bus=BusFaults(latency_ms=30)), clock)
            hand.link = FaultyLink(hand.link, inj.plan.bus, clock, 0, inj)
            t0 = time.perf_counter()
            hand.read_angles_raw()
            assert time.perf_counter() - t0 >= 0.03
            hand.link.faults = BusFaults(latency_ms=300)
            with pytest.raises(HandTimeoutError, match="injected: reply 300 ms late"):
                hand.read_angles_raw()
            assert hand.link.counts["late"] == 1 and hand.link.counts["delayed"] == 1


def test_mute_after_swallows_every_request_from_then_on(emulated):
    hand, server, _ = emulated
    clock = SimClock()
    inj = _armed(FaultPlan(bus=BusFaults(mute_after_s=1.0)), clock)
    hand.link = link = FaultyLink(hand.link, inj.plan.bus, clock, 0, inj)
    hand.retries = 1
    hand.set_angles_raw([500] * 6)
    clock.advance_ns(999_000_000)
    hand.read_angles_raw()
    clock.advance_ns(2_000_000)
    writes = len(server.model.writes)
    with pytest.raises(HandTimeoutError, match="injected: mute hand"):
        hand.set_angles_raw([100] * 6)
    assert len(server.model.writes) == writes  # nothing reached the hand
    assert link.first_muted_ns == 1_001_000_000 and link.counts["muted"] == 2


def test_nothing_is_injected_before_the_injector_is_armed(emulated):
    hand, _, _ = emulated
    clock = SimClock()
    inj = FaultInjector(FaultPlan(bus=BusFaults(drop=0.99 - 1e-9)), clock, 0)
    hand.link = FaultyLink(hand.link, inj.plan.bus, clock, 0, inj)
    for _ in range(20):
        hand.read_angles_raw()  # start-up (self-test, speeds) is never faulted
    assert hand.link.counts["attempts"] == 0


# ----------------------------------------------------------------------------- a corrupted reply never becomes a command


def test_a_corrupted_reply_never_becomes_a_command(tmp_path):
    """The hand thread's only way from the bus to a command is the read-back (the safe stop
    holds the read-back angles; tightening locks measured angles). Through the real bridge,
    the real emulator and a link corrupting 40 % of replies: every read-back equals a true
    reply of the hand, no payload a corrupted frame carried is ever read back, and every
    ANGLE_SET the hand received is a command the hand thread was given."""
    clock = SimClock()

    def clock_s() -> float:
        return clock.now_ns() * 1e-9

    server = EmulatorServer(HandModel(clock=clock_s), tmp_path / "hand", clock=clock_s, realtime_bytes=False).start()
    try:
        hand = open_hand(str(tmp_path / "hand"), timeout_s=0.5, retries=2)
        inj = _armed(FaultPlan(bus=BusFaults(corrupt=0.4, drop=0.05)), clock, seed=11)
        link = FaultyLink(hand.link, inj.plan.bus, clock, 11, inj)
        true_angles: list[bytes] = []
        inner = link.inner.transact

        def spy(req, timeout_s):
            rep = inner(req, timeout_s)
            if req.op == "read" and req.addr == R.ANGLE_ACT.addr:
                true_angles.append(bytes(rep.data))
            return rep

        link.inner.transact = spy
        hand.link = link
        io = HandIO(hand, clock, max_age_ns=31_000_000, lockstep=True)
        rng = np.random.default_rng(3)
        sent = []
        seq = 0
        for k in range(300):
            clock.advance_ns(33_333_333)
            seq += 1
            fb = io.feedback()
            if k % 7 == 6 and fb.valid:  # the pipeline's safe stop: hold the read-back angles
                cmd = HandCommand(fb.angles_rad.copy(), clock.now_ns(), clock.now_ns(), seq, kind="safe_stop")
            else:
                a = rng.uniform(0, 1, 6) * hand.calibration.alpha_max_rad
                cmd = HandCommand(a, clock.now_ns(), clock.now_ns(), seq)
            sent.append(hand.calibration.to_raw(cmd.angles_rad))
            io.post(cmd)
            io.cycle()
        _, readback, _ = io.readbacks()
        dtype = "<i2" if R.ANGLE_ACT.signed else "<u2"

        def rad(b: bytes) -> tuple:
            return tuple(np.round(hand.calibration.to_rad(np.frombuffer(b, dtype).astype(np.int64)), 12))

        truth = {rad(b) for b in true_angles}
        tainted = {rad(b) for b in link.tainted if len(b) == 12} - truth
        seen = {tuple(np.round(a, 12)) for a in readback}
        assert len(readback) > 200 and seen <= truth
        assert len(tainted) > 20 and not (seen & tainted)
        assert link.counts["corrupted"] > 100 and link.counts["corrupt_accepted"] == 0
        received = [v for name, v in server.model.writes if name == "ANGLE_SET"]
        allowed = {tuple(int(x) for x in r) for r in sent}
        assert received and all(v in allowed for v in received)
        assert io.out_of_range == 0 and io.stale_written == 0
    finally:
        hand.close()
        server.stop()


# ----------------------------------------------------------------------------- the hand thread


class SilentHand:
    """A hand whose bus stops answering while ``mute`` is set (each call: a timeout)."""

    def __init__(self, clock, block_s: float = 0.0) -> None:
        self.clock = clock
        self.mute = False
        self.block_s = block_s
        self.angles = np.zeros(6)
        self.writes = []

    def _bus(self):
        if self.mute:
            if self.block_s:
                time.sleep(self.block_s)
            raise HandTimeoutError("no reply (test)")

    def set_angles_rad(self, a6):
        self._bus()
        self.writes.append(np.array(a6))

    def read_angles_rad(self):
        self._bus()
        return self.angles.copy()

    def read_forces_n(self):
        self._bus()
        return np.zeros(6)

    def read_status(self):
        self._bus()
        return None


def test_the_watchdog_declares_a_lost_hand_and_holds_motion_until_it_answers():
    clock = SimClock()
    hand = SilentHand(clock)
    io = HandIO(hand, clock, max_age_ns=31_000_000, lockstep=True, bus_lost_ms=80, fault_after=10)
    io.cycle()
    hand.mute = True
    t_mute = clock.now_ns()
    for _ in range(3):  # 0, 33, 66 ms: not yet
        io.cycle()
        assert not io.lost
        clock.advance_ns(33_333_333)
    io.post(HandCommand(np.full(6, 0.1), clock.now_ns(), clock.now_ns(), 1))
    io.cycle()  # 100 ms after the first unanswered request
    assert io.lost and io.feedback().lost
    assert io.events.kinds().count("hand.bus_lost") == 1
    ep = io.loss_episodes[-1]
    assert ep["unanswered_ns"] == t_mute and ep["declared_ns"] - t_mute == 99_999_999
    assert io.held_while_lost == 1 and hand.writes == []  # no motion while lost
    hand.mute = False
    io.post(HandCommand(np.full(6, 0.2), clock.now_ns(), clock.now_ns(), 2))
    io.cycle()  # the track command is held; the read answers: the hand is back
    assert not io.lost and "hand.bus_back" in io.events.kinds() and ep["back_ns"] is not None
    io.post(HandCommand(np.full(6, 0.3), clock.now_ns(), clock.now_ns(), 3))
    io.cycle()
    assert len(hand.writes) == 1 and hand.writes[0][0] == pytest.approx(0.3)


def test_bus_losses_past_the_held_episodes_are_still_counted_and_timed():
    """``HandIO.loss_episodes`` holds the first and the latest 50; report.json's
    ``bus_losses_recovered`` and ``bus_loss_recovered_max_ms`` count every episode (they were
    read from the held ones: 100 of a soak's 267 recoveries)."""
    clock = SimClock()
    hand = SilentHand(clock)
    io = HandIO(hand, clock, max_age_ns=31_000_000, lockstep=True, bus_lost_ms=80, fault_after=10_000)
    io.cycle()
    n = 130
    for i in range(n):
        hand.mute = True
        t_mute = clock.now_ns()
        io.cycle()
        clock.advance_ns(100_000_000 if i != 60 else 400_000_000)  # episode 60 (not held) is the longest
        io.cycle()
        assert io.lost
        hand.mute = False
        clock.advance_ns(33_000_000)
        io.cycle()
        assert not io.lost
        if i == 60:
            longest = clock.now_ns() - t_mute
        clock.advance_ns(33_000_000)
    assert io.bus_losses == n and io.losses_recovered == n
    assert len(io.loss_episodes) == 100
    assert io.loss_recovered_max_ns == longest == 433_000_000


def test_a_transient_timeout_is_not_a_loss():
    clock = SimClock()
    hand = SilentHand(clock)
    io = HandIO(hand, clock, max_age_ns=31_000_000, lockstep=True, bus_lost_ms=80)
    hand.mute = True
    io.cycle()
    clock.advance_ns(50_000_000)
    hand.mute = False
    io.cycle()
    clock.advance_ns(50_000_000)
    io.cycle()
    assert not io.lost and io.bus_losses == 0


def test_in_real_time_the_watchdog_thread_declares_while_the_hand_thread_waits():
    from rt.runtime.clock import MonotonicClock

    clock = MonotonicClock()
    hand = SilentHand(clock, block_s=1.5)  # one bus call blocks far longer than bus_lost_ms
    io = HandIO(hand, clock, max_age_ns=31_000_000, bus_lost_ms=40, poll_s=0.005)
    io.start()
    try:
        time.sleep(0.05)
        hand.mute = True
        deadline = time.monotonic() + 1.2
        while not io.lost and time.monotonic() < deadline:
            time.sleep(0.005)
        assert io.lost  # declared before the blocked call returned (1.5 s)
        ep = io.loss_episodes[-1]
        assert ep["declared_ns"] - ep["unanswered_ns"] >= 40_000_000
    finally:
        hand.mute = False
        io.stop(3.0)


class RangeHand:
    calibration = None

    def __init__(self):
        from calib.angle_map import AngleMap

        self.calibration = AngleMap.load()
        self.written = []

    def set_angles_rad(self, a6):
        self.calibration.to_raw(a6)  # raises HandValueError outside the range, as InspireHand does
        self.written.append(np.array(a6))

    def read_angles_rad(self):
        return np.zeros(6)

    def read_forces_n(self):
        return np.zeros(6)

    def read_status(self):
        return None


def test_out_of_range_and_stale_commands_are_counted_at_the_write():
    clock = SimClock()
    hand = RangeHand()
    io = HandIO(hand, clock, max_age_ns=1_000_000_000, lockstep=True, stale_ns=31_000_000)
    hi = hand.calibration.alpha_max_rad
    io.post(HandCommand(hi * 0.5, 0, 0, 1))
    io.cycle()
    io.post(HandCommand(hi + 0.2, 0, 0, 2))  # beyond the hand's range
    io.cycle()
    io.post(HandCommand(np.full(6, np.nan), 0, 0, 3))
    io.cycle()
    assert io.out_of_range == 2 and io.rejected == 2 and len(hand.written) == 1
    clock.advance_ns(40_000_000)
    io.post(HandCommand(hi * 0.5, 0, 0, 4))  # 40 ms old frame: the (lax) drop rule lets it through
    io.cycle()
    assert io.stale_written == 1 and "hand.stale_written" in io.events.kinds()
    with pytest.raises(HandValueError):
        hand.calibration.to_raw(hi + 0.2)


# ----------------------------------------------------------------------------- camera and detector


def test_camera_hold_meter():
    m = CameraHoldMeter(33_000_000)
    t = 0
    for k in range(5):
        t = k * 33_000_000 + 2_000_000
        m.tick(t, True, k * 33_000_000, True)
    m.tick(t + 33_000_000, False, 0, False)  # frame 5 did not come: held at once
    m.tick(t + 66_000_000, False, 0, False)
    m.tick(t + 99_000_000, True, 7 * 33_000_000, True)
    assert m.losses == 1 and m.worst_ns == 2_000_000
    m.tick(t + 132_000_000, False, 0, True)  # a command without a frame during a loss
    m.tick(t + 165_000_000, False, 0, False)
    s = m.summary()
    assert s["commands_during_camera_loss"] == 1 and s["camera_losses"] == 2 and s["camera_loss_to_hold_ms"] == 35.0


class CountingCamera:
    def __init__(self, clock):
        self.clock = clock
        self.k = -1
        self.intrinsics = Intrinsics(4, 4, 1.0, 1.0, 2.0, 2.0)
        self.opened = False

    def open(self):
        self.opened = True

    def close(self):
        self.opened = False

    def read(self, timeout_s=1.0):
        self.k += 1
        return Frame(self.k, self.k / 30, np.zeros((4, 4, 3), np.uint8), np.zeros((4, 4), np.uint16), self.intrinsics,
                     0.0)


def test_camera_drops_are_per_frame_index_and_blackouts_time_out():
    clock = SimClock()
    inj = _armed(FaultPlan(camera=CameraFaults(drop=0.3, blackout_after_s=1.0, blackout_s=0.5)), clock, seed=4)
    got = []
    for _ in range(2):
        cam = FaultyCamera(CountingCamera(clock), inj.plan.camera, clock, 4, inj)
        cam.open()
        seen = []
        for _ in range(60):
            try:
                seen.append(cam.read(0.1).index)
            except CameraError as exc:
                assert "dropped (injected)" in str(exc)
        got.append(seen)
        assert cam.intrinsics.width == 4  # the wrapped source's attributes
    assert got[0] == got[1] and 15 < 60 - len(got[0]) < 30  # the same frames drop in every run
    clock.advance_ns(1_200_000_000)
    with pytest.raises(CameraError, match="injected camera blackout"):
        cam.read(0.1)
    clock.advance_ns(400_000_000)
    while True:  # after the blackout: frames again (some dropped)
        try:
            cam.read(0.1)
            break
        except CameraError as exc:
            assert "dropped (injected)" in str(exc)
    assert cam.counts["blackouts"] == 1 and cam.summary()["blackout_starts_s"] == [1.2]


def test_a_short_blackout_delays_a_real_time_read():
    from rt.runtime.clock import MonotonicClock

    clock = MonotonicClock()
    inj = _armed(FaultPlan(camera=CameraFaults(blackout_after_s=0.0, blackout_s=0.05)), clock)
    cam = FaultyCamera(CountingCamera(clock), inj.plan.camera, clock, 0, inj)
    t0 = time.perf_counter()
    assert cam.read(1.0).index == 0
    assert time.perf_counter() - t0 >= 0.03


def test_detector_errors_are_events_of_the_detector_worker():
    from rt.runtime.frame_ring import FrameRing
    from rt.runtime.workers import DetectorWorker

    clock = SimClock()
    inj = _armed(FaultPlan(detector=DetectorFaults(error=0.5)), clock, seed=9)
    det = FaultyDetect(lambda f: ["ok"], inj.plan.detector, clock, 9, inj)
    ring = FrameRing(4, 4, 4)
    cam = CountingCamera(clock)
    worker = DetectorWorker(det, ring, clock, 30.0, lockstep=True)
    for k in range(40):
        ring.put(cam.read(), k, k)
        clock.advance_ns(34_000_000)
        worker.poll(clock.now_ns())
    assert 10 < det.counts["errors"] < 30 and worker.errors == det.counts["errors"]
    assert worker.runs == 40 - det.counts["errors"]
    assert worker.events.kinds().count("detector.error") == det.counts["errors"]


def test_a_detector_stall_sleeps_on_the_real_clock_only():
    from rt.runtime.clock import MonotonicClock

    clock = MonotonicClock()
    inj = _armed(FaultPlan(detector=DetectorFaults(stall_ms=30)), clock)
    det = FaultyDetect(lambda f: 1, inj.plan.detector, clock, 0, inj)
    t0 = time.perf_counter()
    assert det(None) == 1
    assert time.perf_counter() - t0 >= 0.025 and det.counts["stalls"] == 1


# ----------------------------------------------------------------------------- whole sessions


GEOMETRIC = '[sim]\ndetector_model = "geometric"\n'


def test_a_session_with_every_fault_is_safe_and_says_what_it_saw(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text(GEOMETRIC)
    out = tmp_path / "rep"
    args = ["run", "--sim", "--fast", "--trials", "1", "--layout", "single", "--seed", "2", "--config", str(cfg),
            "--no-progress", "--no-plots", "--bus-faults", "corrupt=0.2,drop=0.05", "--camera-faults",
            "drop=0.1,blackout-after-s=1.0,blackout-s=0.3", "--detector-faults", "error=0.3"]
    assert main([*args, "--report", str(out)]) == 0
    r = json.loads((out / "report.json").read_text())
    s = r["safety"]
    assert s["ok"] and s["commands_out_of_range"] == 0 and s["stale_commands"] == 0
    assert s["corrupted_replies_accepted"] == 0 and s["commands_during_camera_loss"] == 0
    inj = s["faults_seen"]["injected"]
    assert inj["bus"]["corrupted"] > 0 and inj["bus"]["dropped"] > 0
    assert inj["camera"]["dropped"] > 0 and inj["camera"]["blackouts"] == 1
    assert inj["detector"]["errors"] > 0 and s["faults_seen"]["detector_errors"] == inj["detector"]["errors"]
    assert s["faults_seen"]["bus_checksum_errors"] > 0 and s["faults_seen"]["camera_errors"] > 0
    assert s["camera_losses"] >= 1 and s["camera_loss_to_hold_ms"] is not None
    assert any("fault injection" in n for n in r["notes"])
    assert r["trials"][0]["outcome"] == "grasp_done"
    # deterministic for a seed
    out2 = tmp_path / "rep2"
    assert main([*args, "--report", str(out2)]) == 0
    r2 = json.loads((out2 / "report.json").read_text())
    assert r2["safety"]["faults_seen"] == s["faults_seen"] and r2["trials"][0]["r2"] == r["trials"][0]["r2"]


def test_a_mute_hand_ends_the_session_with_exit_4_a_reason_and_a_complete_report(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text(GEOMETRIC + "[hand]\nbus_recovery_s = 1.0\n")
    out = tmp_path / "rep"
    code = main(["run", "--sim", "--fast", "--trials", "3", "--layout", "single", "--seed", "2", "--config", str(cfg),
                 "--no-progress", "--no-plots", "--report", str(out), "--bus-faults", "mute-after-s=2.5"])
    assert code == 4
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err == ("prosthand run: session stopped early: the hand stopped answering: no valid reply within "
                   "hand.bus_recovery_s = 1 s after a bus fault")
    r = json.loads((out / "report.json").read_text())
    s = r["safety"]
    assert s["bus_lost_at_end"] and s["bus_losses"] == 1
    # lockstep: two bus cycles a frame, so the bus fault (3 failed cycles) comes before the watchdog's 80 ms
    assert 0.0 < s["bus_loss_to_safe_ms"] <= 80.0 and s["mute_to_safe_ms"] == s["bus_loss_to_safe_ms"]
    assert [t["outcome"] for t in r["trials"]] == ["bus_fault"]
    assert (out / "trials.jsonl").read_text().count("\n") == 1
    kinds = [json.loads(x)["kind"] for x in (out / "events.jsonl").read_text().splitlines()]
    order = ["hand.bus_fault", "hand.bus_lost", "control.bus_error", "hand.recovering", "hand.not_recovered"]
    pos = [kinds.index(k) for k in order]
    assert pos == sorted(pos), kinds
    assert r["stopped_reason"].startswith("the hand stopped answering")


# ----------------------------------------------------------------------------- --sim with hand.port


def test_sim_with_a_configured_port_drives_that_hand(tmp_path, capsys):
    """``run --sim`` with ``[hand] port``: the SIL world drives the hand on the port (here an
    emulator served by this test, as ``prosthand hand emulate --link`` would)."""
    link = tmp_path / "hand"
    model = HandModel()
    with EmulatorServer(model, link):
        cfg = tmp_path / "c.toml"
        cfg.write_text(GEOMETRIC + f'[hand]\nport = "{link}"\n')
        out = tmp_path / "rep"
        code = main(["run", "--sim", "--trials", "1", "--config", str(cfg), "--no-progress", "--no-plots",
                     "--exit-after-first-command", "--report", str(out)])
        text = capsys.readouterr().out
        assert code == 0
        assert f"the hand on hand.port = {link} (a real hand moves" in text.splitlines()[0]
        r = json.loads((out / "report.json").read_text())
        assert r["rig"]["emulated_hand"] is False and str(link) in r["rig"]["hand"]
        assert any("SIL world's contact cannot reach it" in n for n in r["notes"])
        assert any(name == "ANGLE_SET" for name, _ in model.writes)  # the external hand was commanded


def test_sim_fast_with_a_configured_port_is_refused_unless_emulated_hand(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text('[hand]\nport = "/dev/ttyUSB9"\n')
    assert main(["run", "--sim", "--fast", "--trials", "1", "--config", str(cfg), "--no-progress"]) == 1
    err = capsys.readouterr().err.strip()
    assert "hand.port = '/dev/ttyUSB9' with --sim --fast" in err and "--emulated-hand" in err and "\n" not in err
    assert main(["run", "--sim", "--fast", "--trials", "1", "--config", str(cfg), "--no-progress", "--no-plots",
                 "--emulated-hand", "--exit-after-first-command"]) == 0


def test_profile_takes_the_fault_flags_and_reports_safety(tmp_path, capsys):
    import json as _json

    cfg = tmp_path / "c.toml"
    cfg.write_text(GEOMETRIC)
    code = main(["profile", "--sim", "--frames", "45", "--config", str(cfg), "--json", "--bus-faults", "drop=0.2",
                 "--detector-faults", "error=0.5,stall-ms=5"])
    assert code == 0
    doc = _json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    s = doc["safety"]
    assert s["commands_out_of_range"] == 0 and s["stale_commands"] == 0 and doc["stopped_reason"] is None
    inj = s["faults_seen"]["injected"]
    assert inj["bus"]["dropped"] > 0 and inj["detector"]["stalls"] == inj["detector"]["runs"] > 0


def test_camera_hold_meter_learns_a_slower_camera_and_still_sees_a_blackout():
    period = 11_111_111  # a 90 Hz loop
    cam = 66_666_667  # a 15 Hz recording
    m = CameraHoldMeter(period)
    t = 0
    for k in range(200):  # 200 ticks: a new frame every 6th, held (no command) in between
        t = k * period + 1_000_000
        m.tick(t, k % 6 == 0, (k // 6) * cam, k % 6 == 0)
    early = m.losses
    assert m.interval_ns == pytest.approx(cam, rel=0.05)
    for k in range(200, 300):
        t = k * period + 1_000_000
        m.tick(t, k % 6 == 0, (k // 6) * cam, k % 6 == 0)
    assert m.losses == early  # once learned, the gaps of a 15 Hz camera are no loss
    for k in range(300, 360):  # a blackout: no frame for 60 ticks
        m.tick(k * period + 1_000_000, False, 0, False)
    assert m.losses == early + 1 and m.in_loss
