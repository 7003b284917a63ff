"""The client side of the wire (``missiond cmd``, the dashboard, tests and bench): ``Client``
and its latest-sample subscriptions."""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable, Iterable
from typing import Any

import zenoh

from missiond.wire.contract import (
    FLEET_ALIVE_KEYS,
    alive_key,
    cmd_key,
    decode,
    error,
    vehicle_of_alive_key,
)
from missiond.wire.defaults import DEFAULT_ENDPOINT, DEFAULT_VEHICLE_ID
from missiond.wire.session import is_alive, session_config, undeclare_all

log = logging.getLogger("missiond.bus")

class Client:
    """A blocking client for one daemon: commands, telemetry, events, liveliness (``missiond
    cmd``, the dashboard, tests, bench).

    Opens its own peer session that connects to ``connect`` (and listens nowhere by default).
    Callbacks given to ``subscribe*`` and ``watch_liveliness`` run on Zenoh threads.
    """

    def __init__(
        self,
        vehicle_id: str = DEFAULT_VEHICLE_ID,
        *,
        connect: Iterable[str] = (DEFAULT_ENDPOINT,),
        listen: Iterable[str] = (),
        mode: str = "peer",
        config_file: str = "",
        lease_ms: int | None = None,
        retry_connect: bool = False,
    ) -> None:
        self.vid = vehicle_id
        self.session = zenoh.open(
            session_config(mode=mode, listen=listen, connect=connect, config_file=config_file,
                           lease_ms=lease_ms, retry_connect=retry_connect)
        )
        self._decls: list[Any] = []

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        undeclare_all(self._decls)
        self.session.close()

    def wait_for_daemon(self, timeout_s: float = 10.0) -> bool:
        """Wait until the daemon's liveliness token is visible; False at the deadline."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            left = max(0.1, min(1.0, deadline - time.monotonic()))
            replies = self.session.liveliness().get(alive_key(self.vid), timeout=left)
            if any(r.ok is not None for r in replies):
                return True
            time.sleep(0.05)  # poll interval between liveliness queries, not synchronisation
        return False

    def raw(
        self, verb: str, payload: bytes | str | None = None, *, timeout_s: float = 10.0,
        vehicle_id: str | None = None,
    ) -> dict[str, Any]:
        """Send one query and decode the single JSON reply (a reply that is not a JSON object
        comes back as an ``error``). ``vehicle_id``: another daemon reached through this
        session (a fleet behind one router); default this client's.

        Raises ``TimeoutError`` when no reply arrives within ``timeout_s``.
        """
        vid = self.vid if vehicle_id is None else vehicle_id
        kwargs: dict[str, Any] = {"timeout": timeout_s}
        if payload is not None:
            kwargs["payload"] = payload
            kwargs["encoding"] = zenoh.Encoding.APPLICATION_JSON
        asked = time.monotonic()
        replies = self.session.get(cmd_key(vid, verb), **kwargs)
        for r in replies:
            if r.ok is not None:
                body = decode(r.ok.payload.to_bytes())
                if not isinstance(body, dict):
                    return error(f"reply is not a JSON object: {body!r}")
                return body
            if r.err is not None:
                text = r.err.payload.to_string()
                if text == "Timeout":  # zenoh's own answer when the query deadline passes
                    break
                return error(f"zenoh error reply: {text}")
        waited_s = time.monotonic() - asked
        # zenoh ends a query at once when nothing on the network serves its key
        why = (f"no reply within {timeout_s:g} s" if waited_s >= 0.9 * timeout_s
               else f"no reply (nothing serves it; asked for {waited_s:.1f} s)")
        raise TimeoutError(f"{cmd_key(vid, verb)}: {why}; "
                           "is missiond running with this id and endpoint?")

    def cmd(self, verb: str, args: dict[str, Any] | None = None, *,
            timeout_s: float = 10.0) -> dict[str, Any]:
        return self.raw(verb, json.dumps(args) if args else None, timeout_s=timeout_s)

    def subscribe_payload(self, key: str, callback: Callable[[bytes], object]) -> None:
        """Call ``callback`` (on a Zenoh thread) with the payload of every sample on ``key``;
        an exception it raises is logged, never passed back into Zenoh."""

        def on_sample(sample: zenoh.Sample) -> None:
            try:
                callback(sample.payload.to_bytes())
            except Exception as exc:
                log.warning("%s: bad sample: %s", key, exc)

        self._decls.append(self.session.declare_subscriber(key, on_sample))

    def subscribe(
        self, key: str, callback: Callable[[dict[str, Any]], None]
    ) -> None:
        """Call ``callback`` (on a Zenoh thread) with every JSON sample on ``key``."""
        self.subscribe_payload(key, lambda payload: callback(decode(payload)))

    def subscribe_latest(self, key: str, depth: int) -> LatestSamples:
        """Keep the newest ``depth`` samples on ``key`` for a reader that polls (a reader that
        falls behind loses the oldest, which is what a display wants)."""
        sub = self.session.declare_subscriber(key, zenoh.handlers.RingChannel(depth))
        self._decls.append(sub)
        return LatestSamples(sub)

    def watch_liveliness(self, key: str, callback: Callable[[bool], object]) -> None:
        """Call ``callback`` (on a Zenoh thread) with True when a token on ``key`` appears
        (including one already there) and False when it goes away."""
        self._decls.append(self.session.liveliness().declare_subscriber(
            key, lambda sample: callback(is_alive(sample)), history=True))

    def watch_fleet(self, callback: Callable[[str, bool], object]) -> None:
        """Call ``callback(vehicle_id, alive)`` (on a Zenoh thread) for every daemon's token
        (``FLEET_ALIVE_KEYS``): True when one appears (including those already there), False
        when one goes away."""

        def on_sample(sample: zenoh.Sample) -> None:
            vid = vehicle_of_alive_key(str(sample.key_expr))
            if vid is not None:
                callback(vid, is_alive(sample))

        self._decls.append(self.session.liveliness().declare_subscriber(
            FLEET_ALIVE_KEYS, on_sample, history=True))

    def declare_token(self, key: str) -> Any:
        tok = self.session.liveliness().declare_token(key)
        self._decls.append(tok)
        return tok


class LatestSamples:
    """A subscription's newest samples, held by Zenoh until ``drain`` takes them."""

    def __init__(self, subscriber: Any) -> None:
        self._subscriber = subscriber

    def drain(self) -> list[dict[str, Any]]:
        """The JSON objects received since the last call (oldest first); never blocks, and
        skips samples that are not JSON objects."""
        out: list[dict[str, Any]] = []
        while True:
            sample = self._subscriber.try_recv()
            if sample is None:
                return out
            try:
                value = decode(sample.payload.to_bytes())
            except ValueError:
                continue
            if isinstance(value, dict):
                out.append(value)
