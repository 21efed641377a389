"""PX4-like flight modes: arm/disarm, take-off, hold, goto (reposition), return, land, auto-disarm.

:class:`ModeLogic` is the autopilot's navigator. It is pure: commands come in as method calls
with the current :class:`~flight.sitl.dynamics.VehicleState`, and :meth:`ModeLogic.tick` is called
once per physics step with the sim time; it moves the :class:`~flight.sitl.control.SetpointShaper`'s
target and says whether the motors run. Live settings (take-off altitude, cruise speed, landing
speeds, auto-disarm delay, return altitude) are read from the parameter store each time they are
used, so a PARAM_SET takes effect at once.

Modes and the PX4 custom modes reported for them (main 4 = AUTO; sub-mode): HOLD → LOITER (3),
TAKEOFF → TAKEOFF (2), GOTO → LOITER (3) as PX4 reports a reposition to MAVSDK, RTL → RTL (5),
LAND → LAND (6).

Auto-disarm on the ground, as PX4's commander does it (``Commander::handleAutoDisarm``): armed and
never airborne since arming, the vehicle disarms COM_DISARM_PRFLT seconds after arming (no take-off
came); after a flight it disarms COM_DISARM_LAND seconds after touchdown. :meth:`ModeLogic.tick`
returns a notice for the operator when it disarms on its own.
"""
from __future__ import annotations

import enum
import math

from flight.sitl.control import SetpointShaper, Target
from flight.sitl.dynamics import VehicleState
from flight.sitl.params import ParamStore


class Mode(enum.Enum):
    HOLD = "hold"
    TAKEOFF = "takeoff"
    GOTO = "goto"
    RTL = "return"
    LAND = "land"


PX4_MAIN_AUTO = 4
PX4_SUB = {Mode.HOLD: 3, Mode.TAKEOFF: 2, Mode.GOTO: 3, Mode.RTL: 5, Mode.LAND: 6}
PX4_SUB_TO_MODE = {3: Mode.HOLD, 2: Mode.TAKEOFF, 5: Mode.RTL, 6: Mode.LAND}


def px4_custom_mode(mode: Mode) -> int:
    """HEARTBEAT.custom_mode for a mode: ``main << 16 | sub << 24``."""
    return (PX4_MAIN_AUTO << 16) | (PX4_SUB[mode] << 24)


class LandedState(enum.IntEnum):
    """MAV_LANDED_STATE values reported in EXTENDED_SYS_STATE."""

    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class Result(enum.IntEnum):
    """MAV_RESULT values a command can be answered with."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4


Answer = tuple[Result, str]
_TAKEOFF_DONE_M = 0.3
"""Take-off is complete (→ hold) within this height of the take-off altitude."""
_ARRIVED_M = 0.5
"""A return leg (climb, fly home) is complete within this distance."""
_TOUCHDOWN_HOLD_S = 0.3
"""Weight on wheels (or within 0.1 m of the ground, slow) this long counts as landed."""


class ModeLogic:
    """The navigator: mode state, command handling and per-step setpoints."""

    def __init__(self, shaper: SetpointShaper, params: ParamStore) -> None:
        self.shaper = shaper
        self.params = params
        self.armed = False
        self.mode = Mode.HOLD
        self.landed = True
        self.goto_speed_mps: float | None = None
        """Speed set by DO_CHANGE_SPEED; ``None`` uses MPC_XY_CRUISE."""
        self._rtl_phase = "climb"
        self._touchdown_since_s: float | None = None
        self._landed_since_s: float | None = None
        """Touchdown time after a flight (None: not flown since arming)."""
        self._armed_at_s: float | None = None
        """Time of the first step after arming (the pre-flight auto-disarm counts from it)."""
        self.preflight_disarm_floor_s = 0.0
        """Least pre-flight auto-disarm delay, s, whatever COM_DISARM_PRFLT says (0: PX4's rule;
        the SITL raises it with the speed factor, see :mod:`flight.sitl.vehicle_sim`)."""
        self.motors_on = False

    # ----------------------------------------------------------------- status
    @property
    def in_air(self) -> bool:
        return self.armed and not self.landed

    @property
    def cruise_mps(self) -> float:
        return self.goto_speed_mps if self.goto_speed_mps is not None else float(self.params["MPC_XY_CRUISE"])

    def landed_state(self, s: VehicleState) -> LandedState:
        if not self.in_air:
            return LandedState.ON_GROUND
        if self.mode is Mode.TAKEOFF and s.up_m < 1.0:
            return LandedState.TAKEOFF
        if self.mode is Mode.LAND or (self.mode is Mode.RTL and self._rtl_phase == "land"):
            return LandedState.LANDING
        return LandedState.IN_AIR

    # --------------------------------------------------------------- commands
    def arm(self, s: VehicleState) -> Answer:
        if self.armed:
            return Result.ACCEPTED, "already armed"
        if not s.on_ground or abs(s.vd_mps) > 0.5:
            return Result.DENIED, "arming denied: not resting on the ground"
        self.armed = True
        self.landed = True
        self.mode = Mode.HOLD
        self.motors_on = False
        self._landed_since_s = None
        self.shaper.reset(s)
        return Result.ACCEPTED, "armed"

    def disarm(self, s: VehicleState, *, force: bool = False) -> Answer:
        if not self.armed:
            return Result.ACCEPTED, "already disarmed"
        if self.in_air and not force:
            return Result.DENIED, "disarming denied: flying (land first)"
        self._disarm()
        return Result.ACCEPTED, "disarmed"

    def takeoff(self, s: VehicleState, alt_m: float | None = None) -> Answer:
        """Climb to ``alt_m`` above home (MIS_TAKEOFF_ALT when ``None``), then hold."""
        if not self.armed:
            return Result.DENIED, "take-off denied: arm first"
        if self.in_air:
            return Result.DENIED, "take-off denied: already flying"
        alt = float(self.params["MIS_TAKEOFF_ALT"]) if alt_m is None else alt_m
        self.shaper.reset(s)
        self.shaper.target = Target(s.north_m, s.east_m, -alt, None, self.cruise_mps)
        self.mode = Mode.TAKEOFF
        self.landed = False
        self.motors_on = True
        self._touchdown_since_s = None
        return Result.ACCEPTED, f"taking off to {alt:g} m"

    def goto(self, s: VehicleState, north_m: float, east_m: float, up_m: float,
             yaw_rad: float | None) -> Answer:
        """Fly to a local position (the geofence is checked by the caller)."""
        if not self.in_air:
            return Result.DENIED, "reposition denied: take off first"
        if self.mode is Mode.TAKEOFF and s.up_m < 1.0:
            return Result.TEMPORARILY_REJECTED, "reposition rejected: still leaving the ground"
        self.shaper.target = Target(north_m, east_m, -up_m, yaw_rad, self.cruise_mps)
        self.mode = Mode.GOTO
        return Result.ACCEPTED, "reposition"

    def hold(self, s: VehicleState) -> Answer:
        if self.in_air:
            n, e = self.shaper.braking_point(s)
            self.shaper.target = Target(n, e, s.down_m, None, self.cruise_mps)
        self.mode = Mode.HOLD
        return Result.ACCEPTED, "holding"

    def return_to_launch(self, s: VehicleState) -> Answer:
        if not self.in_air:
            return Result.DENIED, "return denied: not flying"
        self.mode = Mode.RTL
        self._rtl_phase = "climb"
        up = max(s.up_m, float(self.params["RTL_RETURN_ALT"]))
        n, e = self.shaper.braking_point(s)
        self.shaper.target = Target(n, e, -up, None, self.cruise_mps)
        return Result.ACCEPTED, "returning"

    def land(self, s: VehicleState) -> Answer:
        if not self.in_air:
            return Result.ACCEPTED, "already on the ground"
        n, e = self.shaper.braking_point(s)
        self._start_descent(n, e)
        self.mode = Mode.LAND
        return Result.ACCEPTED, "landing"

    def change_speed(self, speed_mps: float) -> Answer:
        if not (math.isfinite(speed_mps) and 0.0 < speed_mps <= self.params.spec("MPC_XY_CRUISE").max):
            return Result.DENIED, f"speed {speed_mps} m/s is outside (0, {self.params.spec('MPC_XY_CRUISE').max:g}]"
        self.goto_speed_mps = float(speed_mps)
        if self.shaper.target is not None and self.mode is Mode.GOTO:
            self.shaper.target.speed_xy_mps = self.goto_speed_mps
        return Result.ACCEPTED, f"speed {speed_mps:g} m/s"

    # ------------------------------------------------------------------ steps
    def tick(self, s: VehicleState, now_s: float) -> str | None:
        """Advance the mode logic by one physics step (after the step's commands). Returns a notice
        for the operator when the logic disarmed on its own, else None."""
        if not self.armed:
            self.motors_on = False
            return None
        if self.landed:
            self.motors_on = self.mode is Mode.TAKEOFF
            return self._auto_disarm(now_s)
        target = self.shaper.target
        if self.mode is Mode.TAKEOFF and target is not None and abs(s.down_m - target.down_m) < _TAKEOFF_DONE_M:
            self.mode = Mode.HOLD
        elif self.mode is Mode.RTL:
            self._tick_rtl(s)
        if self.mode is Mode.LAND or (self.mode is Mode.RTL and self._rtl_phase == "land"):
            self._tick_descent(s, now_s)
        return None

    def _auto_disarm(self, now_s: float) -> str | None:
        """Armed on the ground: disarm once COM_DISARM_LAND (after a flight) or COM_DISARM_PRFLT
        (never flown since arming) has run out."""
        if self._landed_since_s is not None:
            delay = float(self.params["COM_DISARM_LAND"])
            if delay >= 0 and now_s - self._landed_since_s >= delay:
                self._disarm()
                return f"Disarmed by auto-disarm: landed {delay:g} s ago (COM_DISARM_LAND)"
            return None
        if self._armed_at_s is None:
            self._armed_at_s = now_s
        delay = float(self.params["COM_DISARM_PRFLT"])
        if delay > 0:
            delay = max(delay, self.preflight_disarm_floor_s)
            if now_s - self._armed_at_s >= delay:
                self._disarm()
                return f"Disarmed by auto-disarm: no take-off within {delay:g} s of arming (COM_DISARM_PRFLT)"
        return None

    def _tick_rtl(self, s: VehicleState) -> None:
        t = self.shaper.target
        if t is None:
            return
        if self._rtl_phase == "climb" and abs(s.down_m - t.down_m) < _ARRIVED_M:
            self._rtl_phase = "return"
            self.shaper.target = Target(0.0, 0.0, t.down_m, None, float(self.params["MPC_XY_CRUISE"]))
        elif self._rtl_phase == "return" and math.hypot(s.north_m, s.east_m) < _ARRIVED_M \
                and math.hypot(s.vn_mps, s.ve_mps) < 0.3:
            self._rtl_phase = "land"
            self._start_descent(0.0, 0.0)

    def _start_descent(self, north_m: float, east_m: float) -> None:
        # Aim a metre below the ground: the descent-speed limit governs, touchdown ends it.
        self.shaper.target = Target(north_m, east_m, 1.0, None, self.cruise_mps, self._descent_speed(99.0))
        self._touchdown_since_s = None

    def _descent_speed(self, height_m: float) -> float:
        fast = self.shaper.cfg.vel_down_max_mps
        slow = float(self.params["MPC_LAND_SPEED"])
        alt1, alt2 = float(self.params["MPC_LAND_ALT1"]), float(self.params["MPC_LAND_ALT2"])
        if height_m >= alt1:
            return fast
        if height_m <= alt2 or alt1 <= alt2:
            return slow
        return slow + (fast - slow) * (height_m - alt2) / (alt1 - alt2)

    def _tick_descent(self, s: VehicleState, now_s: float) -> None:
        t = self.shaper.target
        if t is not None:
            t.vel_down_max_mps = self._descent_speed(s.up_m)
        touching = s.on_ground or (s.up_m < 0.1 and abs(s.vd_mps) < 0.3)
        if not touching:
            self._touchdown_since_s = None
            return
        if self._touchdown_since_s is None:
            self._touchdown_since_s = now_s
        elif now_s - self._touchdown_since_s >= _TOUCHDOWN_HOLD_S:
            self.landed = True
            self.motors_on = False
            self._landed_since_s = now_s
            self.shaper.reset(s)

    def _disarm(self) -> None:
        self.armed = False
        self.landed = True
        self.motors_on = False
        self.mode = Mode.HOLD
        self.shaper.target = None
        self._landed_since_s = None
        self._armed_at_s = None
