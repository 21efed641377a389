"""What the fault tests share: a MAVLink relay the test can cut, and the real processes around it.

:class:`MavlinkRelay` is a small UDP relay between the SITL and the daemon's MAVSDK (real UDP on
loopback, no fake): the SITL sends to the relay, the relay forwards to the daemon's port, and the
daemon's answers go back the same way. ``cut()`` drops everything both ways, as a radio out of range
would; ``restore()`` lets it through again. The relay also reads every packet the vehicle sends
(pymavlink), so a test sees the vehicle's own clock, armed state, PX4 mode, position and STATUSTEXTs,
cut or not, and waits on the vehicle's clock (PX4's SITL tests do the same).
"""
from __future__ import annotations

import math
import select
import socket
import threading
import time
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from hil.demo import ManagedProcess
from perception.world.seeds import DEMO_SEED

PX4_SUB_MODES = {2: "takeoff", 3: "loiter", 5: "return", 6: "land"}
"""PX4 AUTO sub-modes as the SITL reports them (HOLD and a goto both read LOITER)."""


class MavlinkRelay:
    """UDP relay SITL <-> daemon that can be cut; records what the vehicle says (module docstring)."""

    def __init__(self, daemon_port: int):
        self.vehicle_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.vehicle_sock.bind(("127.0.0.1", 0))
        self.port = self.vehicle_sock.getsockname()[1]
        """Where the SITL sends (its --port)."""
        self.daemon_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.daemon_sock.bind(("127.0.0.1", 0))
        self.daemon_addr = ("127.0.0.1", daemon_port)
        self.sitl_addr = None
        self._cut = threading.Event()
        self._from_vehicle = mavlink.MAVLink(None)
        self._from_daemon = mavlink.MAVLink(None)
        self._from_vehicle.robust_parsing = self._from_daemon.robust_parsing = True
        self.t_s = math.nan
        """The vehicle's clock (ATTITUDE time_boot_ms), seconds."""
        self.armed = False
        self.mode = "unknown"
        self.fixes: list[tuple[float, float, float, float]] = []
        """(t_s, lat_deg, lon_deg, relative_alt_m) of each GLOBAL_POSITION_INT."""
        self.texts: list[tuple[float, str]] = []
        """(t_s, text) of each STATUSTEXT."""
        self.gcs_heartbeat_t_s = math.nan
        """Vehicle time of the last heartbeat from the daemon that the relay let through."""
        self.dropped = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="mavlink-relay", daemon=True)
        self._thread.start()

    def cut(self) -> float:
        """Drop everything from now on; returns the vehicle time of the cut."""
        self._cut.set()
        return self.t_s

    def restore(self) -> float:
        self._cut.clear()
        return self.t_s

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self.vehicle_sock.close()
        self.daemon_sock.close()

    def _run(self) -> None:
        socks = [self.vehicle_sock, self.daemon_sock]
        while not self._stop.is_set():
            ready, _, _ = select.select(socks, [], [], 0.1)
            for sock in ready:
                try:
                    data, addr = sock.recvfrom(65536)
                except OSError:
                    continue
                if sock is self.vehicle_sock:
                    self.sitl_addr = addr
                    self._read_vehicle(data)
                    target, out = self.daemon_addr, self.daemon_sock
                else:
                    self._read_daemon(data)
                    target, out = self.sitl_addr, self.vehicle_sock
                if self._cut.is_set() or target is None:
                    self.dropped += 1
                    continue
                try:
                    out.sendto(data, target)
                except OSError:       # the daemon is not there (killed): UDP, nothing to do
                    pass

    def _parse(self, parser, data: bytes) -> list:
        try:
            return parser.parse_buffer(data) or []
        except Exception:            # noqa: BLE001 - the relay forwards what it cannot read
            return []

    def _read_vehicle(self, data: bytes) -> None:
        for msg in self._parse(self._from_vehicle, data):
            kind = msg.get_type()
            if kind == "ATTITUDE":
                self.t_s = msg.time_boot_ms / 1e3
            elif kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
                self.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
                self.mode = PX4_SUB_MODES.get(msg.custom_mode >> 24, str(msg.custom_mode))
            elif kind == "GLOBAL_POSITION_INT":
                self.fixes.append((msg.time_boot_ms / 1e3, msg.lat / 1e7, msg.lon / 1e7, msg.relative_alt / 1e3))
            elif kind == "STATUSTEXT":
                self.texts.append((self.t_s, msg.text))

    def _read_daemon(self, data: bytes) -> None:
        for msg in self._parse(self._from_daemon, data):
            if msg.get_type() == "HEARTBEAT" and not self._cut.is_set():
                self.gcs_heartbeat_t_s = self.t_s

    # ------------------------------------------------------------ what the vehicle did
    def said(self, part: str, since_s: float = -math.inf) -> float | None:
        """Vehicle time of the first STATUSTEXT containing ``part`` at or after ``since_s``."""
        for t, text in list(self.texts):
            if t >= since_s and part in text:
                return t
        return None

    def offset_m(self, fix) -> tuple[float, float, float]:
        """(north, east, up) metres of a fix from the first one (home, before take-off)."""
        _, lat0, lon0, _ = self.fixes[0]
        _, lat, lon, up = fix
        return ((lat - lat0) * 111_320.0, (lon - lon0) * 111_320.0 * math.cos(math.radians(lat0)), up)

    def spread_m(self, t0_s: float, t1_s: float) -> float:
        """Largest horizontal distance between any fix in [t0_s, t1_s] and the first of them."""
        pts = [self.offset_m(f) for f in list(self.fixes) if t0_s <= f[0] <= t1_s]
        return max((math.dist(p[:2], pts[0][:2]) for p in pts), default=math.nan)

    def wait_for(self, predicate, timeout_vehicle_s: float, what: str, speed: float) -> None:
        """Wait until ``predicate()`` for at most ``timeout_vehicle_s`` on the vehicle's clock (with a
        generous wall-clock guard for a stalled SITL)."""
        start = self.t_s
        wall_end = time.monotonic() + timeout_vehicle_s / speed * 4 + 60
        while not predicate():
            if (self.t_s - start > timeout_vehicle_s) or time.monotonic() > wall_end:
                raise AssertionError(f"timed out waiting for {what} ({self.t_s - start:.1f} s of vehicle time; "
                                     f"mode {self.mode}, armed {self.armed})")
            time.sleep(0.05)


def wait_wall(predicate, timeout_s: float, what: str) -> None:
    end = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.1)


def start_sitl(out: Path, speed: float, relay: MavlinkRelay, endpoint: str, params: tuple[str, ...] = ()):
    """``curiosity sitl`` (vehicle + camera over the demo scene) sending MAVLink to the relay."""
    args = ["sitl", "--speed", f"{speed:g}", "--port", str(relay.port), "--local-port", "0",
            "--scene-seed", str(DEMO_SEED), "--zenoh-listen", endpoint, "--status-every", "0"]
    for p in params:
        args += ["--param", p]
    return ManagedProcess("sitl", args, out, ready="zenoh")


def start_fly(out: Path, name: str, config: Path, daemon_port: int, listen: str, connect: list[str],
              extra: tuple[str, ...] = ()) -> ManagedProcess:
    """``curiosity fly`` on MAVSDK port ``daemon_port``; its stdout pumped to ``out/NAME.log``."""
    args = ["fly", "--config", str(config), "--url", f"udpin://0.0.0.0:{daemon_port}", "--listen", listen]
    for ep in connect:
        args += ["--connect", ep]
    proc = ManagedProcess(name, args + list(extra), out)
    threading.Thread(target=proc.pump, args=(False,), daemon=True).start()
    return proc


def log_lines(path: Path) -> list[tuple[int, str]]:
    """(log time ns, text) of the /log messages readable so far."""
    from logs.reader import read_log
    try:
        return [(t, m["message"]) for t, m in read_log(path, topics=("/log",)).messages["/log"]]
    except Exception:            # noqa: BLE001 - not there yet
        return []


def logged(path: Path, part: str) -> bool:
    return any(part in text for _, text in log_lines(path))


def steps_in(path: Path) -> int:
    from logs.reader import read_log
    try:
        return read_log(path, topics=()).counts.get("/policy/step", 0)
    except Exception:            # noqa: BLE001
        return 0
