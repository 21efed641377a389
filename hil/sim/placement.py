"""Where the SITL scene lies on the Earth, and the vehicle's position in the scene's frame.

The scene's frame (``perception.world.scene``) is ENU metres from its aim point on the ground,
the disk centre of ``flight.geometry``. In SITL that aim point sits at a geodetic position, the
**disk origin**; the vehicle's state (``flight.sitl``) is north/east/up metres from its home, on
flat ground at the home altitude.

By default (:func:`default_disk_origin`) the disk origin is ``r_max`` due south of home at the
home altitude, so home is grid point ``(k = n_orbits − 1, j = 0)``: the paper's start (α = 0,
r = r_max, Algorithm 1), and the vehicle's take-off climbs straight into the first view. The
daemon's config uses the same function for its default ``origin``.

Conversion (:class:`DiskPlacement`): home's horizontal position in the disk frame comes from
pymap3d (WGS-84, the disk origin as the ENU origin, as ``flight.geometry.DiskFrame``); heights are
flat-ground: ``up`` in the disk frame is the vehicle's height above home plus
``home_alt − origin_alt`` (0 by default). Over the disk's ±60 m the two tangent planes differ by
less than a millimetre.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pymap3d

from flight.geometry import DEFAULT_DISK, DiskConfig, GeoOrigin


def default_disk_origin(home_lat_deg: float, home_lon_deg: float, home_alt_m: float,
                        disk: DiskConfig = DEFAULT_DISK) -> tuple[float, float, float]:
    """The aim point ``disk.r_max_m`` due south of home, at the home altitude: (lat, lon, alt)."""
    for name, value in (("home_lat_deg", home_lat_deg), ("home_lon_deg", home_lon_deg), ("home_alt_m", home_alt_m)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"default_disk_origin: {name} must be a finite number, got {value!r}")
    lat, lon, _ = pymap3d.enu2geodetic(0.0, -disk.r_max_m, 0.0, home_lat_deg, home_lon_deg, home_alt_m)
    return float(lat), float(lon), float(home_alt_m)


@dataclass(frozen=True)
class DiskPlacement:
    """The disk origin and the vehicle's home; converts between home-relative and disk metres."""

    origin: GeoOrigin
    """The aim point's geodetic position (the scene's ENU origin)."""
    home: GeoOrigin
    """The vehicle's home: where its north/east/up are measured from."""

    @classmethod
    def default(cls, home_lat_deg: float, home_lon_deg: float, home_alt_m: float,
                disk: DiskConfig = DEFAULT_DISK) -> "DiskPlacement":
        """The placement of :func:`default_disk_origin` (home at the outer orbit's α = 0)."""
        return cls(GeoOrigin(*default_disk_origin(home_lat_deg, home_lon_deg, home_alt_m, disk)),
                   GeoOrigin(home_lat_deg, home_lon_deg, home_alt_m))

    @cached_property
    def home_enu_m(self) -> np.ndarray:
        """Home in the disk frame, ENU metres (flat ground: its up is the altitude difference)."""
        o, h = self.origin, self.home
        e, n, _ = pymap3d.geodetic2enu(h.lat_deg, h.lon_deg, o.alt_m, o.lat_deg, o.lon_deg, o.alt_m)
        return np.array([float(e), float(n), h.alt_m - o.alt_m])

    def disk_enu_m(self, north_m: float, east_m: float, up_m: float) -> np.ndarray:
        """A home-relative position (the vehicle state's north, east, up) in the disk frame, ENU."""
        return self.home_enu_m + np.array([east_m, north_m, up_m], dtype=float)

    def home_relative_m(self, enu_m) -> tuple[float, float, float]:
        """A disk-frame ENU position as home-relative ``(north_m, east_m, up_m)`` (the inverse)."""
        e, n, u = np.asarray(enu_m, dtype=float) - self.home_enu_m
        return float(n), float(e), float(u)
