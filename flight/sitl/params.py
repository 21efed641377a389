"""The vehicle's MAVLink parameters (PX4 names), with the typing rules MAVSDK relies on.

A parameter is REAL32 or INT32. On the wire (PARAM_VALUE / PARAM_SET) the value always travels in
a float field; PX4 packs an INT32 byte for byte into that field instead of converting it, and
MAVSDK expects exactly that. A PARAM_SET is accepted only when its type matches the stored one and
its value is finite and inside the parameter's range; a rejected set is answered with the current
value (so the sender sees its value was not taken), as PX4 does.

The defaults are PX4's, except where the parameter's note says otherwise.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass

MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: its PX4 name, type, default, range and meaning."""

    name: str
    type: int
    default: float
    min: float
    max: float
    doc: str


PARAM_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("MIS_TAKEOFF_ALT", MAV_PARAM_TYPE_REAL32, 2.5, 0.0, 120.0,
              "Take-off altitude above home, m (PX4 default 2.5; the client sets the disk height h)."),
    ParamSpec("MPC_XY_CRUISE", MAV_PARAM_TYPE_REAL32, 5.0, 0.5, 12.0,
              "Default horizontal speed of gotos and RTL, m/s (PX4 default 5)."),
    ParamSpec("MPC_LAND_SPEED", MAV_PARAM_TYPE_REAL32, 0.7, 0.2, 2.0,
              "Descent speed near the ground when landing, m/s (PX4 default 0.7)."),
    ParamSpec("MPC_LAND_ALT1", MAV_PARAM_TYPE_REAL32, 10.0, 0.0, 122.0,
              "Height below which the landing descent starts to slow, m (PX4 default 10)."),
    ParamSpec("MPC_LAND_ALT2", MAV_PARAM_TYPE_REAL32, 5.0, 0.0, 122.0,
              "Height below which the landing descends at MPC_LAND_SPEED, m (PX4 default 5)."),
    ParamSpec("RTL_RETURN_ALT", MAV_PARAM_TYPE_REAL32, 30.0, 0.0, 150.0,
              "Minimum height of the return leg, m (PX4 default 60; ours is the disk height 30 m)."),
    ParamSpec("COM_DISARM_LAND", MAV_PARAM_TYPE_REAL32, 2.0, -1.0, 20.0,
              "Auto-disarm this long after landing, s; -1 never (PX4 default 2)."),
    ParamSpec("COM_DISARM_PRFLT", MAV_PARAM_TYPE_REAL32, 10.0, -1.0, 60.0,
              "Auto-disarm if no take-off this long after arming, s; 0 or less never (PX4 default 10; "
              "PX4 documents a negative value as off and its commander also skips 0)."),
    ParamSpec("COM_DL_LOSS_T", MAV_PARAM_TYPE_INT32, 10, 5, 300,
              "Ground-link loss timeout, s of vehicle time (PX4 default 10)."),
    ParamSpec("NAV_DLL_ACT", MAV_PARAM_TYPE_INT32, 2, 0, 3,
              "Action on ground-link loss: 0 none, 1 hold, 2 return, 3 land (PX4 default 0 = off; "
              "ours returns, as the project's safety design asks)."),
    ParamSpec("COM_FAIL_ACT_T", MAV_PARAM_TYPE_REAL32, 5.0, 0.0, 25.0,
              "Hold this long before a failsafe's action, s (PX4 default 5)."),
    ParamSpec("GF_MAX_HOR_DIST", MAV_PARAM_TYPE_REAL32, 200.0, 0.0, 10000.0,
              "Geofence radius around home, m; 0 off (PX4 default 0; ours 200 m)."),
    ParamSpec("GF_MAX_VER_DIST", MAV_PARAM_TYPE_REAL32, 120.0, 0.0, 10000.0,
              "Geofence ceiling above home, m; 0 off (PX4 default 0; ours 120 m)."),
    ParamSpec("GF_MIN_ALT", MAV_PARAM_TYPE_REAL32, 2.0, 0.0, 100.0,
              "Geofence floor above home for gotos, m (not a PX4 parameter; ours)."),
    ParamSpec("MAV_SYS_ID", MAV_PARAM_TYPE_INT32, 1, 1, 250,
              "This vehicle's MAVLink system id (read-only here: set it with --sysid)."),
)


def pack_int32(value: int) -> float:
    """An INT32 packed byte for byte into a float field (PX4's convention)."""
    return struct.unpack("<f", struct.pack("<i", int(value)))[0]


def unpack_int32(wire: float) -> int:
    """The INT32 carried byte for byte in a float field."""
    return struct.unpack("<i", struct.pack("<f", wire))[0]


class ParamError(ValueError):
    """A parameter name, type or value that the vehicle does not accept."""


class ParamStore:
    """Parameter values by name, with the wire encoding and the PARAM_SET acceptance rules."""

    READ_ONLY = frozenset({"MAV_SYS_ID"})

    def __init__(self, overrides: dict[str, float] | None = None) -> None:
        self._specs = {spec.name: spec for spec in PARAM_SPECS}
        self._names = [spec.name for spec in PARAM_SPECS]
        self._values: dict[str, float] = {spec.name: spec.default for spec in PARAM_SPECS}
        for name, value in (overrides or {}).items():
            self.set(name, value)

    def __len__(self) -> int:
        return len(self._names)

    def __getitem__(self, name: str) -> float:
        try:
            return self._values[name]
        except KeyError:
            raise ParamError(f"unknown parameter {name!r}") from None

    def spec(self, name: str) -> ParamSpec:
        if name not in self._specs:
            raise ParamError(f"unknown parameter {name!r}")
        return self._specs[name]

    def name_at(self, index: int) -> str:
        if not 0 <= index < len(self._names):
            raise ParamError(f"parameter index {index} is outside 0..{len(self._names) - 1}")
        return self._names[index]

    def index_of(self, name: str) -> int:
        self.spec(name)
        return self._names.index(name)

    def set(self, name: str, value: float, *, force: bool = False) -> None:
        """Store a value (in natural units: an int for INT32), or raise :class:`ParamError`."""
        spec = self.spec(name)
        if name in self.READ_ONLY and not force:
            raise ParamError(f"parameter {name} is read-only")
        if not (isinstance(value, (int, float)) and math.isfinite(value)):
            raise ParamError(f"parameter {name}: value {value!r} is not a finite number")
        if spec.type == MAV_PARAM_TYPE_INT32 and value != int(value):
            raise ParamError(f"parameter {name} is an integer, got {value!r}")
        if not spec.min <= value <= spec.max:
            raise ParamError(f"parameter {name}: {value} is outside [{spec.min:g}, {spec.max:g}]")
        self._values[name] = int(value) if spec.type == MAV_PARAM_TYPE_INT32 else float(value)

    def set_from_wire(self, name: str, wire_value: float, wire_type: int) -> None:
        """Apply a PARAM_SET: the type must match, the value is decoded from the float field."""
        spec = self.spec(name)
        if wire_type != spec.type:
            raise ParamError(f"parameter {name} has type {spec.type}, PARAM_SET sent type {wire_type}")
        value = unpack_int32(wire_value) if spec.type == MAV_PARAM_TYPE_INT32 else wire_value
        self.set(name, value)

    def wire_value(self, name: str) -> tuple[float, int]:
        """The PARAM_VALUE float field and type of a parameter."""
        spec = self.spec(name)
        value = self._values[name]
        if spec.type == MAV_PARAM_TYPE_INT32:
            return pack_int32(int(value)), spec.type
        return float(value), spec.type
