"""The SITL harness with real parts: a SitlVehicle on its clock, the camera thread, two real Zenoh
peer sessions on loopback (multicast scouting off). The test's session subscribes to the frames
and the truth and queries the disk views, as the daemon does."""
import math
import threading
import time

import numpy as np
import pytest

from flight.geometry import DEFAULT_DISK, grid_to_enu
from hil.link.frame import decode_frame
from hil.link.keys import VehicleKeys
from hil.link.payloads import decode_truth
from hil.link.session import free_endpoint, open_session
from hil.link.views import decode_views
from hil.sim.camera import decode_jpeg
from hil.sim.harness import HarnessConfig, SitlHarness
from hil.sim.placement import default_disk_origin
from perception.frames import FrameGeometry
from tests.flight.sitl.helpers import make_vehicle
from tests.hil.link.peers import wait_until

SEED = 10_001          # a validation seed
SPEED = 2.0            # sim seconds per wall second: the camera runs at min(10, 8 / 2) = 4 Hz of sim time
KEYS = VehicleKeys("cam-test")


class Collector:
    def __init__(self, session):
        self.frames, self.truths, self.lock = [], [], threading.Lock()
        self._subs = [session.declare_subscriber(KEYS.camera_frame, self._on_frame),
                      session.declare_subscriber(KEYS.sim_truth, self._on_truth)]

    def _on_frame(self, sample):
        frame = decode_frame(bytes(sample.payload.to_bytes()))
        with self.lock:
            self.frames.append((time.monotonic(), frame))

    def _on_truth(self, sample):
        with self.lock:
            self.truths.append(decode_truth(bytes(sample.payload.to_bytes())))

    def close(self):
        for sub in self._subs:
            sub.undeclare()


def on_a_roof(vehicle) -> tuple[float, float, float]:
    """A disk origin that puts the vehicle, at rest on the ground at home, on grid point (5, 0):
    r_max due south (the default) and the disk's height below home (home is a 30 m roof)."""
    lat, lon, alt = default_disk_origin(*vehicle.home)
    return lat, lon, alt - DEFAULT_DISK.h_m


@pytest.fixture(scope="module")
def run():
    endpoint = free_endpoint()
    vehicle = make_vehicle(speed=SPEED)
    harness = SitlHarness(HarnessConfig(scene_seed=SEED, vehicle=KEYS.vehicle, listen=(endpoint,),
                                        disk_origin=on_a_roof(vehicle)), vehicle)
    harness.start()
    try:
        with open_session(connect=[endpoint]) as client:
            collector = Collector(client)
            assert wait_until(lambda: len(collector.frames) >= 16, timeout_s=20.0), "too few frames"
            replies = list(client.get(KEYS.sim_views, timeout=10.0))
            collector.close()
            yield harness, collector, replies
    finally:
        harness.stop()


def test_frames_arrive_on_the_vehicle_clock_at_the_camera_rate(run):
    harness, collector, _ = run
    with collector.lock:
        frames = [f for _, f in collector.frames]
        arrivals = [t for t, _ in collector.frames]
    period_s = 1.0 / harness.stats.sim_rate_hz
    assert harness.stats.sim_rate_hz == pytest.approx(4.0)
    seqs, stamps = np.array([f.seq for f in frames]), np.array([f.stamp_s for f in frames])
    assert np.all(np.diff(seqs) > 0) and np.all(np.diff(stamps) > 0)
    # frame n is taken when tick n falls due on the vehicle clock: its stamp is no earlier, and
    # (the clock reads 4 ms steps, the camera polls) not much later
    late = stamps - seqs * period_s
    assert late.min() >= -1e-9 and np.median(late) < 0.1 * period_s + 0.02 and late.max() < period_s
    # about the configured rate in sim time: few ticks skipped
    assert len(frames) >= 0.75 * (seqs[-1] - seqs[0] + 1)
    rate = (len(frames) - 1) / (stamps[-1] - stamps[0])
    assert 0.75 * harness.stats.sim_rate_hz <= rate <= 1.05 * harness.stats.sim_rate_hz
    assert (len(arrivals) - 1) / (arrivals[-1] - arrivals[0]) <= 1.2 * harness.cfg.camera.max_wall_hz
    f = frames[-1]
    assert (f.width_px, f.height_px) == (748, 420) and f.jpeg[:2] == b"\xff\xd8"
    assert math.isclose(sum(q * q for q in f.orientation_wxyz), 1.0, abs_tol=1e-9)


def test_every_frame_has_its_truth_inside_the_image(run):
    _, collector, _ = run
    with collector.lock:
        frames = [f for _, f in collector.frames]
        truths = {t.frame_stamp_s: t for t in collector.truths}
    assert all(f.stamp_s in truths for f in frames[1:])            # truth goes out just before its frame
    for f in frames[1:]:
        t = truths[f.stamp_s]
        assert (t.width_px, t.height_px) == (748, 420) and t.box is not None
        assert 0 <= t.box.x1 < t.box.x2 <= 748 and 0 <= t.box.y1 < t.box.y2 <= 420
        assert np.allclose(f.position_enu_m, grid_to_enu(DEFAULT_DISK, 5, 0), atol=0.05)   # at rest on the roof


def test_a_frame_at_a_grid_point_is_the_views_answer_for_it(run):
    """The key check, end to end: what the daemon receives at grid point (5, 0), brought down to
    the trainee's view, is the environment's direct view of (5, 0), and so is its truth box."""
    _, collector, replies = run
    views = decode_views(bytes(replies[0].ok.payload.to_bytes()))
    with collector.lock:
        frame = collector.frames[-1][1]
        truth = next(t for t in collector.truths if t.frame_stamp_s == frame.stamp_s)
    g = FrameGeometry(frame.width_px, frame.height_px)
    view = g.view(decode_jpeg(frame.jpeg))
    assert np.abs(view.astype(int) - views.rgb[5, 0]).mean() < 3.0            # JPEG noise, nothing more
    assert views.visible[5, 0] and np.abs(g.box_to_view(truth.box) - views.box[5, 0]).max() <= 1.0


def test_the_views_query_answers_the_scenes_disk_views(run):
    _, _, replies = run
    assert len(replies) == 1 and replies[0].ok is not None
    views = decode_views(bytes(replies[0].ok.payload.to_bytes()))
    assert views.scene_seed == SEED and views.grid == (6, 30) and views.size_px == 84
    assert views.rgb.shape == (6, 30, 84, 84, 3) and views.box.shape == (6, 30, 4) and views.visible.shape == (6, 30)
    assert views.visible.sum() > 150 and views.rgb.std() > 10


def test_stop_ends_the_camera_the_session_and_the_vehicle():
    endpoint = free_endpoint()
    vehicle = make_vehicle(speed=1.0)
    harness = SitlHarness(HarnessConfig(scene_seed=SEED, listen=(endpoint,)), vehicle)
    with harness:
        assert harness.running and wait_until(lambda: harness.stats.frames >= 2, timeout_s=10.0)
    assert not harness.running and not harness._thread.is_alive()
    assert vehicle._thread is not None and not vehicle._thread.is_alive()
    harness.stop()                                               # idempotent
    with pytest.raises(ValueError, match="listen or connect"):
        HarnessConfig(scene_seed=SEED)
    with pytest.raises(ValueError, match="scene_seed"):
        HarnessConfig(scene_seed=-1, listen=(endpoint,))
    with pytest.raises(ValueError, match="vehicle"):
        HarnessConfig(scene_seed=SEED, vehicle="a/b", listen=(endpoint,))
