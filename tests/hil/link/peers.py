"""Real Zenoh peers on loopback for the link tests (no mock): one listens on a free port, others connect.

Also a scripted operator (a real session with a token that answers each request with whatever
bytes a test chooses), JPEG and payload factories.
"""
from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable, Iterator

import cv2
import numpy as np
import zenoh

from hil.link.keys import VehicleKeys
from hil.link.payloads import AnnotationRequest, decode_request
from hil.link.session import open_listening_session, open_session

W, H = 64, 48


def jpeg(width: int = W, height: int = H) -> bytes:
    ok, buf = cv2.imencode(".jpg", np.full((height, width, 3), 128, np.uint8))
    assert ok
    return buf.tobytes()


@contextlib.contextmanager
def peers(n: int) -> Iterator[list[zenoh.Session]]:
    """``n`` sessions: the first listens on a free loopback port, the others connect to it."""
    with open_listening_session() as (first, endpoint), contextlib.ExitStack() as stack:
        yield [first] + [stack.enter_context(open_session(connect=[endpoint])) for _ in range(n - 1)]


def wait_until(predicate: Callable[[], bool], timeout_s: float = 5.0) -> bool:
    end = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > end:
            return False
        time.sleep(0.005)
    return True


class ScriptedOperator:
    """An operator on a real session: on each request, ``script(request)`` gives ``[(delay_s, bytes)]``
    to publish on the reply key, each after its delay from the request's arrival."""

    def __init__(self, session: zenoh.Session, name: str,
                 script: Callable[[AnnotationRequest], list[tuple[float, bytes]]], vehicle: str = "sitl"):
        keys = VehicleKeys(vehicle)
        self.requests: list[AnnotationRequest] = []
        self._script = script
        self._pub = session.declare_publisher(keys.annotation_reply)
        self._sub = session.declare_subscriber(keys.annotation_request, self._on_request)
        self.token = session.liveliness().declare_token(keys.operator(name))
        self._threads: list[threading.Thread] = []

    def _on_request(self, sample: zenoh.Sample) -> None:
        request = decode_request(sample.payload.to_bytes())
        self.requests.append(request)
        t = threading.Thread(target=self._play, args=(self._script(request), time.monotonic()))
        self._threads.append(t)
        t.start()

    def _play(self, steps: list[tuple[float, bytes]], t0: float) -> None:
        for delay_s, payload in steps:
            time.sleep(max(0.0, t0 + delay_s - time.monotonic()))
            self._pub.put(payload)

    def join(self) -> None:
        for t in self._threads:
            t.join()
