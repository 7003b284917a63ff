"""The daemon's side of the wire: ``DaemonBus`` (telemetry, events, liveliness, the command
queryables) and the ``Command`` each query becomes on the event loop."""

from __future__ import annotations

import asyncio
import json
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import zenoh

from missiond.wire.contract import (
    COMMAND_QUEUE,
    MAX_PAYLOAD,
    BusError,
    alive_key,
    cmd_key,
    decode,
    encode,
    error,
    events_key,
    telemetry_key,
)
from missiond.wire.session import (
    SessionSettings,
    Writer,
    call_on_loop,
    daemon_session_config,
    is_alive,
    undeclare_all,
)

log = logging.getLogger("missiond.bus")

@dataclass(slots=True)
class Command:
    """A query handed to the event loop. Answer it exactly once with ``DaemonBus.reply``."""

    verb: str
    payload: bytes
    query: zenoh.Query
    received_s: float = field(default_factory=time.monotonic)
    answered: bool = False
    _args: dict[str, Any] | None = None
    _problem: str | None = None

    def decode(self) -> None:
        """Decode the payload now: on the Zenoh thread that received it, so that a 1 MiB
        (or deeply nested) payload never holds the event loop's thread."""
        try:
            self._args = _payload_args(self.payload)
        except ValueError as exc:
            self._problem = str(exc)
        except Exception as exc:  # (MemoryError, ...) answered as a bad payload, never raised
            self._problem = f"payload could not be decoded ({type(exc).__name__})"

    def args(self) -> dict[str, Any]:
        """The JSON object in the payload ({} when empty); ValueError says what is wrong."""
        if self._args is None and self._problem is None:
            self.decode()
        if self._problem is not None:
            raise ValueError(self._problem)
        assert self._args is not None
        return self._args


def _payload_args(payload: bytes) -> dict[str, Any]:
    """The JSON object in a command payload; ValueError says what is wrong."""
    if len(payload) > MAX_PAYLOAD:
        raise ValueError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
    if not payload.strip():
        return {}
    try:
        value = decode(payload)
    except RecursionError:
        # the C decoder stops at the interpreter's recursion limit at once; a scan of the
        # text first would cost tens of ms on 1 MB
        raise ValueError("payload: nested too deep (JSON arrays or objects inside each "
                         "other beyond the decoder's limit)") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"payload is not JSON: {exc}") from None
    if not isinstance(value, dict):
        raise ValueError(f"payload must be a JSON object, got {type(value).__name__}")
    return value


class DaemonBus:
    """The daemon's Zenoh session: telemetry and events out, commands in, liveliness.

    Construct and use from the event loop's thread. ``on_command`` and ``on_ground_link`` are
    called on the event loop (never on a Zenoh thread).
    """

    def __init__(
        self,
        cfg: SessionSettings,
        vehicle_id: str,
        *,
        on_command: Callable[[Command], None],
        ground_token_key: str = "",
        on_ground_link: Callable[[bool], None] | None = None,
    ) -> None:
        self.cfg = cfg
        self.vid = vehicle_id
        self._on_command = on_command
        self._ground_key = ground_token_key
        self._on_ground_link = on_ground_link
        self._loop: asyncio.AbstractEventLoop | None = None
        self._session: zenoh.Session | None = None
        self._writer: Writer | None = None
        self._pending = 0
        self._pending_lock = threading.Lock()
        self._decls: list[Any] = []
        self.busy_replies = 0

    def open(self) -> None:
        """Open the session and declare everything; ``BusError`` says why it could not."""
        self._loop = asyncio.get_running_loop()
        try:
            self._session = zenoh.open(daemon_session_config(self.cfg))
        except zenoh.ZError as exc:
            text = str(exc).split(" at /", 1)[0]  # drop the Rust source locations
            hint = ("is the Zenoh router (missiond router) running at the connect endpoint?"
                    if self.cfg.mode == "client" else
                    "is another missiond using this endpoint?")
            raise BusError(
                f"zenoh: cannot open the {self.cfg.mode} session (listen "
                f"{','.join(self.cfg.listen) or '-'}, connect {','.join(self.cfg.connect) or '-'}"
                f"): {text}; {hint} see --listen/--connect"
            ) from None
        s = self._session
        self._writer = Writer()
        self._tel_pub = s.declare_publisher(
            telemetry_key(self.vid),
            encoding=zenoh.Encoding.APPLICATION_JSON,
            # DROP: a congested link loses telemetry samples instead of stalling the writer
            congestion_control=zenoh.CongestionControl.DROP,
            priority=zenoh.Priority.DATA,
        )
        self._evt_pub = s.declare_publisher(
            events_key(self.vid),
            encoding=zenoh.Encoding.APPLICATION_JSON,
            # BLOCK: a transition is never lost; only the writer thread waits, not the loop
            congestion_control=zenoh.CongestionControl.BLOCK,
            priority=zenoh.Priority.INTERACTIVE_HIGH,
            reliability=zenoh.Reliability.RELIABLE,
        )
        self._decls += [self._tel_pub, self._evt_pub]
        self._decls.append(s.declare_queryable(cmd_key(self.vid, "*"), self._query_callback))
        self._decls.append(s.liveliness().declare_token(alive_key(self.vid)))
        if self._ground_key and self._on_ground_link is not None:
            self._decls.append(
                s.liveliness().declare_subscriber(
                    self._ground_key, self._liveliness_callback, history=True
                )
            )
        log.info(
            "zenoh: %s session %s, listen %s, connect %s, commands on %s",
            self.cfg.mode, s.zid(), ",".join(self.cfg.listen) or "-",
            ",".join(self.cfg.connect) or "-", cmd_key(self.vid, "*"),
        )

    @property
    def session(self) -> zenoh.Session:
        if self._session is None:
            raise RuntimeError("bus not open")
        return self._session

    @property
    def writer(self) -> Writer:
        """The one sender thread, for the other faces on this session (the ROS 2 face)."""
        if self._writer is None:
            raise RuntimeError("bus not open")
        return self._writer

    @property
    def dropped_telemetry(self) -> int:
        return self._writer.dropped_telemetry if self._writer else 0

    # ---------------------------------------------------------- zenoh threads

    def _query_callback(self, query: zenoh.Query) -> None:
        # On a Zenoh thread: copy what we need, then hand off or answer "busy".
        try:
            verb = str(query.key_expr).rsplit("/", 1)[-1]
            payload = query.payload.to_bytes() if query.payload is not None else b""
        except Exception as exc:  # never let a bad query escape into Zenoh
            log.warning("cmd: unreadable query: %s", exc)
            query.drop()
            return
        with self._pending_lock:
            full = self._pending >= COMMAND_QUEUE
            if not full:
                self._pending += 1
        if full:
            self.busy_replies += 1
            try:
                query.reply(query.key_expr, encode(error("busy: command queue full; retry")))
            finally:
                query.drop()
            return
        cmd = Command(verb=verb, payload=payload, query=query)
        cmd.decode()  # here, not on the loop (Command.decode)
        if not call_on_loop(self._loop, self._on_command, cmd):
            query.drop()

    def _liveliness_callback(self, sample: zenoh.Sample) -> None:
        if self._on_ground_link is not None:
            call_on_loop(self._loop, self._on_ground_link, is_alive(sample))

    # ------------------------------------------------------------ event loop

    def reply(self, cmd: Command, body: dict[str, Any]) -> None:
        """Answer a command (once); the send happens on the writer thread."""
        if cmd.answered:
            raise RuntimeError(f"command {cmd.verb!r} answered twice")
        cmd.answered = True
        with self._pending_lock:
            self._pending -= 1
        try:
            data = encode(body)
        except (TypeError, ValueError) as exc:
            data = encode(error(f"internal error: reply not serialisable: {exc}"))
        q = cmd.query

        def send() -> None:
            try:
                q.reply(q.key_expr, data, encoding=zenoh.Encoding.APPLICATION_JSON)
            finally:
                q.drop()  # finalises the query: the querier stops waiting

        self._submit(send)

    def publish_telemetry(self, sample: dict[str, Any]) -> None:
        data = encode(sample)
        pub = self._tel_pub
        if self._writer is not None:
            self._writer.submit_telemetry(lambda: pub.put(data))

    def publish_event(self, event: dict[str, Any]) -> None:
        data = encode(event)
        pub = self._evt_pub
        self._submit(lambda: pub.put(data))

    def _submit(self, job: Callable[[], None]) -> None:
        if self._writer is None:
            raise RuntimeError("bus not open")
        self._writer.submit(job)

    def close(self) -> None:
        """Flush the writer, undeclare everything, close the session; idempotent."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        undeclare_all(self._decls)
        if self._session is not None:
            self._session.close()
            self._session = None


# --------------------------------------------------------------------- client
