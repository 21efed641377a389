"""Shared helpers for the SITL tests: free ports, an in-process vehicle, a raw pymavlink peer."""
from __future__ import annotations

import collections
import math
import socket
import time

from pymavlink.dialects.v20 import common as mavlink2

from flight.sitl.clock import ClockConfig
from flight.sitl.mavlink_endpoint import EndpointConfig
from flight.sitl.vehicle_sim import SitlConfig, SitlVehicle


def free_udp_port() -> int:
    """A UDP port nobody is bound to right now (so parallel tests do not collide)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def make_vehicle(speed: float = math.inf, remote_port: int | None = None, **params) -> SitlVehicle:
    """A SITL vehicle on free ports; step it by hand (``v.step()``) or run it (``v.start()``)."""
    cfg = SitlConfig(endpoint=EndpointConfig(local_host="127.0.0.1", local_port=0,
                                             remote_port=remote_port or free_udp_port()),
                     clock=ClockConfig(speed=speed), params=params,
                     telemetry_speed=None if math.isfinite(speed) else 1.0)
    return SitlVehicle(cfg)


def step_for(v: SitlVehicle, sim_s: float, until=None) -> float:
    """Step ``v`` for up to ``sim_s`` sim seconds (or until ``until(v)``); returns the sim time used."""
    t0 = v.t_s
    while v.t_s - t0 < sim_s:
        v.step()
        if until is not None and until(v):
            break
    return v.t_s - t0


class RawPeer:
    """A bare MAVLink 2 peer on UDP (pymavlink): sends what it is told, collects what comes back."""

    def __init__(self, vehicle_port: int, system_id: int = 250, component_id: int = 190) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)  # the kernel caps it at rmem_max
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.addr = ("127.0.0.1", vehicle_port)
        self.mav = mavlink2.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self.mav.robust_parsing = True
        self.rx = mavlink2.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self.rx.robust_parsing = True
        self.inbox: collections.deque = collections.deque(maxlen=5000)

    def send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.mav), self.addr)

    def send_raw(self, data: bytes) -> None:
        self.sock.sendto(data, self.addr)

    def collect(self, seconds: float) -> list:
        """Messages that arrive in the next ``seconds`` (also kept in ``inbox`` for :meth:`wait_for`)."""
        out = []
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            try:
                data, _ = self.sock.recvfrom(65535)
            except socket.timeout:
                continue
            out.extend(self._parse(data))
        self.inbox.extend(out)
        return out

    def _parse(self, data: bytes) -> list:
        """The good messages in one datagram, each stamped ``rx_monotonic`` (when it was read)."""
        now = time.monotonic()
        msgs = [m for m in (self.rx.parse_buffer(data) or []) if m.get_type() != "BAD_DATA"]
        for m in msgs:
            m.rx_monotonic = now
        return msgs

    def drain(self, max_s: float = 0.5) -> list:
        """What is in the socket, read without waiting (also kept in ``inbox``), for at most
        ``max_s``: a vehicle thread sending as fast as this reads never leaves it empty. A fixed
        short :meth:`collect` can fall behind a vehicle stepped flat out on a loaded machine, and a
        full socket drops the newest datagrams: the very message a test is waiting for."""
        out = []
        deadline = time.monotonic() + max_s
        while time.monotonic() < deadline:
            try:
                data, _ = self.sock.recvfrom(65535, socket.MSG_DONTWAIT)
            except (BlockingIOError, TimeoutError):  # nothing left (the socket has a timeout)
                break
            out.extend(self._parse(data))
        self.inbox.extend(out)
        return out

    def wait_for(self, kind: str, predicate=lambda m: True, timeout_s: float = 3.0):
        """The oldest unclaimed message of ``kind`` matching ``predicate`` (waiting if need be)."""
        deadline = time.monotonic() + timeout_s
        while True:
            for m in list(self.inbox):
                if m.get_type() == kind and predicate(m):
                    self.inbox.remove(m)
                    return m
            if time.monotonic() >= deadline:
                break
            self.collect(0.05)
        raise AssertionError(f"no {kind} within {timeout_s} s")

    def wait_for_text(self, predicate=lambda text: True, timeout_s: float = 3.0) -> tuple[str, list]:
        """The oldest whole STATUSTEXT whose text matches, and its chunks. Reassembled as MAVLink 2
        says: id 0 is a text on its own; otherwise chunks of one id until one shorter than 50 bytes."""
        deadline = time.monotonic() + timeout_s
        while True:
            first = self.wait_for("STATUSTEXT", lambda m: m.chunk_seq == 0, max(0.0, deadline - time.monotonic()))
            parts = [first]
            while first.id != 0 and len(parts[-1].text.encode()) == 50:
                parts.append(self.wait_for("STATUSTEXT", lambda m: m.id == first.id and m.chunk_seq == len(parts),
                                           max(0.1, deadline - time.monotonic())))
            text = "".join(m.text for m in parts)
            if predicate(text):
                return text, parts

    def close(self) -> None:
        self.sock.close()


class SitlProcess:
    """``curiosity sitl`` in a subprocess (the real command line), on free ports.

    ``mavsdk_port`` is where the client listens (``udpin://0.0.0.0:PORT``); ``vehicle_port`` is the
    port the vehicle bound, read from its first output line.
    """

    def __init__(self, speed: float, log_path, params: dict | None = None) -> None:
        import subprocess
        import sys

        self.mavsdk_port = free_udp_port()
        args = [sys.executable, "-c", "import sys; from hil.cli import main; sys.exit(main(sys.argv[1:]))",
                "sitl", "--speed", str(speed), "--port", str(self.mavsdk_port), "--local-port", "0",
                "--status-every", "0"]
        for name, value in (params or {}).items():
            args += ["--param", f"{name}={value}"]
        self._log = open(log_path, "w")
        self.proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=self._log, text=True)
        line = self.proc.stdout.readline()
        if " on UDP :" not in line:
            self.stop()
            raise RuntimeError(f"curiosity sitl did not start: {line!r} (see {log_path})")
        self.vehicle_port = int(line.split(" on UDP :")[1].split()[0])
        self.url = f"udpin://0.0.0.0:{self.mavsdk_port}"

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except Exception:
                self.proc.kill()
                self.proc.wait(timeout=5)
        self.proc.stdout.close()
        self._log.close()


class LoopThread:
    """An asyncio loop in a thread, so that module-scoped fixtures can hold async clients."""

    def __init__(self) -> None:
        import asyncio
        import threading

        self.loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self.loop.run_forever, name="test-asyncio", daemon=True)
        self._thread.start()

    def run(self, coro, timeout_s: float = 120.0):
        import asyncio

        return asyncio.run_coroutine_threadsafe(coro, self.loop).result(timeout_s)

    def close(self) -> None:
        self.loop.call_soon_threadsafe(self.loop.stop)
        self._thread.join(timeout=5)
        self.loop.close()
