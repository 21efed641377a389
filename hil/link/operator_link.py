"""The daemon's side of the operator link: who is online, and one annotation request at a time.

    with OperatorLink(session, "sitl", on_reject=print) as link:   # inside a running asyncio loop
        await link.wait_for_operator(5.0)
        result = await link.request(jpeg, 640, 360, deadline_s=3.0, frame_stamp_s=t)
        if result.outcome is Outcome.BOX: ...

Presence comes from the operators' liveliness tokens ``curiosity/{vehicle}/operator/{name}``
(names must be unique per vehicle). An operator declares its request subscriber before its token,
so an operator seen online is listening. :meth:`OperatorLink.request` sends nothing when no
operator is online; otherwise it publishes the request and returns the first valid reply for its
id that arrives before the deadline, or a timeout. Every other reply (malformed, box outside the
image or NaN, unknown id, past the deadline, a duplicate after the first) is rejected: it is kept
in :attr:`OperatorLink.rejections`, logged on the ``hil.link`` logger and passed to ``on_reject``;
nothing about a reply ever raises into the caller.

Zenoh runs its callbacks on its own threads; they only hand the raw sample to the asyncio loop
with ``loop.call_soon_threadsafe``. All state lives on the loop's thread.
"""
from __future__ import annotations

import asyncio
import collections
import enum
import logging
import uuid
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import zenoh

from hil.link.bridge import to_loop
from hil.link.keys import DEFAULT_VEHICLE, KeyNameError, VehicleKeys
from hil.link.payloads import (
    AnnotationRequest, Box, Detection, PayloadError, check_box_inside, decode_reply, encode_request,
)

log = logging.getLogger("hil.link")


class Outcome(enum.Enum):
    BOX = "box"
    NO_TARGET = "no target"
    TIMEOUT = "timeout"
    NO_OPERATOR = "no operator online"
    CLOSED = "link closed"


@dataclass(frozen=True)
class AnnotationResult:
    """What one request came to. ``elapsed_s``: wall seconds from publishing to the answer or timeout."""

    outcome: Outcome
    request_id: str | None = None
    box: Box | None = None
    operator: str | None = None
    elapsed_s: float = 0.0

    @property
    def answered(self) -> bool:
        return self.outcome in (Outcome.BOX, Outcome.NO_TARGET)


class RejectReason(enum.Enum):
    MALFORMED = "malformed"
    OUTSIDE_IMAGE = "outside the image"
    UNKNOWN_REQUEST = "unknown request"
    EXPIRED = "expired request"
    DUPLICATE = "duplicate"
    BAD_TOKEN = "bad operator token"


@dataclass(frozen=True)
class Rejection:
    reason: RejectReason
    detail: str
    request_id: str | None = None
    operator: str | None = None
    at_s: float = 0.0  # loop clock (monotonic) at arrival


@dataclass
class _Pending:
    request: AnnotationRequest
    sent_s: float
    deadline_at_s: float
    future: asyncio.Future


class OperatorLink:
    """Operator presence and annotation requests over one Zenoh session (owned by the caller).

    Construct inside a running asyncio loop; :meth:`close` (or leaving ``with``) undeclares
    everything and ends a pending request with :attr:`Outcome.CLOSED`.
    """

    def __init__(self, session: zenoh.Session, vehicle: str = DEFAULT_VEHICLE, *,
                 on_reject: Callable[[Rejection], None] | None = None,
                 on_presence: Callable[[frozenset[str]], None] | None = None,
                 history: int = 1024) -> None:
        self.keys = VehicleKeys(vehicle)
        self._loop = asyncio.get_running_loop()
        self._on_reject = on_reject
        self._on_presence = on_presence
        self._online: set[str] = set()
        self._presence_changed = asyncio.Event()
        self._pending: dict[str, _Pending] = {}
        self._finished: collections.OrderedDict[str, bool] = collections.OrderedDict()  # id -> answered
        self._history = history
        self._rejections: collections.deque[Rejection] = collections.deque(maxlen=history)
        self._closed = False
        self._publisher = session.declare_publisher(
            self.keys.annotation_request, encoding=zenoh.Encoding.APPLICATION_OCTET_STREAM,
            congestion_control=zenoh.CongestionControl.BLOCK)
        self._replies = session.declare_subscriber(
            self.keys.annotation_reply, self._threadsafe(self._handle_reply))
        self._presence = session.liveliness().declare_subscriber(
            self.keys.operators, self._threadsafe(self._handle_presence), history=True)

    def __enter__(self) -> OperatorLink:
        return self

    def __exit__(self, *_exc) -> None:
        self.close()

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        for entity in (self._presence, self._replies, self._publisher):
            entity.undeclare()
        for pending in self._pending.values():
            if not pending.future.done():
                pending.future.set_result(AnnotationResult(Outcome.CLOSED, pending.request.request_id))

    # --- presence -------------------------------------------------------------------------------

    def operators_online(self) -> frozenset[str]:
        """Names of the operators whose liveliness token is alive now."""
        return frozenset(self._online)

    async def wait_for_operator(self, timeout_s: float) -> bool:
        """True as soon as an operator is online; False if none came within ``timeout_s``."""
        end_s = self._loop.time() + timeout_s
        while not self._online and not self._closed:
            self._presence_changed.clear()
            remaining_s = end_s - self._loop.time()
            if remaining_s <= 0:
                return False
            try:
                await asyncio.wait_for(self._presence_changed.wait(), remaining_s)
            except asyncio.TimeoutError:
                return bool(self._online)
        return bool(self._online)

    def _handle_presence(self, sample: zenoh.Sample, _arrived_s: float) -> None:
        try:
            name = self.keys.operator_name(sample.key_expr)
        except KeyNameError as exc:
            self._reject(RejectReason.BAD_TOKEN, str(exc), None, None, _arrived_s)
            return
        if sample.kind == zenoh.SampleKind.PUT:
            self._online.add(name)
        else:
            self._online.discard(name)
        log.info("operators online: %s", sorted(self._online) or "none")
        self._presence_changed.set()
        if self._on_presence is not None:
            self._call(self._on_presence, self.operators_online())

    # --- requests -------------------------------------------------------------------------------

    async def request(self, frame_jpeg: bytes, width_px: int, height_px: int, deadline_s: float, *,
                      frame_stamp_s: float, deadline_vehicle_s: float | None = None,
                      detections: Iterable[Detection] = ()) -> AnnotationResult:
        """Ask the operators for the subject's box in one frame; wait at most ``deadline_s`` wall seconds.

        ``frame_stamp_s`` is the frame's vehicle-clock stamp (the auto operator matches truth by
        it); ``deadline_vehicle_s`` defaults to ``frame_stamp_s + deadline_s``. Bad arguments
        (a JPEG whose size is not ``width_px`` x ``height_px``, a non-positive deadline) raise
        :class:`PayloadError`; nothing an operator sends does.
        """
        if self._closed:
            return AnnotationResult(Outcome.CLOSED)
        if not self._online:
            return AnnotationResult(Outcome.NO_OPERATOR)
        stamp_s = float(frame_stamp_s)
        request = AnnotationRequest(
            request_id=uuid.uuid4().hex, vehicle=self.keys.vehicle, frame_stamp_s=stamp_s,
            deadline_vehicle_s=float(stamp_s + deadline_s if deadline_vehicle_s is None else deadline_vehicle_s),
            budget_s=float(deadline_s), width_px=int(width_px), height_px=int(height_px),
            jpeg=bytes(frame_jpeg), detections=tuple(detections))
        payload = encode_request(request)
        sent_s = self._loop.time()
        pending = _Pending(request, sent_s, sent_s + request.budget_s, self._loop.create_future())
        self._pending[request.request_id] = pending
        try:
            self._publisher.put(payload)
            await asyncio.wait({pending.future}, timeout=request.budget_s)
        finally:
            del self._pending[request.request_id]
            answered = pending.future.done() and pending.future.result().answered
            if not pending.future.done():
                pending.future.cancel()
            self._remember(request.request_id, answered)
        if pending.future.cancelled():
            return AnnotationResult(Outcome.TIMEOUT, request.request_id,
                                    elapsed_s=self._loop.time() - sent_s)
        return pending.future.result()

    def _remember(self, request_id: str, answered: bool) -> None:
        self._finished[request_id] = answered
        while len(self._finished) > self._history:
            self._finished.popitem(last=False)

    def _handle_reply(self, sample: zenoh.Sample, arrived_s: float) -> None:
        try:
            reply = decode_reply(sample.payload.to_bytes())
        except PayloadError as exc:
            self._reject(RejectReason.MALFORMED, str(exc), None, None, arrived_s)
            return
        rid, operator = reply.request_id, reply.operator
        pending = self._pending.get(rid)
        if pending is None:
            answered = self._finished.get(rid)
            if answered is None:
                self._reject(RejectReason.UNKNOWN_REQUEST, "no request with this id was sent", rid, operator, arrived_s)
            elif answered:
                self._reject(RejectReason.DUPLICATE, "the request was already answered", rid, operator, arrived_s)
            else:
                self._reject(RejectReason.EXPIRED, "the request had already timed out", rid, operator, arrived_s)
            return
        if pending.future.done():
            self._reject(RejectReason.DUPLICATE, "the request was already answered", rid, operator, arrived_s)
            return
        if arrived_s > pending.deadline_at_s:
            self._reject(RejectReason.EXPIRED, f"arrived {arrived_s - pending.deadline_at_s:.3f} s after "
                         "the deadline", rid, operator, arrived_s)
            return
        if reply.box is not None:
            try:
                check_box_inside(reply.box, pending.request.width_px, pending.request.height_px)
            except PayloadError as exc:
                self._reject(RejectReason.OUTSIDE_IMAGE, str(exc), rid, operator, arrived_s)
                return
        outcome = Outcome.NO_TARGET if reply.box is None else Outcome.BOX
        pending.future.set_result(AnnotationResult(outcome, rid, reply.box, operator, arrived_s - pending.sent_s))

    # --- plumbing -------------------------------------------------------------------------------

    @property
    def rejections(self) -> list[Rejection]:
        """The most recent rejections, oldest first."""
        return list(self._rejections)

    def _reject(self, reason: RejectReason, detail: str, request_id: str | None,
                operator: str | None, at_s: float) -> None:
        rejection = Rejection(reason, detail, request_id, operator, at_s)
        self._rejections.append(rejection)
        log.warning("operator reply rejected (%s): %s [request %s, operator %s]",
                    reason.value, detail, request_id, operator)
        if self._on_reject is not None:
            self._call(self._on_reject, rejection)

    @staticmethod
    def _call(callback: Callable, arg: object) -> None:
        try:
            callback(arg)
        except Exception:  # a faulty observer must not break the link
            log.exception("operator link callback %r failed", callback)

    def _threadsafe(self, handler: Callable[[zenoh.Sample, float], None]) -> Callable[[zenoh.Sample], None]:
        """A Zenoh callback that stamps the arrival and runs ``handler`` on the loop's thread."""
        return to_loop(self._loop, handler, lambda: self._closed)
