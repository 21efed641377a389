"""``curiosity sitl``: run the simulated vehicle (JSBSim F450 + PX4-like autopilot) on MAVLink/UDP."""
from __future__ import annotations

import argparse
import math
import sys
import time

from hil.cli import UsageError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sitl",
        help="run the SITL vehicle, a PX4-like autopilot that MAVSDK clients fly over MAVLink/UDP",
        description="Run the software-in-the-loop vehicle: JSBSim's F450 quadcopter under a PX4-like "
        "autopilot speaking MAVLink 2 over UDP. Like PX4's SITL it sends to the companion port "
        "(127.0.0.1:14540) where MAVSDK listens with udpin://0.0.0.0:14540. Prints a status line "
        "every few seconds; Ctrl-C stops it. Today a MAVSDK client (flight.vehicle.Vehicle) or a ground "
        "station (MAVProxy, QGroundControl) flies it; the flight daemon and the simulated camera are not built yet.",
    )
    p.add_argument("--speed", type=float, default=1.0, metavar="K",
                   help="speed factor: K sim seconds per wall second (default 1 = real time; PX4's tests use 20)")
    p.add_argument("--port", type=int, default=14540,
                   help="UDP port the companion/MAVSDK listens on (default 14540, PX4's offboard port)")
    p.add_argument("--host", default="127.0.0.1", help="host of the companion/MAVSDK (default 127.0.0.1)")
    p.add_argument("--local-port", type=int, default=14580,
                   help="UDP port this vehicle binds (default 14580 as PX4's SITL; 0 = any free port)")
    p.add_argument("--home", default=None, metavar="LAT,LON,ALT",
                   help="home position: degrees, degrees, metres AMSL (default PX4's SITL home 47.397742,8.545594,488)")
    p.add_argument("--sysid", type=int, default=1, help="MAVLink system id (default 1)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="start with a parameter value, e.g. --param NAV_DLL_ACT=3 (repeatable)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="stop after S sim seconds (default: run until Ctrl-C)")
    p.add_argument("--status-every", type=float, default=5.0, metavar="S",
                   help="wall seconds between status lines (default 5; 0 = none)")
    p.set_defaults(func=run)


def parse_home(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    if len(parts) != 3:
        raise UsageError(f"--home must be LAT,LON,ALT (three numbers), got {text!r}")
    try:
        lat, lon, alt = (float(x) for x in parts)
    except ValueError:
        raise UsageError(f"--home must be LAT,LON,ALT (three numbers), got {text!r}") from None
    if not (-89.0 <= lat <= 89.0 and -180.0 <= lon <= 180.0 and math.isfinite(alt)):
        raise UsageError(f"--home {text!r}: latitude must be in [-89, 89], longitude in [-180, 180]")
    return lat, lon, alt


def parse_params(items: list[str]) -> dict[str, float]:
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise UsageError(f"--param must be NAME=VALUE, got {item!r}")
        try:
            out[name.strip().upper()] = float(value) if any(c in value for c in ".eE") else int(value)
        except ValueError:
            raise UsageError(f"--param {item!r}: {value!r} is not a number") from None
    return out


def build_config(args: argparse.Namespace):
    from flight.sitl.clock import ClockConfig
    from flight.sitl.dynamics import DynamicsConfig
    from flight.sitl.mavlink_endpoint import EndpointConfig
    from flight.sitl.vehicle_sim import SitlConfig

    dyn = DynamicsConfig()
    if args.home:
        lat, lon, alt = parse_home(args.home)
        dyn = DynamicsConfig(home_lat_deg=lat, home_lon_deg=lon, home_alt_m=alt)
    try:
        return SitlConfig(dynamics=dyn, clock=ClockConfig(speed=args.speed),
                          endpoint=EndpointConfig(local_port=args.local_port, remote_host=args.host,
                                                  remote_port=args.port, system_id=args.sysid),
                          params=parse_params(args.param))
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def run(args: argparse.Namespace) -> int:
    from flight.sitl.params import ParamError
    from flight.sitl.vehicle_sim import SitlVehicle

    cfg = build_config(args)
    try:
        vehicle = SitlVehicle(cfg)
    except (ParamError, OSError) as exc:
        raise UsageError(str(exc)) from None
    print(f"curiosity sitl: vehicle {cfg.endpoint.system_id} on UDP :{vehicle.endpoint.local_port} -> "
          f"{cfg.endpoint.remote_host}:{cfg.endpoint.remote_port}, speed x{args.speed:g}, "
          f"physics {1.0 / cfg.dynamics.dt_s:.0f} Hz", flush=True)
    if args.duration is not None:
        if not (math.isfinite(args.duration) and args.duration > 0):
            raise UsageError(f"--duration must be positive, got {args.duration}")
        with vehicle:
            from tqdm import tqdm
            with tqdm(total=args.duration, unit="sim s", desc="sitl", file=sys.stderr) as bar:
                while vehicle.t_s < args.duration:
                    vehicle.run(until_s=min(args.duration, vehicle.t_s + 1.0))
                    bar.n = round(vehicle.t_s, 1)
                    bar.refresh()
        return 0
    vehicle.start()
    try:
        while True:
            time.sleep(args.status_every if args.status_every > 0 else 3600.0)
            if args.status_every > 0:
                s = vehicle.snapshot()
                print(f"t={s['t_s']:8.1f}s mode={s['mode']:<8} armed={int(s['armed'])} "
                      f"N={s['north_m']:7.1f} E={s['east_m']:7.1f} up={s['up_m']:6.1f} "
                      f"link={s['link']} speed=x{s['speed']:.1f}", flush=True)
    finally:
        vehicle.stop()
