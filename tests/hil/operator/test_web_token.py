"""The web operator's page token: refused without it, let in with it (HTTP and the WebSocket), over
a real server and a real Zenoh session on loopback."""
from __future__ import annotations

import asyncio
import contextlib
import http.client
import json
import threading

import pytest
import websockets
from websockets.sync.client import connect as ws_connect

from hil.link.session import open_listening_session
from hil.operator.site import COOKIE, Site
from hil.operator.web import WebOperator, WebOperatorConfig

TOKEN = "s3cret-token-for-the-tests-0123"
pytestmark = pytest.mark.timeout(60)


@contextlib.contextmanager
def serving(**config):
    """A web operator on its own asyncio loop thread; yields it once it serves."""
    loop = asyncio.new_event_loop()
    thread = threading.Thread(target=loop.run_forever, daemon=True)
    thread.start()
    call = lambda coro: asyncio.run_coroutine_threadsafe(coro, loop).result(15)  # noqa: E731
    with open_listening_session() as (session, _):
        async def start():
            return await WebOperator(session, WebOperatorConfig(name="alice", port=0, **config)).start()
        op = call(start())
        try:
            yield op
        finally:
            call(op.close())
            loop.call_soon_threadsafe(loop.stop)
            thread.join(5)
            loop.close()


def get(port: int, path: str, cookie: str | None = None) -> http.client.HTTPResponse:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
    conn.request("GET", path, headers={"Cookie": cookie} if cookie else {})
    resp = conn.getresponse()
    resp.body = resp.read()
    conn.close()
    return resp


def test_with_a_token_the_page_and_its_socket_need_it():
    with serving(token=TOKEN) as op:
        assert op.url.endswith(f"/?token={TOKEN}")
        for path in ("/", "/app.js", f"/?token={TOKEN[:-1]}x", "/?token=", "/ws"):
            assert get(op.port, path).status == 401, path
        assert get(op.port, "/", cookie=f"{COOKIE}=wrong-token-of-the-same-size-9").status == 401
        ws_url = f"ws://127.0.0.1:{op.port}/ws"
        with pytest.raises(websockets.InvalidStatus, match="401"):
            ws_connect(ws_url).close()

        first = get(op.port, f"/?token={TOKEN}")  # the printed address: a cookie, and the token off the URL
        assert first.status == 303 and first.getheader("Location") == "/"
        cookie = first.getheader("Set-Cookie")
        assert cookie.startswith(f"{COOKIE}={TOKEN};") and "HttpOnly" in cookie and "SameSite=Strict" in cookie
        jar = f"{COOKIE}={TOKEN}"
        page = get(op.port, "/", cookie=jar)
        assert page.status == 200 and b"<html" in page.body.lower()
        assert get(op.port, "/app.js", cookie=jar).status == 200
        with ws_connect(ws_url, additional_headers={"Cookie": jar}) as ws:
            assert json.loads(ws.recv(timeout=5))["type"]  # the page's first message
        with pytest.raises(websockets.InvalidStatus, match="403"):  # the origin check still holds
            ws_connect(ws_url, additional_headers={"Cookie": jar}, origin="http://evil.example").close()


def test_loopback_needs_no_token_and_another_address_gets_a_generated_one():
    with serving() as op:
        assert op.token is None and "token" not in op.url
        assert get(op.port, "/").status == 200
    with serving(host="0.0.0.0") as op:
        assert op.token is not None and len(op.token) >= 32 and op.url.endswith(f"?token={op.token}")
        assert get(op.port, "/").status == 401
        assert get(op.port, f"/?token={op.token}").status == 303
        assert get(op.port, "/", cookie=f"{COOKIE}={op.token}").status == 200
    with serving(host="0.0.0.0") as again:
        assert again.token != op.token  # a fresh secret each start


@pytest.mark.parametrize("token", ["short", "with space in the token ok", "semi;colon-in-the-token-here", "é" * 20])
def test_a_weak_or_unsendable_token_is_refused(token):
    with pytest.raises(ValueError, match="at least 16 printable ASCII"):
        Site("0.0.0.0", token)
