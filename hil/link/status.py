"""The daemon's status (``curiosity/{vehicle}/status``): what an operator's page shows between requests.

The daemon publishes one at each change of phase, after each action-step and once a second while
it flies, so a page opened mid-mission is up to date within a second. JSON, at most 4 KiB,
validated field by field as every payload of :mod:`hil.link.payloads`:

| field         | type                       | meaning                                              |
|---------------|----------------------------|------------------------------------------------------|
| version       | int                        | 1                                                    |
| vehicle       | str                        | the vehicle's name (a key chunk)                     |
| phase         | str, one of :data:`PHASES` | where the mission is                                 |
| text          | str, ≤ 200 characters      | the same line ``systemctl status`` shows             |
| flight_mode   | str or null, ≤ 32          | the autopilot's mode from telemetry (``"OFFBOARD"``)  |
| armed         | bool                       |                                                      |
| step          | int ≥ 0                    | action-steps taken                                   |
| action        | str or null                | the last step's action (:data:`ACTIONS`)             |
| orbit, angle  | int or null                | the drone's grid point (k, j) after the last step    |
| n_orbits, n_angles | int in [1, 1024]      | the disk's grid, for the page's polar plot           |
| ap, p0        | number in [0, 1] or null   | the trainee's AP on the scene's views now, and at the start |
| clicks        | int ≥ 0                    | annotations received so far                          |
| t_elapsed_s   | number ≥ 0                 | mission time (the paper's t_elapsed)                 |
| mission_s     | number > 0                 | the mission's length                                 |
| operators     | list of str, ≤ 32          | operators online, as the daemon sees them            |
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

from flight.timing import ACTION_NAMES as ACTIONS
from hil.link.fields import (
    VERSION, PayloadError, as_float, as_int, as_name, check_fields, check_version, load_json,
)

PHASES = ("starting", "connecting", "waiting", "taking_off", "flying", "holding", "returning", "landing",
          "landed")
"""Mission phases, in the order a mission meets them ("waiting": for an operator to come online)."""
MAX_STATUS_BYTES = 4096
MAX_TEXT = 200
MAX_OPERATORS = 32


@dataclass(frozen=True)
class VehicleStatus:
    vehicle: str
    phase: str
    text: str = ""
    flight_mode: str | None = None
    armed: bool = False
    step: int = 0
    action: str | None = None
    orbit: int | None = None
    angle: int | None = None
    n_orbits: int = 6
    n_angles: int = 30
    ap: float | None = None
    p0: float | None = None
    clicks: int = 0
    t_elapsed_s: float = 0.0
    mission_s: float = 300.0
    operators: tuple[str, ...] = ()


_FIELDS = {"version", *VehicleStatus.__dataclass_fields__}


def _str(value: Any, field: str, max_len: int, allowed: tuple[str, ...] | None = None) -> str:
    if not isinstance(value, str) or len(value) > max_len or any(ord(c) < 32 for c in value):
        raise PayloadError(field, f"must be a string of at most {max_len} printable characters")
    if allowed is not None and value not in allowed:
        raise PayloadError(field, f"must be one of {', '.join(allowed)}, got {value!r:.40}")
    return value


def _or_none(value: Any, convert, *args):
    return None if value is None else convert(value, *args)


def _status_from(obj: dict[str, Any]) -> VehicleStatus:
    check_fields(obj, _FIELDS)
    check_version(obj["version"], VERSION)
    if not isinstance(obj["armed"], bool):
        raise PayloadError("armed", f"must be true or false, got {type(obj['armed']).__name__}")
    n_orbits = as_int(obj["n_orbits"], "n_orbits", 1, 1024)
    n_angles = as_int(obj["n_angles"], "n_angles", 1, 1024)
    ops = obj["operators"]
    if not isinstance(ops, (list, tuple)) or len(ops) > MAX_OPERATORS:
        raise PayloadError("operators", f"must be a list of at most {MAX_OPERATORS} names")
    if (obj["orbit"] is None) != (obj["angle"] is None):
        raise PayloadError("orbit", "orbit and angle must both be set or both be null")
    return VehicleStatus(
        vehicle=as_name(obj["vehicle"], "vehicle"),
        phase=_str(obj["phase"], "phase", 16, PHASES),
        text=_str(obj["text"], "text", MAX_TEXT),
        flight_mode=_or_none(obj["flight_mode"], _str, "flight_mode", 32),
        armed=obj["armed"],
        step=as_int(obj["step"], "step", 0, 10**9),
        action=_or_none(obj["action"], _str, "action", 16, ACTIONS),
        orbit=_or_none(obj["orbit"], as_int, "orbit", 0, n_orbits - 1),
        angle=_or_none(obj["angle"], as_int, "angle", 0, n_angles - 1),
        n_orbits=n_orbits, n_angles=n_angles,
        ap=_or_none(obj["ap"], as_float, "ap", 0.0, 1.0),
        p0=_or_none(obj["p0"], as_float, "p0", 0.0, 1.0),
        clicks=as_int(obj["clicks"], "clicks", 0, 10**9),
        t_elapsed_s=as_float(obj["t_elapsed_s"], "t_elapsed_s", 0.0),
        mission_s=_positive(obj["mission_s"]),
        operators=tuple(as_name(name, f"operators[{i}]") for i, name in enumerate(ops)))


def _positive(value: Any) -> float:
    out = as_float(value, "mission_s", 0.0)
    if out <= 0:
        raise PayloadError("mission_s", "must be positive")
    return out


def encode_status(status: VehicleStatus) -> bytes:
    """JSON bytes of ``status``; the text's control characters become spaces and it is cut to
    :data:`MAX_TEXT` characters (it is for people); every other field must already be valid."""
    import json

    obj = {"version": VERSION, **asdict(status)}
    obj["text"] = "".join(c if ord(c) >= 32 else " " for c in str(status.text))[:MAX_TEXT]
    obj["operators"] = list(status.operators)
    _status_from(obj)
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()


def decode_status(data: bytes) -> VehicleStatus:
    return _status_from(load_json(data, MAX_STATUS_BYTES))
