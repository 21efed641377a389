"""MissionLog round trip: written here, read back with the mcap library's own seeking reader."""
import base64
import json
import math
import time

import jsonschema
import pytest
from mcap.reader import make_reader

from logs.schemas import ACTION_NAMES, CHANNELS, SCHEMA_VERSION
from logs.writer import MissionLog, installed_versions
from tests.logs.synthetic import META, P0, REWARD, STEPS, readable_messages, step_kwargs, t_ns, write_mission


@pytest.fixture(scope="module")
def mission(tmp_path_factory):
    path = tmp_path_factory.mktemp("log") / "mission.mcap"
    written = write_mission(path)
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        by_topic = {}
        for schema, channel, message in reader.iter_messages():
            by_topic.setdefault(channel.topic, []).append((schema, channel, message))
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    return path, written, summary, by_topic, metadata


def decoded(by_topic, topic):
    return [json.loads(m.data) for _, _, m in by_topic[topic]]


def test_every_channel_with_its_schema_and_json_encoding(mission):
    _, _, summary, by_topic, _ = mission
    assert {c.topic for c in summary.channels.values()} == set(CHANNELS)
    for topic, spec in CHANNELS.items():
        schema, channel, _ = by_topic[topic][0]
        assert (schema.name, schema.encoding, channel.message_encoding) == (spec.schema_name, "jsonschema", "json")
        validator = jsonschema.Draft202012Validator(json.loads(schema.data))
        for _, _, message in by_topic[topic]:
            validator.validate(json.loads(message.data))      # what is written matches its own schema


def test_message_counts_and_times(mission):
    _, _, summary, by_topic, _ = mission
    n = len(STEPS)
    expected = {"/camera/image": n, "/camera/annotations": n, "/vehicle/location": n, "/tf": n,
                "/policy/step": n, "/annotation/request": 2, "/annotation/reply": 3, "/log": n}
    assert {t: len(v) for t, v in by_topic.items()} == expected
    assert summary.statistics.message_count == sum(expected.values())
    steps = by_topic["/policy/step"]
    assert [m.log_time for _, _, m in steps] == [t_ns(r) for r in STEPS]
    assert all(m.publish_time == m.log_time for _, _, m in steps)
    assert [m.sequence for _, _, m in steps] == list(range(n))


def test_images_and_stamps(mission):
    _, written, _, by_topic, _ = mission
    images = decoded(by_topic, "/camera/image")
    assert [base64.b64decode(m["data"]) for m in images] == written["frames"]
    assert {(m["format"], m["frame_id"]) for m in images} == {("jpeg", "camera")}
    t = t_ns(STEPS[1])
    assert images[1]["timestamp"] == {"sec": t // 10**9, "nsec": t % 10**9}


def test_annotations_boxes_colours_and_labels(mission):
    _, _, _, by_topic, _ = mission
    ann = decoded(by_topic, "/camera/annotations")
    assert [len(a["points"]) for a in ann] == [1, 3, 4, 2, 3]      # truth, tracked from step 1, i % 3 detections
    two = ann[2]
    assert [t["text"] for t in two["texts"]] == ["truth", "tracked", "0.90", "0.35"]
    assert [(p["x"], p["y"]) for p in two["points"][0]["points"]] == [(10, 5), (30, 5), (30, 25), (10, 25)]
    colours = [tuple(p["outline_color"].values()) for p in two["points"]]
    assert len(set(colours[:3])) == 3 and colours[2] == colours[3]   # truth, tracked, detections differ
    assert all(p["type"] == 2 for p in two["points"])                  # LINE_LOOP: a closed box
    # read back from the file as it was written: each box by its label
    from logs.records import annotation_boxes
    boxes = annotation_boxes(two)
    assert list(boxes) == ["truth", "tracked", "0.90", "0.35"]
    assert boxes["truth"] == [10, 5, 30, 25] and boxes["tracked"] == [11, 6, 29, 24]
    assert annotation_boxes(ann[0]) == {"truth": [10, 5, 30, 25]}          # step 0: nothing tracked yet


def test_location_and_transform(mission):
    _, _, _, by_topic, _ = mission
    fix = decoded(by_topic, "/vehicle/location")[3]
    assert (fix["latitude"], fix["longitude"], fix["altitude"]) == pytest.approx((47.39777, 8.545594, 521.0))
    assert fix["heading"] == pytest.approx(math.radians(93.0))
    assert fix["position_covariance_type"] == 0 and fix["position_covariance"] == [0.0] * 9
    tf = decoded(by_topic, "/tf")[3]
    assert (tf["parent_frame_id"], tf["child_frame_id"]) == ("enu", "base_link")
    assert tf["translation"] == {"x": 3.0, "y": 6.0, "z": 30.0} and tf["rotation"]["w"] == 1.0


def test_policy_steps_field_by_field(mission):
    _, _, _, by_topic, _ = mission
    for row, step in zip(STEPS, decoded(by_topic, "/policy/step")):
        kw = step_kwargs(row)
        assert step == {"index": kw["index"], "action": kw["action"], "action_name": ACTION_NAMES[kw["action"]],
                        "t_i_s": kw["t_i_s"], "t_model_s": kw["t_model_s"], "t_elapsed_s": kw["t_elapsed_s"],
                        "ap": kw["ap"], "p0": P0, "reward": REWARD, "clicks": kw["clicks"],
                        "q_values": kw["q_values"], "grid": {"orbit": kw["orbit"], "angle": kw["angle"]}}


def test_annotation_requests_replies_and_log(mission):
    _, _, _, by_topic, _ = mission
    req = decoded(by_topic, "/annotation/request")[0]
    assert req == {"request_id": "r1", "deadline_ns": t_ns(STEPS[1]) + 5 * 10**9,
                   "frame_t_ns": t_ns(STEPS[1]) - 20, "operators": ["auto"]}
    replies = decoded(by_topic, "/annotation/reply")
    assert replies[0] == {"request_id": "r1", "operator": "auto", "status": "accepted", "reason": None,
                          "no_target": False, "box_px": [10.0, 5.0, 30.0, 25.0], "raw": None}
    assert replies[-1]["status"] == "rejected" and replies[-1]["reason"] == "unknown request id"
    logs = decoded(by_topic, "/log")
    assert logs[0]["message"] == "step 0" and logs[0]["level"] == 2


def test_metadata_config_seeds_versions(mission):
    _, _, _, _, metadata = mission
    assert metadata["seeds"] == {"scene": "7", "policy": "11"}
    assert metadata["config"]["platform"] == "A" and json.loads(metadata["config"]["mission_s"]) == 300
    assert metadata["versions"] == META["versions"]
    assert metadata["curiosity.log"]["schema_version"] == str(SCHEMA_VERSION)
    assert installed_versions("mcap", "no-such-dist") == {"mcap": "1.6.0", "no-such-dist": "not installed"}


def test_chunks_close_within_a_second_without_any_flush_call(tmp_path):
    """The flush thread alone makes a message readable from the file while the log is still open."""
    path = tmp_path / "open.mcap"
    with MissionLog(path, flush_period_s=0.5, fsync=False) as log:
        log.policy_step(5, **step_kwargs(STEPS[0]))
        deadline = time.monotonic() + 1.0
        seen = []
        while not seen and time.monotonic() < deadline + 0.3:
            time.sleep(0.1)
            seen = [t for _, t, _ in readable_messages(path)]
        assert seen == [5] and time.monotonic() <= deadline, "no chunk on disk within 1 s"
        log.log(6, "after")
    assert path.stat().st_size > 0


def test_metadata_is_in_the_file_as_soon_as_the_log_opens(tmp_path):
    from logs.reader import read_log

    path = tmp_path / "meta.mcap"
    log = MissionLog(path, metadata=META, fsync=False)
    try:
        assert read_log(path).metadata["seeds"] == {"scene": "7", "policy": "11"}   # before any message
    finally:
        log.close()


def test_refuses_to_overwrite_and_writes_nothing_after_close(tmp_path):
    path = tmp_path / "a.mcap"
    log = MissionLog(path, fsync=False)
    log.close()
    log.close()                                            # idempotent
    with pytest.raises(RuntimeError, match="closed"):
        log.log(1, "late")
    with pytest.raises(FileExistsError):
        MissionLog(path)
    MissionLog(path, overwrite=True, fsync=False).close()


@pytest.mark.parametrize("kwargs,field", [
    ({"flush_period_s": 0.0}, "flush_period_s"), ({"flush_period_s": 1.5}, "flush_period_s"),
    ({"flush_period_s": float("nan")}, "flush_period_s"),
    ({"metadata": {"config": {"x": float("nan")}}}, "config['x']"),
    ({"metadata": {"config": [1, 2]}}, "config"),
])
def test_bad_options_create_no_file(tmp_path, kwargs, field):
    with pytest.raises(ValueError, match=field.replace("[", r"\[").replace("]", r"\]")):
        MissionLog(tmp_path / "x.mcap", **kwargs)
    assert not (tmp_path / "x.mcap").exists()
