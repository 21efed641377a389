"""Building the message of each channel from what a caller passes, checked field by field.

Pure functions, no I/O: each returns the JSON-ready dict of one message, or raises ValueError
naming the field at fault (NaN, infinity, a wrong shape or type, a value out of range). Times
``t_ns`` are on the vehicle clock in nanoseconds (a non-negative int); boxes are pixels
``x1, y1, x2, y2`` with ``x1 <= x2`` and ``y1 <= y2`` (DESIGN §6).

| builder                | channel              | fields written (JSON)                                   |
|------------------------|----------------------|---------------------------------------------------------|
| ``image``              | /camera/image        | timestamp, frame_id, format "jpeg", data (base64)       |
| ``annotations``        | /camera/annotations  | points: one closed box per item; texts: its label       |
| ``location``           | /vehicle/location    | timestamp, frame_id, latitude/longitude deg, altitude m, |
|                        |                      | position_covariance m² (ENU), its type, heading rad     |
| ``transform``          | /tf                  | timestamp, parent/child frame, translation m, rotation  |
| ``policy_step``        | /policy/step         | index, action, action_name, t_i_s, t_model_s,           |
|                        |                      | t_elapsed_s, ap, p0, reward{r_l, r_behave, r_time, r_n, |
|                        |                      | reward, win}, clicks, q_values (6 or null),             |
|                        |                      | grid{orbit, angle}, optionally t_parts_s{frame_wait,     |
|                        |                      | decide, act} (vehicle s, adding up to t_i_s)            |
| ``annotation_request`` | /annotation/request  | request_id, deadline_ns, frame_t_ns, operators          |
| ``annotation_reply``   | /annotation/reply    | request_id, operator, status, reason, no_target,        |
|                        |                      | box_px (4 or null), raw                                 |
| ``log_line``           | /log                 | timestamp, level, message, name, file, line             |

Annotation colours (RGBA, 0..1): ground truth green, tracked box blue, detections orange with
their confidence as label ("0.87"); see ``TRUTH_RGBA``, ``TRACKED_RGBA``, ``DETECTION_RGBA``.
"""
from __future__ import annotations

import base64
import math
from collections.abc import Mapping, Sequence

import numpy as np

from logs.schemas import ACTION_NAMES, LOG_LEVELS

TRUTH_RGBA = (0.1, 0.9, 0.2, 1.0)
TRACKED_RGBA = (0.1, 0.55, 1.0, 1.0)
DETECTION_RGBA = (1.0, 0.55, 0.0, 1.0)
LABEL_BACKGROUND_RGBA = (0.0, 0.0, 0.0, 0.6)
TRANSPARENT = (0.0, 0.0, 0.0, 0.0)
RAW_MAX_CHARS = 2000
"""A rejected reply's payload is kept up to this many characters."""
REWARD_KEYS = ("r_l", "r_behave", "r_time", "r_n", "reward")


# --- checks --------------------------------------------------------------------------------------

def check_t_ns(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ValueError(f"{name} must be a non-negative int (ns on the vehicle clock), got {value!r}")
    return int(value)


def check_count(name: str, value, hi: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0 or (
            hi is not None and value > hi):
        span = f"0..{hi}" if hi is not None else "a non-negative int"
        raise ValueError(f"{name} must be {span}, got {value!r}")
    return int(value)


def check_real(name: str, value, lo: float | None = None, hi: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a number, got {type(value).__name__} {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        raise ValueError(f"{name} must lie in [{lo}, {hi}], got {value!r}")
    return value


def check_text(name: str, value, *, empty: bool = False) -> str:
    if not isinstance(value, str) or (not empty and not value):
        raise ValueError(f"{name} must be a {'' if empty else 'non-empty '}string, got {value!r}")
    return value


def check_array(name: str, value, shape: tuple[int, ...]) -> np.ndarray:
    """``value`` as a finite float array of ``shape`` (-1: any length on that axis)."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be numbers of shape {shape}, got {value!r}") from exc
    if arr.ndim != len(shape) or any(s not in (-1, n) for s, n in zip(shape, arr.shape)):
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite, got {arr.tolist()!r}")
    return arr


def check_box(name: str, value) -> list[float]:
    x1, y1, x2, y2 = check_array(name, value, (4,)).tolist()
    if x2 < x1 or y2 < y1:
        raise ValueError(f"{name} must be x1,y1,x2,y2 with x1 <= x2 and y1 <= y2, got {[x1, y1, x2, y2]}")
    return [x1, y1, x2, y2]


def stamp(t_ns: int) -> dict:
    """A Foxglove time from ns."""
    return {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}


def _color(rgba) -> dict:
    return dict(zip("rgba", (float(c) for c in rgba)))


# --- builders ------------------------------------------------------------------------------------

def image(t_ns: int, jpeg: bytes, frame_id: str) -> dict:
    t_ns = check_t_ns("t_ns", t_ns)
    if not isinstance(jpeg, (bytes, bytearray, memoryview)) or bytes(jpeg[:2]) != b"\xff\xd8":
        head = bytes(jpeg[:8]) if isinstance(jpeg, (bytes, bytearray, memoryview)) else type(jpeg).__name__
        raise ValueError(f"jpeg must be JPEG bytes (starting FF D8), got {head!r}")
    return {"timestamp": stamp(t_ns), "frame_id": check_text("frame_id", frame_id), "format": "jpeg",
            "data": base64.b64encode(bytes(jpeg)).decode("ascii")}


def _box_items(ts: dict, box: list[float], rgba, label: str) -> tuple[dict, dict]:
    x1, y1, x2, y2 = box
    corners = [{"x": x1, "y": y1}, {"x": x2, "y": y1}, {"x": x2, "y": y2}, {"x": x1, "y": y2}]
    points = {"timestamp": ts, "type": 2, "points": corners, "outline_color": _color(rgba),
              "outline_colors": [], "fill_color": _color(TRANSPARENT), "thickness": 2.0}
    text = {"timestamp": ts, "position": {"x": x1, "y": y1}, "text": label, "font_size": 12.0,
            "text_color": _color(rgba), "background_color": _color(LABEL_BACKGROUND_RGBA)}
    return points, text


def _or_empty(value, empty_shape):
    """An empty sequence (or None) as an empty array of ``empty_shape``, so its shape checks."""
    try:
        return np.zeros(empty_shape) if value is None or len(value) == 0 else value
    except TypeError:
        return value


def annotations(t_ns: int, truth_box_px=None, tracked_box_px=None, detection_boxes_px=(),
                detection_confidences=()) -> dict:
    """Ground truth, tracked box (either may be None) and detections (N×4 boxes, N confidences)."""
    ts = stamp(check_t_ns("t_ns", t_ns))
    items = []
    if truth_box_px is not None:
        items.append(_box_items(ts, check_box("truth_box_px", truth_box_px), TRUTH_RGBA, "truth"))
    if tracked_box_px is not None:
        items.append(_box_items(ts, check_box("tracked_box_px", tracked_box_px), TRACKED_RGBA, "tracked"))
    boxes = check_array("detection_boxes_px", _or_empty(detection_boxes_px, (0, 4)), (-1, 4))
    confs = check_array("detection_confidences", _or_empty(detection_confidences, (0,)), (-1,))
    if len(confs) != len(boxes):
        raise ValueError(f"detection_confidences must have one value per box: {len(confs)} for {len(boxes)} boxes")
    for i, (box, c) in enumerate(zip(boxes, confs)):
        check_real(f"detection_confidences[{i}]", c, 0.0, 1.0)
        items.append(_box_items(ts, check_box(f"detection_boxes_px[{i}]", box), DETECTION_RGBA, f"{c:.2f}"))
    return {"circles": [], "points": [p for p, _ in items], "texts": [t for _, t in items]}


def annotation_boxes(message: dict) -> dict[str, list[float]]:
    """An :func:`annotations` message read back: each box as x1, y1, x2, y2 by its label ("truth",
    "tracked", or a detection's confidence; a later box of the same label wins)."""
    out = {}
    for points, text in zip(message["points"], message["texts"]):
        xs, ys = [p["x"] for p in points["points"]], [p["y"] for p in points["points"]]
        out[text["text"]] = [min(xs), min(ys), max(xs), max(ys)]
    return out


def location(t_ns: int, lat_deg, lon_deg, alt_m, heading_deg=None, position_covariance_m2=None,
             frame_id: str = "vehicle") -> dict:
    """A WGS84 fix; ``heading_deg`` clockwise from north; covariance 3×3 ENU in m² (or None)."""
    msg = {"timestamp": stamp(check_t_ns("t_ns", t_ns)), "frame_id": check_text("frame_id", frame_id),
           "latitude": check_real("lat_deg", lat_deg, -90.0, 90.0),
           "longitude": check_real("lon_deg", lon_deg, -180.0, 180.0),
           "altitude": check_real("alt_m", alt_m)}
    if position_covariance_m2 is None:
        msg["position_covariance"], msg["position_covariance_type"] = [0.0] * 9, 0
    else:
        cov = check_array("position_covariance_m2", position_covariance_m2, (3, 3))
        msg["position_covariance"], msg["position_covariance_type"] = cov.ravel().tolist(), 3
    if heading_deg is not None:
        msg["heading"] = math.radians(check_real("heading_deg", heading_deg) % 360.0)
    return msg


def transform(t_ns: int, parent_frame: str, child_frame: str, translation_m, rotation_xyzw) -> dict:
    """The child frame's pose in the parent frame: translation in metres, unit quaternion x,y,z,w."""
    t = check_array("translation_m", translation_m, (3,))
    q = check_array("rotation_xyzw", rotation_xyzw, (4,))
    if abs(float(np.linalg.norm(q)) - 1.0) > 1e-3:
        raise ValueError(f"rotation_xyzw must be a unit quaternion, got norm {np.linalg.norm(q):.6g}")
    return {"timestamp": stamp(check_t_ns("t_ns", t_ns)),
            "parent_frame_id": check_text("parent_frame", parent_frame),
            "child_frame_id": check_text("child_frame", child_frame),
            "translation": dict(zip("xyz", t.tolist())), "rotation": dict(zip("xyzw", q.tolist()))}


def _reward(reward) -> dict:
    if not isinstance(reward, Mapping):
        raise ValueError(f"reward must be a mapping of {REWARD_KEYS + ('win',)}, got {reward!r}")
    extra = set(reward) - set(REWARD_KEYS) - {"win"}
    if extra:
        raise ValueError(f"reward has unknown keys {sorted(extra)}; expected {REWARD_KEYS + ('win',)}")
    out = {}
    for key in REWARD_KEYS:
        if key not in reward:
            raise ValueError(f"reward['{key}'] is missing")
        out[key] = check_real(f"reward['{key}']", reward[key])
    win = reward.get("win", False)
    if not isinstance(win, (bool, np.bool_)):
        raise ValueError(f"reward['win'] must be a bool, got {win!r}")
    out["win"] = bool(win)
    return out


STEP_PARTS = ("frame_wait", "decide", "act")
"""The parts of a step's t_i in ``/policy/step``'s optional ``t_parts_s``."""


def policy_step(index, action, t_i_s, t_model_s, t_elapsed_s, ap, p0, reward: Mapping, clicks,
                orbit, angle, q_values=None, t_parts_s: Mapping | None = None) -> dict:
    action = check_count("action", action, hi=len(ACTION_NAMES) - 1)
    parts = {}
    if t_parts_s is not None:
        if not isinstance(t_parts_s, Mapping) or set(t_parts_s) != set(STEP_PARTS):
            raise ValueError(f"t_parts_s must map exactly {', '.join(STEP_PARTS)} to seconds, got {t_parts_s!r}")
        parts = {"t_parts_s": {k: check_real(f"t_parts_s.{k}", t_parts_s[k], lo=0.0) for k in STEP_PARTS}}
    return {"index": check_count("index", index), "action": action, "action_name": ACTION_NAMES[action],
            "t_i_s": check_real("t_i_s", t_i_s, lo=0.0), "t_model_s": check_real("t_model_s", t_model_s, lo=0.0),
            "t_elapsed_s": check_real("t_elapsed_s", t_elapsed_s, lo=0.0),
            "ap": check_real("ap", ap, 0.0, 1.0), "p0": check_real("p0", p0, 0.0, 1.0),
            "reward": _reward(reward), "clicks": check_count("clicks", clicks),
            "q_values": None if q_values is None else check_array("q_values", q_values, (len(ACTION_NAMES),)).tolist(),
            "grid": {"orbit": check_count("orbit", orbit), "angle": check_count("angle", angle)}, **parts}


def annotation_request(t_ns: int, request_id: str, deadline_ns: int, frame_t_ns=None,
                       operators: Sequence[str] = ()) -> dict:
    t_ns = check_t_ns("t_ns", t_ns)
    deadline_ns = check_t_ns("deadline_ns", deadline_ns)
    if deadline_ns < t_ns:
        raise ValueError(f"deadline_ns {deadline_ns} lies before the request's t_ns {t_ns}")
    if isinstance(operators, str):
        raise ValueError(f"operators must be a sequence of names, got the string {operators!r}")
    return {"request_id": check_text("request_id", request_id), "deadline_ns": deadline_ns,
            "frame_t_ns": None if frame_t_ns is None else check_t_ns("frame_t_ns", frame_t_ns),
            "operators": [check_text(f"operators[{i}]", o) for i, o in enumerate(operators)]}


def annotation_reply(t_ns: int, request_id, operator: str, status: str, box_px=None,
                     no_target: bool = False, reason=None, raw=None) -> dict:
    """An accepted reply carries a box or ``no_target``, no reason; a rejected one, its reason
    (and, if it was unreadable, ``raw``: the payload as received, clipped to RAW_MAX_CHARS)."""
    check_t_ns("t_ns", t_ns)
    if status not in ("accepted", "rejected"):
        raise ValueError(f"status must be 'accepted' or 'rejected', got {status!r}")
    if not isinstance(no_target, (bool, np.bool_)):
        raise ValueError(f"no_target must be a bool, got {no_target!r}")
    box = None if box_px is None else check_box("box_px", box_px)
    if status == "accepted":
        check_text("request_id", request_id)
        if (box is None) == (not no_target):
            raise ValueError("an accepted reply needs exactly one of box_px or no_target=True")
        if reason is not None or raw is not None:
            raise ValueError("an accepted reply has no reason and no raw payload")
    else:
        if request_id is not None:
            check_text("request_id", request_id)
        check_text("reason", reason)
        if raw is not None:
            raw = check_text("raw", raw, empty=True)[:RAW_MAX_CHARS]
    return {"request_id": request_id, "operator": check_text("operator", operator), "status": status,
            "reason": reason, "no_target": bool(no_target), "box_px": box, "raw": raw}


def log_line(t_ns: int, message: str, level: str = "info", name: str = "curiosity", file: str = "",
             line: int = 0) -> dict:
    if level not in LOG_LEVELS:
        raise ValueError(f"level must be one of {list(LOG_LEVELS)}, got {level!r}")
    return {"timestamp": stamp(check_t_ns("t_ns", t_ns)), "level": LOG_LEVELS[level],
            "message": check_text("message", message, empty=True), "name": check_text("name", name),
            "file": check_text("file", file, empty=True), "line": check_count("line", line)}
