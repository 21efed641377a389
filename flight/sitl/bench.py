"""SITL vehicle: real-time factor, MAVSDK command round trip, disk-step times against the paper's t_move.

Figures (medians over ``--repeats``):

* ``rtf``: sim seconds per wall second of the whole vehicle (JSBSim physics at 250 Hz, the control
  cascade, mode logic, failsafe, MAVLink telemetry encoded and sent at the rates of a speed-20 run)
  free-running in this process pinned to one CPU core, flying take-off, hold and disk legs, with
  no MAVSDK attached. ``rtf_mavsdk_attached``: the same vehicle in its own process at
  ``--speed 1000`` (as fast as it can) while a MAVSDK client in this process follows it.
* ``ack_ms_p50`` / ``ack_ms_p99``: wall milliseconds from calling MAVSDK's ``set_current_speed``
  (DO_CHANGE_SPEED) to its return on the ACK, vehicle at speed 20 in its own process.
* ``orbit_step_ratio_{A,B}`` / ``radial_step_ratio_{A,B}``: an orbital step at r_max and a radial
  step flown by :class:`flight.vehicle.Vehicle` (transit time on the vehicle's clock) divided by the
  paper's formula, at platform A's and B's cruise speeds; the plain keys repeat platform A's.
"""
from __future__ import annotations

import argparse
import asyncio
import math
import multiprocessing
import os
import statistics
import time
from dataclasses import replace

from tqdm import tqdm


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--repeats", type=int, default=3, help="repetitions of each figure (default 3)")
    parser.add_argument("--rtf-sim-s", type=float, default=60.0, help="sim seconds per RTF run (default 60)")
    parser.add_argument("--acks", type=int, default=200, help="command round trips to time (default 200)")
    parser.add_argument("--step-speed", type=float, default=10.0,
                        help="speed factor of the vehicle during the step timings (default 10)")


def _free_port() -> int:
    import socket
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _config(speed: float, remote_port: int, **kw):
    from flight.sitl.clock import ClockConfig
    from flight.sitl.mavlink_endpoint import EndpointConfig
    from flight.sitl.vehicle_sim import SitlConfig
    return SitlConfig(endpoint=EndpointConfig(local_host="127.0.0.1", local_port=0, remote_port=remote_port),
                      clock=ClockConfig(speed=speed), **kw)


def measure_rtf(sim_s: float) -> float:
    """Free-running RTF of one in-process vehicle flying take-off, hold and disk legs."""
    from flight.sitl.vehicle_sim import SitlVehicle

    v = SitlVehicle(_config(math.inf, _free_port(), telemetry_speed=20.0, params={"MIS_TAKEOFF_ALT": 30.0}))
    try:
        v.logic.arm(v.state)
        v.takeoff(None)
        legs = [(10.86, 0.0), (10.86, 8.66), (0.0, 8.66), (0.0, 0.0)]
        wall0 = time.perf_counter()
        leg = 0
        while v.t_s < sim_s:
            v.poll()
            for _ in range(v.cfg.max_steps_per_poll):
                v.step()
            if v.logic.in_air and v.t_s > 15.0 * (leg + 1) and leg < len(legs):
                n, e = legs[leg]
                v.logic.goto(v.state, n, e, 30.0, math.radians(90.0 * leg))
                leg += 1
        return v.t_s / (time.perf_counter() - wall0)
    finally:
        v.stop()


def _spawn(speed: float):
    """A vehicle in its own process; returns (process, url for MAVSDK)."""
    from flight.sitl.vehicle_sim import serve

    port = _free_port()
    ctx = multiprocessing.get_context("spawn")
    ready = ctx.Queue()
    proc = ctx.Process(target=serve, args=(_config(speed, port), ready), daemon=True)
    proc.start()
    ready.get(timeout=30)
    return proc, f"udpin://0.0.0.0:{port}"


def _stop(proc) -> None:
    proc.terminate()
    proc.join(timeout=5)


async def _rtf_attached(url: str, wall_s: float = 4.0) -> float:
    from flight.vehicle import Vehicle, VehicleConfig

    async with Vehicle(VehicleConfig(url=url)) as v:
        await v.wait_healthy()
        # Pair each new vehicle timestamp with the wall time it arrived (stamps are sparse at ×1000).
        first = last = None
        end = time.perf_counter() + wall_s
        while time.perf_counter() < end or last is None or last == first:
            t = v.vehicle_time_s
            if last is None or t != last[0]:
                last = (t, time.perf_counter())
                first = first or last
            await asyncio.sleep(0.001)
        return (last[0] - first[0]) / (last[1] - first[1])


async def _acks(url: str, n: int) -> list[float]:
    from flight.vehicle import Vehicle, VehicleConfig

    out = []
    async with Vehicle(VehicleConfig(url=url)) as v:
        await v.wait_healthy()
        for _ in tqdm(range(n), desc="acks", leave=False):
            w0 = time.perf_counter()
            await v.action.set_current_speed(2.5)
            out.append((time.perf_counter() - w0) * 1000.0)
    return out


async def _steps(url: str, repeats: int) -> dict[str, list[float]]:
    from flight.geometry import DEFAULT_DISK as disk
    from flight.timing import PLATFORM_A, PLATFORM_B, t_move_orbital_s, t_move_radial_s
    from flight.vehicle import Vehicle, VehicleConfig

    out: dict[str, list[float]] = {}
    async with Vehicle(VehicleConfig(url=url)) as v:  # disk centred on home
        await v.wait_healthy()
        await v.arm()
        await v.takeoff()
        j = 0
        await v.goto_grid(disk.n_orbits - 1, j)
        for platform in (PLATFORM_A, PLATFORM_B):
            v.cfg = replace(v.cfg, cruise_speed_mps=platform.s_a_mps)
            orbit_f = t_move_orbital_s(disk.r_max_m, disk.dalpha_deg, platform.s_a_mps)
            radial_f = t_move_radial_s(disk.dr_m, platform.s_a_mps)
            for _ in tqdm(range(repeats), desc=f"steps {platform.name}", leave=False):
                j += 1
                t = await v.goto_grid(disk.n_orbits - 1, j)
                out.setdefault(f"orbit_step_ratio_{platform.name}", []).append(t / orbit_f)
                await v.sleep_vehicle_s(1.0)
                t = await v.goto_grid(disk.n_orbits - 2, j)
                out.setdefault(f"radial_step_ratio_{platform.name}", []).append(t / radial_f)
                await v.sleep_vehicle_s(1.0)
                await v.goto_grid(disk.n_orbits - 1, j)
                await v.sleep_vehicle_s(1.0)
        await v.return_to_launch()
    return out


def run(args: argparse.Namespace) -> dict:
    if args.repeats < 1 or args.acks < 1 or not args.rtf_sim_s > 0:
        raise ValueError("--repeats and --acks must be at least 1 and --rtf-sim-s positive")
    figures: dict = {}
    cpu = sorted(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpu[-1]})
    try:
        rtfs = [measure_rtf(args.rtf_sim_s) for _ in tqdm(range(args.repeats), desc="rtf", leave=False)]
    finally:
        os.sched_setaffinity(0, set(cpu))
    figures["rtf"] = statistics.median(rtfs)
    figures["rtf_min"] = min(rtfs)
    proc, url = _spawn(1000.0)
    try:
        figures["rtf_mavsdk_attached"] = asyncio.run(_rtf_attached(url))
    finally:
        _stop(proc)
    proc, url = _spawn(20.0)
    try:
        acks = sorted(asyncio.run(_acks(url, args.acks)))
    finally:
        _stop(proc)
    figures["ack_ms_p50"] = statistics.median(acks)
    figures["ack_ms_p99"] = acks[min(len(acks) - 1, int(math.ceil(0.99 * len(acks))) - 1)]
    proc, url = _spawn(args.step_speed)
    try:
        steps = asyncio.run(_steps(url, args.repeats))
    finally:
        _stop(proc)
    for key in ("orbit_step_ratio_A", "radial_step_ratio_A", "orbit_step_ratio_B", "radial_step_ratio_B"):
        figures[key] = statistics.median(steps[key])
    figures["orbit_step_ratio"] = figures["orbit_step_ratio_A"]
    figures["radial_step_ratio"] = figures["radial_step_ratio_A"]
    figures["physics_hz"] = 250.0
    figures["step_speed"] = args.step_speed
    figures["cpus"] = len(cpu)
    return figures
