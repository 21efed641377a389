"""Zenoh sessions for the curiosity processes: peer mode, explicit endpoints, multicast scouting off.

The daemon (or whichever process starts first) listens on a known endpoint and the others connect
to it; every session also listens (an ephemeral loopback port unless told otherwise) so that
Zenoh's gossip scouting joins all peers to one another. On one machine all of it runs on loopback
with no router. Endpoints are Zenoh locators such as ``tcp/127.0.0.1:7447``.

    with open_session(listen=["tcp/127.0.0.1:7447"]) as session:
        ...

Sessions must be closed explicitly (the context manager does it): a process that exits with a
session still open can hang in Zenoh's runtime at interpreter shutdown.

With a :class:`LinkSecurity` (``--keys DIR`` on the command line) a session speaks TLS only, with
mutual authentication against the keys directory's CA (:mod:`hil.link.pki`): its ``tcp/``
endpoints become ``tls/`` ones on the same host and port, ``udp/`` and ``quic/`` are refused, and
the session enforces access rules with default deny (:mod:`hil.link.acl`): a vehicle-side session
the vehicle's, an operator's session its own (only its vehicle may publish to it or subscribe to
its replies). Without one, a session is open to anyone who reaches its endpoints: the loopback
demo's case.
"""
from __future__ import annotations

import contextlib
import json
import re
import socket
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import zenoh

from hil.link.acl import operator_acl, vehicle_acl
from hil.link.keys import DEFAULT_VEHICLE, check_name
from hil.link.pki import KeysError, identity_files, roster

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
"""Where the daemon listens and operators connect by default (Zenoh's own default port)."""

MESH_ENDPOINT = "tcp/127.0.0.1:0"
"""What a session with no listen endpoint listens on, so that gossip can join it to every peer."""

_ENDPOINT = re.compile(r"(tcp|udp|tls|quic)/(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9.-]+):(\d{1,5})")


def check_endpoint(endpoint: str) -> str:
    """``endpoint`` if it reads PROTO/HOST:PORT (tcp, udp, tls or quic; port 0-65535), else ValueError."""
    match = _ENDPOINT.fullmatch(endpoint) if isinstance(endpoint, str) else None
    if match is None or int(match.group(3)) > 65535:
        raise ValueError(f"endpoint must look like tcp/127.0.0.1:7447, got {endpoint!r}")
    return endpoint


@dataclass(frozen=True)
class LinkSecurity:
    """Who a session is, for TLS and access control: the keys directory and an identity in it."""

    dir: Path
    """The keys directory (``curiosity keys init``): ``ca.pem`` and this identity's pair, at least."""
    vehicle: str = DEFAULT_VEHICLE
    """The vehicle whose link this is."""
    operator: str | None = None
    """None for the vehicle side (daemon, camera, SITL), else an operator name; each enforces its own rules."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "dir", Path(self.dir))
        check_name(self.vehicle, "vehicle")
        if self.operator is not None:
            check_name(self.operator, "operator name")

    @property
    def who(self) -> str:
        return f"vehicle {self.vehicle}" if self.operator is None else f"operator {self.operator} of {self.vehicle}"

    def files(self) -> tuple[Path, Path, Path]:
        """``(ca.pem, certificate, key)``, each checked to exist (:class:`KeysError` naming what to copy)."""
        cert, key = identity_files(self.dir, self.vehicle, self.operator)
        for path in (self.dir / "ca.pem", cert, key):
            if not path.is_file():
                raise KeysError(f"{path} is missing: the {self.who} needs {self.dir / 'ca.pem'}, {cert} and {key} "
                                f"(make them with: curiosity keys init {self.dir} --vehicle {self.vehicle}"
                                + (f" --operator {self.operator})" if self.operator else ")"))
        return self.dir / "ca.pem", cert, key

    def tls(self) -> dict:
        """The ``transport/link/tls`` section: this identity's pair for listening and connecting, mTLS on."""
        ca, cert, key = (str(p) for p in self.files())
        return {"root_ca_certificate": ca, "listen_private_key": key, "listen_certificate": cert,
                "connect_private_key": key, "connect_certificate": cert, "enable_mtls": True,
                "verify_name_on_connect": True}

    def acl(self) -> dict:
        """The session's access rules: the vehicle side's (operators: those with a certificate in the
        directory), or an operator's (its vehicle's certificate is the only subject)."""
        if self.operator is not None:
            return operator_acl(self.vehicle, self.operator)
        return vehicle_acl(self.vehicle, roster(self.dir, self.vehicle))

    def endpoint(self, endpoint: str) -> str:
        """``endpoint`` as a TLS one: ``tcp/H:P`` becomes ``tls/H:P``; ``udp``/``quic`` are refused."""
        proto = check_endpoint(endpoint).split("/", 1)[0]
        if proto == "tcp":
            return "tls/" + endpoint[4:]
        if proto != "tls":
            raise ValueError(f"with keys, endpoints must be tls/HOST:PORT (or tcp/, served as tls/), got {endpoint!r}")
        return endpoint


def describe(security: LinkSecurity | None) -> str:
    """One line for a process to say how its link is protected when it starts."""
    if security is None:
        return ("zenoh link OPEN (no keys): anyone who reaches its endpoints may watch the camera and answer "
                "requests; lock it down with curiosity keys init and --keys DIR")
    return f"zenoh over TLS, mutual authentication as {security.who} (keys {security.dir}), access rules: default deny"


def free_endpoint(host: str = "127.0.0.1") -> str:
    """A TCP endpoint on a port the OS reports free just now (for tests and the demo).

    Zenoh 1.x does not tell a session which port a ``:0`` listener got, so the port is picked
    here; another process could take it before Zenoh binds it, in which case opening fails loudly
    and the caller picks again (:func:`open_listening_session` does).
    A port is never handed out twice by one process: the OS may give a just-closed port back on
    the next call, before whoever it was for has bound it (a whole-mission test once got the SITL's
    and the daemon's endpoints on one port, and the daemon could not listen).
    """
    while True:
        port = _os_free_port(host)
        if (host, port) not in _HANDED_OUT:
            _HANDED_OUT.add((host, port))
            return f"tcp/{host}:{port}"


_HANDED_OUT: set[tuple[str, int]] = set()   # (host, port) given by free_endpoint in this process


def _os_free_port(host: str) -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind((host, 0))
        return sock.getsockname()[1]


def make_config(listen: Sequence[str] = (), connect: Sequence[str] = (),
                security: LinkSecurity | None = None) -> zenoh.Config:
    """A peer configuration with the given endpoints and multicast scouting off.

    With no ``listen`` endpoint the session still listens, on :data:`MESH_ENDPOINT` (an ephemeral
    loopback port): Zenoh peers do not forward for one another, so two peers that both connect to
    the daemon (the SITL camera and the auto operator) only hear each other once gossip has told
    one how to connect to the other, which needs a listener. With ``security`` the session is TLS
    only with mutual authentication and access control (module docstring).
    """
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("peer"))
    conf.insert_json5("scouting/multicast/enabled", "false")
    # Zenoh 1.10's shared-memory transport (on by default between peers of one host: a 16 MiB pool per
    # publishing peer, for messages over 3 KB) leaves a departed peer's pool mapped in the peers that
    # stayed: ~16-19 MB more resident memory in a long-running operator per daemon run whose requests
    # it received (docs/BENCHMARKS.md, soak). Loopback TCP copies instead.
    conf.insert_json5("transport/shared_memory/enabled", "false")
    listen = [check_endpoint(e) for e in list(listen) or [MESH_ENDPOINT]]
    connect = [check_endpoint(e) for e in connect]
    if security is not None:
        listen, connect = [security.endpoint(e) for e in listen], [security.endpoint(e) for e in connect]
        conf.insert_json5("transport/link/tls", json.dumps(security.tls()))
        conf.insert_json5("access_control", json.dumps(security.acl()))
    conf.insert_json5("listen/endpoints", json.dumps(listen))
    conf.insert_json5("connect/endpoints", json.dumps(connect))
    return conf


@contextlib.contextmanager
def open_session(listen: Sequence[str] = (), connect: Sequence[str] = (),
                 security: LinkSecurity | None = None) -> Iterator[zenoh.Session]:
    """A Zenoh peer session, closed on exit. A session that connects to a peer not up yet keeps
    trying in the background, so operators may start before the daemon."""
    if not listen and not connect:
        raise ValueError("a session needs at least one listen or connect endpoint")
    session = zenoh.open(make_config(listen, connect, security))
    try:
        yield session
    finally:
        session.close()


@contextlib.contextmanager
def open_listening_session(host: str = "127.0.0.1", tries: int = 5, security: LinkSecurity | None = None
                           ) -> Iterator[tuple[zenoh.Session, str]]:
    """A session listening on a free port of ``host``; yields ``(session, endpoint)`` (``tls/`` with ``security``)."""
    for attempt in range(tries):
        endpoint = free_endpoint(host)
        if security is not None:
            endpoint = security.endpoint(endpoint)
        try:
            session = zenoh.open(make_config(listen=[endpoint], security=security))
        except zenoh.ZError:
            if attempt == tries - 1:
                raise
            continue
        break
    try:
        yield session, endpoint
    finally:
        session.close()
