"""Payloads round-trip, and every bad field is refused with a PayloadError that names it."""
import json
import math
import struct

import pytest

from hil.link import payloads as p
from hil.link.fields import jpeg_size
from hil.link.frame import HEADER_BYTES
from tests.hil.link.peers import H, W, jpeg

JPEG = jpeg()


def request(**over) -> p.AnnotationRequest:
    fields = dict(request_id="r1", vehicle="sitl", frame_stamp_s=12.5, deadline_vehicle_s=14.5, budget_s=2.0,
                  width_px=W, height_px=H, jpeg=JPEG, detections=(p.Detection(p.Box(1, 2, 30, 40), 0.7),))
    return p.AnnotationRequest(**{**fields, **over})


def request_bytes(header: dict, jpeg_bytes: bytes = JPEG, version: int = 1) -> bytes:
    raw = json.dumps(header).encode()
    return struct.pack("<4sHHI", b"CREQ", version, 0, len(raw)) + raw + jpeg_bytes


def header(**over) -> dict:
    out = dict(request_id="r1", vehicle="sitl", frame_stamp_s=12.5, deadline_vehicle_s=14.5, budget_s=2.0,
               width_px=W, height_px=H, detections=[{"box": [1, 2, 30, 40], "confidence": 0.7}])
    out.update(over)
    return {k: v for k, v in out.items() if v is not DROP}


DROP = object()
REPLY = {"version": 1, "request_id": "r1", "operator": "alice", "box": [1.5, 2, 30, 40]}
TRUTH = {"version": 1, "frame_stamp_s": 3.25, "width_px": W, "height_px": H, "box": [0, 0, W, H]}


def reply_bytes(**over) -> bytes:
    return json.dumps({k: v for k, v in {**REPLY, **over}.items() if v is not DROP}).encode()


def truth_bytes(**over) -> bytes:
    return json.dumps({k: v for k, v in {**TRUTH, **over}.items() if v is not DROP}).encode()


def test_round_trips():
    assert p.decode_request(p.encode_request(request())) == request()
    assert p.decode_request(p.encode_request(request(detections=()))) == request(detections=())
    for box in (p.Box(1.5, 2, 30, 40), None):
        reply = p.AnnotationReply("r1", "alice", box)
        assert p.decode_reply(p.encode_reply(reply)) == reply
        truth = p.SimTruth(3.25, W, H, box)
        assert p.decode_truth(p.encode_truth(truth)) == truth
    frame = p.CameraFrame(7, 1.25, (1.0, -2.0, 30.0), (0.5, 0.5, 0.5, 0.5), W, H, JPEG)
    data = p.encode_frame(frame)
    assert len(data) == HEADER_BYTES + len(JPEG) and p.decode_frame(data) == frame
    assert p.decode_reply(reply_bytes()) == p.AnnotationReply("r1", "alice", p.Box(1.5, 2, 30, 40))
    assert jpeg_size(JPEG) == (W, H)


@pytest.mark.parametrize("data,field", [
    (reply_bytes(version=2), "version"),
    (reply_bytes(version="1"), "version"),
    (reply_bytes(version=True), "version"),
    (reply_bytes(request_id=DROP), "request_id"),
    (reply_bytes(request_id=""), "request_id"),
    (reply_bytes(request_id="a/b"), "request_id"),
    (reply_bytes(request_id=5), "request_id"),
    (reply_bytes(operator="a*"), "operator"),
    (reply_bytes(box=DROP), "box"),
    (reply_bytes(box=[1, 2, 3]), "box"),
    (reply_bytes(box="none"), "box"),
    (reply_bytes(box=[5, 2, 5, 40]), "box"),        # zero width
    (reply_bytes(box=[1, 40, 30, 2]), "box"),       # y2 < y1
    (reply_bytes(box=[1, 2, "3", 4]), "box[2]"),
    (reply_bytes(box=[1, 2, True, 4]), "box[2]"),
    (reply_bytes(extra=1), "extra"),
    (b'{"version":1,"request_id":"r1","operator":"a","box":[NaN,1,2,3]}', "box[0]"),
    (b'{"version":1,"request_id":"r1","operator":"a","box":[0,1,Infinity,3]}', "box[2]"),
    (b'{"version":1,"request_id":"r1","operator":"a","box":[0,1,1e999,3]}', "box[2]"),
    (b'{"version":1,"version":1,"request_id":"r1","operator":"a","box":null}', "version"),
    (b'[1,2]', "payload"),
    (b'{"version":1', "payload"),
    (b'\xff\xfe', "payload"),
    (b'[' * 3000, "payload"),
    (b'{"version":' + b'9' * 5000 + b'}', "payload"),
    (b'{' + b' ' * 5000 + b'}', "payload"),
])
def test_bad_replies_name_the_field(data, field):
    with pytest.raises(p.PayloadError) as exc:
        p.decode_reply(data)
    assert exc.value.field == field
    assert str(exc.value).startswith(field)


@pytest.mark.parametrize("over,field", [
    (dict(box=[0, 0, W + 1, H]), "box"),
    (dict(box=[-0.5, 0, 10, 10]), "box"),
    (dict(width_px=0), "width_px"),
    (dict(width_px=8193), "width_px"),
    (dict(height_px=48.0), "height_px"),
    (dict(frame_stamp_s=-1), "frame_stamp_s"),
    (dict(frame_stamp_s=None), "frame_stamp_s"),
    (dict(version=0), "version"),
])
def test_bad_truths_name_the_field(over, field):
    with pytest.raises(p.PayloadError) as exc:
        p.decode_truth(truth_bytes(**over))
    assert exc.value.field == field


@pytest.mark.parametrize("over,field", [
    (dict(request_id=DROP), "request_id"),
    (dict(vehicle="a b"), "vehicle"),
    (dict(frame_stamp_s=math.inf), "frame_stamp_s"),
    (dict(deadline_vehicle_s=12.0), "deadline_vehicle_s"),   # before the frame
    (dict(budget_s=0), "budget_s"),
    (dict(budget_s=1e6), "budget_s"),
    (dict(budget_s=math.nan), "budget_s"),
    (dict(width_px=W + 1), "jpeg"),                           # the JPEG says otherwise
    (dict(width_px="64"), "width_px"),
    (dict(detections={}), "detections"),
    (dict(detections=[{"box": [0, 0, 1, 1], "confidence": 0.5}] * 257), "detections"),
    (dict(detections=[[0, 0, 1, 1]]), "detections[0]"),
    (dict(detections=[{"box": [0, 0, 1, 1]}]), "confidence"),
    (dict(detections=[{"box": [0, 0, 1, 1], "confidence": 1.5}]), "detections[0].confidence"),
    (dict(detections=[{"box": [0, 0, W, H + 1], "confidence": 0.5}]), "detections[0].box"),
    (dict(colour="red"), "colour"),
])
def test_bad_request_headers_name_the_field(over, field):
    with pytest.raises(p.PayloadError) as exc:
        p.decode_request(request_bytes(header(**over)))
    assert exc.value.field == field


@pytest.mark.parametrize("data,field", [
    (b"", "payload"),
    (request_bytes(header()).replace(b"CREQ", b"CFRM", 1), "magic"),
    (request_bytes(header(), version=2), "version"),
    (request_bytes(header())[:40], "header_len"),
    (request_bytes(header(), jpeg_bytes=b""), "jpeg"),
    (request_bytes(header(), jpeg_bytes=JPEG[:-2]), "jpeg"),          # truncated: no EOI
    (request_bytes(header(), jpeg_bytes=b"\xff\xd8" + b"\x00" * 50 + b"\xff\xd9"), "jpeg"),
    (request_bytes(header(), jpeg_bytes=b"\xff\xd8\xff\xda\x00\x02\xff\xd9"), "jpeg"),  # scan before SOF
    (request_bytes(header(), jpeg_bytes=b"\xff\xd8\xff\xe0\xff\xff\xff\xd9"), "jpeg"),  # segment overruns
    (request_bytes(header(), jpeg_bytes=JPEG + b"\x00" * (8 * 1024 * 1024)), "jpeg"),       # JPEG > 8 MiB
    (request_bytes(header(), jpeg_bytes=JPEG + b"\x00" * (9 * 1024 * 1024)), "payload"),
    (struct.pack("<4sHHI", b"CREQ", 1, 0, 70000) + b"{}" * 35000, "header_len"),
])
def test_bad_request_framing_names_the_field(data, field):
    with pytest.raises(p.PayloadError) as exc:
        p.decode_request(data)
    assert exc.value.field == field


def frame_bytes(**over) -> bytes:
    f = dict(magic=b"CFRM", version=1, header_len=84, seq=1, stamp_s=2.0, pos=(0.0, 0.0, 30.0),
             q=(1.0, 0.0, 0.0, 0.0), w=W, h=H, jpeg=JPEG, jpeg_len=None)
    f.update(over)
    jpeg_len = len(f["jpeg"]) if f["jpeg_len"] is None else f["jpeg_len"]
    return struct.pack("<4sHHId3d4dHHI", f["magic"], f["version"], f["header_len"], f["seq"], f["stamp_s"],
                       *f["pos"], *f["q"], f["w"], f["h"], jpeg_len) + f["jpeg"]


@pytest.mark.parametrize("over,field", [
    (dict(magic=b"CREQ"), "magic"),
    (dict(version=9), "version"),
    (dict(header_len=100), "header_len"),
    (dict(jpeg_len=3), "jpeg_len"),
    (dict(stamp_s=math.nan), "stamp_s"),
    (dict(stamp_s=-0.5), "stamp_s"),
    (dict(pos=(0.0, math.inf, 0.0)), "position_enu_m[1]"),
    (dict(q=(1.0, 1.0, 0.0, 0.0)), "orientation_wxyz"),
    (dict(q=(math.nan, 0.0, 0.0, 0.0)), "orientation_wxyz[0]"),
    (dict(q=(1e200, 0.0, 0.0, 0.0)), "orientation_wxyz"),   # found by the 10,000-case fuzz: its square overflowed
    (dict(w=0), "width_px"),
    (dict(h=H + 2), "jpeg"),
    (dict(jpeg=b"not a jpeg"), "jpeg"),
])
def test_bad_frames_name_the_field(over, field):
    assert p.decode_frame(frame_bytes()).seq == 1
    with pytest.raises(p.PayloadError) as exc:
        p.decode_frame(frame_bytes(**over))
    assert exc.value.field == field


def test_encoders_refuse_what_decoders_would():
    with pytest.raises(p.PayloadError, match="box"):
        p.encode_reply(p.AnnotationReply("r1", "alice", p.Box(math.nan, 0, 1, 1)))
    with pytest.raises(p.PayloadError, match="budget_s"):
        p.encode_request(request(budget_s=-1.0))
    with pytest.raises(p.PayloadError, match="jpeg"):
        p.encode_request(request(jpeg=jpeg(W, H + 1)))
    with pytest.raises(p.PayloadError, match="box"):
        p.encode_truth(p.SimTruth(1.0, W, H, p.Box(0, 0, W + 1, H)))
    with pytest.raises(p.PayloadError, match="seq"):
        p.encode_frame(p.CameraFrame(-1, 0.0, (0, 0, 0), (1, 0, 0, 0), W, H, JPEG))


@pytest.mark.parametrize("decode", [p.decode_request, p.decode_reply, p.decode_truth, p.decode_frame])
@pytest.mark.parametrize("value", [None, "text", 5, [b"x"]])
def test_non_bytes_are_refused(decode, value):
    with pytest.raises(p.PayloadError, match="payload"):
        decode(value)
