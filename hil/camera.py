"""``curiosity camera``: a real camera on the companion computer, published as the SITL camera is.

Frames come from :class:`perception.sources.VideoSource` (V4L2 device, GStreamer pipeline, or a
video file for tests and replays), are stamped and posed, JPEG-encoded and published on
``curiosity/{vehicle}/camera/frame`` in the same payload as the SITL camera's
(:mod:`hil.link.frame`), so the daemon cannot tell them apart.

**Pose.** With ``mavsdk_url`` the camera follows the vehicle's MAVSDK telemetry: its position in
the disk frame (the disk centre at ``origin``, or r_max south of home as the daemon places it by
default), its heading, and the mount's fixed downward pitch ``pitch_down_deg`` (a camera fixed to
the airframe; the heading is the vehicle's). The stamp is then the vehicle clock. Without it
(a replay, a bench test) the pose is the fixed ``fixed_pose`` and the stamp counts seconds since
the first frame. The autopilot must offer the camera its own MAVLink link (PX4: a second MAVLink
instance, or mavlink-router): two MAVSDK clients cannot share one UDP port. The SITL vehicle
takes every address that speaks MAVLink to it as a peer, so beside the daemon on the companion
port the camera connects with ``--mavsdk udpout://127.0.0.1:LOCAL_PORT`` (the vehicle's own port;
tests/hil/test_camera_cli.py does so).
"""
from __future__ import annotations

import asyncio
import math
import time
from dataclasses import dataclass

from flight.geometry import CameraPose
from hil.link.frame import CameraFrame, encode_frame
from hil.link.keys import VehicleKeys, check_name


@dataclass(frozen=True)
class RealCameraConfig:
    device: str | None = None
    gstreamer: str | None = None
    file: str | None = None
    vehicle: str = "sitl"
    mavsdk_url: str | None = None
    """MAVSDK URL of the autopilot's link for the camera; None = ``fixed_pose``."""
    origin: tuple[float, float, float] | None = None
    """The disk centre (lat, lon, alt AMSL); None = r_max due south of home (the daemon's default)."""
    pitch_down_deg: float = 30.0
    """The mount's pitch below the horizon (ours: the disk's elevation θ = 30°, the subject centred
    from any grid point on level flight)."""
    fixed_pose: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 30.0)
    """east, north, up (m), yaw (deg from north), pitch down (deg) when there is no MAVSDK link."""
    fps: float | None = None
    """Frames per second to publish at; None = the source's rate (a file: its own, real time)."""
    jpeg_quality: int = 95
    """As the SITL camera's (hil.sim.camera: 95, 4:4:4)."""
    frames: int | None = None
    """Stop after this many frames (None: until the source ends or the process is stopped)."""

    def __post_init__(self) -> None:
        check_name(self.vehicle, "vehicle")
        if sum(x is not None for x in (self.device, self.gstreamer, self.file)) != 1:
            raise ValueError("give exactly one of --device, --gstreamer, --file")
        if not (math.isfinite(self.pitch_down_deg) and -90.0 <= self.pitch_down_deg <= 90.0):
            raise ValueError(f"--pitch-deg must be in [-90, 90], got {self.pitch_down_deg}")
        if len(self.fixed_pose) != 5 or not all(math.isfinite(v) for v in self.fixed_pose):
            raise ValueError(f"--fixed-pose must be five finite numbers E,N,U,YAW,PITCH, got {self.fixed_pose!r}")
        if self.fps is not None and not (math.isfinite(self.fps) and 0 < self.fps <= 120):
            raise ValueError(f"--fps must be in (0, 120], got {self.fps}")
        if not 1 <= self.jpeg_quality <= 100:
            raise ValueError(f"JPEG quality must be in 1..100, got {self.jpeg_quality}")


def frame_payload(rgb, seq: int, stamp_s: float, pose: CameraPose, quality: int) -> bytes:
    from hil.sim.camera import encode_jpeg, orientation_wxyz

    h, w = rgb.shape[:2]
    return encode_frame(CameraFrame(seq, stamp_s, tuple(float(v) for v in pose.position_enu_m),
                                    orientation_wxyz(pose), w, h, encode_jpeg(rgb, quality)))


async def _vehicle_pose(cfg: RealCameraConfig):
    """A callable giving (stamp_s, pose) from MAVSDK telemetry, and the vehicle to close."""
    from flight.vehicle import Vehicle, VehicleConfig

    v = Vehicle(VehicleConfig(url=cfg.mavsdk_url))
    await v.connect()
    await v.wait_healthy()
    if cfg.origin is None:
        from hil.sim.placement import default_disk_origin
        v.place_disk(*default_disk_origin(*v.home, v.cfg.disk))
    else:
        v.place_disk(*cfg.origin)

    def pose():
        e, n, u = v.enu_m()
        att = v._latest.get("attitude_euler")
        yaw = float(att.yaw_deg) % 360.0 if att is not None else 0.0
        return v.vehicle_time_s, CameraPose(e, n, u, yaw, cfg.pitch_down_deg)
    return pose, v


async def run_camera(cfg: RealCameraConfig, session, say=print) -> int:
    """Publish frames until the source ends (a file), ``cfg.frames`` are sent, or cancellation."""
    from perception.sources import VideoSource

    keys = VehicleKeys(cfg.vehicle)
    loop = asyncio.get_running_loop()
    src = VideoSource.open(device=cfg.device, gstreamer=cfg.gstreamer, file=cfg.file)
    vehicle = None
    try:
        if cfg.mavsdk_url is not None:
            pose_of, vehicle = await _vehicle_pose(cfg)
        else:
            fixed = CameraPose(*cfg.fixed_pose)
            t0 = time.monotonic()

            def pose_of():
                return time.monotonic() - t0, fixed
        pub = session.declare_publisher(keys.camera_frame)
        period_s = 1.0 / cfg.fps if cfg.fps else (1.0 / src.fps if src.fps and src.is_file else 0.0)
        say(f"curiosity camera: {src.name} -> {keys.camera_frame}"
            f"{f' at {1.0 / period_s:.1f} fps' if period_s else ''}", flush=True)
        seq, next_s = 0, time.monotonic()
        while cfg.frames is None or seq < cfg.frames:
            rgb = await loop.run_in_executor(None, src.read)
            if rgb is None:
                break
            stamp_s, pose = pose_of()
            pub.put(frame_payload(rgb, seq, max(0.0, stamp_s), pose, cfg.jpeg_quality))
            seq += 1
            next_s += period_s
            await asyncio.sleep(max(0.0, next_s - time.monotonic()))
        pub.undeclare()
        return seq
    finally:
        src.close()
        if vehicle is not None:
            await vehicle.close()
