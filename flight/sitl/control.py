"""The autopilot's controllers: a smoothed setpoint, then position → velocity → attitude → rate.

* :class:`SetpointShaper` turns a target (position, yaw, speed limit) into a kinematic reference
  that accelerates at no more than ``acc_hor_mps2``, cruises at the speed limit and brakes in time
  (PX4's trajectory generator plays this part, with MPC_ACC_HOR and MPC_XY_CRUISE).
* :class:`Cascade` tracks that reference: position error → velocity setpoint (plus the
  reference's feed-forward velocity) → acceleration (PI) → tilt angles and collective → body-rate
  requests → stick deflections for the F450's own rate loops (see :mod:`flight.sitl.dynamics`).

Everything here is pure arithmetic on floats (no I/O, no clock): the vehicle calls
:meth:`Cascade.update` once per physics step with the step length.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from flight.sitl.dynamics import STICK_RATE_RAD_S, VehicleState

G_MPS2 = 9.80665
_BRAKE_FRACTION = 0.7
"""The braking curve uses this share of the acceleration limit, leaving margin for the jerk limit."""
_VEL_TRACK_GAIN = 4.0
"""1/s: how fast the reference's velocity closes on the desired one (below the jerk limit)."""


@dataclass(frozen=True)
class ControlConfig:
    """Controller gains and limits. PX4 parameter names in brackets; defaults are PX4's unless said."""

    hover_throttle: float = 0.408
    """Collective that holds the F450 in hover (REFERENCE.md §JSBSim, measured) [MPC_THR_HOVER]."""
    pos_xy_p: float = 0.95
    """Horizontal position gain, 1/s [MPC_XY_P]."""
    pos_z_p: float = 1.0
    """Vertical position gain, 1/s [MPC_Z_P]."""
    vel_xy_p: float = 1.8
    """Horizontal velocity gain, (m/s²)/(m/s) [MPC_XY_VEL_P_ACC]."""
    vel_xy_i: float = 0.4
    """Horizontal velocity integral gain [MPC_XY_VEL_I_ACC]."""
    vel_z_p: float = 4.0
    """Vertical velocity gain [MPC_Z_VEL_P_ACC]."""
    vel_z_i: float = 2.0
    """Vertical velocity integral gain [MPC_Z_VEL_I_ACC]."""
    acc_hor_mps2: float = 3.0
    """Horizontal acceleration limit of the setpoint [MPC_ACC_HOR]."""
    jerk_mps3: float = 10.0
    """Horizontal jerk limit of the setpoint. PX4 uses 4 m/s³ [MPC_JERK_AUTO]; 10 keeps the step
    times closer to the paper's formula while the F450's 0.75 rad/s stick rate still follows."""
    acc_ver_mps2: float = 3.0
    """Vertical acceleration limit of the setpoint [MPC_ACC_UP_MAX]."""
    vel_up_max_mps: float = 3.0
    """Climb speed limit in automatic modes [MPC_Z_V_AUTO_UP]."""
    vel_down_max_mps: float = 1.5
    """Descent speed limit in automatic modes [MPC_Z_V_AUTO_DN]."""
    vel_xy_max_mps: float = 12.0
    """Absolute horizontal speed limit [MPC_XY_VEL_MAX]."""
    tilt_max_deg: float = 30.0
    """Tilt cap. PX4 allows 45° [MPC_TILTMAX_AIR]; the F450 model has almost no drag, so we cap at
    30° (REFERENCE.md: uncapped it reaches unrealistic speeds)."""
    att_p: float = 6.5
    """Roll/pitch angle gain, (rad/s)/rad [MC_ROLL_P, MC_PITCH_P]."""
    yaw_p: float = 2.8
    """Yaw angle gain, (rad/s)/rad [MC_YAW_P]."""
    yaw_rate_max_rad_s: float = 0.6
    """Yaw rate limit in automatic modes (PX4 MPC_YAWRAUTO_MAX 45°/s; the F450's sticks top out at
    0.75 rad/s, so we stay below)."""

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"ControlConfig.{name} must be positive and finite, got {value!r}")
        if not self.hover_throttle < 1.0:
            raise ValueError(f"ControlConfig.hover_throttle must be below 1, got {self.hover_throttle}")
        if not self.tilt_max_deg < 60.0:
            raise ValueError(f"ControlConfig.tilt_max_deg must be below 60, got {self.tilt_max_deg}")


def wrap_pi(angle_rad: float) -> float:
    """An angle wrapped into (-π, π]."""
    return math.atan2(math.sin(angle_rad), math.cos(angle_rad))


def _approach(value: float, target: float, max_step: float) -> float:
    if target > value + max_step:
        return value + max_step
    if target < value - max_step:
        return value - max_step
    return target


@dataclass
class Target:
    """Where the autopilot should go: local NED metres from home, compass yaw, speed limits."""

    north_m: float
    east_m: float
    down_m: float
    yaw_rad: float | None = None
    """Heading to turn to; ``None`` keeps the current one."""
    speed_xy_mps: float = 5.0
    """Horizontal speed limit of this leg (the cruise speed)."""
    vel_down_max_mps: float | None = None
    """Descent speed limit of this leg (``None``: the controller's default)."""


class SetpointShaper:
    """A kinematic reference (position, velocity, yaw) that moves toward a :class:`Target`.

    Horizontally it flies the straight line to the target: speed rises at ``acc_hor_mps2`` up to
    the leg's speed limit and falls in time to stop at the target (a trapezoid profile); vertically
    the same with the vertical limits. Yaw turns at ``yaw_rate_max_rad_s``.
    """

    def __init__(self, cfg: ControlConfig) -> None:
        self.cfg = cfg
        self.pos = [0.0, 0.0, 0.0]
        self.vel = [0.0, 0.0, 0.0]
        self.acc = [0.0, 0.0, 0.0]
        self._acc_xy = [0.0, 0.0]
        self.yaw_rad = 0.0
        self.target: Target | None = None

    def reset(self, state: VehicleState) -> None:
        """Start from the vehicle's current position at rest (used on arming and on hold)."""
        self.pos = [state.north_m, state.east_m, state.down_m]
        self.vel = [0.0, 0.0, 0.0]
        self.acc = [0.0, 0.0, 0.0]
        self._acc_xy = [0.0, 0.0]
        self.yaw_rad = state.yaw_rad
        self.target = None

    def braking_point(self, state: VehicleState) -> tuple[float, float]:
        """Where the vehicle stops horizontally if it brakes now at the acceleration limit."""
        vn, ve = state.vn_mps, state.ve_mps
        speed = math.hypot(vn, ve)
        if speed < 1e-6:
            return state.north_m, state.east_m
        d = speed * speed / (2.0 * self.cfg.acc_hor_mps2)
        return state.north_m + vn / speed * d, state.east_m + ve / speed * d

    def update(self, dt_s: float) -> None:
        t = self.target
        cfg = self.cfg
        if t is None:
            self.vel = [0.0, 0.0, 0.0]
            self.acc = [0.0, 0.0, 0.0]
            return
        v0 = list(self.vel)
        # Horizontal: speed along the line to the target, trapezoid-limited.
        dn = t.north_m - self.pos[0]
        de = t.east_m - self.pos[1]
        dist = math.hypot(dn, de)
        v_lim = min(t.speed_xy_mps, cfg.vel_xy_max_mps)
        a = cfg.acc_hor_mps2
        if dist > 1e-4:
            v_des = min(v_lim, math.sqrt(2.0 * _BRAKE_FRACTION * a * dist))
            vn_des, ve_des = v_des * dn / dist, v_des * de / dist
        else:
            vn_des = ve_des = 0.0
        # Acceleration asked for (first order toward the desired velocity, capped), reached at a
        # bounded jerk so that the attitude loop can follow it.
        an_des = _VEL_TRACK_GAIN * (vn_des - self.vel[0])
        ae_des = _VEL_TRACK_GAIN * (ve_des - self.vel[1])
        a_norm = math.hypot(an_des, ae_des)
        if a_norm > a:
            an_des, ae_des = an_des * a / a_norm, ae_des * a / a_norm
        da_n, da_e = an_des - self._acc_xy[0], ae_des - self._acc_xy[1]
        da = math.hypot(da_n, da_e)
        max_da = cfg.jerk_mps3 * dt_s
        if da > max_da:
            da_n, da_e = da_n * max_da / da, da_e * max_da / da
        self._acc_xy[0] += da_n
        self._acc_xy[1] += da_e
        self.vel[0] += self._acc_xy[0] * dt_s
        self.vel[1] += self._acc_xy[1] * dt_s
        step_n, step_e = self.vel[0] * dt_s, self.vel[1] * dt_s
        if step_n * step_n + step_e * step_e >= dist * dist and dist < v_lim * dt_s * 2.0:
            self.pos[0], self.pos[1] = t.north_m, t.east_m
            self.vel[0] = self.vel[1] = 0.0
            self._acc_xy = [0.0, 0.0]
        else:
            self.pos[0] += step_n
            self.pos[1] += step_e
        # Vertical (down is positive).
        dd = t.down_m - self.pos[2]
        v_dn_max = t.vel_down_max_mps if t.vel_down_max_mps is not None else cfg.vel_down_max_mps
        lim = v_dn_max if dd > 0 else cfg.vel_up_max_mps
        v_des_d = math.copysign(min(lim, math.sqrt(2.0 * cfg.acc_ver_mps2 * abs(dd))), dd)
        self.vel[2] = _approach(self.vel[2], v_des_d, cfg.acc_ver_mps2 * dt_s)
        step_d = self.vel[2] * dt_s
        if abs(step_d) >= abs(dd) and abs(dd) < lim * dt_s * 2.0:
            self.pos[2] = t.down_m
            self.vel[2] = v0[2] = 0.0  # arrived: no feed-forward spike from the snap
        else:
            self.pos[2] += step_d
        # Yaw.
        if t.yaw_rad is not None:
            err = wrap_pi(t.yaw_rad - self.yaw_rad)
            self.yaw_rad = wrap_pi(self.yaw_rad + _approach(0.0, err, cfg.yaw_rate_max_rad_s * dt_s))
        self.acc = [self._acc_xy[0], self._acc_xy[1], (self.vel[2] - v0[2]) / dt_s]


class Cascade:
    """Position → velocity → acceleration → attitude → body-rate control of the F450."""

    def __init__(self, cfg: ControlConfig) -> None:
        self.cfg = cfg
        self._tan_tilt_max = math.tan(math.radians(cfg.tilt_max_deg))
        self.reset()

    def reset(self) -> None:
        """Clear the integrators (on arming and whenever the motors are off)."""
        self._i_n = self._i_e = self._i_d = 0.0

    def update(self, s: VehicleState, pos_sp: list[float], vel_ff: list[float], acc_ff: list[float],
               yaw_sp_rad: float, dt_s: float, *,
               max_down_mps: float | None = None) -> tuple[float, float, float, float]:
        """Sticks (roll, pitch, yaw, throttle) that drive the vehicle along the reference."""
        cfg = self.cfg
        # Position → velocity setpoint (NED), with the reference's velocity as feed-forward.
        vn_sp = vel_ff[0] + cfg.pos_xy_p * (pos_sp[0] - s.north_m)
        ve_sp = vel_ff[1] + cfg.pos_xy_p * (pos_sp[1] - s.east_m)
        vd_sp = vel_ff[2] + cfg.pos_z_p * (pos_sp[2] - s.down_m)
        sp = math.hypot(vn_sp, ve_sp)
        if sp > cfg.vel_xy_max_mps:
            vn_sp, ve_sp = vn_sp * cfg.vel_xy_max_mps / sp, ve_sp * cfg.vel_xy_max_mps / sp
        vd_sp = min(max(vd_sp, -cfg.vel_up_max_mps), max_down_mps if max_down_mps is not None else cfg.vel_down_max_mps)
        # Velocity → acceleration (PI), integrators clamped so they cannot wind up.
        en, ee, ed = vn_sp - s.vn_mps, ve_sp - s.ve_mps, vd_sp - s.vd_mps
        self._i_n = min(max(self._i_n + en * dt_s, -2.0), 2.0)
        self._i_e = min(max(self._i_e + ee * dt_s, -2.0), 2.0)
        self._i_d = min(max(self._i_d + ed * dt_s, -2.0), 2.0)
        an = acc_ff[0] + cfg.vel_xy_p * en + cfg.vel_xy_i * self._i_n
        ae = acc_ff[1] + cfg.vel_xy_p * ee + cfg.vel_xy_i * self._i_e
        ad = acc_ff[2] + cfg.vel_z_p * ed + cfg.vel_z_i * self._i_d
        # Acceleration → tilt in the heading frame (forward, right), capped.
        cy, sy = math.cos(s.yaw_rad), math.sin(s.yaw_rad)
        a_fwd = an * cy + ae * sy
        a_right = -an * sy + ae * cy
        lift = max(G_MPS2 - ad, 0.3 * G_MPS2)  # specific thrust needed along the vertical
        t_fwd, t_right = a_fwd / lift, a_right / lift
        t = math.hypot(t_fwd, t_right)
        if t > self._tan_tilt_max:
            t_fwd, t_right = t_fwd * self._tan_tilt_max / t, t_right * self._tan_tilt_max / t
        pitch_sp = -math.atan(t_fwd)
        roll_sp = math.atan(t_right * math.cos(pitch_sp))
        # Collective: hover throttle scaled by the lift asked for and the tilt.
        cos_tilt = max(math.cos(s.roll_rad) * math.cos(s.pitch_rad), 0.5)
        throttle = cfg.hover_throttle * lift / G_MPS2 / cos_tilt
        # Attitude → Euler rates → body rates → sticks.
        roll_dot = cfg.att_p * (roll_sp - s.roll_rad)
        pitch_dot = cfg.att_p * (pitch_sp - s.pitch_rad)
        yaw_dot = cfg.yaw_p * wrap_pi(yaw_sp_rad - s.yaw_rad)
        yaw_dot = min(max(yaw_dot, -cfg.yaw_rate_max_rad_s), cfg.yaw_rate_max_rad_s)
        sr, cr = math.sin(s.roll_rad), math.cos(s.roll_rad)
        sp_, cp = math.sin(s.pitch_rad), math.cos(s.pitch_rad)
        p = roll_dot - sp_ * yaw_dot
        q = cr * pitch_dot + sr * cp * yaw_dot
        r = -sr * pitch_dot + cr * cp * yaw_dot
        k = 1.0 / STICK_RATE_RAD_S
        return p * k, q * k, r * k, min(max(throttle, 0.0), 1.0)
