"""An error latched in the hand (over-current, over-temperature, stall) is an event: the
controller goes to its safe state, the trial ends with the cause, and the session keeps the
hand open and clears the error before the next trial (or stops, saying why)."""

from __future__ import annotations

import json

import numpy as np

from firmware_bridge.registers import ErrorBit, StatusCode
from rt.cli import main
from rt.control.feedback import Feedback
from rt.runtime.clock import SimClock
from rt.runtime.hand_io import HandIO
from rt.sim.world import SimWorld


class HealthHand:
    """A hand that reports ERROR/STATUS/TEMP in one read and takes CLEAR_ERROR."""

    def __init__(self) -> None:
        self.angles = np.zeros(6)
        self.errors = np.zeros(6, dtype=np.int64)
        self.temp = np.full(6, 31, dtype=np.int64)
        self.clears = 0

    def set_angles_rad(self, a6):
        self.angles = np.array(a6, dtype=float)

    def read_angles_rad(self):
        return self.angles.copy()

    def read_forces_n(self):
        return np.zeros(6)

    def read_status(self):
        raise AssertionError("read_health replaces read_status")

    def read_health(self):
        return self.errors.copy(), np.zeros(6, dtype=np.int64), self.temp.copy()

    def clear_errors(self):
        self.clears += 1
        self.errors[:] = 0


def test_hand_io_reports_a_latched_error_and_clears_it_on_request():
    clock = SimClock()
    hand = HealthHand()
    io = HandIO(hand, clock, max_age_ns=31_000_000, lockstep=True, status_every=10)
    io.cycle()  # cycle 0 reads the health
    assert not io.feedback().hand_fault
    hand.errors[3] = int(ErrorBit.OVER_CURRENT)
    hand.temp[3] = 44
    for _ in range(10):
        io.cycle()
    fb = io.feedback()
    assert fb.hand_fault and fb.errors[3] == int(ErrorBit.OVER_CURRENT) and fb.temp_c[3] == 44.0
    fault = io.events.events("hand.fault")
    assert len(fault) == 1 and fault[0].detail["dofs"] == [3] and fault[0].detail["errors"] == {"3": ["over_current"]}
    io.request_clear_errors()
    io.cycle()  # CLEAR_ERROR, then a health read at once (not 10 cycles later)
    assert hand.clears == 1 and not io.feedback().hand_fault
    assert io.events.kinds()[-2:] == ["hand.clear_errors", "hand.fault_cleared"]
    st = io.stats()
    assert st["hand_faults"] == 1 and st["clear_errors"] == 1 and st["max_temp_c"] == 44.0


def test_the_controller_opens_the_hand_on_a_hand_fault():
    from test_control_grasp import OBJ, cfg, committed, library

    from calib.angle_map import AngleMap
    from rt.control import GraspController

    ctrl = GraspController(cfg(), library(), AngleMap.load())
    ctrl.reset([OBJ])
    ok = Feedback(np.zeros(6), np.zeros(6))
    wrist = (0.0, 0.4, 0.45)
    assert ctrl.step(0.0, wrist, 0.0, committed(), ok).state == "GRASPING"
    cmd = ctrl.step(0.1, wrist, 0.1, committed(), Feedback(np.zeros(6), np.zeros(6), hand_fault=True))
    assert cmd.state == "SAFE"
    assert np.allclose(cmd.angles_rad, ctrl.open_pose)
    assert "hand_fault" in [e.kind for e in cmd.events]


def _latch_over_current(monkeypatch, at_call: int, sticky: bool = False) -> None:
    """Latch OVER_CURRENT on DOF 2 of the (in-process, --fast) emulated hand at the world's
    ``at_call``-th contact update; ``sticky``: CLEAR_ERROR does not clear it."""
    orig = SimWorld.apply_contact
    calls = [0]

    def apply_contact(self, hand_model, t, angle_map):
        calls[0] += 1
        if calls[0] == at_call:
            with hand_model.lock:
                hand_model.errors[2] |= int(ErrorBit.OVER_CURRENT)
                hand_model.status[2] = int(StatusCode.OVER_CURRENT_STOP)
                if sticky:
                    hand_model.clear_errors = lambda: None
        return orig(self, hand_model, t, angle_map)

    monkeypatch.setattr(SimWorld, "apply_contact", apply_contact)


def test_a_sil_session_ends_the_faulted_trial_recovers_the_hand_and_goes_on(monkeypatch, tmp_path):
    _latch_over_current(monkeypatch, at_call=30)
    out = tmp_path / "rep"
    code = main(["run", "--sim", "--fast", "--trials", "2", "--seed", "3", "--report", str(out), "--no-progress",
                 "--no-plots"])
    assert code == 0
    r = json.loads((out / "report.json").read_text())
    t0, t1 = r["trials"]
    assert t0["outcome"] == "hand_fault" and t0["success"] is False
    assert "dof 2 over_current" in t0["success_reason"]
    assert t1["outcome"] == "grasp_done"  # the hand works again
    kinds = [json.loads(x)["kind"] for x in (out / "events.jsonl").read_text().splitlines()]
    order = ["hand.fault", "control.hand_fault", "hand.recovering", "hand.clear_errors", "hand.fault_cleared",
             "hand.recovered"]
    pos = [kinds.index(k) for k in order]
    assert pos == sorted(pos), kinds
    assert r["hand_bus"]["hand_faults"] == 1 and r["stopped_reason"] is None


def test_a_fault_that_does_not_clear_stops_the_session_with_the_reason(monkeypatch, tmp_path, capsys):
    _latch_over_current(monkeypatch, at_call=30, sticky=True)
    cfg = tmp_path / "c.toml"
    cfg.write_text("[hand]\nfault_recovery_s = 2.0\n")
    out = tmp_path / "rep"
    code = main(["run", "--sim", "--fast", "--trials", "3", "--seed", "3", "--config", str(cfg), "--report", str(out),
                 "--no-progress", "--no-plots"])
    assert code == 3
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("prosthand run: session stopped early: the hand did not recover within hand.fault_recovery_s")
    assert "dof 2 over_current" in err
    r = json.loads((out / "report.json").read_text())  # the report is written all the same
    assert [t["outcome"] for t in r["trials"]] == ["hand_fault"]
    assert r["stopped_reason"] and r["events"]["counts"]["hand.not_recovered"] == 1
