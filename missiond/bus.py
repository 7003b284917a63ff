"""The Zenoh side of missiond, the one wire contract: key names, the default endpoint (with
the other default names in ``missiond.bus_defaults``, which imports no zenoh, for parsers), the
JSON codec, session config, the daemon's bus and a client (``missiond cmd``, the dashboard,
tests and bench all use it).

Keys (``<id>`` is the vehicle id, ``uav`` by default; see ``docs/protocol.md``)::

    missiond/<id>/telemetry     JSON samples at telemetry.rate_hz
    missiond/<id>/events        JSON: state transitions (kind "transition") and warnings
    missiond/<id>/cmd/<verb>    queryables: JSON in (the query payload), JSON out
    missiond/<id>/alive         the daemon's liveliness token (missiond/*/alive: the fleet)
    groundrobot/<id>/alive      the ground robot's token the daemon watches (configurable)

Threading: Zenoh's Python API has no asyncio. Its callbacks (queries, liveliness changes) run
on Zenoh threads and only hand off to the event loop with ``loop.call_soon_threadsafe``; they
never block and never call back into Zenoh, except that a query arriving while the command
queue is full is answered ``busy`` right there (so nothing is dropped silently). Everything the
daemon sends (telemetry, events, replies) goes through one writer thread, so a congested link
can stall that thread but never the control loop. Telemetry waits there in a bounded queue
that drops the *oldest* sample (a late sample is worth less than a fresh one); events and
replies are never dropped.
"""

from __future__ import annotations

import asyncio
import collections
import json
import logging
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import zenoh

from missiond.bus_defaults import DEFAULT_ENDPOINT, DEFAULT_VEHICLE_ID
from planners.errors import MissiondError

log = logging.getLogger("missiond.bus")

TELEMETRY_QUEUE = 4    # samples; the oldest is dropped when the writer falls behind
COMMAND_QUEUE = 256    # queries waiting for the event loop; beyond this: ok:false "busy"
MAX_PAYLOAD = 1 << 20  # bytes; a larger query payload is refused before parsing

# how a client re-dials a daemon that went away: soon at first, then every second at most
# (Zenoh's "retry" is null by default, so it is inserted whole)
CONNECT_RETRY = {"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2}


class BusError(MissiondError, ConnectionError):
    """The Zenoh session could not be opened (endpoint in use, bad config file)."""


# ------------------------------------------------------------------------- keys


def telemetry_key(vid: str) -> str:
    return f"missiond/{vid}/telemetry"


def events_key(vid: str) -> str:
    return f"missiond/{vid}/events"


def cmd_key(vid: str, verb: str) -> str:
    return f"missiond/{vid}/cmd/{verb}"


def alive_key(vid: str) -> str:
    return f"missiond/{vid}/alive"


# every daemon's liveliness token: what a fleet view subscribes to
FLEET_ALIVE_KEYS = alive_key("*")


def vehicle_of_alive_key(key: str) -> str | None:
    """The vehicle id in a ``missiond/<id>/alive`` key (None for any other key)."""
    parts = key.split("/")
    if len(parts) == 3 and parts[0] == "missiond" and parts[2] == "alive" and parts[1]:
        return parts[1]
    return None


def ground_token_key(template: str, vid: str) -> str:
    """The ground robot's token key for a vehicle (``template`` as ``DEFAULT_GROUND_TOKEN``)."""
    return template.replace("{id}", vid)


# ------------------------------------------------------------------------ codec


def ok(**fields: Any) -> dict[str, Any]:
    return {"ok": True, **fields}


def error(message: str, **fields: Any) -> dict[str, Any]:
    return {"ok": False, "error": message, **fields}


def encode(obj: dict[str, Any]) -> bytes:
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()


def decode(data: bytes) -> Any:
    """The JSON value in a payload; ``ValueError`` (``JSONDecodeError``) when it is not JSON."""
    return json.loads(data)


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


@dataclass(slots=True)
class Command:
    """A query handed to the event loop. Answer it exactly once with ``DaemonBus.reply``."""

    verb: str
    payload: bytes
    query: zenoh.Query
    received_s: float = field(default_factory=time.monotonic)
    answered: bool = False

    def args(self) -> dict[str, Any]:
        """The JSON object in the payload ({} when empty); ValueError says what is wrong."""
        if len(self.payload) > MAX_PAYLOAD:
            raise ValueError(f"payload of {len(self.payload)} bytes exceeds {MAX_PAYLOAD}")
        if not self.payload.strip():
            return {}
        try:
            value = decode(self.payload)
        except RecursionError:
            # the C decoder stops at the interpreter's recursion limit at once; a scan of the
            # text first would hold the event loop's thread for tens of ms on 1 MB
            raise ValueError("payload: nested too deep (JSON arrays or objects inside each "
                             "other beyond the decoder's limit)") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ValueError(f"payload is not JSON: {exc}") from None
        if not isinstance(value, dict):
            raise ValueError(f"payload must be a JSON object, got {type(value).__name__}")
        return value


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
        raise TimeoutError(f"{cmd_key(vid, verb)}: no reply within {timeout_s:g} s; "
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
