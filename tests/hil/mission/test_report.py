"""hil.mission.report: the daemon's status, the detections it shows and its link-loss test, on
plain values (the stepper, vehicle and disk are stand-ins holding the few fields these read; the
daemon's own runs with the real parts are in tests/e2e)."""
import math
from types import SimpleNamespace as NS

import numpy as np

from flight.geometry import DEFAULT_DISK as DISK
from flight.timing import REQUEST, STAY
from flight.vehicle import ArrivalTimeout, CommandFailed, TelemetryLost
from hil.link.status import decode_status, encode_status
from hil.mission.report import MAX_DETECTIONS_SHOWN, detections_px, frame_detections, link_lost, mission_status
from perception.frames import FrameGeometry


def test_link_lost_tells_a_lost_link_from_a_refusal():
    assert link_lost(TelemetryLost("no telemetry"), 0.1, 2.0)
    for name in ("TIMEOUT", "NO_SYSTEM", "CONNECTION_ERROR"):
        assert link_lost(CommandFailed("goto", NS(name=name)), 0.1, 2.0), name
    assert not link_lost(CommandFailed("arm", NS(name="DENIED")), 0.1, 2.0)
    assert not link_lost(ArrivalTimeout("slow"), 0.1, 2.0)
    # any error while telemetry is older than the stale limit is a lost link
    assert link_lost(CommandFailed("arm", NS(name="DENIED")), 2.5, 2.0)
    assert link_lost(ArrivalTimeout("slow"), 2.5, 2.0)
    assert not link_lost(ArrivalTimeout("slow"), 2.0, 2.0)


def _stepper(ap=0.42, p0=0.30, steps=7, clicks=2, t=31.5):
    return NS(ap=ap, p0=p0, steps=steps, clicks=clicks, t_elapsed_s=t)


def _vehicle(in_air=True, cell=(3, 11), armed=True, mode="OFFBOARD"):
    return NS(flight_mode=NS(name=mode), in_air=in_air, armed=armed, frame=object(), grid_position=lambda: cell)


def _status(phase="flying", stepper=None, vehicle=None, last=NS(orbit=5, angle=2, action=REQUEST)):
    st = mission_status(vehicle_name="drone1", phase=phase, text="step 7", stepper=stepper or _stepper(),
                        vehicle=vehicle, disk=DISK, last_step=last, mission_s=300.0,
                        operators=frozenset({"zoe", "ann"}))
    assert decode_status(encode_status(st)) == st     # what the page gets is a valid status
    return st


def test_status_shows_the_mission_as_it_is():
    st = _status(vehicle=_vehicle())
    assert (st.phase, st.text, st.flight_mode, st.armed) == ("flying", "step 7", "OFFBOARD", True)
    assert (st.step, st.clicks, st.t_elapsed_s, st.mission_s) == (7, 2, 31.5, 300.0)
    assert (st.ap, st.p0, st.action) == (0.42, 0.30, "request")
    assert (st.orbit, st.angle) == (3, 11)          # in the air: where it is now, not the last step's
    assert (st.n_orbits, st.n_angles) == (DISK.n_orbits, DISK.n_angles)
    assert st.operators == ("ann", "zoe")


def test_status_on_the_ground_and_before_anything():
    st = _status(vehicle=_vehicle(in_air=False), last=NS(orbit=5, angle=2, action=STAY))
    assert (st.orbit, st.angle, st.action) == (5, 2, "stay")
    st = _status(phase="starting", vehicle=None, last=None)
    assert st.ap is None and st.p0 is None           # not scored yet
    assert (st.orbit, st.angle, st.action, st.flight_mode, st.armed) == (None, None, None, None, False)


def test_status_shows_no_number_that_is_not_one():
    assert _status(stepper=_stepper(ap=math.nan)).ap is None
    st = _status(stepper=_stepper(ap=1.2, p0=-0.1))
    assert (st.ap, st.p0) == (1.0, 0.0)
    st = _status(stepper=_stepper(ap=0.5, p0=math.inf))
    assert st.ap == 0.5 and st.p0 is None
    assert _status(stepper=_stepper(t=-1.0)).t_elapsed_s == 0.0


def test_detections_are_thresholded_mapped_and_clipped_to_the_frame():
    g = FrameGeometry(160, 84, 84)       # a wide frame: the view is its centre square, 38 px in
    boxes = np.array([[10, 10, 20, 30],      # kept
                      [0, 0, 5, 5],          # below the threshold
                      [-10, 5, 30, 40],      # leaves the view's left edge: stays in the frame
                      [30, 30, 30, 40],      # no area
                      [np.nan, 1, 2, 3]],    # not a box
                     np.float32)
    scores = np.array([0.9, 0.1, 1.5, 0.9, 0.9], np.float32)
    shown = frame_detections(g, boxes, scores, 0.5)
    assert [c for _, c in shown] == [0.8999999761581421, 1.5]
    np.testing.assert_allclose(shown[0][0], [48, 10, 58, 30])
    px = detections_px(g, boxes, scores, 0.5)
    assert len(px) == 2 and px[1].confidence == 1.0
    assert (px[0].box.x1, px[0].box.y1, px[0].box.x2, px[0].box.y2) == (48.0, 10.0, 58.0, 30.0)
    assert (px[1].box.x1, px[1].box.x2) == (28.0, 68.0)


def test_detections_outside_the_frame_are_dropped_and_capped():
    g = FrameGeometry(84, 84, 84)
    outside = detections_px(g, np.array([[90, 10, 120, 30]], np.float32), np.array([0.9], np.float32), 0.5)
    assert outside == []
    many = np.tile(np.array([[1, 1, 9, 9]], np.float32), (100, 1))
    assert len(detections_px(g, many, np.full(100, 0.9, np.float32), 0.5)) == MAX_DETECTIONS_SHOWN
