"""Preallocated ring of RGB-D frames shared by the camera thread, the loop and the detector.

The writer copies each camera frame into a free slot (never the newest one and never one a
reader has pinned) and publishes it; readers ``acquire_latest()`` the newest slot, work on
its arrays in place (no copy) and ``release()`` it. With ``capacity >= readers + 2`` the
writer always finds a free slot. Times are loop-clock nanoseconds.
"""

from __future__ import annotations

import threading

import numpy as np

from rt.camera.base import Frame, Intrinsics


class FrameRing:
    def __init__(self, capacity: int, height: int, width: int) -> None:
        if capacity < 3:
            raise ValueError(f"a frame ring needs >= 3 slots, got {capacity}")
        self.capacity = int(capacity)
        self.height = int(height)
        self.width = int(width)
        self.color = np.zeros((capacity, height, width, 3), dtype=np.uint8)
        self.depth = np.zeros((capacity, height, width), dtype=np.uint16)
        self.index = np.full(capacity, -1, dtype=np.int64)  # camera frame index
        self.t_ns = np.zeros(capacity, dtype=np.int64)  # capture time, loop clock
        self.stamp_s = np.zeros(capacity, dtype=np.float64)  # the source's own timestamp_s
        self.arrival_ns = np.zeros(capacity, dtype=np.int64)  # when it entered the ring
        self.seq = np.full(capacity, -1, dtype=np.int64)  # publish sequence number
        # head orientation at the frame's capture time (camera -> tracking frame,
        # rt.perception.head_motion), rot_ok False where the source gave none (no IMU)
        self.rot = np.zeros((capacity, 3, 3), dtype=np.float64)
        self.rot_ok = np.zeros(capacity, dtype=bool)
        self.intrinsics: Intrinsics | None = None
        self._pins = np.zeros(capacity, dtype=np.int64)
        self._latest = -1
        self._next = 0
        self._published = 0
        self._latest_taken = True
        self._cond = threading.Condition()
        self.dropped_unread = 0  # frames overwritten before any reader took them

    @property
    def published(self) -> int:
        return self._published

    def _free_slot(self) -> int:
        for _ in range(self.capacity):
            slot = self._next
            self._next = (self._next + 1) % self.capacity
            if slot != self._latest and self._pins[slot] == 0:
                return slot
        raise RuntimeError("frame ring: no free slot (too many readers hold frames)")

    def put(self, frame: Frame, t_ns: int, arrival_ns: int, rot: np.ndarray | None = None) -> int:
        """Copy ``frame`` into a free slot and publish it; returns its sequence number.
        ``rot``: the head orientation at its capture time (None: unknown)."""
        if frame.color.shape != (self.height, self.width, 3) or frame.depth.shape != (self.height, self.width):
            raise ValueError(
                f"frame of shape colour {frame.color.shape} depth {frame.depth.shape} does not fit "
                f"the ring ({self.height}x{self.width})"
            )
        with self._cond:
            slot = self._free_slot()
            self._pins[slot] += 1  # held by the writer while copying
        np.copyto(self.color[slot], frame.color)
        np.copyto(self.depth[slot], frame.depth)
        if rot is not None:
            self.rot[slot] = rot
        self.rot_ok[slot] = rot is not None
        with self._cond:
            self._pins[slot] -= 1
            self.index[slot] = frame.index
            self.t_ns[slot] = t_ns
            self.arrival_ns[slot] = arrival_ns
            self.stamp_s[slot] = frame.timestamp_s
            self.intrinsics = frame.intrinsics
            seq = self._published
            self.seq[slot] = seq
            self._published += 1
            if not self._latest_taken:
                self.dropped_unread += 1
            self._latest = slot
            self._latest_taken = False
            self._cond.notify_all()
        return seq

    def acquire_latest(self, newer_than: int = -1) -> int:
        """Pin and return the newest slot if its seq > ``newer_than``, else -1."""
        with self._cond:
            slot = self._latest
            if slot < 0 or self.seq[slot] <= newer_than:
                return -1
            self._pins[slot] += 1
            self._latest_taken = True
            return slot

    def wait_newer(self, newer_than: int, timeout_s: float) -> bool:
        """Block until a frame with seq > ``newer_than`` is published (not for budgeted stages)."""
        with self._cond:
            return self._cond.wait_for(lambda: self._published - 1 > newer_than, timeout_s)

    def release(self, slot: int) -> None:
        with self._cond:
            if self._pins[slot] <= 0:
                raise RuntimeError(f"frame ring: slot {slot} released but not held")
            self._pins[slot] -= 1

    def frame(self, slot: int) -> Frame:
        """A ``Frame`` viewing a pinned slot (valid until ``release``); ``timestamp_s`` is the
        source's own timestamp, ``host_time_s`` the ring arrival time (loop clock)."""
        assert self.intrinsics is not None
        return Frame(
            index=int(self.index[slot]),
            timestamp_s=float(self.stamp_s[slot]),
            color=self.color[slot],
            depth=self.depth[slot],
            intrinsics=self.intrinsics,
            host_time_s=self.arrival_ns[slot] * 1e-9,
        )
