"""The pinhole camera of a ``flight.geometry.CameraPose``: its axes and projection (pure numpy).

ENU frame; the camera has no roll. Image convention (shared by the renderer, the boxes and the
tests): ``u`` is the column from the left edge, ``v`` the row from the top edge, in pixels, with
pixel ``(col, row)`` covering ``[col, col + 1) × [row, row + 1)``; the square image spans the
field of view ``fov_deg`` both ways (paper: 37.2°, square crop).
"""
from __future__ import annotations

import math

import numpy as np

from flight.geometry import CameraPose


def camera_axes(pose: CameraPose) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Position, forward (optical axis), up and right unit vectors of a pose, in ENU."""
    for name in ("east_m", "north_m", "up_m", "yaw_deg", "pitch_down_deg"):
        if not math.isfinite(getattr(pose, name)):
            raise ValueError(f"camera pose {name} is not finite: {getattr(pose, name)!r}")
    if not -90.0 <= pose.pitch_down_deg <= 90.0:
        raise ValueError(f"camera pose pitch_down_deg must be in [-90, 90], got {pose.pitch_down_deg}")
    yaw, pitch = math.radians(pose.yaw_deg), math.radians(pose.pitch_down_deg)
    forward = np.array([math.sin(yaw) * math.cos(pitch), math.cos(yaw) * math.cos(pitch), -math.sin(pitch)])
    up = np.array([math.sin(yaw) * math.sin(pitch), math.cos(yaw) * math.sin(pitch), math.cos(pitch)])
    right = np.cross(forward, up)
    return pose.position_enu_m.astype(float), forward, up, right


def project(pose: CameraPose, points_enu, size: int, fov_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates ``(u, v)`` [n, 2] and depth along the optical axis [n] of ENU points.

    Points behind the camera have depth <= 0 and meaningless pixel coordinates.
    """
    pos, forward, up, right = camera_axes(pose)
    rel = np.atleast_2d(np.asarray(points_enu, dtype=float)) - pos
    depth = rel @ forward
    with np.errstate(divide="ignore", invalid="ignore"):
        t = math.tan(math.radians(fov_deg) / 2.0)
        x = (rel @ right) / depth / t
        y = (rel @ up) / depth / t
    half = size / 2.0
    return np.c_[half + half * x, half - half * y], depth
