"""The web page's WebSocket input and the daemon's config loader under random and mutated input:
each either accepts a value valid in every field or refuses it with its own error type naming
the field or key; nothing else escapes (no TypeError, KeyError, OverflowError...)."""
import json
import math

from hypothesis import given
from hypothesis import strategies as st

from hil.link.fields import PayloadError
from hil.mission import config as daemon_config
from hil.mission.config import ConfigError, DaemonConfig, load_config
from hil.operator.page import PageReply, parse_page_message
from tests.fuzz.settings import FUZZ, Count

W, H = 748, 420
LEAVES = st.one_of(st.none(), st.booleans(), st.integers(-2**70, 2**70), st.floats(allow_nan=True, allow_infinity=True),
                   st.text(max_size=40), st.sampled_from(["reply", "r1", "A", "B", "heuristic", "land", "return",
                                                         "tcp/127.0.0.1:7447", "udpin://0.0.0.0:14540"]))
JSONISH = st.recursive(LEAVES, lambda inner: st.one_of(st.lists(inner, max_size=5),
                                                       st.dictionaries(st.text(max_size=12), inner, max_size=5)),
                       max_leaves=12)

# --- the page's messages -------------------------------------------------------------------------

VALID_PAGE = {"type": "reply", "request_id": "r1", "box": [10.5, 20, 300, 400]}
page_count = Count()


def _frame_size(request_id):
    return (W, H) if request_id == "r1" else None


@st.composite
def page_messages(draw):
    kind = draw(st.sampled_from(["mutated", "mutated", "json", "text", "bytes"]))
    if kind == "mutated":
        obj = dict(VALID_PAGE)
        for _ in range(draw(st.integers(1, 3))):
            key = draw(st.sampled_from(["type", "request_id", "box", "box", "extra"]))
            if key == "box" and draw(st.booleans()):      # a box near the frame: inside, across its edge, outside
                x1, y1 = draw(st.floats(-20, W + 20)), draw(st.floats(-20, H + 20))
                obj["box"] = [x1, y1, x1 + draw(st.floats(0.01, 400)), y1 + draw(st.floats(0.01, 300))]
            elif key == "box" and draw(st.booleans()):
                obj["box"] = [draw(st.one_of(st.floats(-10, 1000), LEAVES)) for _ in range(draw(st.integers(0, 5)))]
            elif draw(st.integers(0, 4)) == 0:
                obj.pop(key, None)
            else:
                obj[key] = draw(JSONISH)
        return json.dumps(obj, allow_nan=True)
    if kind == "json":
        return json.dumps(draw(JSONISH), allow_nan=True)
    if kind == "text":
        return draw(st.text(max_size=300))
    return draw(st.binary(max_size=100))


@FUZZ
@given(page_messages())
def test_page_messages_are_a_valid_reply_or_a_named_refusal(message):
    page_count.cases += 1
    try:
        reply = parse_page_message(message, _frame_size)
    except PayloadError as exc:
        page_count.refused += 1
        assert exc.field and exc.reason
        return
    page_count.accepted += 1
    assert isinstance(reply, PageReply) and reply.request_id == "r1"
    if reply.box is not None:
        x1, y1, x2, y2 = reply.box
        assert all(math.isfinite(v) for v in reply.box) and 0 <= x1 < x2 <= W and 0 <= y1 < y2 <= H


def test_page_fuzz_reached_both_outcomes():
    """Runs after the fuzz test above (same module, file order): it must have both accepted and
    refused something, or its strategy never reached the parser's checks."""
    assert page_count.cases > 0 and page_count.accepted > 0 and page_count.refused > page_count.accepted, \
        page_count.summary()


# --- the daemon's config -------------------------------------------------------------------------

KNOWN = sorted(daemon_config._KEYS)
config_count = Count()


@st.composite
def config_mappings(draw):
    data: dict = {}
    for _ in range(draw(st.integers(0, 5))):
        if draw(st.integers(0, 5)) == 0:
            section, key = draw(st.text(max_size=8)), draw(st.text(max_size=8))
        else:
            section, key = draw(st.sampled_from(KNOWN))
        value = draw(st.one_of(JSONISH, st.lists(st.floats(allow_nan=True), max_size=4),
                               st.lists(st.sampled_from(["tcp/127.0.0.1:7447", "udp/[::1]:7", "x"]), max_size=3)))
        if draw(st.integers(0, 9)) == 0:
            data[section] = value                       # a section that is not a table
        elif isinstance(data.get(section), dict) or section not in data:
            data.setdefault(section, {})[key] = value
    return data


@FUZZ
@given(config_mappings())
def test_config_mappings_are_a_checked_config_or_a_config_error(data):
    config_count.cases += 1
    try:
        cfg = daemon_config.config_from_mapping(data)
    except ConfigError as exc:
        config_count.refused += 1
        assert str(exc)
        return
    config_count.accepted += 1
    assert isinstance(cfg, DaemonConfig)
    for f in ("seconds", "click_s"):
        assert math.isfinite(getattr(cfg, f)) and getattr(cfg, f) > 0


def test_config_fuzz_reached_both_outcomes():
    assert config_count.accepted > 0 and config_count.refused > 0, config_count.summary()


@FUZZ
@given(st.one_of(st.text(max_size=400), st.binary(max_size=200).map(lambda b: b.decode("latin-1"))))
def test_config_files_of_any_text_load_or_fail_with_a_config_error(tmp_path_factory, text):
    path = tmp_path_factory.getbasetemp() / "fuzz.toml"
    path.write_text(text, encoding="utf-8", errors="surrogateescape")
    try:
        assert isinstance(load_config(path), DaemonConfig)
    except ConfigError as exc:
        assert str(path) in str(exc) or "." in str(exc) or ":" in str(exc)
