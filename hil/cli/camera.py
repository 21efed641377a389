"""``curiosity camera``: publish a real camera's frames on Zenoh as the SITL camera does (hil.camera)."""
from __future__ import annotations

import argparse
import asyncio
import signal
import sys

from hil.cli import UsageError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("camera", help="publish a real camera (V4L2, GStreamer, or a video file) on camera/frame",
                       description="Read frames through OpenCV from a V4L2 device, a GStreamer pipeline (a Jetson's "
                       "CSI camera) or a video file, stamp and pose each (the vehicle's MAVSDK telemetry and the "
                       "mount's pitch, or a fixed pose), and publish them on curiosity/VEHICLE/camera/frame in the "
                       "SITL camera's format, so the daemon cannot tell them apart.")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--device", help="V4L2 device, e.g. /dev/video0")
    src.add_argument("--gstreamer", metavar="PIPELINE", help="a GStreamer pipeline ending in appsink")
    src.add_argument("--file", help="a video file (tests, replays)")
    p.add_argument("--vehicle", default="sitl", help="vehicle name in the keys (default sitl)")
    p.add_argument("--mavsdk", default=None, metavar="URL", help="the autopilot's MAVSDK link for the pose "
                   "(default: none, --fixed-pose)")
    p.add_argument("--pitch-deg", type=float, default=30.0, help="the mount's pitch below the horizon (default 30)")
    p.add_argument("--fixed-pose", default="0,0,0,0,30", metavar="E,N,U,YAW,PITCH",
                   help="pose without MAVSDK: metres ENU, yaw and pitch in degrees (default 0,0,0,0,30)")
    p.add_argument("--fps", type=float, default=None, help="publish rate (default: the source's)")
    p.add_argument("--frames", type=int, default=None, help="stop after N frames")
    p.add_argument("--listen", action="append", default=[], metavar="EP", help="Zenoh endpoint to listen on")
    p.add_argument("--connect", action="append", default=[], metavar="EP",
                   help="Zenoh endpoint to connect to (default tcp/127.0.0.1:7447, where curiosity fly listens)")
    p.add_argument("--keys", default=None, metavar="DIR",
                   help="the keys directory (curiosity keys init): Zenoh over TLS as the vehicle side of --vehicle, "
                   "peers authenticated by certificate, access rules with default deny; tcp/ endpoints are "
                   "served as tls/. Default: an open link")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hil.camera import RealCameraConfig, run_camera
    from hil.link.session import DEFAULT_ENDPOINT, LinkSecurity, check_endpoint, describe, open_session
    from perception.sources import SourceError

    try:
        pose = tuple(float(x) for x in args.fixed_pose.split(","))
    except ValueError:
        raise UsageError(f"--fixed-pose must be five numbers E,N,U,YAW,PITCH, got {args.fixed_pose!r}") from None
    cfg = RealCameraConfig(device=args.device, gstreamer=args.gstreamer, file=args.file, vehicle=args.vehicle,
                           mavsdk_url=args.mavsdk, pitch_down_deg=args.pitch_deg, fixed_pose=pose, fps=args.fps,
                           frames=args.frames)
    listen = [check_endpoint(e) for e in args.listen]
    connect = [check_endpoint(e) for e in args.connect] or ([] if listen else [DEFAULT_ENDPOINT])
    security = None if args.keys is None else LinkSecurity(args.keys, args.vehicle)
    if security is not None:
        security.files()  # missing keys stop it here, with what to copy
    print(f"curiosity camera: {describe(security)}", file=sys.stderr)

    async def main():
        task = asyncio.current_task()
        asyncio.get_running_loop().add_signal_handler(signal.SIGTERM, task.cancel)
        with open_session(listen=listen, connect=connect, security=security) as session:
            return await run_camera(cfg, session)

    try:
        sent = asyncio.run(main())
    except SourceError as exc:
        raise UsageError(str(exc)) from None
    except (asyncio.CancelledError, KeyboardInterrupt):
        return 0
    print(f"curiosity camera: {sent} frames sent", file=sys.stderr)
    return 0
