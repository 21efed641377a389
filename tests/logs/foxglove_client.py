"""A minimal Foxglove WebSocket client for the tests (the protocol's subscribe and message-data
frames, over the `websockets` library): what a Foxglove app would see of a live view."""
from __future__ import annotations

import json
import struct
import time

from websockets.sync.client import connect

SUBPROTOCOL = "foxglove.sdk.v1"


def watch(url: str, topics: list[str], seconds: float, until=None) -> tuple[dict, dict[str, list[bytes]]]:
    """Connect, subscribe to ``topics`` once advertised, collect messages for ``seconds`` (or until
    ``until(received)`` is true); returns (advertised topic -> channel, topic -> message payloads)."""
    advertised: dict[str, dict] = {}
    received: dict[str, list[bytes]] = {t: [] for t in topics}
    by_sub: dict[int, str] = {}
    end = time.monotonic() + seconds
    with connect(url, subprotocols=[SUBPROTOCOL], open_timeout=10) as ws:
        while time.monotonic() < end and not (until and until(received)):
            try:
                msg = ws.recv(timeout=0.5)
            except TimeoutError:
                continue
            if isinstance(msg, str):
                op = json.loads(msg)
                if op.get("op") == "advertise":
                    subs = []
                    for ch in op["channels"]:
                        advertised[ch["topic"]] = ch
                        if ch["topic"] in topics and ch["topic"] not in by_sub.values():
                            sid = len(by_sub) + 1
                            by_sub[sid] = ch["topic"]
                            subs.append({"id": sid, "channelId": ch["id"]})
                    if subs:
                        ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            elif msg[:1] == b"\x01":
                sid, _t_ns = struct.unpack_from("<IQ", msg, 1)
                if sid in by_sub:
                    received[by_sub[sid]].append(msg[13:])
    return advertised, received
