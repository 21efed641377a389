"""Zenoh sessions for the curiosity processes: peer mode, explicit endpoints, multicast scouting off.

The daemon (or whichever process starts first) listens on a known endpoint and the others connect
to it; every session also listens (an ephemeral loopback port unless told otherwise) so that
Zenoh's gossip scouting joins all peers to one another. On one machine all of it runs on loopback
with no router. Endpoints are Zenoh locators such as ``tcp/127.0.0.1:7447``.

    with open_session(listen=["tcp/127.0.0.1:7447"]) as session:
        ...

Sessions must be closed explicitly (the context manager does it): a process that exits with a
session still open can hang in Zenoh's runtime at interpreter shutdown.
"""
from __future__ import annotations

import contextlib
import json
import re
import socket
from collections.abc import Iterator, Sequence

import zenoh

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


def free_endpoint(host: str = "127.0.0.1") -> str:
    """A TCP endpoint on a port the OS reports free just now (for tests and the demo).

    Zenoh 1.x does not tell a session which port a ``:0`` listener got, so the port is picked
    here; another process could take it before Zenoh binds it, in which case opening fails loudly
    and the caller picks again (:func:`open_listening_session` does).
    """
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind((host, 0))
        return f"tcp/{host}:{sock.getsockname()[1]}"


def make_config(listen: Sequence[str] = (), connect: Sequence[str] = ()) -> zenoh.Config:
    """A peer configuration with the given endpoints and multicast scouting off.

    With no ``listen`` endpoint the session still listens, on :data:`MESH_ENDPOINT` (an ephemeral
    loopback port): Zenoh peers do not forward for one another, so two peers that both connect to
    the daemon (the SITL camera and the auto operator) only hear each other once gossip has told
    one how to connect to the other, which needs a listener.
    """
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("peer"))
    conf.insert_json5("scouting/multicast/enabled", "false")
    listen = list(listen) or [MESH_ENDPOINT]
    conf.insert_json5("listen/endpoints", json.dumps([check_endpoint(e) for e in listen]))
    conf.insert_json5("connect/endpoints", json.dumps([check_endpoint(e) for e in connect]))
    return conf


@contextlib.contextmanager
def open_session(listen: Sequence[str] = (), connect: Sequence[str] = ()) -> Iterator[zenoh.Session]:
    """A Zenoh peer session, closed on exit. A session that connects to a peer not up yet keeps
    trying in the background, so operators may start before the daemon."""
    if not listen and not connect:
        raise ValueError("a session needs at least one listen or connect endpoint")
    session = zenoh.open(make_config(listen, connect))
    try:
        yield session
    finally:
        session.close()


@contextlib.contextmanager
def open_listening_session(host: str = "127.0.0.1", tries: int = 5) -> Iterator[tuple[zenoh.Session, str]]:
    """A session listening on a free port of ``host``; yields ``(session, endpoint)``."""
    for attempt in range(tries):
        endpoint = free_endpoint(host)
        try:
            session = zenoh.open(make_config(listen=[endpoint]))
        except zenoh.ZError:
            if attempt == tries - 1:
                raise
            continue
        break
    try:
        yield session, endpoint
    finally:
        session.close()
