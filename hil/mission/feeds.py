"""What the daemon hears from the vehicle side of Zenoh: the newest camera frame, and SITL truth.

Zenoh runs subscriber callbacks on its own threads. These classes only hand each sample to the
asyncio loop (``call_soon_threadsafe``); every piece of state lives on the loop's thread.

* :class:`FrameFeed` keeps **the newest frame only**: a frame that arrives before the last one was
  used replaces it and counts as dropped (DESIGN §4: stale frames are never queued). A payload
  that does not decode is counted, logged and ignored.
* :class:`TruthFeed` keeps the recent ``sim/truth`` boxes by frame stamp (SITL only), so the log
  can draw the ground truth over the frames the daemon decided on.
"""
from __future__ import annotations

import asyncio
import collections
import logging
from collections.abc import Callable

import zenoh

from hil.link.frame import CameraFrame, decode_frame
from hil.link.payloads import PayloadError, SimTruth, decode_truth

log = logging.getLogger("hil.mission")


class FrameFeed:
    """The newest ``camera/frame``; ``await feed.next(after_seq, timeout_s)`` waits for a newer one."""

    def __init__(self, session: zenoh.Session, key: str, on_frame: Callable[[CameraFrame], None] | None = None):
        self._loop = asyncio.get_running_loop()
        self._on_frame = on_frame
        self._newest: CameraFrame | None = None
        self._newest_used = True
        self._arrived = asyncio.Event()
        self.received = 0
        """Frames decoded."""
        self.used = 0
        """Frames handed to the mission (a decision or a tracker update)."""
        self.dropped = 0
        """Frames replaced by a newer one before anything used them."""
        self.bad = 0
        """Payloads that did not decode."""
        self.last_arrival_wall_s: float | None = None
        """Loop time the newest frame arrived."""
        self.taken_arrival_wall_s: float | None = None
        """Loop time the frame last handed out by :meth:`take` / :meth:`next` arrived."""
        self._sub = session.declare_subscriber(key, self._callback)

    def _callback(self, sample: zenoh.Sample) -> None:
        data = bytes(sample.payload.to_bytes())
        self._loop.call_soon_threadsafe(self._arrive, data)

    def _arrive(self, data: bytes) -> None:
        try:
            frame = decode_frame(data)
        except PayloadError as exc:
            self.bad += 1
            log.warning("camera frame rejected: %s", exc)
            return
        if self._newest is not None and frame.seq <= self._newest.seq and frame.stamp_s <= self._newest.stamp_s:
            return                     # a late duplicate; keep the newer one we hold
        if not self._newest_used:
            self.dropped += 1
        self.received += 1
        self._newest, self._newest_used = frame, False
        self.last_arrival_wall_s = self._loop.time()
        self._arrived.set()
        if self._on_frame is not None:
            self._on_frame(frame)

    @property
    def newest(self) -> CameraFrame | None:
        return self._newest

    def take(self) -> CameraFrame | None:
        """The newest frame, marked used (None before the first)."""
        if self._newest is not None and not self._newest_used:
            self._newest_used = True
            self.used += 1
            self.taken_arrival_wall_s = self.last_arrival_wall_s
        return self._newest

    async def next(self, after_seq: int | None, timeout_s: float) -> CameraFrame | None:
        """The newest frame newer than ``after_seq`` (any frame if None), marked used; None on timeout."""
        end = self._loop.time() + timeout_s
        while self._newest is None or (after_seq is not None and self._newest.seq <= after_seq):
            self._arrived.clear()
            remaining = end - self._loop.time()
            if remaining <= 0:
                return None
            try:
                await asyncio.wait_for(self._arrived.wait(), remaining)
            except asyncio.TimeoutError:
                return None
        return self.take()

    @property
    def dropped_share(self) -> float:
        return self.dropped / self.received if self.received else 0.0

    def close(self) -> None:
        self._sub.undeclare()


class TruthFeed:
    """Recent ``sim/truth`` messages by frame stamp (SITL only)."""

    def __init__(self, session: zenoh.Session, key: str, keep: int = 256):
        self._loop = asyncio.get_running_loop()
        self._by_stamp: collections.OrderedDict[float, SimTruth] = collections.OrderedDict()
        self._keep = keep
        self.bad = 0
        self._sub = session.declare_subscriber(
            key, lambda s: self._loop.call_soon_threadsafe(self._arrive, bytes(s.payload.to_bytes())))

    def _arrive(self, data: bytes) -> None:
        try:
            truth = decode_truth(data)
        except PayloadError as exc:
            self.bad += 1
            log.warning("sim/truth rejected: %s", exc)
            return
        self._by_stamp[truth.frame_stamp_s] = truth
        while len(self._by_stamp) > self._keep:
            self._by_stamp.popitem(last=False)

    def get(self, stamp_s: float, tolerance_s: float = 1e-3) -> SimTruth | None:
        truth = self._by_stamp.get(stamp_s)
        if truth is not None:
            return truth
        for s, t in reversed(self._by_stamp.items()):
            if abs(s - stamp_s) <= tolerance_s:
                return t
        return None

    def close(self) -> None:
        self._sub.undeclare()


class ClockRate:
    """Vehicle seconds per wall second, measured (the SITL speed factor, 1 on a real drone)."""

    def __init__(self, min_span_wall_s: float = 1.0) -> None:
        self._first: tuple[float, float] | None = None
        self._last: tuple[float, float] | None = None
        self._min_span = min_span_wall_s

    def sample(self, wall_s: float, vehicle_s: float) -> None:
        if self._first is None:
            self._first = (wall_s, vehicle_s)
        self._last = (wall_s, vehicle_s)

    @property
    def rate(self) -> float:
        if self._first is None or self._last is None or self._last[0] - self._first[0] < self._min_span:
            return 1.0
        return max((self._last[1] - self._first[1]) / (self._last[0] - self._first[0]), 1e-3)
