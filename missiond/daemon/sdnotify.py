"""systemd's notify protocol over ``NOTIFY_SOCKET``, without libsystemd.

One datagram per call, fields separated by newlines (``READY=1``, ``STATUS=...``,
``WATCHDOG=1``, ``STOPPING=1``). Outside systemd (no ``NOTIFY_SOCKET``) every call is a no-op
returning False, so the daemon never needs to know how it was started. A name starting with
``@`` is a socket in the abstract namespace.
"""

from __future__ import annotations

import logging
import os
import socket
from collections.abc import Mapping

log = logging.getLogger("missiond.sdnotify")


class Notifier:
    """Sends notify datagrams; thread-safe (one ``sendto`` per call), never raises."""

    def __init__(self, environ: Mapping[str, str] | None = None) -> None:
        env = os.environ if environ is None else environ
        addr = env.get("NOTIFY_SOCKET", "")
        self._addr: str | None = None
        self._sock: socket.socket | None = None
        if addr:
            self._addr = "\0" + addr[1:] if addr.startswith("@") else addr
            self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
        self._warned = False

    @property
    def enabled(self) -> bool:
        return self._sock is not None

    def notify(self, *fields: str) -> bool:
        """Send ``fields`` as one datagram; False when not under systemd or the send failed."""
        if self._sock is None or self._addr is None:
            return False
        for f in fields:
            if "=" not in f:
                raise ValueError(f"sd_notify field {f!r}: expected NAME=value")
        try:
            self._sock.sendto("\n".join(fields).encode("utf-8"), self._addr)
        except OSError as exc:
            if not self._warned:  # once: a dead socket would otherwise log 20 times a second
                log.warning("NOTIFY_SOCKET %s: send failed (%s)", self._addr.lstrip("\0"), exc)
                self._warned = True
            return False
        return True

    def ready(self, status: str = "") -> bool:
        fields = ["READY=1", f"MAINPID={os.getpid()}"]
        if status:
            fields.append(f"STATUS={_one_line(status)}")
        return self.notify(*fields)

    def status(self, text: str) -> bool:
        return self.notify(f"STATUS={_one_line(text)}")

    def watchdog(self) -> bool:
        return self.notify("WATCHDOG=1")

    def stopping(self, status: str = "") -> bool:
        fields = ["STOPPING=1"]
        if status:
            fields.append(f"STATUS={_one_line(status)}")
        return self.notify(*fields)

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None


def watchdog_period_s(environ: Mapping[str, str] | None = None) -> float | None:
    """Half of ``WatchdogSec=`` (how often to send ``WATCHDOG=1``), or None when not asked.

    ``WATCHDOG_PID``, when set, must be this process (the variable may be inherited by children).
    """
    env = os.environ if environ is None else environ
    usec = env.get("WATCHDOG_USEC", "")
    pid = env.get("WATCHDOG_PID", "")
    if not usec:
        return None
    try:
        if pid and int(pid) != os.getpid():
            return None
        value = int(usec)
    except ValueError:
        log.warning("WATCHDOG_USEC=%r / WATCHDOG_PID=%r: not integers; watchdog off", usec, pid)
        return None
    if value <= 0:
        return None
    return value / 2e6


def _one_line(text: str) -> str:
    return " ".join(text.split())
