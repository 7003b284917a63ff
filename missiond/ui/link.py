"""The dashboard's Zenoh feed: a ``missiond.wire.client.Client`` on the daemon's keys.

Its callbacks run on Zenoh threads and only hand data over: telemetry is kept in a ring the UI
drains once per frame (a UI that falls behind drops the *oldest* samples, which is what a
display wants); events and liveliness changes go to the loop with ``call_soon_threadsafe``
(never dropped: there are few of them and each one matters). Commands are queries on
``missiond/<id>/cmd/<verb>``, sent from a worker thread.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable, Sequence
from typing import Any

from missiond.wire.client import Client, LatestSamples
from missiond.wire.contract import alive_key, decode, events_key, telemetry_key
from missiond.wire.session import call_on_loop

TELEMETRY_RING = 64            # samples buffered between frames; older ones are dropped
COMMAND_TIMEOUT_S = 3.0


def event_from_payload(payload: bytes) -> dict[str, Any]:
    """An event sample as a dict; a payload that is not a JSON object is shown as its text."""
    try:
        ev = decode(payload)
    except ValueError:
        return {"kind": "event", "message": payload[:200].decode("utf-8", "replace")}
    return ev if isinstance(ev, dict) else {"kind": "event", "message": str(ev)}


class ZenohLink:
    """The dashboard's session with one daemon. Open and use from the event loop's thread;
    the session retries the connection every second, so a restarted daemon is found again.

    ``client``: a session shared by the links to every daemon of a fleet (its owner closes
    it); None: the link opens and closes its own."""

    def __init__(self, vehicle_id: str, connect: Sequence[str], ground_key: str, *,
                 client: Client | None = None) -> None:
        self.vid = vehicle_id
        self.connect = list(connect)
        self.ground_key = ground_key
        self._shared = client
        self._client: Client | None = None
        self._telemetry: LatestSamples | None = None

    def open(
        self,
        loop: asyncio.AbstractEventLoop,
        *,
        on_event: Callable[[dict[str, Any], float], None],
        on_daemon_alive: Callable[[bool, float], None],
        on_ground_alive: Callable[[bool], None],
    ) -> None:
        """Subscribe to telemetry, events, the daemon's token and (if any) the ground
        robot's; the callbacks are called on ``loop``."""
        self._client = c = self._shared or Client(self.vid, connect=self.connect,
                                                  retry_connect=True)
        self._telemetry = c.subscribe_latest(telemetry_key(self.vid), TELEMETRY_RING)
        c.subscribe_payload(events_key(self.vid), lambda payload: call_on_loop(
            loop, on_event, event_from_payload(payload), time.time()))
        c.watch_liveliness(alive_key(self.vid), lambda alive: call_on_loop(
            loop, on_daemon_alive, alive, time.monotonic()))
        if self.ground_key:
            c.watch_liveliness(self.ground_key, lambda alive: call_on_loop(
                loop, on_ground_alive, alive))

    def drain_telemetry(self) -> list[dict[str, Any]]:
        """Samples received since the last call (oldest first), decoded; never blocks."""
        return self._telemetry.drain() if self._telemetry is not None else []

    def command(self, verb: str, timeout_s: float = COMMAND_TIMEOUT_S) -> dict[str, Any]:
        """Blocking query ``missiond/<id>/cmd/<verb>`` with ``{}``: run it in a worker thread.

        Raises ``TimeoutError`` when the daemon does not answer within ``timeout_s``.
        """
        if self._client is None:
            raise RuntimeError(f"dashboard link to {self.vid}: command {verb!r} before open()")
        return self._client.raw(verb, b"{}", timeout_s=timeout_s, vehicle_id=self.vid)

    def close(self) -> None:
        """Undeclare everything and close the session (not a shared one); idempotent."""
        if self._client is not None:
            if self._shared is None:
                self._client.close()
            self._client = None
            self._telemetry = None
