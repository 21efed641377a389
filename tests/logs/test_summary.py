"""log summary: the figures of a small synthetic mission, worked out by hand; logs cut short or broken."""
import json

import pytest

from logs import LAYOUT_PATH
from logs.reader import LogError, read_log
from logs.schemas import CHANNELS
from logs.summary import JSON_KEYS, summarize_file, summarize_steps
from tests.logs.synthetic import write_mission

# The five steps of tests/logs/synthetic.py: P_0 = 0.1; left 4.0 s (model 3.6), request 1.5 (1.205),
# request 1.3 (1.205), stay 0.4 (0.305), left 4.4 (3.6); mission time 11.6 s; AP 0.1 -> 0.5; 2 clicks.
BY_HAND = {
    "duration_s": 11.6, "steps": 5, "clicks": 2, "ap_start": 0.1, "ap_end": 0.5,
    "actions": {"stay": 1, "request": 2, "left": 2, "right": 0, "forward": 0, "backward": 0},
    "itb_t": 0.4 / 11.6, "itb_u": 0.4 / 2,
    "time_ratio": {"stay": 0.4 / 0.305, "request": (1.5 / 1.205 + 1.3 / 1.205) / 2,
                   "left": (4.0 / 3.6 + 4.4 / 3.6) / 2, "right": None, "forward": None, "backward": None},
}


@pytest.fixture(scope="module")
def log_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("sum") / "mission.mcap"
    write_mission(path)
    return path


def test_figures_by_hand(log_path):
    s = summarize_file(log_path)
    assert s.complete and s.note is None
    got = s.as_json()
    assert list(got) == list(JSON_KEYS)
    for key, value in BY_HAND.items():
        assert got[key] == pytest.approx(value), key
    assert got["channels"]["/policy/step"] == 5 and got["channels"]["/annotation/reply"] == 3
    assert set(got["channels"]) == set(CHANNELS)
    assert s.t_measured_median_s["left"] == pytest.approx(4.2) and s.t_model_median_s["request"] == 1.205
    assert s.ap_trace[0] == (0.0, 0.1) and s.ap_trace[-1] == (11.6, 0.5)
    assert set(got["t_parts"].values()) == {None}          # the synthetic mission's steps carry no parts
    json.dumps(got, allow_nan=False)


def test_steps_in_any_order_and_no_steps():
    a = {"index": 0, "action_name": "left", "t_i_s": 2.0, "t_model_s": 1.0, "t_elapsed_s": 2.0,
         "ap": 0.3, "p0": 0.2, "clicks": 0}
    b = {**a, "index": 1, "action_name": "request", "t_elapsed_s": 3.0, "ap": 0.5, "clicks": 1}
    s = summarize_steps([b, a], {})
    assert (s.ap_start, s.ap_end, s.duration_s, s.itb_u) == (0.2, 0.5, 3.0, pytest.approx(0.3))
    parted = [{**a, "t_parts_s": {"frame_wait": 0.2, "decide": 0.1, "act": 1.7}},
              {**a, "index": 1, "t_parts_s": {"frame_wait": 0.4, "decide": 0.1, "act": 1.5}}, b]
    s = summarize_steps(parted, {})
    assert s.t_parts["left"] == pytest.approx({"frame_wait": 0.3, "decide": 0.1, "act": 1.6})
    assert s.t_parts["request"] is None                       # b has none
    empty = summarize_steps([], {"/policy/step": 0})
    assert (empty.steps, empty.itb_t, empty.itb_u, empty.ap_start) == (0, None, None, None)
    with pytest.raises(LogError, match="lacks"):
        summarize_steps([{"index": 0}], {})
    with pytest.raises(LogError, match="finite"):
        summarize_steps([{**a, "ap": float("nan")}], {})


def test_a_log_cut_short_keeps_its_whole_chunks(tmp_path):
    whole = tmp_path / "small_chunks.mcap"
    write_mission(whole, chunk_size_bytes=2000, fsync=False)            # a chunk every step or so
    data = whole.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    contents = read_log(cut)
    assert not contents.complete and "byte" in contents.error
    assert contents.metadata["seeds"] == {"scene": "7", "policy": "11"}
    indices = [m["index"] for _, m in contents.messages["/policy/step"]]
    assert 1 <= len(indices) < 5 and indices == list(range(len(indices)))
    s = summarize_file(cut)
    assert not s.complete and s.steps == len(indices)


def test_garbage_and_flipped_bytes(tmp_path, log_path):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all" * 10)
    with pytest.raises(LogError, match="not a readable MCAP file"):
        read_log(junk)
    data = bytearray(log_path.read_bytes())
    data[len(data) // 2] ^= 0xFF                            # inside a chunk: its CRC no longer matches
    flipped = tmp_path / "flipped.mcap"
    flipped.write_bytes(bytes(data))
    contents = read_log(flipped)
    assert not contents.complete and contents.error


def test_layout_panels_and_topics():
    layout = json.loads(LAYOUT_PATH.read_text())
    leaves, stack = [], [layout["layout"]]
    while stack:
        node = stack.pop()
        if isinstance(node, str):
            leaves.append(node)
        else:
            stack += [node["first"], node["second"]]
    assert sorted(leaves) == sorted(layout["configById"])
    kinds = {panel.split("!")[0] for panel in leaves}
    assert {"Image", "Plot", "map"} <= kinds
    image = layout["configById"]["Image!curiosity-camera"]["imageMode"]
    assert image["imageTopic"] == "/camera/image" and "/camera/annotations" in image["annotations"]
    plotted = [p["value"] for k, v in layout["configById"].items() if k.startswith("Plot") for p in v["paths"]]
    assert "/policy/step.ap" in plotted and "/policy/step.index" in plotted
    assert layout["configById"]["map!curiosity-path"]["followTopic"] == "/vehicle/location"
    topics = {p.split(".")[0] for p in plotted} | {image["imageTopic"], *image["annotations"]}
    assert topics <= set(CHANNELS)


def test_layout_is_package_data():
    import tomllib
    from pathlib import Path

    pyproject = tomllib.loads((Path(__file__).parents[2] / "pyproject.toml").read_text())
    assert "*.json" in pyproject["tool"]["setuptools"]["package-data"]["*"]
    assert LAYOUT_PATH.parent.name == "logs" and LAYOUT_PATH.suffix == ".json"
