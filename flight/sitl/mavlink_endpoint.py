"""The vehicle's MAVLink 2 link over UDP (pymavlink's encoder and parser, a plain socket).

Like PX4's SITL, the vehicle binds a local port and sends to a configured remote (by default
127.0.0.1:14540, where MAVSDK listens with ``udpin://0.0.0.0:14540``); every address that sends
it a valid MAVLink packet becomes a peer that receives the telemetry too. Each peer has its own
parser, so a stream of garbage from one cannot corrupt another's packets; undecodable bytes are
counted and dropped, never raised.
"""
from __future__ import annotations

import socket
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

MAVLink = mavlink2.MAVLink
_MAX_DATAGRAM = 65535


@dataclass(frozen=True)
class EndpointConfig:
    """UDP addresses of the link. Defaults: PX4 SITL's companion link (REFERENCE.md, PX4 ports)."""

    local_host: str = "0.0.0.0"
    """Address the vehicle binds (all interfaces, as PX4's SITL)."""
    local_port: int = 14580
    """Port the vehicle binds (PX4 SITL instance 0 binds 14580 for its 14540 link); 0 = any free."""
    remote_host: str = "127.0.0.1"
    """Where telemetry goes before any peer has spoken."""
    remote_port: int = 14540
    """The companion/offboard port (PX4 convention; the ground station's is 14550)."""
    system_id: int = 1
    """This vehicle's MAVLink system id (PX4 MAV_SYS_ID default 1)."""
    component_id: int = 1
    """Autopilot component; MAVSDK discovers autopilots only on component 1."""

    def __post_init__(self) -> None:
        for name in ("local_port", "remote_port"):
            port = getattr(self, name)
            if not (isinstance(port, int) and 0 <= port <= 65535):
                raise ValueError(f"EndpointConfig.{name} must be a port number 0..65535, got {port!r}")
        if self.remote_port == 0:
            raise ValueError("EndpointConfig.remote_port must not be 0")
        if not 1 <= self.system_id <= 250:
            raise ValueError(f"EndpointConfig.system_id must be 1..250, got {self.system_id}")
        if not 1 <= self.component_id <= 255:
            raise ValueError(f"EndpointConfig.component_id must be 1..255, got {self.component_id}")


class MavlinkEndpoint:
    """Send and receive MAVLink 2 messages on one UDP socket; non-blocking."""

    def __init__(self, cfg: EndpointConfig | None = None) -> None:
        self.cfg = cfg or EndpointConfig()
        self.mav = MAVLink(None, srcSystem=self.cfg.system_id, srcComponent=self.cfg.component_id)
        self.mav.robust_parsing = True
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((self.cfg.local_host, self.cfg.local_port))
        except OSError as exc:
            self.sock.close()
            raise OSError(f"cannot bind UDP {self.cfg.local_host}:{self.cfg.local_port} ({exc.strerror}); "
                          "is another SITL running? choose another port") from exc
        self.sock.setblocking(False)
        self.remote = (socket.gethostbyname(self.cfg.remote_host), self.cfg.remote_port)
        self._parsers: dict[tuple[str, int], MAVLink] = {}
        self.peers: list[tuple[str, int]] = [self.remote]
        self.bad_packets = 0
        self.sent = 0

    @property
    def local_port(self) -> int:
        return self.sock.getsockname()[1]

    def fileno(self) -> int:
        return self.sock.fileno()

    def receive(self) -> list[tuple[object, tuple[str, int]]]:
        """All messages waiting on the socket, with the address each came from."""
        out = []
        while True:
            try:
                data, addr = self.sock.recvfrom(_MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                # ICMP port-unreachable from a peer that went away surfaces here on Linux.
                continue
            parser = self._parsers.get(addr)
            if parser is None:
                parser = MAVLink(None, srcSystem=self.cfg.system_id, srcComponent=self.cfg.component_id)
                parser.robust_parsing = True
                self._parsers[addr] = parser
            try:
                msgs = parser.parse_buffer(data) or []
            except Exception:  # pymavlink raises assorted errors on hostile input
                self.bad_packets += 1
                continue
            for msg in msgs:
                if msg.get_type() == "BAD_DATA":
                    self.bad_packets += 1
                    continue
                if addr not in self.peers:
                    self.peers.append(addr)
                out.append((msg, addr))
        return out

    def send(self, msg) -> None:
        """Pack once (one sequence number) and send to every peer."""
        buf = msg.pack(self.mav)
        for addr in self.peers:
            try:
                self.sock.sendto(buf, addr)
            except OSError:
                pass  # a vanished peer must not stop the vehicle
        self.sent += 1

    def close(self) -> None:
        self.sock.close()
