"""The ROS 2 face on real Zenoh peer sessions on loopback: a second session plays the ROS 2 robot
(rmw_zenoh's keys, tokens and attachments, format as in tests/missiond/test_ros2_wire.py) and
decodes every message with an independent CDR decoder (mcap-ros2-support, from the standard
.msg texts written out below), never with rosbags, which encodes."""

from __future__ import annotations

import asyncio
import contextlib
import math
import struct
import threading
import time
from collections.abc import Iterator
from typing import Any

import zenoh
import zenoh.ext
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory

from missiond.ros2 import Ros2Face, types, wire
from missiond.wire.session import Writer, session_config
from tests.conftest import free_endpoint
from tests.missiond.test_ros2_wire import KNOWN_HASHES

# the standard ROS 2 Jazzy definitions (comments and constants dropped)
DEFS = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec\n",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Quaternion": "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n",
    "geometry_msgs/Pose": "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
    "geometry_msgs/PoseStamped": "std_msgs/Header header\ngeometry_msgs/Pose pose\n",
    "geometry_msgs/PoseArray": "std_msgs/Header header\ngeometry_msgs/Pose[] poses\n",
    "nav_msgs/Path": "std_msgs/Header header\ngeometry_msgs/PoseStamped[] poses\n",
    "std_msgs/MultiArrayDimension": "string label\nuint32 size\nuint32 stride\n",
    "std_msgs/MultiArrayLayout": "std_msgs/MultiArrayDimension[] dim\nuint32 data_offset\n",
    "std_msgs/Float64MultiArray": "std_msgs/MultiArrayLayout layout\nfloat64[] data\n",
    "std_msgs/String": "string data\n",
    "diagnostic_msgs/KeyValue": "string key\nstring value\n",
    "diagnostic_msgs/DiagnosticStatus": ("byte level\nstring name\nstring message\n"
                                         "string hardware_id\ndiagnostic_msgs/KeyValue[] values\n"),
    "diagnostic_msgs/DiagnosticArray": ("std_msgs/Header header\n"
                                        "diagnostic_msgs/DiagnosticStatus[] status\n"),
    "std_srvs/Trigger_Response": "bool success\nstring message\n",
}


def decoder(ros_type: str) -> Any:
    """mcap-ros2-support's decoder for a type, from the texts above."""
    package, _, name = ros_type.split("/")
    top = f"{package}/{name}"
    needed: list[str] = []

    def walk(t: str) -> None:
        for line in DEFS[t].splitlines():
            sub = line.split()[0].split("[")[0]
            if "/" in sub and sub not in needed:
                needed.append(sub)
                walk(sub)

    walk(top)
    text = DEFS[top] + "".join(f"{'=' * 80}\nMSG: {t}\n{DEFS[t]}" for t in needed)
    schema = Schema(id=1, name=ros_type, encoding="ros2msg", data=text.encode())
    return DecoderFactory().decoder_for("cdr", schema)


TOPIC_TYPES = {
    "pose": types.POSE_STAMPED, "tether": types.FLOAT64_MULTI_ARRAY,
    "contacts": types.POSE_ARRAY, "state": types.STRING, "path": types.PATH,
    "diagnostics": types.DIAGNOSTIC_ARRAY,
}
SAMPLE = {"t": 1797174079.75, "id": "uav1", "state": "executing",
          "reason": "airborne on a taut tether", "position": [2.02, 2.42, 1.26],
          "reading": {"r": 3.316, "elevation": 0.31, "azimuth": 0.83},
          "contacts": [[0.05, 0.05, 0.05], [1.32, 1.65, 0.924]], "static_length": 2.222,
          "health": ["ok"], "failsafe": [], "executor": "flying", "vehicle_phase": "flying"}


def peer(listen: list[str] = (), connect: list[str] = ()) -> zenoh.Session:  # type: ignore[assignment]
    return zenoh.open(session_config(listen=listen, connect=connect))


@contextlib.contextmanager
def daemon_and_robot() -> Iterator[tuple[zenoh.Session, zenoh.Session]]:
    ep = free_endpoint()
    daemon = peer(listen=[ep])
    robot = peer(connect=[ep])
    try:
        yield daemon, robot
    finally:
        robot.close()
        daemon.close()


class Recorder:
    """The robot's subscriber on every data key of domain 0: (key, payload, attachment)."""

    def __init__(self, session: zenoh.Session, pattern: str = "0/**") -> None:
        self.samples: list[tuple[str, bytes, bytes]] = []
        self._lock = threading.Lock()
        self._sub = session.declare_subscriber(pattern, self._on)

    def _on(self, s: zenoh.Sample) -> None:
        with self._lock:
            self.samples.append((str(s.key_expr), s.payload.to_bytes(),
                                 s.attachment.to_bytes() if s.attachment else b""))

    def on(self, key: str) -> list[tuple[bytes, bytes]]:
        with self._lock:
            return [(p, a) for k, p, a in self.samples if k == key]


async def until(pred: Any, timeout_s: float = 5.0, what: str = "") -> None:
    async with asyncio.timeout(timeout_s):
        while not pred():  # noqa: ASYNC110
            await asyncio.sleep(0.01)


def tokens(session: zenoh.Session, pattern: str = "@ros2_lv/0/**") -> set[str]:
    return {str(r.ok.key_expr) for r in session.liveliness().get(pattern, timeout=2.0) if r.ok}


def key(face: Ros2Face, relative: str, ros_type: str) -> str:
    """The data key a ROS 2 node computes, with the known hash where the test has one."""
    type_hash = KNOWN_HASHES.get(ros_type) or types.type_hash(ros_type)
    return f"0/uav1/{relative}/{wire.dds_type_name(ros_type)}/{type_hash}"


def test_every_topic_reaches_a_ros_subscriber_with_rmw_zenohs_keys_and_attachments() -> None:
    async def main() -> None:
        with daemon_and_robot() as (daemon, robot):
            recorder = Recorder(robot)
            face = Ros2Face(daemon, 0, "/uav1", "missiond")
            try:
                await asyncio.sleep(0.3)  # the subscriber is known to the daemon's session
                start_ns = time.time_ns()
                face.publish_plan([[0.5, 0.5, 1.0], [1.0, 2.0, 1.5]], t_unix_s=1797174079.75)
                face.publish_diagnostics({**SAMPLE, "health": ["stale"],
                                          "failsafe": ["stale_sensors"]})
                for i in range(3):
                    face.publish_telemetry({**SAMPLE, "position": [2.0 + i, 2.42, 1.26]})
                    await asyncio.sleep(0.05)
                keys = {rel: key(face, rel, t) for rel, t in TOPIC_TYPES.items()}
                await until(lambda: all(recorder.on(k) for k in keys.values()))
                await until(lambda: len(recorder.on(keys["pose"])) == 3)
            finally:
                face.close()
            for rel, ros_type in TOPIC_TYPES.items():
                received = recorder.on(keys[rel])
                gids = set()
                for n, (payload, attachment) in enumerate(received, start=1):
                    seq, stamp_ns, gid = wire.decode_attachment(attachment)
                    assert seq == n, (rel, seq)  # per publisher, from 1
                    assert start_ns - 1e9 < stamp_ns < time.time_ns() + 1e9
                    gids.add(gid)
                    decoder(ros_type)(payload)  # every message decodes
                assert len(gids) == 1 and len(gids.pop()) == 16
            dec = {rel: decoder(t) for rel, t in TOPIC_TYPES.items()}
            poses = [dec["pose"](p) for p, _ in recorder.on(keys["pose"])]
            assert [m.pose.position.x for m in poses] == [2.0, 3.0, 4.0]
            m = poses[0]
            assert m.header.frame_id == "map" and (m.header.stamp.sec, m.header.stamp.nanosec) \
                == (1797174079, 750000000)
            assert (m.pose.position.y, m.pose.position.z, m.pose.orientation.w) == (2.42, 1.26, 1.0)
            tether = dec["tether"](recorder.on(keys["tether"])[-1][0])
            assert tether.layout.dim[0].label == "length,elevation,azimuth,static_length"
            assert (tether.layout.dim[0].size, tether.layout.dim[0].stride) == (4, 4)
            assert list(tether.data) == [3.316, 0.31, 0.83, 2.222]
            contacts = dec["contacts"](recorder.on(keys["contacts"])[-1][0])
            assert [(p.position.x, p.position.y, p.position.z) for p in contacts.poses] == \
                [(0.05, 0.05, 0.05), (1.32, 1.65, 0.924)]
            states = [dec["state"](p).data for p, _ in recorder.on(keys["state"])]
            assert states == ["executing"]  # only when it changes
            path = dec["path"](recorder.on(keys["path"])[0][0])
            assert [(p.pose.position.x, p.pose.position.y, p.pose.position.z)
                    for p in path.poses] == [(0.5, 0.5, 1.0), (1.0, 2.0, 1.5)]
            assert path.header.frame_id == "map"
            diag = dec["diagnostics"](recorder.on(keys["diagnostics"])[0][0])
            health, failsafe = diag.status
            assert (health.level, health.name, health.message) == \
                (1, "/uav1/missiond: health", "stale")
            assert (failsafe.level, failsafe.message) == (2, "stale_sensors")
            assert {kv.key: kv.value for kv in health.values}["state"] == "executing"

    asyncio.run(main())


def test_tether_without_a_reading_is_nan() -> None:
    async def main() -> None:
        with daemon_and_robot() as (daemon, robot):
            recorder = Recorder(robot)
            face = Ros2Face(daemon, 0, "/uav1")
            try:
                await asyncio.sleep(0.3)
                face.publish_telemetry({**SAMPLE, "reading": None, "position": None})
                k = key(face, "tether", types.FLOAT64_MULTI_ARRAY)
                await until(lambda: recorder.on(k))
            finally:
                face.close()
            data = list(decoder(types.FLOAT64_MULTI_ARRAY)(recorder.on(k)[0][0]).data)
            assert all(math.isnan(v) for v in data[:3]) and data[3] == 2.222
            assert not recorder.on(key(face, "pose", types.POSE_STAMPED))  # no position, no pose

    asyncio.run(main())


def test_liveliness_tokens_let_ros2_discover_the_node_topics_and_services() -> None:
    async def main() -> None:
        with daemon_and_robot() as (daemon, robot):
            face = Ros2Face(daemon, 0, "/uav1", "missiond")
            face.serve(lambda verb, args: {"ok": True, "state": "idle"})
            await asyncio.sleep(0.3)
            zid = str(daemon.zid())
            seen = tokens(robot)
            node = f"@ros2_lv/0/{zid}/0/0/NN/%/%uav1/missiond"
            expected = {node}
            entity = 1
            for rel, (ros_type, qos) in (("pose", (types.POSE_STAMPED, "::,10:,:,:,,")),
                                         ("tether", (types.FLOAT64_MULTI_ARRAY, "::,10:,:,:,,")),
                                         ("contacts", (types.POSE_ARRAY, "::,10:,:,:,,")),
                                         ("state", (types.STRING, ":1:,1:,:,:,,")),
                                         ("path", (types.PATH, ":1:,1:,:,:,,")),
                                         ("diagnostics", (types.DIAGNOSTIC_ARRAY, "::,10:,:,:,,"))):
                expected.add(f"@ros2_lv/0/{zid}/0/{entity}/MP/%/%uav1/missiond/%uav1%{rel}/"
                             f"{wire.dds_type_name(ros_type)}/{types.type_hash(ros_type)}/{qos}")
                entity += 1
            for verb in ("pause", "resume", "land", "abort", "goto"):
                ros_type = "missiond_msgs/srv/GoTo" if verb == "goto" else "std_srvs/srv/Trigger"
                type_hash = KNOWN_HASHES.get(ros_type) or types.type_hash(ros_type)
                expected.add(f"@ros2_lv/0/{zid}/0/{entity}/SS/%/%uav1/missiond/%uav1%{verb}/"
                             f"{wire.dds_type_name(ros_type)}/{type_hash}/::,1000:,:,:,,")
                entity += 1
            assert expected <= seen, sorted(expected - seen)
            assert {t for t in seen if t.startswith(f"@ros2_lv/0/{zid}/")} == expected
            face.close()
            await asyncio.sleep(0.3)
            assert not {t for t in tokens(robot) if t.startswith(f"@ros2_lv/0/{zid}/")}

    asyncio.run(main())


def test_path_is_transient_local_a_late_subscriber_gets_the_plan() -> None:
    async def main() -> None:
        with daemon_and_robot() as (daemon, robot):
            face = Ros2Face(daemon, 0, "/uav1")
            try:
                face.publish_plan([[1.0, 1.0, 1.0]])
                face.publish_telemetry(SAMPLE)  # the state, latched too
                await asyncio.sleep(0.5)  # sent, and nobody was listening
                got: dict[str, bytes] = {}
                def keep(rel: str) -> Any:
                    return lambda s: got.setdefault(rel, s.payload.to_bytes())

                subs = [zenoh.ext.declare_advanced_subscriber(
                    robot, key(face, rel, t), keep(rel),
                    history=zenoh.ext.HistoryConfig(detect_late_publishers=True))
                    for rel, t in (("path", types.PATH), ("state", types.STRING))]
                await until(lambda: len(got) == 2)
                for s in subs:
                    s.undeclare()
            finally:
                face.close()
            path = decoder(types.PATH)(got["path"])
            assert [(p.pose.position.x, p.pose.position.z) for p in path.poses] == [(1.0, 1.0)]
            assert decoder(types.STRING)(got["state"]).data == "executing"

    asyncio.run(main())


TRIGGER_REQUEST = b"\x00\x01\x00\x00\x00"  # CDR LE header, then the empty struct's one uint8


def goto_request(x: float, y: float, z: float, frame: str = "map",
                 stamp_s: int = 1797174080) -> bytes:
    """A missiond_msgs/srv/GoTo request (a PoseStamped goal) in CDR, written out by hand."""
    name = frame.encode() + b"\x00"
    body = struct.pack("<iII", stamp_s, 5, len(name)) + name
    body += b"\x00" * (-len(body) % 8)  # align the float64s (offsets from after the header)
    body += struct.pack("<7d", x, y, z, 0.0, 0.0, 0.0, 1.0)
    return b"\x00\x01\x00\x00" + body


def call(robot: zenoh.Session, service_key: str, request: bytes, seq: int, gid: bytes
         ) -> list[tuple[str, bytes, bytes]]:
    """A ROS 2 client's call as rmw_zenoh makes it: a query with the request CDR and an
    attachment (its sequence number, now, its GID); (key, payload, attachment) per reply."""
    replies = robot.get(service_key, payload=request,
                        attachment=wire.encode_attachment(seq, time.time_ns(), gid),
                        target=zenoh.QueryTarget.ALL_COMPLETE, timeout=5.0)
    return [(str(r.ok.key_expr), r.ok.payload.to_bytes(),
             r.ok.attachment.to_bytes() if r.ok.attachment is not None else b"")
            for r in replies if r.ok is not None]


def test_trigger_call_reaches_the_verb_handler_and_answers_a_trigger_response() -> None:
    async def main() -> None:
        with daemon_and_robot() as (daemon, robot):
            calls: list[tuple[str, dict[str, Any], bool]] = []
            loop_thread = threading.get_ident()

            def handler(verb: str, args: dict[str, Any]) -> dict[str, Any]:
                calls.append((verb, args, threading.get_ident() == loop_thread))
                if verb == "pause":
                    return {"ok": False, "error": "pause: not legal in landing", "state": "landing"}
                return {"ok": True, "state": "landing", "reason": "land command"}

            face = Ros2Face(daemon, 0, "/uav1")
            face.serve(handler)
            await asyncio.sleep(0.3)
            gid = bytes(range(100, 116))
            land_key = key(face, "land", types.TRIGGER)
            assert land_key.endswith(KNOWN_HASHES["std_srvs/srv/Trigger"])
            replies = await asyncio.to_thread(call, robot, land_key, TRIGGER_REQUEST, 7, gid)
            pause = await asyncio.to_thread(call, robot, key(face, "pause", types.TRIGGER),
                                            TRIGGER_REQUEST, 8, gid)
            face.close()
            assert calls == [("land", {}, True), ("pause", {}, True)]
            (reply_key, payload, attachment), = replies
            assert reply_key == land_key
            seq, stamp_ns, reply_gid = wire.decode_attachment(attachment)
            assert (seq, reply_gid) == (7, gid) and abs(stamp_ns - time.time_ns()) < 5e9
            response = decoder("std_srvs/srv/Trigger_Response")(payload)
            assert (response.success, response.message) == (True, "landing: land command")
            response = decoder("std_srvs/srv/Trigger_Response")(pause[0][1])
            assert (response.success, response.message) == \
                (False, "landing: pause: not legal in landing")

    asyncio.run(main())


def test_goto_takes_a_pose_stamped_goal_in_map_and_an_async_handler() -> None:
    async def main() -> None:
        with daemon_and_robot() as (daemon, robot):
            calls: list[tuple[str, dict[str, Any]]] = []

            async def handler(verb: str, args: dict[str, Any]) -> dict[str, Any]:
                calls.append((verb, args))
                await asyncio.sleep(0.01)
                return {"ok": True, "state": "paused", "reason": "replanning for goto",
                        "planning": "goto"}

            face = Ros2Face(daemon, 0, "/uav1")
            face.serve(handler)
            await asyncio.sleep(0.3)
            goto_key = key(face, "goto", types.GOTO)
            ok = await asyncio.to_thread(call, robot, goto_key, goto_request(2.4, 2.6, 1.5), 1,
                                         bytes(16))
            bad = await asyncio.to_thread(call, robot, goto_key,
                                          goto_request(1, 1, 1, frame="odom"), 2, bytes(16))
            junk = await asyncio.to_thread(call, robot, goto_key, b"\x00\x01", 3, bytes(16))
            face.close()
            assert calls == [("goto", {"target": [2.4, 2.6, 1.5]})]
            dec = decoder("std_srvs/srv/Trigger_Response")  # GoTo's response: the same fields
            assert (dec(ok[0][1]).success, dec(ok[0][1]).message) == \
                (True, "paused: replanning for goto")
            assert not dec(bad[0][1]).success and "frame_id 'odom'" in dec(bad[0][1]).message
            assert not dec(junk[0][1]).success and "not a CDR" in dec(junk[0][1]).message
            assert [wire.decode_attachment(r[0][2])[0] for r in (ok, bad, junk)] == [1, 2, 3]

    asyncio.run(main())


def test_bad_names_are_refused() -> None:
    with daemon_and_robot() as (daemon, _):
        for ns, node, domain in (("/a//b", "missiond", 0), ("/uav", "bad-name", 0),
                                 ("/uav", "missiond", 300)):
            try:
                Ros2Face(daemon, domain, ns, node)
            except ValueError:
                continue
            raise AssertionError((ns, node, domain))


def pose_stamped(x: float, y: float, z: float, frame: str = "map",
                 stamp_s: int = 1797174080) -> bytes:
    """A geometry_msgs/msg/PoseStamped in CDR, written out by hand (the GoTo request's layout)."""
    return goto_request(x, y, z, frame, stamp_s)


def test_the_robots_reel_pose_reaches_the_loop_and_the_subscription_is_in_the_graph() -> None:
    async def main() -> None:
        with daemon_and_robot() as (daemon, robot):
            got: list[tuple[float, tuple[float, float, float], str, bool]] = []
            loop_thread = threading.get_ident()
            face = Ros2Face(daemon, 0, "/uav1")
            name = face.subscribe_pose(
                "/robot/reel_pose",
                lambda t, xyz, frame: got.append((t, xyz, frame,
                                                  threading.get_ident() == loop_thread)))
            assert name == "/robot/reel_pose"
            await asyncio.sleep(0.3)
            zid = str(daemon.zid())
            reel_key = (f"0/robot/reel_pose/geometry_msgs::msg::dds_::PoseStamped_/"
                        f"{KNOWN_HASHES['geometry_msgs/msg/PoseStamped']}")
            subscription = (f"@ros2_lv/0/{zid}/0/7/MS/%/%uav1/missiond/%robot%reel_pose/"
                            f"geometry_msgs::msg::dds_::PoseStamped_/"
                            f"{KNOWN_HASHES['geometry_msgs/msg/PoseStamped']}/::,10:,:,:,,")
            assert subscription in tokens(robot)
            pub = robot.declare_publisher(reel_key)
            pub.put(pose_stamped(0.1, 0.2, 0.0),
                    attachment=wire.encode_attachment(1, time.time_ns(), bytes(16)))
            pub.put(b"junk")  # logged and skipped
            pub.put(pose_stamped(0.3, 0.2, 0.0))
            await until(lambda: len(got) == 2)
            face.close()
            pub.undeclare()
            assert [(xyz, frame, on_loop) for _, xyz, frame, on_loop in got] == [
                ((0.1, 0.2, 0.0), "map", True), ((0.3, 0.2, 0.0), "map", True)]
            assert got[0][0] == 1797174080 + 5e-9

    asyncio.run(main())


def test_requests_beyond_the_queue_are_answered_busy_at_once() -> None:
    async def main() -> None:
        with daemon_and_robot() as (daemon, robot):
            from missiond.ros2 import face as face_module

            face = Ros2Face(daemon, 0, "/uav1")
            face.serve(lambda verb, args: {"ok": True, "state": "landing"})
            face._requests = face_module._Budget(0)  # a full queue
            await asyncio.sleep(0.3)
            replies = await asyncio.to_thread(call, robot, key(face, "land", types.TRIGGER),
                                              TRIGGER_REQUEST, 5, bytes(16))
            face.close()
            response = decoder("std_srvs/srv/Trigger_Response")(replies[0][1])
            assert (response.success, response.message) == \
                (False, "busy: command queue full; retry")
            assert wire.decode_attachment(replies[0][2])[0] == 5 and face.busy_replies == 1

    asyncio.run(main())


def test_a_shared_writer_sends_what_was_queued_before_close_and_keeps_running() -> None:
    async def main() -> None:
        with daemon_and_robot() as (daemon, robot):
            recorder = Recorder(robot)
            writer = Writer()
            face = Ros2Face(daemon, 0, "/uav1", writer=writer)
            await asyncio.sleep(0.3)
            face.publish_plan([[1.0, 1.0, 1.0]])
            for _ in range(5):
                face.publish_telemetry(SAMPLE)
            face.close()  # returns once the writer has undeclared the face
            face.close()  # idempotent
            zid = str(daemon.zid())
            await asyncio.sleep(0.2)
            assert not {t for t in tokens(robot) if t.startswith(f"@ros2_lv/0/{zid}/")}
            ran = threading.Event()
            writer.submit(ran.set)
            assert await asyncio.to_thread(ran.wait, 2.0)  # the writer is not the face's
            writer.close()
            assert recorder.on(key(face, "path", types.PATH))  # queued before close: sent
            assert recorder.on(key(face, "state", types.STRING))
            assert writer.errors == 0  # nothing put on an undeclared publisher

    asyncio.run(main())
