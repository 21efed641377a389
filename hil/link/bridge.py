"""Zenoh callbacks into asyncio: Zenoh calls back on its own threads; state lives on the loop's.

    sub = session.declare_subscriber(key, to_loop(loop, handler, lambda: closed))

``handler(sample, arrived_s)`` then runs on ``loop``'s thread, with ``arrived_s`` the loop clock
(``loop.time()``, monotonic) read on Zenoh's thread as the sample arrived, so a busy loop does not
make a reply look late. Nothing runs once ``is_closed()`` is true or the loop has closed.
"""
from __future__ import annotations

from asyncio import AbstractEventLoop
from collections.abc import Callable

import zenoh


def to_loop(loop: AbstractEventLoop, handler: Callable[[zenoh.Sample, float], None],
            is_closed: Callable[[], bool]) -> Callable[[zenoh.Sample], None]:
    """A Zenoh callback that stamps the arrival and hands the sample to ``handler`` on ``loop``."""

    def on_loop(sample: zenoh.Sample, arrived_s: float) -> None:
        if not is_closed():
            handler(sample, arrived_s)

    def callback(sample: zenoh.Sample) -> None:
        try:
            loop.call_soon_threadsafe(on_loop, sample, loop.time())
        except RuntimeError:  # the loop is closed: nobody is listening any more
            pass

    return callback
