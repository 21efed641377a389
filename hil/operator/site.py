"""The web operator's HTTP side: the static page, the checks on who may open the WebSocket, and
one open page's outgoing queue. Used by :mod:`hil.operator.web`.

The page's files (``static/``) are read once at start and served with a strict Content-Security-
Policy (scripts, styles and the socket from this origin only; images from data: and blob: URLs).
A WebSocket upgrade from another origin is refused (403), and when the server listens on loopback
so is any request whose Host is not a loopback name (421), so that a web site in the operator's
browser can neither drive the page's socket nor reach it through DNS rebinding.
"""
from __future__ import annotations

import asyncio
import collections
import contextlib
import http
import logging
from pathlib import Path

import websockets
from websockets.asyncio.server import ServerConnection
from websockets.datastructures import Headers
from websockets.http11 import Request, Response

log = logging.getLogger("hil.operator")
STATIC = Path(__file__).with_name("static")
_HTML, _JS, _CSS = "text/html; charset=utf-8", "text/javascript; charset=utf-8", "text/css; charset=utf-8"
ROUTES = {"/": ("index.html", _HTML), "/index.html": ("index.html", _HTML), "/app.js": ("app.js", _JS),
          "/app.css": ("app.css", _CSS)}
SOCKET_PATH = "/ws"
CSP = ("default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data: blob:; "
       "connect-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'")
_LOOPBACK_NAMES = {"localhost", "127.0.0.1", "::1", "[::1]"}


def is_loopback(host: str) -> bool:
    return host in _LOOPBACK_NAMES or host.startswith("127.")


class Site:
    """``process_request`` for ``websockets.serve``: static files, or None to go on to the socket."""

    def __init__(self, listen_host: str) -> None:
        self._loopback_only = is_loopback(listen_host)
        self._files = {path: ((STATIC / name).read_bytes(), ctype) for path, (name, ctype) in ROUTES.items()}

    def __call__(self, _connection: ServerConnection, request: Request) -> Response | None:
        path = request.path.split("?", 1)[0]
        host = request.headers.get("Host", "")
        if self._loopback_only and not is_loopback(_host_name(host)):
            return response(http.HTTPStatus.MISDIRECTED_REQUEST, b"unexpected Host header\n")
        if path == SOCKET_PATH:
            origin = request.headers.get("Origin")
            if origin is not None and origin != f"http://{host}":
                return response(http.HTTPStatus.FORBIDDEN, b"cross-origin WebSocket refused\n")
            return None  # on to the WebSocket handshake
        if path not in self._files:
            return response(http.HTTPStatus.NOT_FOUND, b"not found\n")
        body, ctype = self._files[path]
        return response(http.HTTPStatus.OK, body, ctype)


def _host_name(host_header: str) -> str:
    """The name in a Host header, without its port (``[::1]:8080`` → ``[::1]``)."""
    if host_header.startswith("["):
        return host_header[:host_header.find("]") + 1]
    return host_header.rsplit(":", 1)[0]


def response(status: http.HTTPStatus, body: bytes, ctype: str = "text/plain; charset=utf-8") -> Response:
    headers = Headers([("Content-Type", ctype), ("Content-Length", str(len(body))), ("Connection", "close"),
                       ("Cache-Control", "no-cache"), ("X-Content-Type-Options", "nosniff"),
                       ("Referrer-Policy", "no-referrer"), ("Content-Security-Policy", CSP)])
    return Response(status.value, status.phrase, headers, body)


class PageSocket:
    """One open page: a sender task drains its queue in order; live frames are coalesced (only the
    newest waits), so a slow page gets fewer frames, never stale ones. A page that lets
    ``MAX_QUEUE`` messages pile up is closed (it reconnects by itself)."""

    MAX_QUEUE = 256

    def __init__(self, ws: ServerConnection, cid: int) -> None:
        self.ws, self.id = ws, cid
        self._queue: collections.deque[str | bytes] = collections.deque()
        self._frame: bytes | None = None
        self._wake = asyncio.Event()
        self._task = asyncio.get_running_loop().create_task(self._send_loop(), name=f"web-page-{cid}")

    def push(self, message: str | bytes) -> None:
        if self._task.done():
            return
        if len(self._queue) >= self.MAX_QUEUE:
            log.warning("web operator: page %d is not keeping up, closing it", self.id)
            self._task.cancel()
            asyncio.get_running_loop().create_task(self.ws.close(1008, "too slow"))
            return
        self._queue.append(message)
        self._wake.set()

    def push_frame(self, message: bytes) -> None:
        self._frame = message
        self._wake.set()

    async def _send_loop(self) -> None:
        with contextlib.suppress(websockets.ConnectionClosed):
            while True:
                await self._wake.wait()
                self._wake.clear()
                while self._queue:
                    await self.ws.send(self._queue.popleft())
                if self._frame is not None:
                    frame, self._frame = self._frame, None
                    await self.ws.send(frame)

    def stop(self) -> None:
        self._task.cancel()
