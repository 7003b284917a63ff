"""A scripted ground robot on the wire: puts where its reel is on ``missiond/<id>/reel``, as a
real robot would, from its own Zenoh session (a peer that connects to the daemon).

The simulated world drives the reel along ``reel_path``; this is the robot's side of it, so
the daemon learns of the motion only through the key, exactly as from hardware. A thread of
its own: ``position()`` is read there (the simulated world replaces its reel array on every
move, so reading the reference is safe) and put at ``rate_hz``.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections.abc import Callable, Iterable

import zenoh

from missiond.wire.contract import reel_key
from missiond.wire.session import session_config

log = logging.getLogger("missiond.bus")

Point = tuple[float, float, float]
RATE_HZ = 20.0  # the contract's range is 1-50 Hz


class ReelRobot:
    """Puts ``{"position": position(), "t": time.time()}`` on ``missiond/<vid>/reel`` at
    ``rate_hz`` (a ``position()`` of None puts nothing) until ``close``."""

    def __init__(self, vehicle_id: str, position: Callable[[], Point | None], *,
                 connect: Iterable[str], rate_hz: float = RATE_HZ) -> None:
        self._position = position
        self._period_s = 1.0 / rate_hz
        # retry: a robot may start before the daemon it talks to (a simulate peer does)
        self._session = zenoh.open(session_config(mode="peer", listen=(),
                                                  connect=tuple(connect), retry_connect=True))
        self._pub = self._session.declare_publisher(
            reel_key(vehicle_id), encoding=zenoh.Encoding.APPLICATION_JSON,
            # DROP: a late position is worth nothing, the next one replaces it
            congestion_control=zenoh.CongestionControl.DROP)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="reel-robot", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(self._period_s):
            try:
                p = self._position()
                if p is not None:
                    self._pub.put(json.dumps({"position": list(p), "t": time.time()}))
            except Exception as exc:  # a scripted robot must not take the daemon down
                log.warning("reel robot: %s: %s", type(exc).__name__, exc)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._pub.undeclare()
        self._session.close()


def robot_endpoints(listen: Iterable[str], connect: Iterable[str]) -> tuple[str, ...]:
    """Where a robot beside the daemon connects: the daemon's listen endpoints (a wildcard
    address as loopback), else where the daemon itself connects (a router)."""
    out = [e.replace("0.0.0.0", "127.0.0.1").replace("[::]", "[::1]") for e in listen]
    return tuple(out) or tuple(connect)


__all__ = ["RATE_HZ", "ReelRobot", "robot_endpoints"]
