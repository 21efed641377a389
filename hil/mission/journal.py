"""What the daemon writes to its MCAP log, in one place: :class:`Journal`.

:class:`hil.mission.daemon.Daemon` decides and flies; each thing it records (a camera frame and
its pose, a decision's boxes, a policy step, a request and its reply, an operator's presence, a
note) goes through one method here, stamped on the vehicle clock. The writes are queued on the
log's own thread (:class:`hil.mission.result.BackgroundLog`), so none of them blocks the loop,
and a log that cannot be written only counts what it lost.
"""
from __future__ import annotations

import logging
from collections.abc import Callable

from hil.link.frame import CameraFrame
from hil.link.operator_link import Rejection
from hil.mission.report import frame_detections
from hil.mission.result import BackgroundLog, MissionResult

log = logging.getLogger("hil.mission")


def ns(t_s: float) -> int:
    """Seconds as the log's nanoseconds (never negative)."""
    return max(0, int(round(t_s * 1e9)))


class Journal:
    """The mission log's writer. ``vehicle_time_s`` gives the vehicle clock (NaN before the
    vehicle is connected: such messages are stamped 0)."""

    def __init__(self, mlog: BackgroundLog, result: MissionResult, vehicle_time_s: Callable[[], float]):
        self.mlog, self.result, self._clock = mlog, result, vehicle_time_s

    def now_ns(self) -> int:
        t = self._clock()
        return ns(t) if t == t else 0

    def note(self, message: str, level: str = "info") -> None:
        """A line for people: Python's log and the mission log's ``/log``."""
        getattr(log, "warning" if level == "warning" else "info")(message)
        self.mlog.log(self.now_ns(), message, level=level, name="hil.mission")

    def frame(self, frame: CameraFrame) -> None:
        """A camera frame and the camera's pose in the disk's frame, at the frame's stamp."""
        t_ns = ns(frame.stamp_s)
        self.mlog.camera_image(t_ns, jpeg=frame.jpeg)
        w, x, y, z = frame.orientation_wxyz
        self.mlog.transform(t_ns, parent_frame="disk", child_frame="camera",
                            translation_m=frame.position_enu_m, rotation_xyzw=(x, y, z, w))

    def rejection(self, rej: Rejection) -> None:
        """An operator reply the link refused, with its reason (counted on the result)."""
        self.result.rejections += 1
        self.mlog.annotation_reply(self.now_ns(), request_id=rej.request_id, operator=rej.operator or "unknown",
                                   status="rejected", reason=f"{rej.reason.value}: {rej.detail}")

    def presence(self, online: frozenset[str]) -> None:
        self.mlog.log(self.now_ns(), f"operators online: {', '.join(sorted(online)) or 'none'}", name="hil.link")

    def location(self, position) -> None:
        self.mlog.vehicle_location(self.now_ns(), lat_deg=position.latitude_deg, lon_deg=position.longitude_deg,
                                   alt_m=position.absolute_altitude_m)

    def decision(self, frame: CameraFrame, geometry, truth, track, detections, score_threshold: float) -> None:
        """What the trainee saw at a decision, on the frame's stamp: the true box (SITL), the
        tracked box and the detections above ``score_threshold`` (the capped, drawable ones)."""
        shown = frame_detections(geometry, *detections, score_threshold)
        self.mlog.camera_annotations(
            ns(frame.stamp_s), truth_box_px=None if truth is None or truth.box is None else list(truth.box),
            tracked_box_px=None if track is None else geometry.box_to_frame(track).tolist(),
            detection_boxes_px=[b.tolist() for b, _ in shown], detection_confidences=[c for _, c in shown])

    def step(self, rec) -> None:
        """A finished :class:`hil.mission.step.StepRecord`."""
        self.mlog.policy_step(self.now_ns(), index=rec.index, action=rec.action, t_i_s=rec.t_i_s,
                              t_model_s=rec.t_model_s, t_elapsed_s=rec.t_elapsed_s, ap=rec.ap, p0=rec.p0,
                              reward=rec.reward, clicks=rec.clicks, orbit=rec.orbit, angle=rec.angle,
                              q_values=rec.q_values, t_parts_s=rec.t_parts_s)

    def request(self, sent_ns: int, request_id: str, deadline_s: float, frame: CameraFrame, operators) -> None:
        self.mlog.annotation_request(sent_ns, request_id=request_id, deadline_ns=sent_ns + ns(deadline_s),
                                     frame_t_ns=ns(frame.stamp_s), operators=sorted(operators))

    def reply(self, request_id: str, operator: str | None, **fields) -> None:
        """An accepted reply: ``box_px=[...]`` or ``no_target=True``."""
        self.mlog.annotation_reply(self.now_ns(), request_id=request_id, operator=operator or "unknown",
                                   status="accepted", **fields)
