"""systemd's notify protocol (``sd_notify(3)``), for the daemon as a ``Type=notify`` service.

systemd gives a service a datagram socket in ``NOTIFY_SOCKET`` (a path, or ``@name`` for the
abstract namespace) and, with ``WatchdogSec=``, the interval in ``WATCHDOG_USEC`` (and the PID it
is meant for in ``WATCHDOG_PID``). The service sends newline-separated ``KEY=VALUE`` lines:
``READY=1`` once it is up, ``WATCHDOG=1`` at least every half interval, ``STATUS=...`` for a
person reading ``systemctl status``, ``STOPPING=1`` on its way out. Outside systemd (no
``NOTIFY_SOCKET``) every call does nothing, so the daemon runs the same from a shell.

A send that fails (the supervisor went away) is counted, never raised: losing the supervisor
must not stop a flying vehicle.
"""
from __future__ import annotations

import os
import socket


class Notifier:
    """Sends notify lines to ``NOTIFY_SOCKET`` (taken from ``environ``, default ``os.environ``)."""

    def __init__(self, environ: dict | None = None) -> None:
        env = os.environ if environ is None else environ
        address = env.get("NOTIFY_SOCKET") or None
        if address is not None and address.startswith("@"):
            address = "\0" + address[1:]
        self.address = address
        self.failures = 0
        self.sent = 0
        self._sock = None
        if address is not None:
            self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
        usec = env.get("WATCHDOG_USEC")
        pid = env.get("WATCHDOG_PID")
        self.watchdog_s: float | None = None
        """The watchdog interval, seconds; None when systemd set none (or set it for another PID)."""
        if usec and usec.isdigit() and int(usec) > 0 and (not pid or pid == str(os.getpid())):
            self.watchdog_s = int(usec) / 1e6

    @property
    def enabled(self) -> bool:
        return self._sock is not None

    def send(self, **fields: str | int) -> bool:
        """One datagram of ``KEY=VALUE`` lines (``send(READY=1, STATUS="up")``); True if sent."""
        if self._sock is None:
            return False
        lines = []
        for key, value in fields.items():
            text = str(value).replace("\n", " ")
            lines.append(f"{key}={text}")
        try:
            self._sock.sendto("\n".join(lines).encode(), self.address)
        except OSError:
            self.failures += 1
            return False
        self.sent += 1
        return True

    def ready(self, status: str = "") -> bool:
        return self.send(READY=1, STATUS=status) if status else self.send(READY=1)

    def status(self, text: str) -> bool:
        return self.send(STATUS=text)

    def watchdog(self) -> bool:
        return self.send(WATCHDOG=1)

    def stopping(self, status: str = "") -> bool:
        return self.send(STOPPING=1, STATUS=status) if status else self.send(STOPPING=1)

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None
