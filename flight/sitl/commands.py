"""COMMAND_LONG / COMMAND_INT handling: what each supported command does and how it is answered.

Every command addressed to the vehicle gets exactly one COMMAND_ACK (sent by the caller) with the
:class:`~flight.sitl.modes.Result` returned here, and a human reason that the vehicle also sends
as STATUSTEXT when the command is refused. Unknown commands are UNSUPPORTED; known commands with
unusable arguments (NaN where a value is needed, a latitude out of range, an unknown frame, a mode
that does not exist) are DENIED. Nothing here raises on bad input.

Supported: COMPONENT_ARM_DISARM (400), NAV_TAKEOFF (22), DO_REPOSITION (192, COMMAND_INT in
frames GLOBAL / GLOBAL_INT (AMSL) and GLOBAL_RELATIVE_ALT(_INT), or COMMAND_LONG with degrees in
p5/p6), DO_SET_MODE (176, PX4 AUTO sub-modes hold, take-off, return, land), NAV_LAND (21),
NAV_RETURN_TO_LAUNCH (20), DO_CHANGE_SPEED (178), REQUEST_MESSAGE (512),
REQUEST_AUTOPILOT_CAPABILITIES (520), SET_MESSAGE_INTERVAL (511: a positive interval in µs, 0 for
the default rate, -1 to stop; a stopped stream starts again on a later 0 or positive interval).

A refusal's reason longer than 50 bytes reaches the ground station whole, as chunked STATUSTEXT.
The mission protocol (MISSION_* messages, not commands) is answered in :mod:`flight.sitl.missions`.
"""
from __future__ import annotations

import math
from typing import Protocol

from flight.sitl.modes import PX4_MAIN_AUTO, Answer, Result
from flight.sitl.telemetry import MSG_AUTOPILOT_VERSION, ON_REQUEST

CMD_NAV_RETURN_TO_LAUNCH = 20
CMD_NAV_LAND = 21
CMD_NAV_TAKEOFF = 22
CMD_DO_SET_MODE = 176
CMD_DO_CHANGE_SPEED = 178
CMD_DO_REPOSITION = 192
CMD_COMPONENT_ARM_DISARM = 400
CMD_SET_MESSAGE_INTERVAL = 511
CMD_REQUEST_MESSAGE = 512
CMD_REQUEST_AUTOPILOT_CAPABILITIES = 520
FORCE_DISARM_MAGIC = 21196
"""COMPONENT_ARM_DISARM p2 that forces a disarm in flight (MAVLink common.xml)."""

FRAME_GLOBAL = 0
FRAME_GLOBAL_RELATIVE_ALT = 3
FRAME_GLOBAL_INT = 5
FRAME_GLOBAL_RELATIVE_ALT_INT = 6
_AMSL_FRAMES = (FRAME_GLOBAL, FRAME_GLOBAL_INT)
_RELATIVE_FRAMES = (FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT)


class VehicleContext(Protocol):
    """What command handling needs from the vehicle (implemented by ``SitlVehicle``)."""

    logic: object
    state: object
    scheduler: object
    home_alt_m: float

    def goto_global(self, lat_deg: float, lon_deg: float, alt_amsl_m: float, yaw_rad: float | None) -> Answer: ...

    def takeoff(self, alt_amsl_m: float | None) -> Answer: ...

    def queue_message(self, msg_id: int) -> None: ...


def _finite(*values: float) -> bool:
    return all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)


def handle_command(v: VehicleContext, command: int, p: list[float], *, frame: int | None = None,
                   x: int | None = None, y: int | None = None, z: float | None = None) -> Answer:
    """Run one command. ``p`` is param1..param7 (COMMAND_LONG) or param1..param4 plus NaNs
    (COMMAND_INT, whose x/y/z and frame come separately)."""
    s = v.state
    logic = v.logic
    if command == CMD_COMPONENT_ARM_DISARM:
        if p[0] == 1.0:
            return logic.arm(s)
        if p[0] == 0.0:
            return logic.disarm(s, force=p[1] == FORCE_DISARM_MAGIC)
        return Result.DENIED, f"COMPONENT_ARM_DISARM param1 must be 0 or 1, got {p[0]}"
    if command == CMD_NAV_TAKEOFF:
        return v.takeoff(p[6] if _finite(p[6]) else None)
    if command == CMD_DO_REPOSITION:
        return _reposition(v, p, frame, x, y, z)
    if command == CMD_DO_SET_MODE:
        return _set_mode(v, p)
    if command == CMD_NAV_LAND:
        return logic.land(s)
    if command == CMD_NAV_RETURN_TO_LAUNCH:
        return logic.return_to_launch(s)
    if command == CMD_DO_CHANGE_SPEED:
        if p[0] not in (0.0, 1.0):
            return Result.DENIED, f"DO_CHANGE_SPEED: speed type {p[0]} is not air (0) or ground (1)"
        if p[1] == -1.0:
            return Result.ACCEPTED, "speed unchanged"
        if p[1] == -2.0:
            logic.goto_speed_mps = None
            return Result.ACCEPTED, "speed back to MPC_XY_CRUISE"
        return logic.change_speed(p[1])
    if command == CMD_REQUEST_MESSAGE:
        if not _finite(p[0]) or int(p[0]) != p[0] or int(p[0]) not in ON_REQUEST:
            return Result.DENIED, f"REQUEST_MESSAGE: message {p[0]} is not available"
        v.queue_message(int(p[0]))
        return Result.ACCEPTED, "sending"
    if command == CMD_REQUEST_AUTOPILOT_CAPABILITIES:
        if p[0] != 1.0:
            return Result.DENIED, "REQUEST_AUTOPILOT_CAPABILITIES param1 must be 1"
        v.queue_message(MSG_AUTOPILOT_VERSION)
        return Result.ACCEPTED, "sending"
    if command == CMD_SET_MESSAGE_INTERVAL:
        if not _finite(p[0], p[1]) or int(p[0]) != p[0]:
            return Result.DENIED, "SET_MESSAGE_INTERVAL needs a message id and an interval"
        if not v.scheduler.set_interval_us(int(p[0]), p[1]):
            return Result.DENIED, f"SET_MESSAGE_INTERVAL: message {int(p[0])} is not streamed"
        return Result.ACCEPTED, "interval set"
    return Result.UNSUPPORTED, f"command {command} is not supported"


def _reposition(v: VehicleContext, p: list[float], frame: int | None, x: int | None, y: int | None,
                z: float | None) -> Answer:
    s = v.state
    if frame is None:  # COMMAND_LONG: degrees in p5/p6, AMSL metres in p7
        lat, lon, alt, relative = p[4], p[5], p[6], False
    else:
        if frame not in _AMSL_FRAMES + _RELATIVE_FRAMES:
            return Result.DENIED, f"DO_REPOSITION: frame {frame} is not supported (use 0 GLOBAL)"
        lat = x / 1e7 if x not in (None, 0, 0x7FFFFFFF) else math.nan
        lon = y / 1e7 if y not in (None, 0, 0x7FFFFFFF) else math.nan
        alt, relative = (z if z is not None else math.nan), frame in _RELATIVE_FRAMES
    # NaN means "keep the current one" (MAVLink DO_REPOSITION).
    if math.isnan(lat) != math.isnan(lon):
        return Result.DENIED, "DO_REPOSITION: give both latitude and longitude, or neither"
    if math.isnan(lat):
        lat, lon = s.lat_deg, s.lon_deg
    if math.isnan(alt):
        alt, relative = s.alt_m, False
    if not _finite(lat, lon, alt) or not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        return Result.DENIED, f"DO_REPOSITION: position ({lat}, {lon}, {alt}) is not valid"
    if relative:
        alt = alt + v.home_alt_m
    yaw = p[3] if _finite(p[3]) else None
    if _finite(p[0]) and p[0] > 0:
        answer = v.logic.change_speed(p[0])
        if answer[0] is not Result.ACCEPTED:
            return answer
    return v.goto_global(lat, lon, alt, yaw)


def _set_mode(v: VehicleContext, p: list[float]) -> Answer:
    if not _finite(p[0], p[1]) or not (int(p[0]) & 1):
        return Result.DENIED, "DO_SET_MODE: only PX4 custom modes (flag 1) are supported"
    main = int(p[1])
    sub = int(p[2]) if _finite(p[2]) else 0
    if main != PX4_MAIN_AUTO:
        return Result.DENIED, f"DO_SET_MODE: main mode {main} needs a pilot; this vehicle flies AUTO (4) only"
    s, logic = v.state, v.logic
    if sub == 3:
        return logic.hold(s)
    if sub == 5:
        return logic.return_to_launch(s)
    if sub == 6:
        return logic.land(s)
    if sub == 2:
        return v.takeoff(None)
    return Result.DENIED, f"DO_SET_MODE: AUTO sub-mode {sub} is not supported (hold 3, take-off 2, return 5, land 6)"
