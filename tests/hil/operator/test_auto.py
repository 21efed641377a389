"""The automatic operator answers from sim/truth after the click time, over real Zenoh sessions."""
import asyncio
import random
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hil.link.keys import VehicleKeys
from hil.link.operator_link import OperatorLink, Outcome
from hil.link.payloads import Box, SimTruth, encode_truth
from hil.operator.auto import AutoOperator, AutoOperatorConfig, noisy_box
from tests.hil.link.peers import H, W, jpeg, peers, wait_until

JPEG = jpeg()
KEYS = VehicleKeys()
pytestmark = pytest.mark.timeout(60)


def publish_truths(camera, truths, op: AutoOperator) -> None:
    """Publish ``truths`` again every 50 ms until ``op`` holds the last ones: the camera and the
    operator reach each other only once gossip has joined them (both connect to the daemon), and
    what is put before that is lost, as a live 10-Hz camera stream can afford."""
    kept = truths[-op.config.truth_frames:]
    with camera.declare_publisher(KEYS.sim_truth) as pub:
        for _ in range(100):
            for truth in truths:
                pub.put(encode_truth(truth))
            if wait_until(lambda: all(op.truth_for(t.frame_stamp_s) for t in kept), 0.05):
                return
    raise AssertionError("the auto operator never received sim/truth")


def run_link(daemon, ask, **link_kw):
    async def main():
        with OperatorLink(daemon, **link_kw) as link:
            assert await link.wait_for_operator(5.0)
            return await ask(link), link
    return asyncio.run(main())


def test_answers_with_the_truth_of_the_frame_asked_about():
    truths = [SimTruth(1.0, W, H, Box(1, 2, 10, 20)), SimTruth(1.1, W, H, Box(5, 6, 30, 40)),
              SimTruth(1.2, W, H, None)]

    async def ask(link):
        return [await link.request(JPEG, W, H, 2.0, frame_stamp_s=s) for s in (1.1, 1.2, 1.0 + 2e-4)]

    with peers(3) as (daemon, op_session, camera):
        with AutoOperator(op_session, AutoOperatorConfig(click_s=0.9, speed=9.0)) as op:
            publish_truths(camera, truths, op)
            results, link = run_link(daemon, ask)
    assert [(r.outcome, r.box) for r in results] == [
        (Outcome.BOX, Box(5, 6, 30, 40)), (Outcome.NO_TARGET, None), (Outcome.BOX, Box(1, 2, 10, 20))]
    assert all(r.operator == "auto" for r in results)
    assert all(0.1 <= r.elapsed_s < 0.3 for r in results)   # click 0.9 s at speed 9
    assert (op.stats.requests, op.stats.boxes, op.stats.no_target) == (3, 2, 1) and link.rejections == []


def test_noise_keeps_the_box_inside_the_image():
    truth = SimTruth(2.0, W, H, Box(0, 0, W, H))

    async def ask(link):
        return [await link.request(JPEG, W, H, 2.0, frame_stamp_s=2.0) for _ in range(3)]

    with peers(3) as (daemon, op_session, camera):
        with AutoOperator(op_session, AutoOperatorConfig(click_s=0.0, noise_px=4.0, seed=3)) as op:
            publish_truths(camera, [truth], op)
            results, _ = run_link(daemon, ask)
    boxes = [r.box for r in results]
    assert len(set(boxes)) == 3 and all(b != truth.box for b in boxes)
    assert all(0 <= b.x1 < b.x2 <= W and 0 <= b.y1 < b.y2 <= H for b in boxes)


def test_no_truth_or_an_expired_budget_is_not_answered():
    async def ask(link):
        no_truth = await link.request(JPEG, W, H, 0.3, frame_stamp_s=9.0)
        expired = await link.request(JPEG, W, H, 0.1, frame_stamp_s=1.0)
        await asyncio.sleep(0.3)
        return no_truth, expired

    with peers(3) as (daemon, op_session, camera):
        with AutoOperator(op_session, AutoOperatorConfig(click_s=0.25)) as op:
            publish_truths(camera, [SimTruth(1.0, W, H, Box(1, 1, 5, 5))], op)
            (no_truth, expired), link = run_link(daemon, ask)
    assert no_truth.outcome is Outcome.TIMEOUT and expired.outcome is Outcome.TIMEOUT
    assert (op.stats.no_truth, op.stats.expired, op.stats.boxes) == (1, 1, 0) and link.rejections == []


def test_bad_requests_and_truths_are_counted_not_fatal():
    with peers(2) as (op_session, other):
        with AutoOperator(op_session, AutoOperatorConfig(click_s=0.0)) as op:
            kinds = lambda: {r.split(":")[0] for r in op.stats.rejected}  # noqa: E731
            for _ in range(100):  # until the operator's subscriptions have reached this peer
                other.put(KEYS.annotation_request, b"CREQ junk")
                other.put(KEYS.sim_truth, b'{"version": 1}')
                if wait_until(lambda: len(kinds()) == 2, 0.05):
                    break
            publish_truths(other, [SimTruth(1.0, W, H, None)], op)
    assert kinds() == {"annotation/request", "sim/truth"}
    assert op.stats.requests == 0


def test_closing_takes_the_operator_offline():
    async def main(daemon, op_session):
        with OperatorLink(daemon) as link:
            op = AutoOperator(op_session, AutoOperatorConfig(name="op-2"))
            assert await link.wait_for_operator(5.0) and link.operators_online() == {"op-2"}
            op.close()
            for _ in range(500):
                if not link.operators_online():
                    break
                await asyncio.sleep(0.01)
            return link.operators_online()

    with peers(2) as sessions:
        assert asyncio.run(main(*sessions)) == frozenset()


def test_truth_memory_is_bounded_and_matched_by_nearest_stamp():
    with peers(2) as (op_session, camera):
        with AutoOperator(op_session, AutoOperatorConfig(truth_frames=3, stamp_tolerance_s=0.01)) as op:
            publish_truths(camera, [SimTruth(t, W, H, Box(0, 0, 1 + t, 1)) for t in (1.0, 2.0, 3.0, 4.0)], op)
            assert op.truth_for(1.0) is None
            assert op.truth_for(2.005).frame_stamp_s == 2.0 and op.truth_for(3.995).frame_stamp_s == 4.0
            assert op.truth_for(2.5) is None


@settings(max_examples=200, deadline=None)
@given(st.floats(0, 200), st.floats(0, 200), st.floats(0.01, 100), st.floats(0.01, 100), st.floats(0, 50),
       st.integers(1, 300), st.integers(1, 300), st.integers(0, 1000))
def test_noisy_box_stays_inside_with_positive_area(x, y, bw, bh, noise, w, h, seed):
    box = Box(min(x, w - 0.01), min(y, h - 0.01), 0.0, 0.0)
    box = Box(box.x1, box.y1, min(box.x1 + bw, w), min(box.y1 + bh, h))
    out = noisy_box(box, noise, w, h, random.Random(seed))
    assert 0 <= out.x1 < out.x2 <= w and 0 <= out.y1 < out.y2 <= h


@pytest.mark.parametrize("kw", [dict(click_s=-1), dict(speed=0), dict(noise_px=float("nan")),
                                dict(name="a/b"), dict(vehicle="*"), dict(truth_frames=0)])
def test_bad_config_is_refused(kw):
    with pytest.raises(ValueError):
        AutoOperatorConfig(**kw)
