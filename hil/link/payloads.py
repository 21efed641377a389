"""Versioned payloads of the operator link and the camera, each validated field by field on receipt.

``encode_*`` checks its input with the same rules as ``decode_*``, so no sender can put a payload
on the wire that a receiver would refuse. Every failure raises :class:`PayloadError` (a
``ValueError``) whose ``field`` names the offending field; nothing else escapes a decoder.
Boxes are pixel ``[x1, y1, x2, y2]`` with x1 < x2, y1 < y2 inside ``[0, width] x [0, height]``.

**Annotation request** (``annotation/request``, daemon → operators): a 12-byte prefix, a JSON
header, then the JPEG.

| bytes      | field       | type         | meaning                                         |
|------------|-------------|--------------|-------------------------------------------------|
| 0–3        | magic       | ``b"CREQ"``  |                                                 |
| 4–5        | version     | u16 LE       | 1                                               |
| 6–7        | reserved    | u16 LE       | 0                                               |
| 8–11       | header_len  | u32 LE       | bytes of JSON that follow (≤ 64 KiB)            |
| 12–        | header      | UTF-8 JSON   | the fields below                                |
| rest       | jpeg        | JPEG         | the frame; its SOF size must equal width × height |

| JSON field           | type            | meaning                                              |
|----------------------|-----------------|------------------------------------------------------|
| request_id           | str             | 1–64 of ``A-Z a-z 0-9 _ -``; unique per request       |
| vehicle              | str             | the vehicle's name (a key chunk)                     |
| frame_stamp_s        | number ≥ 0      | the frame's timestamp on the vehicle clock           |
| deadline_vehicle_s   | number ≥ stamp  | reply due by this vehicle-clock time                 |
| budget_s             | number in (0, 3600] | reply due within this many wall seconds of receipt |
| width_px, height_px  | int in [1, 8192]| the frame's size                                     |
| detections           | list (optional) | ≤ 256 of ``{"box": [x1,y1,x2,y2], "confidence": c}``, c in [0, 1] |

**Annotation reply** (``annotation/reply``, operator → daemon): JSON, ≤ 4 KiB.

| field      | type                  | meaning                                        |
|------------|-----------------------|------------------------------------------------|
| version    | int                   | 1                                              |
| request_id | str                   | the request answered                           |
| operator   | str                   | the operator's name (a key chunk)              |
| box        | [x1,y1,x2,y2] or null | the subject's box, or null for "no target"     |

**Sim truth** (``sim/truth``, SITL camera → auto operator, one per frame): JSON, ≤ 4 KiB:
``version`` (1), ``frame_stamp_s`` (the frame's vehicle-clock stamp), ``width_px``, ``height_px``,
``box`` (the subject's box, or null when it is not visible).

**Camera frame** (``camera/frame``): an 84-byte binary header + JPEG, see :mod:`hil.link.frame`
(re-exported here).
"""
from __future__ import annotations

import json
import struct
from dataclasses import dataclass
from typing import Any

from hil.link.fields import (
    MAX_DIM_PX, MAX_JPEG_BYTES, VERSION, Box, PayloadError, as_box, as_float, as_id, as_int, as_name,
    check_box_inside, check_fields, check_jpeg, check_version, load_json,
)
from hil.link.frame import CameraFrame, decode_frame, encode_frame

__all__ = [
    "VERSION", "Box", "PayloadError", "Detection", "AnnotationRequest", "AnnotationReply", "SimTruth",
    "CameraFrame", "encode_request", "decode_request", "encode_reply", "decode_reply",
    "encode_truth", "decode_truth", "encode_frame", "decode_frame", "check_box_inside",
]

MAX_HEADER_BYTES = 64 * 1024
MAX_SMALL_BYTES = 4096
MAX_DETECTIONS = 256
MAX_BUDGET_S = 3600.0

_REQUEST_PREFIX = struct.Struct("<4sHHI")
_REQUEST_MAGIC = b"CREQ"


@dataclass(frozen=True)
class Detection:
    """A trainee detection the operator may see drawn on the frame."""

    box: Box
    confidence: float


@dataclass(frozen=True)
class AnnotationRequest:
    request_id: str
    vehicle: str
    frame_stamp_s: float
    deadline_vehicle_s: float
    budget_s: float
    width_px: int
    height_px: int
    jpeg: bytes
    detections: tuple[Detection, ...] = ()


@dataclass(frozen=True)
class AnnotationReply:
    request_id: str
    operator: str
    box: Box | None  # None: "no target"


@dataclass(frozen=True)
class SimTruth:
    frame_stamp_s: float
    width_px: int
    height_px: int
    box: Box | None  # None: the subject is not visible


def _size(obj: dict[str, Any]) -> tuple[int, int]:
    return as_int(obj["width_px"], "width_px", 1, MAX_DIM_PX), as_int(obj["height_px"], "height_px", 1, MAX_DIM_PX)


def _dumps(obj: dict[str, Any]) -> bytes:
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()


# --- annotation request -------------------------------------------------------------------------

_REQUEST_FIELDS = {"request_id", "vehicle", "frame_stamp_s", "deadline_vehicle_s", "budget_s",
                   "width_px", "height_px"}


def _request_from(obj: dict[str, Any], jpeg: Any) -> AnnotationRequest:
    check_fields(obj, _REQUEST_FIELDS, {"detections"})
    width_px, height_px = _size(obj)
    stamp_s = as_float(obj["frame_stamp_s"], "frame_stamp_s", 0.0)
    raw = obj.get("detections", [])
    if not isinstance(raw, (list, tuple)) or len(raw) > MAX_DETECTIONS:
        raise PayloadError("detections", f"must be a list of at most {MAX_DETECTIONS} detections")
    detections = []
    for i, det in enumerate(raw):
        field = f"detections[{i}]"
        if not isinstance(det, dict):
            raise PayloadError(field, "must be an object {box, confidence}")
        check_fields(det, {"box", "confidence"})
        detections.append(Detection(as_box(det["box"], f"{field}.box", width_px, height_px),
                                    as_float(det["confidence"], f"{field}.confidence", 0.0, 1.0)))
    return AnnotationRequest(
        request_id=as_id(obj["request_id"], "request_id"),
        vehicle=as_name(obj["vehicle"], "vehicle"),
        frame_stamp_s=stamp_s,
        deadline_vehicle_s=as_float(obj["deadline_vehicle_s"], "deadline_vehicle_s", stamp_s),
        budget_s=_budget(obj["budget_s"]),
        width_px=width_px, height_px=height_px,
        jpeg=check_jpeg(jpeg, width_px, height_px, MAX_JPEG_BYTES),
        detections=tuple(detections))


def _budget(value: Any) -> float:
    budget_s = as_float(value, "budget_s", 0.0, MAX_BUDGET_S)
    if budget_s <= 0.0:
        raise PayloadError("budget_s", "must be positive")
    return budget_s


def encode_request(req: AnnotationRequest) -> bytes:
    obj = {name: getattr(req, name) for name in sorted(_REQUEST_FIELDS)}
    obj["detections"] = [{"box": list(d.box), "confidence": d.confidence} for d in req.detections]
    _request_from(obj, req.jpeg)
    header = _dumps(obj)
    if len(header) > MAX_HEADER_BYTES:
        raise PayloadError("header", f"{len(header)} bytes, more than the {MAX_HEADER_BYTES} allowed")
    return _REQUEST_PREFIX.pack(_REQUEST_MAGIC, VERSION, 0, len(header)) + header + bytes(req.jpeg)


def decode_request(data: bytes) -> AnnotationRequest:
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise PayloadError("payload", f"must be bytes, got {type(data).__name__}")
    data = bytes(data)
    if len(data) > _REQUEST_PREFIX.size + MAX_HEADER_BYTES + MAX_JPEG_BYTES:
        raise PayloadError("payload", f"{len(data)} bytes, more than a request may hold")
    if len(data) < _REQUEST_PREFIX.size:
        raise PayloadError("payload", f"{len(data)} bytes, shorter than the {_REQUEST_PREFIX.size}-byte prefix")
    magic, version, _, header_len = _REQUEST_PREFIX.unpack_from(data)
    if magic != _REQUEST_MAGIC:
        raise PayloadError("magic", f"must be {_REQUEST_MAGIC!r}, got {magic!r}")
    check_version(version, VERSION)
    end = _REQUEST_PREFIX.size + header_len
    if header_len > MAX_HEADER_BYTES or end > len(data):
        raise PayloadError("header_len", f"{header_len} bytes do not fit the {len(data)}-byte payload")
    obj = load_json(data[_REQUEST_PREFIX.size:end], MAX_HEADER_BYTES, "header")
    return _request_from(obj, data[end:])


# --- annotation reply ---------------------------------------------------------------------------

def _reply_from(obj: dict[str, Any]) -> AnnotationReply:
    check_fields(obj, {"version", "request_id", "operator", "box"})
    check_version(obj["version"], VERSION)
    box = None if obj["box"] is None else as_box(obj["box"], "box")
    return AnnotationReply(as_id(obj["request_id"], "request_id"), as_name(obj["operator"], "operator"), box)


def encode_reply(reply: AnnotationReply) -> bytes:
    obj = {"version": VERSION, "request_id": reply.request_id, "operator": reply.operator,
           "box": None if reply.box is None else list(reply.box)}
    _reply_from(obj)
    return _dumps(obj)


def decode_reply(data: bytes) -> AnnotationReply:
    """A structurally valid reply; whether its box lies inside the request's image is the link's
    check (:func:`check_box_inside`), since only the request knows the image size."""
    return _reply_from(load_json(data, MAX_SMALL_BYTES))


# --- sim truth ----------------------------------------------------------------------------------

def _truth_from(obj: dict[str, Any]) -> SimTruth:
    check_fields(obj, {"version", "frame_stamp_s", "width_px", "height_px", "box"})
    check_version(obj["version"], VERSION)
    width_px, height_px = _size(obj)
    box = None if obj["box"] is None else as_box(obj["box"], "box", width_px, height_px)
    return SimTruth(as_float(obj["frame_stamp_s"], "frame_stamp_s", 0.0), width_px, height_px, box)


def encode_truth(truth: SimTruth) -> bytes:
    obj = {"version": VERSION, "frame_stamp_s": truth.frame_stamp_s, "width_px": truth.width_px,
           "height_px": truth.height_px, "box": None if truth.box is None else list(truth.box)}
    _truth_from(obj)
    return _dumps(obj)


def decode_truth(data: bytes) -> SimTruth:
    return _truth_from(load_json(data, MAX_SMALL_BYTES))
