"""Stall injection in the full SIL session: the monitor counts the misses, the degrade policy
acts in order, and the hand never receives a command computed from a stale frame."""

from __future__ import annotations

import numpy as np
import pytest

from rt.config import load_config
from rt.runtime.hand_io import KIND_CODE
from rt.session import RunOptions, Session


def _run(stall_ms: float, every: int, stage: str = "intent", misses: int = 5, trials: int = 1, max_trial_s: float = 12.0):
    cfg = load_config(None, overrides={"loop": {"max_consecutive_misses": misses}})
    s = Session(cfg, RunOptions(sim=True, fast=True, trials=trials, seed=4, progress=False, stall_ms=stall_ms,
                                stall_every=every, stall_stage=stage, max_trial_s=max_trial_s))
    return s, s.run()


def _assert_no_stale_command(s: Session) -> None:
    w = s.pipe.hand_io.written()
    track = w["kind"] == KIND_CODE["track"]
    ages = w["write_ns"][track] - w["frame_ns"][track]
    assert track.sum() > 0
    assert (ages <= s.pipe.monitor.budget_ns).all()
    assert s.pipe.hand_io.stale_dropped == 0  # the loop-side gate already refused them


@pytest.mark.parametrize("stage", ["intent", "control"])
def test_isolated_stalls_counted_and_degraded_in_order(stage):
    s, r = _run(stall_ms=50.0, every=20, stage=stage)
    loop = s.pipe.loop
    injected = loop.stall.injected
    assert injected >= 5
    assert r["latency"]["deadline_misses"] == injected
    assert r["degrade"]["misses_by_stage"] == {stage: injected}
    kinds = [e.kind for e in s.events.events() if e.kind.startswith("degrade.")]
    assert kinds.count("degrade.skip_optional") == injected
    assert "degrade.hold" not in kinds and "degrade.safe_stop" not in kinds
    # every skip step is followed by its recovery before the next skip (the last one may be
    # cut off by the end of the trial before its recover frames)
    alternating = ["degrade.skip_optional", "degrade.recover"] * injected
    assert kinds in (alternating, alternating[:-1]), kinds
    # the stalled frames' commands were refused (computed from frames older than the budget):
    # by the controller's own stale-frame rule or by the monitor's gate
    refused = r["degrade"]["stale_refused"] + s.events.count("control.stale_frame")
    assert refused >= injected - 1
    if stage == "control":  # the command was computed, then found too old at the gate
        assert r["degrade"]["stale_refused"] >= injected - 1
    # the frame after each stall skipped the optional telemetry stage
    tel = s.pipe.loop.stage_names.index("telemetry")
    missed = np.flatnonzero(loop.times.missed[: loop.frames])
    assert all(loop.times.stage_ns[m + 1, tel] == -1 for m in missed if m + 1 < loop.frames)
    _assert_no_stale_command(s)
    assert r["trials"][0]["outcome"] in ("grasp_done", "timeout")


def test_consecutive_stalls_hold_then_safe_stop():
    s, r = _run(stall_ms=40.0, every=1, misses=4, max_trial_s=3.0)
    degrade = [e for e in s.events.events() if e.kind.startswith("degrade.") and e.kind != "degrade.rearm"]
    assert [e.kind for e in degrade][:3] == ["degrade.skip_optional", "degrade.hold", "degrade.safe_stop"]
    assert [e.frame for e in degrade][:3] == [0, 1, 3]
    assert r["trials"][0]["outcome"] == "safe_stop" and r["trials"][0]["success"] is False
    assert r["degrade"]["safe_stops"] == 1
    w = s.pipe.hand_io.written()
    kinds = w["kind"].tolist()
    assert KIND_CODE["safe_stop"] in kinds
    # nothing computed from a frame went out after the hold step: only the safe poses
    assert all(k != KIND_CODE["track"] for k in kinds)
