"""Zenoh sessions and the thread hand-offs every face of missiond uses: session config, the one
writer thread that does every send (``Writer``), and the hops from Zenoh's threads to the loop."""

from __future__ import annotations

import asyncio
import collections
import json
import logging
import threading
from collections.abc import Callable, Iterable, Sequence
from typing import Any, Protocol

import zenoh

from missiond.wire.contract import TELEMETRY_QUEUE

log = logging.getLogger("missiond.bus")

# how a client re-dials a daemon that went away: soon at first, then every second at most
# (Zenoh's "retry" is null by default, so it is inserted whole)
CONNECT_RETRY = {"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2}


# --------------------------------------------------------------------- sessions


class SessionSettings(Protocol):
    """What the daemon's session is opened with (``missiond.config.ZenohConfig`` is one)."""

    @property
    def mode(self) -> str: ...
    @property
    def listen(self) -> Sequence[str]: ...
    @property
    def connect(self) -> Sequence[str]: ...
    @property
    def config_file(self) -> str: ...
    @property
    def multicast_scouting(self) -> bool: ...
    @property
    def lease_ms(self) -> int | None: ...


def session_config(
    *,
    mode: str = "peer",
    listen: Iterable[str] = (),
    connect: Iterable[str] = (),
    config_file: str = "",
    multicast_scouting: bool = False,
    lease_ms: int | None = None,
    retry_connect: bool = False,
) -> zenoh.Config:
    """A Zenoh config; multicast scouting and gossip are off unless asked for.

    ``retry_connect``: keep re-dialling ``connect`` (``CONNECT_RETRY``), so a restarted daemon
    is found again within a second.
    """
    cfg = zenoh.Config.from_file(config_file) if config_file else zenoh.Config()
    cfg.insert_json5("mode", json.dumps(mode))
    cfg.insert_json5("listen/endpoints", json.dumps(list(listen)))
    cfg.insert_json5("connect/endpoints", json.dumps(list(connect)))
    cfg.insert_json5("scouting/multicast/enabled", json.dumps(multicast_scouting))
    cfg.insert_json5("scouting/gossip/enabled", json.dumps(multicast_scouting))
    if lease_ms is not None:
        cfg.insert_json5("transport/link/tx/lease", json.dumps(lease_ms))
    if retry_connect:
        cfg.insert_json5("connect/retry", json.dumps(CONNECT_RETRY))
    return cfg


def daemon_session_config(z: SessionSettings) -> zenoh.Config:
    return session_config(
        mode=z.mode, listen=z.listen, connect=z.connect, config_file=z.config_file,
        multicast_scouting=z.multicast_scouting, lease_ms=z.lease_ms,
    )


# -------------------------------------------------------------- Zenoh threads


def call_on_loop(loop: asyncio.AbstractEventLoop | None, fn: Callable[..., None],
                 *args: Any) -> bool:
    """From a Zenoh thread, hand ``fn(*args)`` to the event loop without blocking or calling
    back into Zenoh; False when there is no loop to hand it to (not open, or shut down)."""
    if loop is None or loop.is_closed():
        return False
    try:
        loop.call_soon_threadsafe(fn, *args)
    except RuntimeError:  # the loop closed between the check and the call
        return False
    return True


def is_alive(sample: zenoh.Sample) -> bool:
    """A liveliness sample: True when the token appeared, False when it went away."""
    return bool(sample.kind == zenoh.SampleKind.PUT)


def undeclare_all(decls: list[Any]) -> None:
    """Undeclare in reverse order of declaration; a failure is logged and the rest go on."""
    for d in reversed(decls):
        try:
            d.undeclare()
        except Exception as exc:
            log.debug("undeclare %s failed: %s: %s", type(d).__name__, type(exc).__name__, exc)
    decls.clear()



class Writer:
    """One thread that does every send, in order; telemetry may be dropped (oldest first).

    Shared by every face of the daemon that sends on Zenoh (this bus, the ROS 2 face), so a
    congested link stalls this thread, never the event loop."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._jobs: collections.deque[Callable[[], None]] = collections.deque()
        self._telemetry: collections.deque[Callable[[], None]] = collections.deque(
            maxlen=TELEMETRY_QUEUE
        )
        self._closing = False
        self.dropped_telemetry = 0
        self.errors = 0
        self._thread = threading.Thread(target=self._run, name="missiond-bus-writer", daemon=True)
        self._thread.start()

    def submit(self, job: Callable[[], None]) -> None:
        with self._cond:
            self._jobs.append(job)
            self._cond.notify()

    def submit_telemetry(self, job: Callable[[], None]) -> None:
        with self._cond:
            if len(self._telemetry) == self._telemetry.maxlen:
                self.dropped_telemetry += 1
            self._telemetry.append(job)
            self._cond.notify()

    def close(self, timeout_s: float = 2.0) -> None:
        with self._cond:
            self._closing = True
            self._cond.notify()
        self._thread.join(timeout_s)

    def _run(self) -> None:
        while True:
            with self._cond:
                while not (self._jobs or self._telemetry or self._closing):
                    self._cond.wait()
                if self._jobs:
                    job = self._jobs.popleft()
                elif self._telemetry:
                    job = self._telemetry.popleft()
                else:
                    return  # closing and drained
            try:
                job()
            except Exception as exc:  # a send failing must not kill the writer
                self.errors += 1
                log.warning("bus writer: send failed: %s: %s", type(exc).__name__, exc)
