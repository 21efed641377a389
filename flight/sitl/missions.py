"""The MAVLink mission protocol for a vehicle that holds no plan: every list is empty.

This vehicle flies commands (COMMAND_LONG / COMMAND_INT), not stored plans. Ground stations
(QGroundControl, MAVProxy) still ask for the mission, fence and rally lists when they connect, and
PX4 answers them, so this vehicle answers as PX4 does for empty plans
(``src/modules/mavlink/mavlink_mission.cpp``), except that it refuses uploads:

=========================  ======================================================================
received                   answer (targeted at the sender's system/component, its mission_type)
=========================  ======================================================================
MISSION_REQUEST_LIST       MISSION_COUNT with count 0, for MISSION (0), FENCE (1) and RALLY (2)
MISSION_COUNT, count 0     MISSION_ACK ACCEPTED (an empty upload clears the plan; PX4 the same)
MISSION_COUNT, count > 0   MISSION_ACK UNSUPPORTED, and a STATUSTEXT saying why (PX4 uploads)
MISSION_CLEAR_ALL          MISSION_ACK ACCEPTED, also for ALL (255) (PX4 the same)
MISSION_ITEM(_INT)         MISSION_ACK ERROR and a STATUSTEXT: no upload in progress (PX4 the same)
MISSION_REQUEST(_INT)      MISSION_ACK ERROR and a STATUSTEXT: the plan is empty (PX4 the same
                           after a list request; when idle PX4 ignores it)
MISSION_ACK                nothing (the ground station closing a download)
=========================  ======================================================================

A mission_type that is none of these gets MISSION_ACK INVALID and a STATUSTEXT that names it. The
vehicle claims no MAV_PROTOCOL_CAPABILITY_MISSION_* bit: it has nothing to exchange.
"""
from __future__ import annotations

import enum

MISSION_TYPE_NAMES = {0: "mission", 1: "fence", 2: "rally"}
"""MAV_MISSION_TYPE values that a plan can have."""
MISSION_TYPE_ALL = 255
"""MAV_MISSION_TYPE_ALL: only MISSION_CLEAR_ALL takes it."""
MAV_COMP_ID_MISSIONPLANNER = 190
"""PX4 also takes mission messages addressed to this component."""
MESSAGES = frozenset({"MISSION_REQUEST_LIST", "MISSION_COUNT", "MISSION_CLEAR_ALL", "MISSION_ITEM",
                      "MISSION_ITEM_INT", "MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"})
"""The mission-protocol messages :func:`answer` handles."""


class MissionResult(enum.IntEnum):
    """MAV_MISSION_RESULT values used in MISSION_ACK (common.xml)."""

    ACCEPTED = 0
    ERROR = 1
    UNSUPPORTED = 3
    INVALID = 5


def answer(mav, msg, src: tuple[int, int]) -> tuple[list, str | None]:
    """The replies to one mission-protocol message, and a reason to send as STATUSTEXT (or None).

    ``mav`` is the vehicle's pymavlink encoder; ``src`` the sender's (system, component).
    """
    kind = msg.get_type()
    mission_type = getattr(msg, "mission_type", 0)
    if kind == "MISSION_ACK":
        return [], None

    def ack(result: MissionResult):
        return mav.mission_ack_encode(src[0], src[1], int(result), mission_type)

    allowed = (*MISSION_TYPE_NAMES, MISSION_TYPE_ALL) if kind == "MISSION_CLEAR_ALL" else tuple(MISSION_TYPE_NAMES)
    if mission_type not in allowed:
        known = ", ".join(f"{k} {v}" for k, v in MISSION_TYPE_NAMES.items())
        return [ack(MissionResult.INVALID)], (f"{kind}: mission type {mission_type} is unknown (known: {known}"
                                              f"{', 255 all' if kind == 'MISSION_CLEAR_ALL' else ''})")
    name = MISSION_TYPE_NAMES.get(mission_type, "all")
    if kind == "MISSION_REQUEST_LIST":
        return [mav.mission_count_encode(src[0], src[1], 0, mission_type)], None
    if kind == "MISSION_CLEAR_ALL":
        return [ack(MissionResult.ACCEPTED)], None
    if kind == "MISSION_COUNT":
        if msg.count == 0:
            return [ack(MissionResult.ACCEPTED)], None
        return [ack(MissionResult.UNSUPPORTED)], (f"{name} upload of {msg.count} items refused: this vehicle "
                                                  "flies commands, it stores no plans")
    if kind in ("MISSION_ITEM", "MISSION_ITEM_INT"):
        return [ack(MissionResult.ERROR)], f"{kind} {msg.seq} ignored: no {name} upload in progress"
    if kind in ("MISSION_REQUEST", "MISSION_REQUEST_INT"):
        return [ack(MissionResult.ERROR)], f"{kind} {msg.seq}: the {name} list is empty"
    raise ValueError(f"{kind} is not a mission-protocol message")
