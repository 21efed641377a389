"""The daemon's status payload (``hil.link.status``): round trip, and every bad field named."""
import json

import pytest

from hil.link.fields import PayloadError
from hil.link.status import MAX_TEXT, PHASES, VehicleStatus, decode_status, encode_status

GOOD = VehicleStatus("sitl", "flying", "step 4 move at (5, 1)", "OFFBOARD", True, 4, "left", 5, 1,
                     ap=0.31, p0=0.12, clicks=2, t_elapsed_s=12.5, mission_s=300.0, operators=("alice", "web"))


def test_round_trip_keeps_every_field():
    assert decode_status(encode_status(GOOD)) == GOOD
    before = VehicleStatus("sitl", "starting")          # nothing known yet: nulls where allowed
    assert decode_status(encode_status(before)) == before


def test_text_for_people_is_cleaned_not_refused():
    s = decode_status(encode_status(VehicleStatus("sitl", "holding", "no camera\nframe" + "x" * 500)))
    assert s.text.startswith("no camera frame") and len(s.text) == MAX_TEXT


def mutate(**fields) -> bytes:
    obj = json.loads(encode_status(GOOD)) | fields
    return json.dumps(obj).encode()


@pytest.mark.parametrize("fields, field", [
    ({"phase": "cruising"}, "phase"), ({"version": 2}, "version"), ({"vehicle": "a/b"}, "vehicle"),
    ({"ap": float("nan")}, "ap"), ({"ap": 1.5}, "ap"), ({"p0": -0.1}, "p0"), ({"armed": "yes"}, "armed"),
    ({"step": -1}, "step"), ({"step": 2.5}, "step"), ({"action": "jump"}, "action"),
    ({"orbit": 6}, "orbit"), ({"angle": 30}, "angle"), ({"orbit": None}, "orbit"),
    ({"n_orbits": 0}, "n_orbits"), ({"clicks": True}, "clicks"), ({"t_elapsed_s": -1}, "t_elapsed_s"),
    ({"mission_s": 0}, "mission_s"), ({"operators": ["ok", "../x"]}, "operators[1]"),
    ({"operators": ["a"] * 33}, "operators"), ({"text": "a\x07b"}, "text"), ({"text": "x" * 201}, "text"),
    ({"flight_mode": 3}, "flight_mode"), ({"extra": 1}, "extra"),
])
def test_a_bad_field_is_named(fields, field):
    with pytest.raises(PayloadError) as err:
        decode_status(mutate(**fields))
    assert err.value.field == field


def test_missing_field_oversize_and_not_json_are_refused():
    obj = json.loads(encode_status(GOOD))
    del obj["clicks"]
    with pytest.raises(PayloadError, match="clicks: missing"):
        decode_status(json.dumps(obj).encode())
    with pytest.raises(PayloadError, match="payload"):
        decode_status(b"{" + b" " * 5000 + b"}")
    with pytest.raises(PayloadError, match="payload"):
        decode_status(b"\xff\xfe")


def test_the_encoder_refuses_what_a_reader_would():
    with pytest.raises(PayloadError, match="phase"):
        encode_status(VehicleStatus("sitl", "cruising"))
    with pytest.raises(PayloadError, match="ap"):
        encode_status(VehicleStatus("sitl", "flying", ap=float("inf")))
    assert PHASES[0] == "starting" and PHASES[-1] == "landed"
