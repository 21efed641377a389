"""hil.mission.feeds on two real Zenoh peers on loopback: the newest frame only, never a queue."""
import asyncio

from hil.link.frame import CameraFrame, encode_frame
from hil.link.keys import VehicleKeys
from hil.mission.feeds import ClockRate, FrameFeed
from tests.hil.link.peers import jpeg, peers

KEYS = VehicleKeys("sitl")


def frame(seq: int, stamp_s: float) -> bytes:
    return encode_frame(CameraFrame(seq, stamp_s, (0.0, 50.0, 35.0), (1.0, 0.0, 0.0, 0.0), 64, 48, jpeg()))


async def until(predicate, timeout_s=5.0):
    end = asyncio.get_running_loop().time() + timeout_s
    while not predicate():
        if asyncio.get_running_loop().time() > end:
            return False
        await asyncio.sleep(0.01)
    return True


def test_only_the_newest_frame_is_kept_and_the_others_count_as_dropped():
    async def main(daemon, camera):
        seen = []
        feed = FrameFeed(daemon, KEYS.camera_frame, on_frame=lambda f: seen.append(f.seq))
        pub = camera.declare_publisher(KEYS.camera_frame)
        await asyncio.sleep(0.3)
        assert await feed.next(None, 0.2) is None            # nothing yet: a timeout, not an error
        for seq in range(5):
            pub.put(frame(seq, 0.1 * seq))
        pub.put(b"CFRM garbage")                             # counted as bad, ignored
        assert await until(lambda: feed.received == 5 and feed.bad == 1)
        got = await feed.next(None, 1.0)
        assert got.seq == 4 and feed.dropped == 4 and feed.used == 1
        assert seen == [0, 1, 2, 3, 4]                       # every frame is logged, only the newest used
        assert await feed.next(4, 0.2) is None               # nothing newer than the one used
        pub.put(frame(3, 0.3))                               # an old frame arriving late is ignored
        pub.put(frame(5, 0.5))
        got = await feed.next(4, 2.0)
        assert got.seq == 5 and feed.dropped == 4 and feed.received == 6
        assert feed.dropped_share == 4 / 6
        feed.close()

    with peers(2) as (daemon, camera):
        asyncio.run(main(daemon, camera))


def test_the_clock_rate_is_measured_once_a_second_has_passed():
    rate = ClockRate()
    assert rate.rate == 1.0
    rate.sample(100.0, 7.0)
    rate.sample(100.5, 8.5)
    assert rate.rate == 1.0                                  # less than a wall second: not yet known
    rate.sample(102.0, 13.0)
    assert rate.rate == 3.0
