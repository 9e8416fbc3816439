"""Memory of a long session: the structures that grew per frame or per fault in a faulty
soak (tools/soak.py) stay bounded (the hand thread's loss episodes: tests/test_faults.py).

Deterministic (seeded, simulated clocks, traced bytes or lengths; nothing timed)."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from firmware_bridge import open_hand
from firmware_bridge.emulator import EmulatorServer, HandModel
from rt.rigs.faults import TAINTED_HELD, BusFaults, FaultInjector, FaultPlan, FaultyLink
from rt.runtime.clock import SimClock
from rt.sim import d455
from rt.sim.d455 import DROP_MEMO, NoiseTables


def _traced_bytes(path_part: str) -> int:
    snap = tracemalloc.take_snapshot().filter_traces([tracemalloc.Filter(True, f"*{path_part}")])
    return sum(s.size for s in snap.statistics("filename"))


def test_the_frame_drop_memo_does_not_grow_with_the_frames():
    """The SIL camera asks ``frame_draw`` about every frame a few times: the memo is a fixed
    table, so memory after 3000 frames equals memory after 1000 (it was a dict that grew to
    4096 frames, ~0.4 MB, and was cleared: a saw tooth every 2.3 min at 30 Hz)."""
    noise = NoiseTables(7)
    tracemalloc.start()
    try:
        for k in range(1000):
            for _ in range(3):
                noise.frame_draw(k)
        first = _traced_bytes(d455.__file__.rsplit("/", 1)[-1])
        for k in range(1000, 3000):
            for _ in range(3):
                noise.frame_draw(k)
        later = _traced_bytes(d455.__file__.rsplit("/", 1)[-1])
    finally:
        tracemalloc.stop()
    assert later <= first
    assert len(noise._drop) == DROP_MEMO
    # the draws are the seeded ones, whichever slot held them before
    for k in (0, 5, DROP_MEMO, 2999, 123_456):
        want = float(np.random.default_rng(np.random.SeedSequence([7, 4551, k])).random())
        assert noise.frame_draw(k) == want
        assert noise.frame_dropped(k, 0.5) == (want < 0.5)


@pytest.fixture
def emulated(tmp_path):
    t = [0.0]
    server = EmulatorServer(HandModel(clock=lambda: t[0]), tmp_path / "hand", clock=lambda: t[0],
                            realtime_bytes=False).start()
    hand = open_hand(str(tmp_path / "hand"), timeout_s=0.5, retries=12)
    yield hand
    hand.close()
    server.stop()


def test_corrupted_payloads_held_for_the_checks_are_the_last_ones_only(emulated):
    """``FaultyLink.tainted`` (the payloads a corrupted reply carried) is a ring: a soak of
    hours at 1 % corruption must not keep every one; the counts keep the totals."""
    hand = emulated
    clock = SimClock()
    inj = FaultInjector(FaultPlan(bus=BusFaults(corrupt=0.3)), clock, 3)
    inj.arm(clock.now_ns())
    link = FaultyLink(hand.link, inj.plan.bus, clock, 3, inj)
    hand.link = link
    for _ in range(1500):
        hand.read_angles_raw()
    c = link.counts
    assert c["corrupted"] > 2 * TAINTED_HELD and c["corrupt_accepted"] == 0
    assert len(link.tainted) == TAINTED_HELD
