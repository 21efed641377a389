"""The MCAP channels of a mission log (DESIGN.md §5) and the JSON schemas of their messages.

Every channel is JSON-encoded (MCAP message encoding ``json``, schema encoding ``jsonschema``).
The five Foxglove types are written with Foxglove's schema names, so Foxglove picks its Image,
Map, 3D and Log panels for them; their fields follow Foxglove's published message definitions
(times as ``{"sec", "nsec"}``, colours as RGBA in 0..1, image bytes base64). The three project
types are this project's own, versioned by ``SCHEMA_VERSION`` (written in the log's metadata).

| topic                 | schema                        | one message per                             |
|-----------------------|-------------------------------|---------------------------------------------|
| /camera/image         | foxglove.CompressedImage      | camera frame (JPEG)                         |
| /camera/annotations   | foxglove.ImageAnnotations     | frame: ground truth, tracked, detections    |
| /vehicle/location     | foxglove.LocationFix          | position fix (WGS84)                        |
| /tf                   | foxglove.FrameTransform       | transform between two frames                |
| /policy/step          | curiosity.PolicyStep          | action-step of the mission loop (DESIGN §4) |
| /annotation/request   | curiosity.AnnotationRequest   | request sent to the operators               |
| /annotation/reply     | curiosity.AnnotationReply     | reply received (accepted or rejected)       |
| /log                  | foxglove.Log                  | text log line                               |

The fields of each message are tabled in ``logs.records``, which builds them.
"""
from __future__ import annotations

from dataclasses import dataclass

SCHEMA_VERSION = 1
"""Version of the project's own schemas (``curiosity.*``); bumped on any change of their fields."""

ACTION_NAMES = ("stay", "request", "left", "right", "forward", "backward")
"""Algorithm 1's actions in index order (the same tuple as ``flight.timing.ACTION_NAMES``, which
``logs`` may not import; a test keeps the two equal)."""

LOG_LEVELS = {"unknown": 0, "debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}
"""``foxglove.LogLevel`` values by name."""


def _num(description: str = "", **extra) -> dict:
    return {"type": "number", "description": description, **extra}


def _int(description: str = "", **extra) -> dict:
    return {"type": "integer", "description": description, **extra}


def _str(description: str = "", **extra) -> dict:
    return {"type": "string", "description": description, **extra}


def _obj(title: str, description: str, properties: dict, *, closed: bool = False,
         optional: tuple[str, ...] = ()) -> dict:
    """An object schema whose properties are all required but ``optional`` (the writer writes them)."""
    schema = {"title": title, "description": description, "type": "object",
              "properties": properties, "required": [k for k in properties if k not in optional]}
    if closed:
        schema["additionalProperties"] = False
    return schema


def _time(description: str) -> dict:
    return {"type": "object", "title": "time", "description": description,
            "properties": {"sec": _int(minimum=0), "nsec": _int(minimum=0, maximum=999_999_999)},
            "required": ["sec", "nsec"]}


def _color(description: str) -> dict:
    return _obj("foxglove.Color", description,
                {c: _num(f"{name} value between 0 and 1", minimum=0, maximum=1)
                 for c, name in zip("rgba", ("Red", "Green", "Blue", "Alpha"))})


def _point2(description: str) -> dict:
    return _obj("foxglove.Point2", description, {"x": _num("x, pixels"), "y": _num("y, pixels")})


def _vector3(description: str) -> dict:
    return _obj("foxglove.Vector3", description, {k: _num() for k in "xyz"})


def _enum(title: str, names: dict[str, int], description: str) -> dict:
    return {"title": title, "description": description,
            "oneOf": [{"title": n.upper(), "const": v} for n, v in names.items()]}


COMPRESSED_IMAGE = _obj("foxglove.CompressedImage", "A compressed image", {
    "timestamp": _time("Timestamp of the image (vehicle clock)"),
    "frame_id": _str("Frame of reference of the image (camera optical frame)"),
    "data": _str("Compressed image data", contentEncoding="base64"),
    "format": _str("Image format: jpeg"),
})

_POINTS_TYPES = {"unknown": 0, "points": 1, "line_loop": 2, "line_strip": 3, "line_list": 4}
IMAGE_ANNOTATIONS = _obj("foxglove.ImageAnnotations", "Array of annotations for a 2D image", {
    "circles": {"type": "array", "maxItems": 0, "description": "Circle annotations (none written)"},
    "points": {"type": "array", "description": "Boxes, as closed polygons of their four corners",
               "items": _obj("foxglove.PointsAnnotation", "An array of points on a 2D image", {
                   "timestamp": _time("Timestamp of annotation"),
                   "type": _enum("foxglove.PointsAnnotationType", _POINTS_TYPES, "Type of points"),
                   "points": {"type": "array", "items": _point2("Corner in image pixels")},
                   "outline_color": _color("Outline color"),
                   "outline_colors": {"type": "array", "items": _color("Per-segment color")},
                   "fill_color": _color("Fill color"),
                   "thickness": _num("Stroke thickness in pixels", minimum=0),
               })},
    "texts": {"type": "array", "description": "Box labels",
              "items": _obj("foxglove.TextAnnotation", "A text label on a 2D image", {
                  "timestamp": _time("Timestamp of annotation"),
                  "position": _point2("Bottom-left origin of the text in image pixels"),
                  "text": _str("Text to display"),
                  "font_size": _num("Font size in pixels", minimum=0),
                  "text_color": _color("Text color"),
                  "background_color": _color("Background fill color"),
              })},
})

_COVARIANCE_TYPES = {"unknown": 0, "approximated": 1, "diagonal_known": 2, "known": 3}
LOCATION_FIX = _obj("foxglove.LocationFix", "A navigation satellite fix", {
    "timestamp": _time("Timestamp of the fix (vehicle clock)"),
    "frame_id": _str("Frame of the sensor"),
    "latitude": _num("Latitude in degrees", minimum=-90, maximum=90),
    "longitude": _num("Longitude in degrees", minimum=-180, maximum=180),
    "altitude": _num("Altitude in metres"),
    "position_covariance": {"type": "array", "items": _num(), "minItems": 9, "maxItems": 9,
                            "description": "Position covariance (m^2), ENU, row-major"},
    "position_covariance_type": _enum("foxglove.PositionCovarianceType", _COVARIANCE_TYPES,
                                      "Type of position_covariance"),
    "heading": _num("Heading (yaw) in radians, clockwise from north"),
}, optional=("heading",))

FRAME_TRANSFORM = _obj("foxglove.FrameTransform", "A transform between two reference frames", {
    "timestamp": _time("Timestamp of transform (vehicle clock)"),
    "parent_frame_id": _str("Name of the parent frame"),
    "child_frame_id": _str("Name of the child frame"),
    "translation": _vector3("Child origin in the parent frame, metres"),
    "rotation": _obj("foxglove.Quaternion", "Child orientation in the parent frame",
                     {k: _num() for k in "xyzw"}),
})

LOG = _obj("foxglove.Log", "A log message", {
    "timestamp": _time("Timestamp of log message (vehicle clock)"),
    "level": _enum("foxglove.LogLevel", LOG_LEVELS, "Log level"),
    "message": _str("Log message"),
    "name": _str("Process or node name"),
    "file": _str("Filename"),
    "line": _int("Line number in the file", minimum=0),
})

_NUM_OR_NULL = {"type": ["number", "null"]}
POLICY_STEP = _obj("curiosity.PolicyStep", "One action-step of the mission loop", {
    "index": _int("Step index from 0", minimum=0),
    "action": _int("Action index (Algorithm 1)", minimum=0, maximum=5),
    "action_name": {"enum": list(ACTION_NAMES), "description": "Action name"},
    "t_i_s": _num("t_i measured: what the step really took, s", minimum=0),
    "t_model_s": _num("t_i by the paper's time model for this action, s", minimum=0),
    "t_elapsed_s": _num("Mission time elapsed at the end of the step, s", minimum=0),
    "ap": _num("Trainee AP after the step", minimum=0, maximum=1),
    "p0": _num("P_0: trainee AP at the start of the mission", minimum=0, maximum=1),
    "reward": _obj("curiosity.RewardTerms", "Reward terms (paper §Reward)", {
        "r_l": _num("R_l, learning reward"), "r_behave": _num("R_behave, annoyance"),
        "r_time": _num("R_time = -c_t t_i"), "r_n": _num("R_n"), "reward": _num("R_T, total"),
        "win": {"type": "boolean", "description": "Win condition met"},
    }, closed=True),
    "clicks": _int("Operator clicks so far (cumulative)", minimum=0),
    "q_values": {"type": ["array", "null"], "items": _num(), "minItems": 6, "maxItems": 6,
                 "description": "Q-values of the six actions, or null for a policy without them"},
    "grid": _obj("curiosity.GridPoint", "Disk grid point after the step", {
        "orbit": _int("Orbit index k (0 innermost)", minimum=0),
        "angle": _int("Angle index j (alpha = j * 12 deg)", minimum=0),
    }, closed=True),
    "t_parts_s": _obj("curiosity.StepTimeParts", "Where t_i went, vehicle seconds (the daemon's steps; "
                      "they add up to t_i)", {
        "frame_wait": _num("From the daemon free for the step to a frame to decide on (after a move: "
                           "one taken at the new grid point)", minimum=0),
        "decide": _num("The frame's view, the detections and the policy's decision", minimum=0),
        "act": _num("The command carried out: the flight, the round padded to t_train, the request", minimum=0),
    }, closed=True),
}, closed=True, optional=("t_parts_s",))

_BOX_OR_NULL = {"type": ["array", "null"], "items": _num(), "minItems": 4, "maxItems": 4,
                "description": "Box in the frame's pixels, x1,y1,x2,y2, or null"}
ANNOTATION_REQUEST = _obj("curiosity.AnnotationRequest", "A request for a box, sent to the operators", {
    "request_id": _str("Request id", minLength=1),
    "deadline_ns": _int("Deadline on the vehicle clock, ns", minimum=0),
    "frame_t_ns": {"type": ["integer", "null"], "description": "Timestamp of the frame sent, ns"},
    "operators": {"type": "array", "items": _str(), "description": "Operators online when sent"},
}, closed=True)

ANNOTATION_REPLY = _obj("curiosity.AnnotationReply", "A reply received from an operator", {
    "request_id": {"type": ["string", "null"], "description": "Request id (null if unreadable)"},
    "operator": _str("Operator who replied"),
    "status": {"enum": ["accepted", "rejected"], "description": "What the daemon did with it"},
    "reason": {"type": ["string", "null"], "description": "Why it was rejected (null if accepted)"},
    "no_target": {"type": "boolean", "description": "The operator saw no target"},
    "box_px": _BOX_OR_NULL,
    "raw": {"type": ["string", "null"], "description": "Payload as received, clipped (rejected only)"},
}, closed=True)


@dataclass(frozen=True)
class ChannelSpec:
    """One MCAP channel: its topic, schema name and JSON schema."""

    topic: str
    schema_name: str
    schema: dict


CHANNELS = {c.topic: c for c in (
    ChannelSpec("/camera/image", "foxglove.CompressedImage", COMPRESSED_IMAGE),
    ChannelSpec("/camera/annotations", "foxglove.ImageAnnotations", IMAGE_ANNOTATIONS),
    ChannelSpec("/vehicle/location", "foxglove.LocationFix", LOCATION_FIX),
    ChannelSpec("/tf", "foxglove.FrameTransform", FRAME_TRANSFORM),
    ChannelSpec("/policy/step", "curiosity.PolicyStep", POLICY_STEP),
    ChannelSpec("/annotation/request", "curiosity.AnnotationRequest", ANNOTATION_REQUEST),
    ChannelSpec("/annotation/reply", "curiosity.AnnotationReply", ANNOTATION_REPLY),
    ChannelSpec("/log", "foxglove.Log", LOG),
)}
"""Every channel of a mission log, by topic (DESIGN.md §5)."""
