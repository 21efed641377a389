"""The daemon's operator link over real Zenoh sessions on loopback (multicast scouting off, no mock)."""
import asyncio
import json
import time

import pytest

from hil.link.keys import VehicleKeys
from hil.link.operator_link import OperatorLink, Outcome, RejectReason
from hil.link.payloads import AnnotationReply, Box, Detection, PayloadError, encode_reply
from hil.link.session import open_listening_session, open_session
from tests.hil.link.peers import H, W, ScriptedOperator, jpeg, peers

JPEG = jpeg()
pytestmark = pytest.mark.timeout(60)


def reply(rid: str, box=(1, 2, 30, 40), operator: str = "alice") -> bytes:
    return encode_reply(AnnotationReply(rid, operator, None if box is None else Box(*box)))


def raw(rid: str, box, operator: str = "alice") -> bytes:
    return json.dumps({"version": 1, "request_id": rid, "operator": operator, "box": box}).encode()


async def until(predicate, timeout_s: float = 5.0) -> bool:
    """Poll ``predicate`` without blocking the loop (presence arrives through it)."""
    for _ in range(int(timeout_s / 0.01)):
        if predicate():
            return True
        await asyncio.sleep(0.01)
    return predicate()


async def ask(link: OperatorLink, deadline_s: float = 2.0, **kw):
    assert await link.wait_for_operator(5.0)
    return await link.request(JPEG, W, H, deadline_s, frame_stamp_s=4.0, **kw)


def test_bad_replies_are_rejected_and_the_first_valid_one_wins():
    def script(req):
        rid = req.request_id
        return [(0.00, b"\x00garbage"),
                (0.01, raw(rid, [float("nan"), 0, 10, 10])),
                (0.02, reply("0" * 32)),                       # an id never sent
                (0.03, reply(rid, (0, 0, W + 5, 10))),         # outside the 64x48 image
                (0.04, raw(rid, [5, 5, 5, 9])),                # zero area
                (0.05, reply(rid, (2, 3, 20, 30))),            # the first valid one
                (0.06, reply(rid, (4, 4, 8, 8)))]              # a duplicate

    async def main(daemon, op_session):
        seen = []
        with OperatorLink(daemon, on_reject=seen.append) as link:
            op = ScriptedOperator(op_session, "alice", script)
            result = await ask(link, detections=[Detection(Box(1, 1, 9, 9), 0.4)])
            await asyncio.sleep(0.2)
            op.join()
        assert result.outcome is Outcome.BOX and result.box == Box(2, 3, 20, 30)
        assert result.operator == "alice" and result.request_id == op.requests[0].request_id
        assert op.requests[0].detections == (Detection(Box(1, 1, 9, 9), 0.4),)
        assert [r.reason for r in seen] == [
            RejectReason.MALFORMED, RejectReason.MALFORMED, RejectReason.UNKNOWN_REQUEST,
            RejectReason.OUTSIDE_IMAGE, RejectReason.MALFORMED, RejectReason.DUPLICATE]
        assert "box[0]" in seen[1].detail and "outside" in seen[3].detail
        assert seen == link.rejections

    with peers(2) as (daemon, op_session):
        asyncio.run(main(daemon, op_session))


def test_first_valid_reply_wins_among_two_operators():
    async def main(daemon, a, b):
        with OperatorLink(daemon) as link:
            slow = ScriptedOperator(a, "slow", lambda r: [(0.3, reply(r.request_id, (1, 1, 5, 5), "slow"))])
            fast = ScriptedOperator(b, "fast", lambda r: [(0.05, reply(r.request_id, None, "fast")),
                                                          (0.1, reply(r.request_id, (1, 1, 2, 2), "fast"))])
            assert await until(lambda: link.operators_online() == {"slow", "fast"})
            result = await ask(link)
            await asyncio.sleep(0.5)
            slow.join(), fast.join()
        assert (result.outcome, result.box, result.operator) == (Outcome.NO_TARGET, None, "fast")
        assert result.answered and 0.03 < result.elapsed_s < 0.3
        assert [(r.reason, r.operator) for r in link.rejections] == [
            (RejectReason.DUPLICATE, "fast"), (RejectReason.DUPLICATE, "slow")]

    with peers(3) as sessions:
        asyncio.run(main(*sessions))


def test_a_late_reply_times_out_then_is_rejected_as_expired():
    async def main(daemon, op_session):
        with OperatorLink(daemon) as link:
            op = ScriptedOperator(op_session, "alice", lambda r: [(0.4, reply(r.request_id))])
            result = await ask(link, deadline_s=0.2)
            await asyncio.sleep(0.4)
            op.join()
        assert result.outcome is Outcome.TIMEOUT and not result.answered
        assert 0.2 <= result.elapsed_s < 0.35
        assert [r.reason for r in link.rejections] == [RejectReason.EXPIRED]
        assert link.rejections[0].request_id == result.request_id

    with peers(2) as sessions:
        asyncio.run(main(*sessions))


def request_while_blocked(script, deadline_s: float, block_s: float):
    """One request while the loop is blocked (a busy daemon) for ``block_s`` right after sending it."""
    async def main(daemon, op_session):
        with OperatorLink(daemon) as link:
            op = ScriptedOperator(op_session, "alice", script)
            assert await link.wait_for_operator(5.0)

            async def block():
                await asyncio.sleep(0.01)
                time.sleep(block_s)

            result, _ = await asyncio.gather(link.request(JPEG, W, H, deadline_s, frame_stamp_s=1.0), block())
            op.join()
        return result, link.rejections

    with peers(2) as sessions:
        return asyncio.run(main(*sessions))


@pytest.mark.parametrize("reply_at_s,outcome", [(0.1, Outcome.BOX), (1.4, Outcome.TIMEOUT)])
def test_the_arrival_time_decides_whether_a_reply_is_late_not_a_busy_loop(reply_at_s, outcome):
    """The loop is blocked past the 0.8-s deadline while the reply arrives: a reply that arrived in
    time still counts; one that arrived after the deadline is refused although the request is pending.
    (Margins of 0.6 s either side of the deadline: on a loaded 2-core machine a reply scheduled 0.1 s
    before a 0.2-s deadline arrived after it.)"""
    result, rejections = request_while_blocked(lambda r: [(reply_at_s, reply(r.request_id))], 0.8, 2.0)
    assert result.outcome is outcome
    if outcome is Outcome.TIMEOUT:
        assert [r.reason for r in rejections] == [RejectReason.EXPIRED] and "after the deadline" in rejections[0].detail
    else:
        assert rejections == []


def test_a_duplicate_queued_behind_the_first_reply_is_rejected():
    """Both replies arrive while the loop is busy, so the second is handled before request() resumes."""
    result, rejections = request_while_blocked(
        lambda r: [(0.05, reply(r.request_id, (1, 1, 9, 9))), (0.06, reply(r.request_id, (2, 2, 9, 9)))], 2.0, 0.3)
    assert result.box == Box(1, 1, 9, 9)
    assert [r.reason for r in rejections] == [RejectReason.DUPLICATE]


def test_no_operator_online_sends_no_request():
    got = []

    async def main(daemon, listener):
        sub = listener.declare_subscriber(VehicleKeys().annotation_request, got.append)
        with OperatorLink(daemon) as link:
            assert not await link.wait_for_operator(0.2)
            result = await link.request(JPEG, W, H, 1.0, frame_stamp_s=1.0)
            await asyncio.sleep(0.3)
        sub.undeclare()
        assert result.outcome is Outcome.NO_OPERATOR and result.request_id is None
        assert link.operators_online() == frozenset()

    with peers(2) as sessions:
        asyncio.run(main(*sessions))
    assert got == []


def test_an_operator_whose_session_closes_is_seen_offline():
    async def main(daemon, endpoint):
        presence = []
        with OperatorLink(daemon, on_presence=presence.append) as link:
            with open_session(connect=[endpoint]) as op_session:
                ScriptedOperator(op_session, "bob", lambda r: [])
                assert await link.wait_for_operator(5.0) and link.operators_online() == {"bob"}
            assert await until(lambda: not link.operators_online())
            assert (await link.request(JPEG, W, H, 1.0, frame_stamp_s=1.0)).outcome is Outcome.NO_OPERATOR
        assert presence == [frozenset({"bob"}), frozenset()]

    with open_listening_session() as (daemon, endpoint):
        asyncio.run(main(daemon, endpoint))


def test_close_ends_a_pending_request_and_bad_arguments_raise():
    async def main(daemon, op_session):
        link = OperatorLink(daemon)
        ScriptedOperator(op_session, "alice", lambda r: [])
        assert await link.wait_for_operator(5.0)
        with pytest.raises(PayloadError, match="jpeg"):
            await link.request(jpeg(W + 1, H), W, H, 1.0, frame_stamp_s=1.0)
        with pytest.raises(PayloadError, match="budget_s"):
            await link.request(JPEG, W, H, 0.0, frame_stamp_s=1.0)
        task = asyncio.ensure_future(link.request(JPEG, W, H, 5.0, frame_stamp_s=1.0))
        await asyncio.sleep(0.1)
        link.close()
        result = await task
        assert result.outcome is Outcome.CLOSED and result.request_id
        assert (await link.request(JPEG, W, H, 1.0, frame_stamp_s=1.0)).outcome is Outcome.CLOSED

    with peers(2) as sessions:
        asyncio.run(main(*sessions))


def test_a_failing_callback_does_not_break_the_link():
    def boom(_):
        raise RuntimeError("observer bug")

    async def main(daemon, op_session):
        with OperatorLink(daemon, on_reject=boom, on_presence=boom) as link:
            op = ScriptedOperator(op_session, "alice", lambda r: [(0.0, b"junk"), (0.02, reply(r.request_id))])
            result = await ask(link)
            op.join()
        assert result.outcome is Outcome.BOX and link.rejections[0].reason is RejectReason.MALFORMED

    with peers(2) as sessions:
        asyncio.run(main(*sessions))


def test_requests_in_parallel_get_their_own_replies():
    def script(req):
        x = 1 + int(req.frame_stamp_s)
        return [(0.05, reply(req.request_id, (x, x, x + 5, x + 5)))]

    async def main(daemon, op_session):
        with OperatorLink(daemon) as link:
            op = ScriptedOperator(op_session, "alice", script)
            assert await link.wait_for_operator(5.0)
            results = await asyncio.gather(*(link.request(JPEG, W, H, 2.0, frame_stamp_s=float(i))
                                             for i in range(5)))
            op.join()
        assert [r.box.x1 for r in results] == [1, 2, 3, 4, 5]
        assert link.rejections == []

    with peers(2) as sessions:
        asyncio.run(main(*sessions))
