"""hil.mission.journal: what the daemon writes, through a real BackgroundLog into a real MCAP file
read back with logs.reader (the independent ``mcap`` reader): each record on its channel, stamped
on the vehicle clock (0 before the vehicle is connected, the frame's own stamp for a frame's
records), rejections counted, a request's deadline after its sending."""
import cv2
import numpy as np

from hil.link.frame import CameraFrame
from hil.link.operator_link import RejectReason, Rejection
from hil.mission.journal import Journal, ns
from hil.mission.result import BackgroundLog, MissionResult
from hil.mission.step import StepRecord
from logs.reader import read_log
from logs.writer import MissionLog
from perception.frames import FrameGeometry

TOPICS = ("/camera/image", "/tf", "/camera/annotations", "/policy/step", "/annotation/request",
          "/annotation/reply", "/log", "/vehicle/location")


def _frame(stamp_s=12.5):
    ok, jpeg = cv2.imencode(".jpg", np.zeros((84, 160, 3), np.uint8))
    return CameraFrame(seq=3, stamp_s=stamp_s, position_enu_m=(1.0, 2.0, 3.0),
                       orientation_wxyz=(0.0, 0.0, 0.0, 1.0), width_px=160, height_px=84, jpeg=jpeg.tobytes())


def _write(tmp_path, clock):
    path = tmp_path / "m.mcap"
    result = MissionResult(path)
    with MissionLog(path) as mlog:
        blog = BackgroundLog(mlog, result)
        j = Journal(blog, result, lambda: clock[0])
        j.note("before the vehicle")                          # NaN clock: stamped 0
        clock[0] = 40.0
        frame = _frame()
        j.frame(frame)
        j.rejection(Rejection(RejectReason.OUTSIDE_IMAGE, "x2 > width", request_id="r1", operator=None))
        j.decision(frame, FrameGeometry(160, 84, 84), None, np.array([10.0, 10.0, 20.0, 30.0]),
                   (np.array([[10, 10, 20, 30], [0, 0, 5, 5]], np.float32), np.array([0.9, 0.1], np.float32)), 0.5)
        j.step(StepRecord(index=0, action=2, kind="move", orbit=9, angle=0, t_i_s=3.0, t_model_s=0.5,
                          t_elapsed_s=3.0, trained=True, annotated=False, ap=0.4, p0=0.3, clicks=0,
                          reward={"r_l": 0.1, "r_behave": 0.0, "r_time": -0.1, "r_n": 0.0, "reward": 0.0},
                          t_parts_s={"frame_wait": 0.25, "decide": 0.05, "act": 2.7}))
        sent = j.now_ns()
        j.request(sent, "r2", 5.0, frame, frozenset({"bob", "alice"}))
        j.reply("r2", None, box_px=[1.0, 2.0, 30.0, 40.0])
        blog.drain()
    return read_log(path, topics=TOPICS), result


def test_each_record_lands_on_its_channel_on_the_vehicle_clock(tmp_path):
    got, result = _write(tmp_path, [float("nan")])
    m = {t: [msg for _, msg in got.messages[t]] for t in TOPICS}
    assert got.complete
    assert [x["message"] for x in m["/log"]] == ["before the vehicle"]
    assert [t for t, _ in got.messages["/log"]] == [0]
    # a frame's image, pose and annotations carry the frame's stamp, not the clock's
    assert [t for t, _ in got.messages["/camera/image"]] == [ns(12.5)]
    assert [t for t, _ in got.messages["/tf"]] == [ns(12.5)]
    tf = m["/tf"][0]
    assert tf["parent_frame_id"] == "disk" and tf["child_frame_id"] == "camera"
    assert [t for t, _ in got.messages["/camera/annotations"]] == [ns(12.5)]
    assert result.rejections == 1
    rej, acc = m["/annotation/reply"]
    assert rej["status"] == "rejected" and rej["operator"] == "unknown" and "outside the image" in rej["reason"]
    assert acc["status"] == "accepted" and acc["request_id"] == "r2"
    req = m["/annotation/request"][0]
    assert req["operators"] == ["alice", "bob"] and req["frame_t_ns"] == ns(12.5)
    assert req["deadline_ns"] == ns(40.0) + ns(5.0)
    assert acc["box_px"] == [1.0, 2.0, 30.0, 40.0]
    # the tracked box (mapped into the frame: the view is its centre square, 38 px in) and the one
    # detection above the threshold, with its confidence
    ann = m["/camera/annotations"][0]
    assert [t["text"] for t in ann["texts"]] == ["tracked", "0.90"]
    assert [(p["x"], p["y"]) for p in ann["points"][0]["points"]][::2] == [(48.0, 10.0), (58.0, 30.0)]
    assert len(ann["points"]) == 2
    assert [t for t, _ in got.messages["/policy/step"]] == [ns(40.0)]
    assert m["/policy/step"][0]["action"] == 2
    assert m["/policy/step"][0]["t_parts_s"] == {"frame_wait": 0.25, "decide": 0.05, "act": 2.7}
