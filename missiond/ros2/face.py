"""The ROS 2 face: missiond as a ROS 2 node on an existing Zenoh session, speaking rmw_zenoh's
wire format (``missiond.ros2.wire``), so ``ros2 topic echo`` and ``ros2 service call`` on a
robot running ``rmw_zenoh_cpp`` work with no bridge. See ``docs/ros2.md``.

Threading, as in ``missiond.wire`` and with its writer (the daemon passes its bus's, so one
thread does every send): the ``publish_*`` methods and ``serve`` are called on the event loop
and only copy the sample and hand it to that writer thread, which builds the messages, encodes
the CDR and puts them on Zenoh; so the control loop pays a dict
copy and a lock, never an encoding or a congested link. Telemetry samples wait in the writer's
bounded queue that drops the oldest (a late pose is worth less than a fresh one); the plan,
state changes, diagnostics and service replies wait in order and are never dropped. Service
requests arrive on Zenoh threads and are handed to the event loop with ``call_on_loop``; their
callbacks never block and never call back into Zenoh, except that a request arriving while
``COMMAND_QUEUE`` are pending is answered "busy" right there.
"""

from __future__ import annotations

import asyncio
import inspect
import logging
import threading
import time
from collections.abc import Awaitable, Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import zenoh
import zenoh.ext

from missiond.ros2 import messages, types, wire
from missiond.wire.contract import COMMAND_QUEUE
from missiond.wire.session import Writer, call_on_loop, undeclare_all

log = logging.getLogger("missiond.ros2")

VerbHandler = Callable[[str, dict[str, Any]], "dict[str, Any] | Awaitable[dict[str, Any]]"]
# (stamp, Unix s; position, m; frame_id)
PoseHandler = Callable[[float, tuple[float, float, float], str], None]

TRIGGER_VERBS = ("pause", "resume", "land", "abort")
GOTO_VERB = "goto"
# topic name (relative to the namespace) -> ROS type, QoS
TOPICS: dict[str, tuple[str, wire.Qos]] = {
    "pose": (types.POSE_STAMPED, wire.TOPIC_QOS),
    "tether": (types.FLOAT64_MULTI_ARRAY, wire.TOPIC_QOS),
    "contacts": (types.POSE_ARRAY, wire.TOPIC_QOS),
    "state": (types.STRING, wire.LATCHED_QOS),
    "path": (types.PATH, wire.LATCHED_QOS),
    "diagnostics": (types.DIAGNOSTIC_ARRAY, wire.TOPIC_QOS),
}


class Ros2Error(ValueError):
    """A ROS 2 face that cannot be set up as asked (bad namespace, node name, domain)."""


class _Budget:
    """How many requests may wait for the event loop at once (taken on a Zenoh thread, given
    back on the loop when answered)."""

    def __init__(self, limit: int) -> None:
        self._limit = limit
        self._taken = 0
        self._lock = threading.Lock()

    def take(self) -> bool:
        with self._lock:
            if self._taken >= self._limit:
                return False
            self._taken += 1
            return True

    def give_back(self) -> None:
        with self._lock:
            self._taken -= 1


@dataclass(slots=True)
class _Publisher:
    """One ROS publisher: its Zenoh publisher (advanced, with a cache, when transient-local),
    its token and the attachment state."""

    name: str
    ros_type: str
    key: str
    token: str
    gid: bytes
    publisher: Any
    sequence_number: int = 0

    def put(self, message: Any) -> None:
        """On the writer thread: encode and put with rmw_zenoh's attachment."""
        payload = types.serialize(message, self.ros_type)
        self.sequence_number += 1
        attachment = wire.encode_attachment(self.sequence_number, wire.now_ns(), self.gid)
        self.publisher.put(payload, attachment=attachment)


@dataclass(frozen=True, slots=True)
class _Service:
    verb: str
    name: str
    ros_type: str
    key: str
    token: str


class Ros2Face:
    """missiond's ROS 2 node ``<namespace>/<node_name>`` on ``session`` (not owned: the
    daemon's). Construct, ``serve`` and publish from the event loop's thread. ``writer``: the
    sender thread to share (not owned; the daemon's bus's), else the face starts its own."""

    def __init__(self, session: zenoh.Session, domain_id: int = 0, namespace: str = "/uav",
                 node_name: str = "missiond", *, writer: Writer | None = None) -> None:
        if not 0 <= int(domain_id) <= 232:
            raise Ros2Error(f"ros2.domain_id {domain_id!r}: must be 0..232")
        try:
            ns = wire.check_namespace(namespace)
            wire.check_node_name(node_name)
        except wire.WireError as exc:
            raise Ros2Error(f"ros2: {exc}") from None
        self._session = session
        self._loop: asyncio.AbstractEventLoop | None = None
        self._handler: VerbHandler | None = None
        self._requests = _Budget(COMMAND_QUEUE)
        self._decls: list[Any] = []
        self._next_entity_id = 0
        self.busy_replies = 0
        self._last_state: str | None = None
        self._tasks: set[asyncio.Future[None]] = set()
        self._closing = False
        self._closed = False  # set on the writer thread: a sample still queued is not sent
        self.node = wire.NodeInfo(domain_id=int(domain_id), zid=str(session.zid()),
                                  node_id=self._entity_id(), namespace=ns, name=node_name)
        self._owns_writer = writer is None
        self._writer = Writer() if writer is None else writer
        self._declare_token(self.node.token())
        self.publishers = {rel: self._declare_publisher(rel, ros_type, qos)
                           for rel, (ros_type, qos) in TOPICS.items()}
        self.services: dict[str, _Service] = {}
        # rosbags builds each type's serialiser on first use (tens of ms): do that now, on the
        # writer, so the first samples are not delayed or dropped
        self._writer.submit(warm_up)

    # ------------------------------------------------------------- declarations

    def _entity_id(self) -> int:
        """rmw_zenoh numbers the node and its entities from one counter per context."""
        entity_id = self._next_entity_id
        self._next_entity_id += 1
        return entity_id

    def _declare_token(self, token: str) -> None:
        self._decls.append(self._session.liveliness().declare_token(token))

    def _declare_publisher(self, relative: str, ros_type: str, qos: wire.Qos) -> _Publisher:
        name = wire.fully_qualified(self.node.namespace, relative)
        type_hash = types.type_hash(ros_type)
        key = wire.data_key(self.node.domain_id, name, ros_type, type_hash)
        token = wire.entity_token(self.node, self._entity_id(), wire.PUBLISHER, name, ros_type,
                                  type_hash, qos)
        publisher: Any
        if qos.durability == wire.TRANSIENT_LOCAL:
            # as rmw_zenoh: an advanced publisher whose cache (depth samples) answers the
            # history query of a transient-local subscription, and that announces itself so
            # late subscribers find it. Its samples are sequenced by number (miss detection
            # on), not by timestamp, so the session needs no 'timestamping' setting.
            publisher = zenoh.ext.declare_advanced_publisher(
                self._session, key, cache=zenoh.ext.CacheConfig(max_samples=qos.depth),
                publisher_detection=True, sample_miss_detection=zenoh.ext.MissDetectionConfig(
                    heartbeat=None, sporadic_heartbeat=None),
                reliability=zenoh.Reliability.RELIABLE,
                congestion_control=zenoh.CongestionControl.DROP,
            )
        else:
            publisher = self._session.declare_publisher(
                key, reliability=zenoh.Reliability.RELIABLE,
                congestion_control=zenoh.CongestionControl.DROP,
            )
        self._decls.append(publisher)
        self._declare_token(token)
        return _Publisher(name=name, ros_type=ros_type, key=key, token=token,
                          gid=wire.entity_gid(token), publisher=publisher)

    def serve(self, verb_handler: VerbHandler) -> None:
        """Serve ``<ns>/pause``, ``resume``, ``land``, ``abort`` (std_srvs/srv/Trigger) and
        ``<ns>/goto`` (missiond_msgs/srv/GoTo) by calling ``verb_handler(verb, args)`` on the
        event loop: the daemon's command dispatch, returning its JSON reply (or awaitable)."""
        if self._handler is not None:
            raise RuntimeError("ros2: serve() called twice")
        self._loop = asyncio.get_running_loop()
        self._handler = verb_handler
        for verb in (*TRIGGER_VERBS, GOTO_VERB):
            ros_type = types.GOTO if verb == GOTO_VERB else types.TRIGGER
            name = wire.fully_qualified(self.node.namespace, verb)
            type_hash = types.type_hash(ros_type)
            service = _Service(
                verb=verb, name=name, ros_type=ros_type,
                key=wire.data_key(self.node.domain_id, name, ros_type, type_hash),
                token=wire.entity_token(self.node, self._entity_id(), wire.SERVICE, name,
                                        ros_type, type_hash, wire.SERVICE_QOS),
            )
            self._decls.append(self._session.declare_queryable(
                service.key, self._query_callback(service), complete=True))
            self._declare_token(service.token)
            self.services[verb] = service

    def subscribe_pose(self, topic: str, on_pose: PoseHandler) -> str:
        """Subscribe to a ``geometry_msgs/msg/PoseStamped`` topic (the robot's reel pose; a
        name relative to the namespace, or absolute): ``on_pose(stamp_unix_s, (x, y, z),
        frame_id)`` is called on the event loop for every message. Returns the full name."""
        self._loop = self._loop or asyncio.get_running_loop()
        name = wire.fully_qualified(self.node.namespace, topic)
        type_hash = types.type_hash(types.POSE_STAMPED)
        key = wire.data_key(self.node.domain_id, name, types.POSE_STAMPED, type_hash)
        token = wire.entity_token(self.node, self._entity_id(), wire.SUBSCRIPTION, name,
                                  types.POSE_STAMPED, type_hash, wire.TOPIC_QOS)

        def callback(sample: zenoh.Sample) -> None:  # on a Zenoh thread: copy, hand off
            call_on_loop(self._loop, self._on_pose, name, on_pose, sample.payload.to_bytes())

        self._decls.append(self._session.declare_subscriber(key, callback))
        self._declare_token(token)
        return name

    @staticmethod
    def _on_pose(name: str, on_pose: PoseHandler, payload: bytes) -> None:
        try:
            msg = types.deserialize(payload, types.POSE_STAMPED)
        except Exception as exc:
            log.warning("ros2 %s: not a CDR PoseStamped: %s: %s", name, type(exc).__name__, exc)
            return
        stamp = msg.header.stamp
        p = msg.pose.position
        on_pose(stamp.sec + stamp.nanosec * 1e-9, (float(p.x), float(p.y), float(p.z)),
                str(msg.header.frame_id))

    # ----------------------------------------------------------- event loop: out

    def publish_telemetry(self, sample: Mapping[str, Any]) -> None:
        """One telemetry sample (``docs/protocol.md``): pose, tether, contacts; state when it
        changed (latched). The sample is copied; building and encoding happen on the writer."""
        s = {k: sample.get(k) for k in ("t", "position", "reading", "static_length", "contacts")}
        p = self.publishers

        def send() -> None:
            if self._closed:
                return
            if s["position"] is not None:
                p["pose"].put(messages.pose_from_sample(s))
            p["tether"].put(messages.tether_from_sample(s))
            p["contacts"].put(messages.contacts_from_sample(s))

        self._writer.submit_telemetry(send)
        state = sample.get("state")
        if isinstance(state, str) and state != self._last_state:
            self._last_state = state
            self._submit(lambda: p["state"].put(messages.state_message(state)))

    def publish_plan(self, waypoints: Sequence[Sequence[float]], t_unix_s: float | None = None
                     ) -> None:
        """The current plan's waypoint positions [[x, y, z], ...] as the latched ``path``."""
        points = [tuple(float(v) for v in w[:3]) for w in waypoints]
        stamp = time.time() if t_unix_s is None else t_unix_s
        pub = self.publishers["path"]
        self._submit(lambda: pub.put(messages.path_message(points, stamp)))

    def publish_diagnostics(self, status: Mapping[str, Any]) -> None:
        """Health and failsafe causes (status or telemetry fields) as a DiagnosticArray."""
        s = {k: status.get(k) for k in ("t", "health", "failsafe", "state", "reason",
                                         "vehicle_phase", "executor")}
        hardware_id = wire.fully_qualified(self.node.namespace, self.node.name)
        pub = self.publishers["diagnostics"]
        self._submit(lambda: pub.put(messages.diagnostics_message(s, hardware_id)))

    def _submit(self, send: Callable[[], None]) -> None:
        """An in-order send on the writer, skipped once the publishers are undeclared."""
        self._writer.submit(lambda: None if self._closed else send())

    # ------------------------------------------------------------ zenoh threads

    def _query_callback(self, service: _Service) -> Callable[[zenoh.Query], None]:
        def callback(query: zenoh.Query) -> None:
            try:
                payload = query.payload.to_bytes() if query.payload is not None else b""
                attachment = query.attachment.to_bytes() if query.attachment is not None else b""
            except Exception as exc:  # never let a bad query escape into Zenoh
                log.warning("ros2 %s: unreadable request: %s", service.name, exc)
                query.drop()
                return
            if not self._requests.take():
                self.busy_replies += 1
                self._answer(query, service, attachment,
                             {"ok": False, "error": "busy: command queue full; retry"}, now=True)
                return
            if not call_on_loop(self._loop, self._on_request, service, payload, attachment, query):
                query.drop()
        return callback

    # ------------------------------------------------------------ event loop: in

    def _on_request(self, service: _Service, payload: bytes, attachment: bytes,
                    query: zenoh.Query) -> None:
        try:
            args = self._request_args(service, payload)
        except ValueError as exc:
            self._finish(query, service, attachment, {"ok": False, "error": str(exc)})
            return
        handler = self._handler
        if handler is None:  # closed meanwhile
            self._finish(query, service, attachment, {"ok": False, "error": "shutting down"})
            return
        try:
            result = handler(service.verb, args)
        except Exception as exc:
            log.exception("ros2 %s: the verb handler failed", service.name)
            self._finish(query, service, attachment,
                         {"ok": False, "error": f"internal error: {type(exc).__name__}: {exc}"})
            return
        if inspect.isawaitable(result):
            task = asyncio.ensure_future(self._await_reply(service, attachment, query, result))
            self._tasks.add(task)  # a reference until done, so the task is not collected
            task.add_done_callback(self._tasks.discard)
        else:
            self._finish(query, service, attachment, result)

    async def _await_reply(self, service: _Service, attachment: bytes, query: zenoh.Query,
                           result: Awaitable[dict[str, Any]]) -> None:
        try:
            reply = await result
        except Exception as exc:
            log.exception("ros2 %s: the verb handler failed", service.name)
            reply = {"ok": False, "error": f"internal error: {type(exc).__name__}: {exc}"}
        self._finish(query, service, attachment, reply)

    @staticmethod
    def _request_args(service: _Service, payload: bytes) -> dict[str, Any]:
        """The JSON command arguments a request stands for; ValueError says what is wrong."""
        try:
            request = types.deserialize(payload, service.ros_type + "_Request")
        except Exception as exc:
            raise ValueError(f"{service.verb}: request is not a CDR {service.ros_type} "
                             f"request: {type(exc).__name__}: {exc}") from None
        if service.verb != GOTO_VERB:
            return {}
        goal = request.goal
        frame = goal.header.frame_id
        if frame not in ("", messages.FRAME_ID):
            raise ValueError(f"goto: goal frame_id {frame!r}: only {messages.FRAME_ID!r} "
                             f"(or empty) is accepted")
        p = goal.pose.position
        return {"target": [float(p.x), float(p.y), float(p.z)]}

    def _finish(self, query: zenoh.Query, service: _Service, attachment: bytes,
                reply: Mapping[str, Any]) -> None:
        self._requests.give_back()
        self._answer(query, service, attachment, reply)

    def _answer(self, query: zenoh.Query, service: _Service, attachment: bytes,
                reply: Mapping[str, Any], now: bool = False) -> None:
        """Reply as rmw_zenoh's ``send_response``: the response CDR on the service key, the
        attachment carrying the request's sequence number and the client's GID."""
        try:
            seq, _, client_gid = wire.decode_attachment(attachment)
        except wire.WireError:
            seq, client_gid = 0, bytes(wire.GID_SIZE)
            log.debug("ros2 %s: request without an rmw_zenoh attachment", service.name)
        response = types.MSG[service.ros_type + "_Response"](
            success=bool(reply.get("ok")), message=trigger_message(reply))
        response_type = service.ros_type + "_Response"

        def send() -> None:
            try:
                query.reply(service.key, types.serialize(response, response_type),
                            attachment=wire.encode_attachment(seq, wire.now_ns(), client_gid))
            finally:
                query.drop()  # finalises the query: the client stops waiting

        if now:
            send()
        else:
            self._writer.submit(send)

    # ----------------------------------------------------------------- lifecycle

    @property
    def dropped_telemetry(self) -> int:
        """Telemetry samples dropped (oldest first) because the writer fell behind."""
        return self._writer.dropped_telemetry

    def close(self, timeout_s: float = 2.0) -> None:
        """Send what is queued, undeclare every token, publisher and queryable; idempotent.
        The session stays open (it is the daemon's), and so does a shared writer: the
        undeclaring is its next job, after the plan, state and replies queued before it (a
        telemetry sample still waiting is skipped), so nothing is put on an undeclared
        publisher. Blocks for at most ``timeout_s`` (a writer stuck on a congested link: the
        session's close undeclares the rest)."""
        if self._closing:
            return
        self._closing = True
        self._handler = None
        if self._owns_writer:
            self._writer.close(timeout_s)
            self._closed = True
            undeclare_all(self._decls)
            return
        done = threading.Event()

        def finish() -> None:
            self._closed = True
            undeclare_all(self._decls)
            done.set()

        self._writer.submit(finish)
        if not done.wait(timeout_s):
            log.warning("ros2: the writer did not reach the face's close within %.1f s; its "
                        "declarations go with the session", timeout_s)


def warm_up() -> None:
    """Encode one message of every type the face sends."""
    sample = {"t": 0.0, "position": [0.0, 0.0, 0.0], "contacts": [[0.0, 0.0, 0.0]]}
    for message, ros_type in (
        (messages.pose_from_sample(sample), types.POSE_STAMPED),
        (messages.tether_from_sample(sample), types.FLOAT64_MULTI_ARRAY),
        (messages.contacts_from_sample(sample), types.POSE_ARRAY),
        (messages.state_message("idle"), types.STRING),
        (messages.path_message([(0.0, 0.0, 0.0)], 0.0), types.PATH),
        (messages.diagnostics_message(sample, "warm_up"), types.DIAGNOSTIC_ARRAY),
        (types.MSG[types.TRIGGER + "_Response"](success=True, message=""),
         types.TRIGGER + "_Response"),
        (types.MSG[types.GOTO + "_Response"](success=True, message=""),
         types.GOTO + "_Response"),
    ):
        types.deserialize(types.serialize(message, ros_type), ros_type)
    types.deserialize(b"\x00\x01\x00\x00\x00", types.TRIGGER + "_Request")


def trigger_message(reply: Mapping[str, Any]) -> str:
    """The daemon's JSON reply in a Trigger/GoTo response's ``message``: the reason or error,
    then the state (``landing: land command``)."""
    text = reply.get("reason") if reply.get("ok") else reply.get("error")
    state = reply.get("state")
    parts = [str(p) for p in (state, text) if p]
    return ": ".join(parts)
