"""The exploration disk: grid points, ENU metres and latitude/longitude (paper §Environment).

The drone flies on a horizontal disk at height ``h`` above the aim point, the perturbed centre of
the scene. Positions on the disk are grid points ``(k, j)``:

* ``k`` is the orbit index, 0 (innermost, ``r = Δr``) to ``n_orbits - 1`` (outermost, ``r_max``);
* ``j`` is the angle index, 0 to ``n_angles - 1``, with ``α = j·Δα``.

Frames and conventions (DESIGN.md §6):

* ENU metres with the origin on the ground at the aim point (the disk's centre): east, north, up.
* ``α`` is a compass bearing from the disk centre to the drone, clockwise from north. With the
  camera facing the centre, increasing ``α`` moves the drone to its **left**, which is what the
  paper's "left (α+Δα)" means.
* Headings (yaw) are compass degrees, clockwise from north, 0..360; the drone always yaws toward
  the centre, ``yaw = α + 180°``; the camera pitches down by ``atan(h / r)``.
* Latitude/longitude go through pymap3d (WGS-84), with the aim point's geodetic position as the
  ENU origin; altitudes are metres above the ellipsoid, as MAVLink's AMSL in SITL.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pymap3d


@dataclass(frozen=True)
class DiskConfig:
    """Parameters of the exploration disk. Defaults are the paper's (§Environment, §Simulation)."""

    theta_deg: float = 30.0
    """θ: elevation of the outer orbit as seen from the subject (paper: 30°)."""
    d_m: float = 60.0
    """d: line-of-sight standoff from the subject to the outer orbit (paper: 60 simulated metres)."""
    n_orbits: int = 6
    """Number of concentric orbits (paper §Simulation: 6, Δr = 8.66 m for d = 60 m)."""
    dalpha_deg: float = 12.0
    """Δα: orbital step, about a third of the camera's field of view (paper: 12°)."""
    fov_deg: float = 37.2
    """Camera field of view, square crop (GoPro Hero 4 Black, Narrow; paper §Environment)."""

    def __post_init__(self) -> None:
        if not 0.0 < self.theta_deg < 90.0:
            raise ValueError(f"DiskConfig.theta_deg must be in (0, 90), got {self.theta_deg}")
        if not self.d_m > 0.0:
            raise ValueError(f"DiskConfig.d_m must be positive, got {self.d_m}")
        if self.n_orbits < 1:
            raise ValueError(f"DiskConfig.n_orbits must be at least 1, got {self.n_orbits}")
        if not 0.0 < self.dalpha_deg <= 180.0 or abs(360.0 / self.dalpha_deg - round(360.0 / self.dalpha_deg)) > 1e-9:
            raise ValueError(f"DiskConfig.dalpha_deg must divide 360, got {self.dalpha_deg}")
        if not 0.0 < self.fov_deg < 180.0:
            raise ValueError(f"DiskConfig.fov_deg must be in (0, 180), got {self.fov_deg}")

    @property
    def h_m(self) -> float:
        """Disk height above the aim point, ``d·sinθ`` (30 m by default)."""
        return self.d_m * math.sin(math.radians(self.theta_deg))

    @property
    def r_max_m(self) -> float:
        """Outer orbit radius, ``d·cosθ`` (51.96 m by default)."""
        return self.d_m * math.cos(math.radians(self.theta_deg))

    @property
    def dr_m(self) -> float:
        """Δr: spacing between orbits, ``r_max / n_orbits`` (8.66 m by default)."""
        return self.r_max_m / self.n_orbits

    @property
    def r_min_m(self) -> float:
        """Innermost orbit radius, equal to Δr."""
        return self.dr_m

    @property
    def n_angles(self) -> int:
        """Grid points per orbit, ``360° / Δα`` (30 by default)."""
        return int(round(360.0 / self.dalpha_deg))

    @property
    def n_views(self) -> int:
        """Grid points on the disk (180 by default)."""
        return self.n_orbits * self.n_angles

    def radius_m(self, k: int) -> float:
        """Radius of orbit ``k`` (0 = innermost)."""
        self.check_grid(k, 0)
        return (k + 1) * self.dr_m

    def alpha_deg(self, j: int) -> float:
        """Bearing of angle index ``j``, ``j·Δα``, wrapped into [0, 360)."""
        return (j % self.n_angles) * self.dalpha_deg

    def check_grid(self, k: int, j: int) -> None:
        if not (0 <= int(k) < self.n_orbits) or int(k) != k:
            raise ValueError(f"orbit index k={k} is outside 0..{self.n_orbits - 1}")
        if not (0 <= int(j) < self.n_angles) or int(j) != j:
            raise ValueError(f"angle index j={j} is outside 0..{self.n_angles - 1}")


DEFAULT_DISK = DiskConfig()


@dataclass(frozen=True)
class CameraPose:
    """A camera on the disk: position in ENU metres, compass yaw and downward pitch in degrees."""

    east_m: float
    north_m: float
    up_m: float
    yaw_deg: float
    """Compass heading the camera faces, clockwise from north."""
    pitch_down_deg: float
    """Angle below the horizon of the optical axis (positive looks down)."""

    @property
    def position_enu_m(self) -> np.ndarray:
        return np.array([self.east_m, self.north_m, self.up_m])


def grid_to_enu(disk: DiskConfig, k: int, j: int) -> tuple[float, float, float]:
    """ENU metres (relative to the aim point on the ground) of grid point ``(k, j)``."""
    disk.check_grid(k, j)
    r = disk.radius_m(k)
    a = math.radians(disk.alpha_deg(j))
    return r * math.sin(a), r * math.cos(a), disk.h_m


def enu_to_polar(east_m: float, north_m: float) -> tuple[float, float]:
    """Radius (m) and compass bearing (deg, [0, 360)) of a horizontal ENU offset from the centre."""
    r = math.hypot(east_m, north_m)
    bearing = math.degrees(math.atan2(east_m, north_m)) % 360.0
    return r, bearing


def snap_to_grid(disk: DiskConfig, east_m: float, north_m: float) -> tuple[int, int]:
    """The grid point ``(k, j)`` nearest in radius and bearing to an ENU position."""
    r, bearing = enu_to_polar(east_m, north_m)
    k = int(np.clip(round(r / disk.dr_m) - 1, 0, disk.n_orbits - 1))
    j = int(round(bearing / disk.dalpha_deg)) % disk.n_angles
    return k, j


def yaw_to_centre_deg(east_m: float, north_m: float) -> float:
    """Compass heading from an ENU position toward the disk centre."""
    return (math.degrees(math.atan2(-east_m, -north_m))) % 360.0


def look_at_pose(east_m: float, north_m: float, up_m: float,
                 target_enu_m: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> CameraPose:
    """A camera at the given ENU position looking at ``target_enu_m``."""
    de = target_enu_m[0] - east_m
    dn = target_enu_m[1] - north_m
    du = target_enu_m[2] - up_m
    yaw = math.degrees(math.atan2(de, dn)) % 360.0
    pitch_down = math.degrees(math.atan2(-du, math.hypot(de, dn)))
    return CameraPose(east_m, north_m, up_m, yaw, pitch_down)


def grid_pose(disk: DiskConfig, k: int, j: int) -> CameraPose:
    """The camera pose at grid point ``(k, j)``: on the disk, looking at the aim point."""
    return look_at_pose(*grid_to_enu(disk, k, j))


def all_grid_points(disk: DiskConfig) -> list[tuple[int, int]]:
    """Every grid point, orbit by orbit from the inside out, angle index 0..n_angles-1."""
    return [(k, j) for k in range(disk.n_orbits) for j in range(disk.n_angles)]


@dataclass(frozen=True)
class GeoOrigin:
    """The geodetic position of the ENU origin (the aim point on the ground)."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0
    """Ellipsoid height of the ground at the aim point, metres."""

    def __post_init__(self) -> None:
        if not -90.0 <= self.lat_deg <= 90.0 or not math.isfinite(self.lat_deg):
            raise ValueError(f"latitude {self.lat_deg} is outside [-90, 90]")
        if not -180.0 <= self.lon_deg <= 180.0 or not math.isfinite(self.lon_deg):
            raise ValueError(f"longitude {self.lon_deg} is outside [-180, 180]")
        if not math.isfinite(self.alt_m):
            raise ValueError(f"altitude {self.alt_m} is not finite")


@dataclass(frozen=True)
class DiskFrame:
    """The disk placed on the Earth: converts grid points and ENU metres to latitude/longitude."""

    origin: GeoOrigin
    disk: DiskConfig = field(default_factory=DiskConfig)

    def enu_to_geodetic(self, east_m: float, north_m: float, up_m: float) -> tuple[float, float, float]:
        lat, lon, alt = pymap3d.enu2geodetic(east_m, north_m, up_m,
                                             self.origin.lat_deg, self.origin.lon_deg, self.origin.alt_m)
        return float(lat), float(lon), float(alt)

    def geodetic_to_enu(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
        e, n, u = pymap3d.geodetic2enu(lat_deg, lon_deg, alt_m,
                                       self.origin.lat_deg, self.origin.lon_deg, self.origin.alt_m)
        return float(e), float(n), float(u)

    def grid_to_geodetic(self, k: int, j: int) -> tuple[float, float, float]:
        """Latitude, longitude (deg) and ellipsoid altitude (m) of grid point ``(k, j)``."""
        return self.enu_to_geodetic(*grid_to_enu(self.disk, k, j))

    def geodetic_to_grid(self, lat_deg: float, lon_deg: float) -> tuple[int, int]:
        """The grid point nearest to a latitude/longitude."""
        e, n, _ = self.geodetic_to_enu(lat_deg, lon_deg, self.origin.alt_m)
        return snap_to_grid(self.disk, e, n)

    def yaw_to_centre_deg(self, lat_deg: float, lon_deg: float) -> float:
        e, n, _ = self.geodetic_to_enu(lat_deg, lon_deg, self.origin.alt_m)
        return yaw_to_centre_deg(e, n)
