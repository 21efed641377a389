"""The vehicle's physics: JSBSim's F450 quadcopter, shipped in the jsbsim wheel.

The F450's own flight-control system (``fcs/ScasEngage`` = 1) is a set of body-rate loops and a
motor mixer: each stick (±1) asks for a body rate of ±0.75 rad/s (aileron+ rolls right, elevator+
pitches the nose up, rudder+ yaws right) and ``fcs/throttle-cmd-norm`` is the collective. Our
autopilot (:mod:`flight.sitl.control`) therefore commands body rates through the sticks; the rate
loop is JSBSim's.

State is read out in a local north-east-down frame whose origin is the home position on the
ground. Latitude/longitude come straight from JSBSim (WGS-84 geodetic); the local offsets use the
ellipsoid's radii of curvature at home (a flat-earth tangent plane, millimetre-exact over the few
hundred metres the vehicle flies).
"""
from __future__ import annotations

import contextlib
import math
import os
from dataclasses import dataclass

FT_TO_M = 0.3048
STICK_RATE_RAD_S = 0.75
"""Body rate asked for by a full stick deflection (F450 ``FlightControl.xml``: gain 0.75)."""
_READ = ("position/lat-geod-deg", "position/long-gc-deg", "position/h-agl-ft",
         "velocities/v-north-fps", "velocities/v-east-fps", "velocities/v-down-fps",
         "attitude/phi-rad", "attitude/theta-rad", "attitude/psi-rad",
         "velocities/p-rad_sec", "velocities/q-rad_sec", "velocities/r-rad_sec",
         "gear/unit[0]/WOW", "gear/unit[1]/WOW", "gear/unit[2]/WOW")
"""JSBSim properties read into a :class:`VehicleState`, in its order."""
_WRITE = ("fcs/aileron-cmd-norm", "fcs/elevator-cmd-norm", "fcs/rudder-cmd-norm", "fcs/throttle-cmd-norm")
_WGS84_A_M = 6378137.0
_WGS84_E2 = 6.69437999014e-3


@dataclass(frozen=True)
class DynamicsConfig:
    """Parameters of the physics. Defaults: REFERENCE.md §JSBSim (verified on these machines)."""

    home_lat_deg: float = 47.397742
    """Home latitude (PX4 SITL's default home, Zurich)."""
    home_lon_deg: float = 8.545594
    """Home longitude (PX4 SITL's default home)."""
    home_alt_m: float = 488.0
    """Home ground altitude, metres above the ellipsoid, as reported in MAVLink 'AMSL' fields."""
    home_yaw_deg: float = 0.0
    """Initial compass heading on the ground."""
    dt_s: float = 1.0 / 250.0
    """Physics step. 1/250 s gives clean landings (at 1/120 s the stiff gear can flip the quad)."""
    ic_h_agl_ft: float = 0.5
    """Initial height of the reference point; 0 buries the gear and launches the quad tumbling."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.home_lat_deg) and -89.0 <= self.home_lat_deg <= 89.0):
            raise ValueError(f"DynamicsConfig.home_lat_deg must be in [-89, 89], got {self.home_lat_deg}")
        if not (math.isfinite(self.home_lon_deg) and -180.0 <= self.home_lon_deg <= 180.0):
            raise ValueError(f"DynamicsConfig.home_lon_deg must be in [-180, 180], got {self.home_lon_deg}")
        if not math.isfinite(self.home_alt_m):
            raise ValueError(f"DynamicsConfig.home_alt_m must be finite, got {self.home_alt_m}")
        if not math.isfinite(self.home_yaw_deg):
            raise ValueError(f"DynamicsConfig.home_yaw_deg must be finite, got {self.home_yaw_deg}")
        if not (math.isfinite(self.dt_s) and 1.0 / 1000.0 <= self.dt_s <= 1.0 / 120.0):
            raise ValueError(f"DynamicsConfig.dt_s must be in [1/1000, 1/120] s (physics ≥ 120 Hz), got {self.dt_s}")


@dataclass
class VehicleState:
    """One physics sample. Local frame: NED metres from home on the ground; angles in radians."""

    t_s: float
    north_m: float
    east_m: float
    down_m: float
    vn_mps: float
    ve_mps: float
    vd_mps: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    """Heading, radians in [0, 2π), clockwise from north."""
    p_rad_s: float
    q_rad_s: float
    r_rad_s: float
    lat_deg: float
    lon_deg: float
    alt_m: float
    """Altitude above the ellipsoid (MAVLink 'AMSL' in this SITL)."""
    on_ground: bool

    @property
    def up_m(self) -> float:
        return -self.down_m


@contextlib.contextmanager
def _quiet_stdio():
    """Silence JSBSim's C++ banner and model-loading chatter (it writes to file descriptors 1, 2)."""
    saved = [os.dup(1), os.dup(2)]
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)


class F450Dynamics:
    """JSBSim's F450 stepped at a fixed ``dt_s``; sticks in, :class:`VehicleState` out."""

    def __init__(self, cfg: DynamicsConfig | None = None) -> None:
        import jsbsim  # heavy: loaded only when a vehicle is built

        self.cfg = cfg or DynamicsConfig()
        with _quiet_stdio():
            fdm = jsbsim.FGFDMExec(None)
            fdm.set_debug_level(0)
            if not fdm.load_model("F450"):
                raise RuntimeError("JSBSim could not load the F450 model shipped in the jsbsim wheel")
        fdm.set_dt(self.cfg.dt_s)
        fdm["ic/lat-geod-deg"] = self.cfg.home_lat_deg
        fdm["ic/long-gc-deg"] = self.cfg.home_lon_deg
        fdm["ic/terrain-elevation-ft"] = 0.0
        fdm["ic/h-agl-ft"] = self.cfg.ic_h_agl_ft
        fdm["ic/psi-true-deg"] = self.cfg.home_yaw_deg % 360.0
        with _quiet_stdio():
            if not fdm.run_ic():
                raise RuntimeError("JSBSim rejected the F450's initial conditions")
        fdm["fcs/ScasEngage"] = 1.0
        self._fdm = fdm
        self._get = fdm.get_property_value
        self._set = fdm.set_property_value
        # Property nodes read and write ~5x faster than lookups by name (measured: 0.13 vs 0.75 µs).
        pm = fdm.get_property_manager()
        node = {name: pm.get_node(name, False) for name in _READ + _WRITE}
        missing = [name for name, n in node.items() if n is None]
        if missing:
            raise RuntimeError(f"the F450 model lacks the properties {missing}")
        self._readers = [node[name].get_double_value for name in _READ]
        self._writers = [node[name].set_double_value for name in _WRITE]
        lat0 = math.radians(self.cfg.home_lat_deg)
        s2 = math.sin(lat0) ** 2
        r_n = _WGS84_A_M / math.sqrt(1.0 - _WGS84_E2 * s2)
        r_m = r_n * (1.0 - _WGS84_E2) / (1.0 - _WGS84_E2 * s2)
        self._m_per_deg_lat = math.radians(1.0) * r_m
        self._m_per_deg_lon = math.radians(1.0) * r_n * math.cos(lat0)
        self._steps = 0
        self.set_sticks(0.0, 0.0, 0.0, 0.0)
        # Let the gear settle, then take the resting height as the ground reference.
        self._ground_h_m = 0.0
        for _ in range(int(round(1.0 / self.cfg.dt_s))):
            fdm.run()
        self._ground_h_m = self._get("position/h-agl-ft") * FT_TO_M
        self._hold_down = False

    def set_sticks(self, roll: float, pitch: float, yaw: float, throttle: float) -> None:
        """Stick deflections in [-1, 1] (body-rate requests) and collective throttle in [0, 1]."""
        w = self._writers
        w[0](-1.0 if roll < -1.0 else 1.0 if roll > 1.0 else roll)
        w[1](-1.0 if pitch < -1.0 else 1.0 if pitch > 1.0 else pitch)
        w[2](-1.0 if yaw < -1.0 else 1.0 if yaw > 1.0 else yaw)
        w[3](0.0 if throttle < 0.0 else 1.0 if throttle > 1.0 else throttle)

    def step(self) -> None:
        """Advance the physics by one ``dt_s``."""
        if not self._fdm.run():
            raise RuntimeError("JSBSim stopped running (the simulation diverged)")
        self._steps += 1

    @property
    def t_s(self) -> float:
        """Sim time since the vehicle booted (whole physics steps)."""
        return self._steps * self.cfg.dt_s

    def set_hold_down(self, on: bool) -> None:
        """Pin the airframe to the ground (``forces/hold-down``) while it is disarmed.

        At touchdown the stiff gear springs can bounce a motor-off quad; holding it down once it
        has landed keeps the ground phase clean (REFERENCE.md §JSBSim).
        """
        if on != self._hold_down:
            self._set("forces/hold-down", 1.0 if on else 0.0)
            self._hold_down = on

    def state(self) -> VehicleState:
        (lat, lon, h_ft, vn, ve, vd, phi, theta, psi, p, q, r, wow0, wow1, wow2) = [f() for f in self._readers]
        h_m = h_ft * FT_TO_M - self._ground_h_m
        return VehicleState(
            t_s=self.t_s,
            north_m=(lat - self.cfg.home_lat_deg) * self._m_per_deg_lat,
            east_m=(lon - self.cfg.home_lon_deg) * self._m_per_deg_lon,
            down_m=-h_m,
            vn_mps=vn * FT_TO_M, ve_mps=ve * FT_TO_M, vd_mps=vd * FT_TO_M,
            roll_rad=phi, pitch_rad=theta, yaw_rad=psi % (2.0 * math.pi),
            p_rad_s=p, q_rad_s=q, r_rad_s=r,
            lat_deg=lat, lon_deg=lon, alt_m=self.cfg.home_alt_m + h_m,
            on_ground=wow0 > 0.5 or wow1 > 0.5 or wow2 > 0.5,
        )

    def local_ned_m(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
        """Local NED metres from home of a geodetic position (the same tangent plane as the state)."""
        return ((lat_deg - self.cfg.home_lat_deg) * self._m_per_deg_lat,
                (lon_deg - self.cfg.home_lon_deg) * self._m_per_deg_lon,
                -(alt_m - self.cfg.home_alt_m))
