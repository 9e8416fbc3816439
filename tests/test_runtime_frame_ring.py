"""FrameRing: newest slot to readers, pinned slots never overwritten."""

from __future__ import annotations

import numpy as np
import pytest

from rt.camera.base import Frame, Intrinsics
from rt.runtime.frame_ring import FrameRing

INTR = Intrinsics(8, 4, 5.0, 5.0, 4.0, 2.0)


def _frame(i: int) -> Frame:
    return Frame(i, i * 0.033, np.full((4, 8, 3), i, np.uint8), np.full((4, 8), i, np.uint16), INTR)


def test_latest_and_pinning():
    ring = FrameRing(3, 4, 8)
    assert ring.acquire_latest() == -1
    ring.put(_frame(1), 10, 11)
    slot = ring.acquire_latest()
    assert slot >= 0 and ring.color[slot, 0, 0, 0] == 1
    assert ring.acquire_latest(newer_than=0) == -1  # nothing newer than seq 0
    for i in range(2, 10):
        ring.put(_frame(i), 10 * i, 10 * i + 1)
        assert ring.color[slot, 0, 0, 0] == 1  # the pinned frame is untouched
    f = ring.frame(slot)
    assert f.index == 1 and f.timestamp_s == pytest.approx(0.033) and ring.t_ns[slot] == 10
    ring.release(slot)
    newest = ring.acquire_latest()
    assert ring.index[newest] == 9 and ring.seq[newest] == 8
    ring.release(newest)
    assert ring.dropped_unread == 7
    with pytest.raises(RuntimeError):
        ring.release(newest)


def test_shape_mismatch_and_small_ring_rejected():
    with pytest.raises(ValueError):
        FrameRing(2, 4, 8)
    ring = FrameRing(3, 5, 8)
    with pytest.raises(ValueError):
        ring.put(_frame(1), 0, 0)


def test_wait_newer():
    ring = FrameRing(3, 4, 8)
    assert not ring.wait_newer(-1, 0.01)
    ring.put(_frame(1), 0, 0)
    assert ring.wait_newer(-1, 0.01)
