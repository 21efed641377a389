"""Bad values passed to each MissionLog method: a ValueError naming the field, and nothing written."""
import re

import numpy as np
import pytest

from flight.timing import ACTION_NAMES as FLIGHT_ACTION_NAMES
from logs.schemas import ACTION_NAMES
from logs.writer import MissionLog
from tests.logs.synthetic import STEPS, jpeg, step_kwargs

NAN, INF = float("nan"), float("inf")
VALID = {
    "camera_image": {"jpeg": jpeg(1)},
    "camera_annotations": {"truth_box_px": [1, 2, 3, 4], "tracked_box_px": [1, 2, 3, 4],
                           "detection_boxes_px": [[1, 2, 3, 4]], "detection_confidences": [0.5]},
    "vehicle_location": {"lat_deg": 47.4, "lon_deg": 8.5, "alt_m": 500.0, "heading_deg": 10.0,
                         "position_covariance_m2": np.eye(3)},
    "transform": {"parent_frame": "enu", "child_frame": "body", "translation_m": [0, 0, 1],
                  "rotation_xyzw": [0, 0, 0, 1]},
    "policy_step": step_kwargs(STEPS[0]),
    "annotation_request": {"request_id": "r1", "deadline_ns": 2000, "operators": ["auto"]},
    "annotation_reply": {"request_id": "r1", "operator": "auto", "status": "accepted", "box_px": [1, 2, 3, 4]},
    "log": {"message": "hello", "level": "warning"},
}
BAD = [
    ("camera_image", {"jpeg": b"\x89PNG...."}, "jpeg"),
    ("camera_image", {"jpeg": "not bytes"}, "jpeg"),
    ("camera_image", {"frame_id": ""}, "frame_id"),
    ("camera_annotations", {"truth_box_px": [1, 2, 3]}, "truth_box_px"),
    ("camera_annotations", {"tracked_box_px": [1, NAN, 3, 4]}, "tracked_box_px"),
    ("camera_annotations", {"truth_box_px": [5, 2, 3, 4]}, "truth_box_px"),
    ("camera_annotations", {"detection_boxes_px": [1, 2, 3, 4]}, "detection_boxes_px"),
    ("camera_annotations", {"detection_boxes_px": [[1, 2, 3, 4], [1, 2, 3, 4]]}, "detection_confidences"),
    ("camera_annotations", {"detection_confidences": [1.5]}, "detection_confidences[0]"),
    ("camera_annotations", {"detection_confidences": [NAN]}, "detection_confidences"),
    ("vehicle_location", {"lat_deg": NAN}, "lat_deg"),
    ("vehicle_location", {"lat_deg": 91.0}, "lat_deg"),
    ("vehicle_location", {"lon_deg": "8.5"}, "lon_deg"),
    ("vehicle_location", {"alt_m": INF}, "alt_m"),
    ("vehicle_location", {"heading_deg": NAN}, "heading_deg"),
    ("vehicle_location", {"position_covariance_m2": np.eye(2)}, "position_covariance_m2"),
    ("transform", {"translation_m": [0, 0]}, "translation_m"),
    ("transform", {"translation_m": [0, NAN, 0]}, "translation_m"),
    ("transform", {"rotation_xyzw": [0, 0, 0, 2]}, "rotation_xyzw"),
    ("transform", {"child_frame": ""}, "child_frame"),
    ("policy_step", {"index": -1}, "index"),
    ("policy_step", {"index": 1.0}, "index"),
    ("policy_step", {"action": 6}, "action"),
    ("policy_step", {"action": True}, "action"),
    ("policy_step", {"t_i_s": NAN}, "t_i_s"),
    ("policy_step", {"t_i_s": -0.1}, "t_i_s"),
    ("policy_step", {"t_model_s": INF}, "t_model_s"),
    ("policy_step", {"t_elapsed_s": None}, "t_elapsed_s"),
    ("policy_step", {"ap": 1.2}, "ap"),
    ("policy_step", {"ap": NAN}, "ap"),
    ("policy_step", {"p0": -0.5}, "p0"),
    ("policy_step", {"reward": {"r_l": 0.0}}, "reward['r_behave']"),
    ("policy_step", {"reward": {**step_kwargs(STEPS[0])["reward"], "r_time": NAN}}, "reward['r_time']"),
    ("policy_step", {"reward": {**step_kwargs(STEPS[0])["reward"], "bonus": 1.0}}, "reward"),
    ("policy_step", {"reward": {**step_kwargs(STEPS[0])["reward"], "win": "yes"}}, "reward['win']"),
    ("policy_step", {"clicks": -1}, "clicks"),
    ("policy_step", {"q_values": [0.0] * 5}, "q_values"),
    ("policy_step", {"q_values": [0.0] * 5 + [NAN]}, "q_values"),
    ("policy_step", {"orbit": -1}, "orbit"),
    ("policy_step", {"angle": 2.5}, "angle"),
    ("policy_step", {"t_parts_s": {"frame_wait": 0.1, "decide": 0.1}}, "t_parts_s"),
    ("policy_step", {"t_parts_s": {"frame_wait": 0.1, "decide": NAN, "act": 1.0}}, "t_parts_s.decide"),
    ("policy_step", {"t_parts_s": {"frame_wait": -0.1, "decide": 0.1, "act": 1.0}}, "t_parts_s.frame_wait"),
    ("annotation_request", {"request_id": ""}, "request_id"),
    ("annotation_request", {"deadline_ns": 500}, "deadline_ns"),
    ("annotation_request", {"deadline_ns": 2.0e9}, "deadline_ns"),
    ("annotation_request", {"operators": "auto"}, "operators"),
    ("annotation_request", {"frame_t_ns": -1}, "frame_t_ns"),
    ("annotation_reply", {"status": "maybe"}, "status"),
    ("annotation_reply", {"box_px": [1, 2, NAN, 4]}, "box_px"),
    ("annotation_reply", {"box_px": None}, "box_px"),
    ("annotation_reply", {"no_target": True}, "box_px"),
    ("annotation_reply", {"reason": "why"}, "reason"),
    ("annotation_reply", {"status": "rejected"}, "reason"),
    ("annotation_reply", {"operator": ""}, "operator"),
    ("annotation_reply", {"request_id": None}, "request_id"),
    ("log", {"level": "loud"}, "level"),
    ("log", {"message": None}, "message"),
    ("log", {"line": -3}, "line"),
]


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    with MissionLog(tmp_path_factory.mktemp("bad") / "bad.mcap", fsync=False) as log:
        yield log


@pytest.mark.parametrize("method", list(VALID))
def test_valid_input_is_written(log, method):
    topic = {"camera_image": "/camera/image", "camera_annotations": "/camera/annotations",
             "vehicle_location": "/vehicle/location", "transform": "/tf", "policy_step": "/policy/step",
             "annotation_request": "/annotation/request", "annotation_reply": "/annotation/reply",
             "log": "/log"}[method]
    before = log.counts[topic]
    getattr(log, method)(1000, **VALID[method])
    assert log.counts[topic] == before + 1


@pytest.mark.parametrize("method,override,field", BAD, ids=[f"{m}-{f}-{i}" for i, (m, _, f) in enumerate(BAD)])
def test_bad_input_names_the_field_and_writes_nothing(log, method, override, field):
    counts = dict(log.counts)
    with pytest.raises(ValueError, match=rf"(^|\W){re.escape(field)}\W"):
        getattr(log, method)(1000, **{**VALID[method], **override})
    assert log.counts == counts


@pytest.mark.parametrize("method", list(VALID))
@pytest.mark.parametrize("t_ns", [-1, 1.5e9, None, True])
def test_bad_time_names_t_ns(log, method, t_ns):
    with pytest.raises(ValueError, match="t_ns"):
        getattr(log, method)(t_ns, **VALID[method])


def test_numpy_scalars_and_arrays_are_accepted(log):
    log.policy_step(np.int64(7), **{**step_kwargs(STEPS[1]), "ap": np.float32(0.25), "index": np.int64(1),
                                     "q_values": np.arange(6, dtype=np.float32)})
    log.camera_annotations(8, detection_boxes_px=np.zeros((0, 4)), detection_confidences=np.zeros(0))


def test_action_names_match_flight_timing():
    assert ACTION_NAMES == FLIGHT_ACTION_NAMES
