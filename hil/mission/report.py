"""What the daemon shows, as pure functions of its state: the status the operators' pages and
``systemctl status`` read, the detections drawn on a request's frame and logged with each decision,
and whether a flight error means the MAVLink link is gone.

:class:`hil.mission.daemon.Daemon` calls them and does the I/O (Zenoh, the MCAP log); here nothing
is published, awaited or clocked, so each is tested on plain values.
"""
from __future__ import annotations

import math

import numpy as np

from flight.timing import ACTION_NAMES
from flight.vehicle import CommandFailed, TelemetryLost, VehicleError
from hil.link.payloads import Box, Detection
from hil.link.status import VehicleStatus
from perception.frames import FrameGeometry

MAX_DETECTIONS_SHOWN = 64
"""Detections a request carries at most (the page draws them faintly; the rest would be clutter)."""
LINK_LOST_RESULTS = ("TIMEOUT", "NO_SYSTEM", "CONNECTION_ERROR")
"""MAVSDK command results that mean nothing answered (rather than a refusal)."""


def link_lost(exc: VehicleError, telemetry_age_s: float, stale_s: float) -> bool:
    """Whether a flight error means the MAVLink link is gone (rather than a refusal): telemetry
    lost, a command nobody answered, or no telemetry for more than ``stale_s`` wall seconds."""
    if isinstance(exc, TelemetryLost):
        return True
    unanswered = isinstance(exc, CommandFailed) and getattr(exc.result, "name", "") in LINK_LOST_RESULTS
    return unanswered or telemetry_age_s > stale_s


def _unit(x) -> float | None:
    """A probability for the page: None when not a number, else clamped to [0, 1]."""
    if x is None or not math.isfinite(float(x)):
        return None
    return min(1.0, max(0.0, float(x)))


def mission_status(*, vehicle_name: str, phase: str, text: str, stepper, vehicle, disk, last_step,
                   mission_s: float, operators) -> VehicleStatus:
    """The daemon's status now. ``vehicle`` is the :class:`flight.vehicle.Vehicle` or None before
    it is connected; ``last_step`` the last :class:`hil.mission.step.StepRecord` or None. AP and
    P_0 are shown only once the base trainee is scored (after "starting") and only when finite."""
    mode = None if vehicle is None else vehicle.flight_mode
    cell = (last_step.orbit, last_step.angle) if last_step is not None else None
    if vehicle is not None and vehicle.in_air and vehicle.frame is not None:
        cell = vehicle.grid_position()      # where it is now (between grid points: the nearest)
    ap = _unit(stepper.ap) if phase != "starting" else None
    return VehicleStatus(
        vehicle=vehicle_name, phase=phase, text=text,
        flight_mode=None if mode is None else str(getattr(mode, "name", mode))[:32],
        armed=bool(vehicle is not None and vehicle.armed), step=stepper.steps,
        action=None if last_step is None else ACTION_NAMES[last_step.action],
        orbit=None if cell is None else int(cell[0]), angle=None if cell is None else int(cell[1]),
        n_orbits=disk.n_orbits, n_angles=disk.n_angles,
        ap=ap, p0=None if ap is None else _unit(stepper.p0),
        clicks=stepper.clicks, t_elapsed_s=max(0.0, stepper.t_elapsed_s),
        mission_s=mission_s, operators=tuple(sorted(operators)))


def _drawable(box) -> bool:
    b = np.asarray(box, np.float64).reshape(-1)
    return b.shape == (4,) and bool(np.isfinite(b).all()) and b[2] > b[0] and b[3] > b[1]


def frame_detections(geometry: FrameGeometry, boxes, scores, threshold: float) -> list[tuple[np.ndarray, float]]:
    """The detections scoring at least ``threshold``, as (frame-pixel box, score) pairs; a box that
    is not finite or has no area is left out rather than failing the step."""
    return [(geometry.box_to_frame(b), float(c)) for b, c in zip(boxes, scores)
            if c >= threshold and _drawable(b)]


def detections_px(geometry: FrameGeometry, boxes, scores, threshold: float) -> list[Detection]:
    """:func:`frame_detections` clipped to the frame, as the request's payload: at most
    :data:`MAX_DETECTIONS_SHOWN`, confidences capped at 1, boxes with nothing inside the frame dropped."""
    out = []
    for (x1, y1, x2, y2), c in frame_detections(geometry, boxes, scores, threshold):
        x1, y1 = max(0.0, float(x1)), max(0.0, float(y1))
        x2, y2 = min(float(geometry.width_px), float(x2)), min(float(geometry.height_px), float(y2))
        if x2 > x1 and y2 > y1:
            out.append(Detection(Box(x1, y1, x2, y2), min(1.0, c)))
    return out[:MAX_DETECTIONS_SHOWN]
