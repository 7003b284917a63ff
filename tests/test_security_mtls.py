"""Command security over real Zenoh TLS sessions on loopback, with the shipped configs.

Certificates are made at test time with the ``openssl`` command, exactly as
``docs/security.md`` tells an operator to (one CA; leaf certificates for the daemon
``missiond``, the ground robot ``groundrobot`` and an ``observer``; and a rogue CA that also
signs a ``groundrobot``). The sessions load ``configs/zenoh/daemon-mtls.json5`` and
``configs/zenoh/robot-mtls.json5`` unchanged except for certificate paths and endpoints.

A stand-in for the daemon's command queryable (``missiond/uav/cmd/*``, as the daemon bus
declares it) counts every query that reaches it; the real daemon process is tested at the end.
"""

from __future__ import annotations

import asyncio
import json
import shutil
import subprocess
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import zenoh
import zenoh.ext

from missiond.ros2 import Ros2Face, wire
from missiond.wire.client import Client
from tests.conftest import REPO, DaemonProcess, free_port
from tests.missiond.test_ros2_face import TRIGGER_REQUEST, call, decoder, pose_stamped
from tests.missiond.test_ros2_wire import KNOWN_HASHES

DAEMON_CONFIG = REPO / "configs" / "zenoh" / "daemon-mtls.json5"
ROBOT_CONFIG = REPO / "configs" / "zenoh" / "robot-mtls.json5"
VID = "uav"
CMD_VERBS = ("status", "load", "plan", "start", "pause", "resume", "abort", "land", "goto")
LINK_TIMEOUT_S = 5.0
# How long a message that must never arrive is given to arrive anyway. Delivery on loopback
# takes milliseconds; the positive controls in each test show the same path is otherwise live.
ABSENCE_WAIT_S = 1.0

pytestmark = pytest.mark.skipif(shutil.which("openssl") is None, reason="needs openssl")


# ------------------------------------------------------------------ certificates (openssl)


def _openssl(*args: str, cwd: Path) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True, timeout=60)


def make_ca(directory: Path, name: str) -> None:
    """A self-signed CA ``<name>.pem`` / ``<name>.key`` (P-256), as in docs/security.md."""
    _openssl(
        "req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256", "-nodes",
        "-keyout", f"{name}.key", "-out", f"{name}.pem", "-days", "30",
        "-subj", f"/CN={name}",
        "-addext", "basicConstraints=critical,CA:TRUE",
        "-addext", "keyUsage=critical,keyCertSign,cRLSign",
        cwd=directory,
    )


def make_leaf(directory: Path, ca: str, common_name: str, *, out: str | None = None) -> None:
    """A leaf certificate signed by ``ca`` with CN ``common_name`` and SAN localhost/127.0.0.1
    (needed when it listens: the connecting side verifies the name)."""
    stem = out or common_name
    _openssl(
        "req", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256", "-nodes",
        "-keyout", f"{stem}.key", "-out", f"{stem}.csr", "-subj", f"/CN={common_name}",
        cwd=directory,
    )
    (directory / f"{stem}.ext").write_text(
        "subjectAltName=DNS:localhost,IP:127.0.0.1\n"
        "basicConstraints=critical,CA:FALSE\n"
        "keyUsage=critical,digitalSignature\n"
        "extendedKeyUsage=serverAuth,clientAuth\n"
    )
    _openssl(
        "x509", "-req", "-in", f"{stem}.csr", "-CA", f"{ca}.pem", "-CAkey", f"{ca}.key",
        "-CAcreateserial", "-out", f"{stem}.pem", "-days", "30", "-extfile", f"{stem}.ext",
        cwd=directory,
    )


@pytest.fixture(scope="module")
def pki(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("pki")
    make_ca(d, "ca")
    for cn in ("missiond", "groundrobot", "observer"):
        make_leaf(d, "ca", cn)
    make_ca(d, "rogue-ca")
    make_leaf(d, "rogue-ca", "groundrobot", out="rogue-groundrobot")
    return d


# ------------------------------------------------------------------------- sessions


def shipped_config(
    path: Path, pki: Path, identity: str, *, listen: Sequence[str] = (),
    connect: Sequence[str] = (), ca: str = "ca",
) -> zenoh.Config:
    """A shipped config with only the certificate paths and the endpoints replaced."""
    c = zenoh.Config.from_file(str(path))
    c.insert_json5("listen/endpoints", json.dumps(list(listen)))
    c.insert_json5("connect/endpoints", json.dumps(list(connect)))
    c.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(str(pki / f"{ca}.pem")))
    for side in ("listen", "connect"):
        c.insert_json5(f"transport/link/tls/{side}_certificate",
                       json.dumps(str(pki / f"{identity}.pem")))
        c.insert_json5(f"transport/link/tls/{side}_private_key",
                       json.dumps(str(pki / f"{identity}.key")))
    return c


def peer_config(
    pki: Path, identity: str | None, connect: str, *, ca: str = "ca", protocol_tls: bool = True
) -> zenoh.Config:
    """A peer with no access control of its own: what an arbitrary client on the link runs.
    ``identity=None`` presents no client certificate."""
    c = zenoh.Config()
    c.insert_json5("mode", json.dumps("peer"))
    c.insert_json5("listen/endpoints", "[]")
    c.insert_json5("connect/endpoints", json.dumps([connect]))
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("scouting/gossip/enabled", "false")
    if protocol_tls:
        c.insert_json5("transport/link/tls/root_ca_certificate",
                       json.dumps(str(pki / f"{ca}.pem")))
    if identity is not None:
        c.insert_json5("transport/link/tls/connect_certificate",
                       json.dumps(str(pki / f"{identity}.pem")))
        c.insert_json5("transport/link/tls/connect_private_key",
                       json.dumps(str(pki / f"{identity}.key")))
        c.insert_json5("transport/link/tls/enable_mtls", "true")
    return c


def wait_for(predicate: Callable[[], bool], timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)  # polling interval of a deadline-bounded wait
    return predicate()


def linked(a: zenoh.Session, b: zenoh.Session, timeout_s: float = LINK_TIMEOUT_S) -> bool:
    return wait_for(lambda: a.zid() in b.info.peers_zid(), timeout_s)


@dataclass
class StandIn:
    """The daemon's Zenoh surface: cmd queryable, telemetry publisher, liveliness."""

    session: zenoh.Session
    endpoint: str
    queries: list[str] = field(default_factory=list)
    ground_events: list[str] = field(default_factory=list)
    decls: list[Any] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def open(self) -> StandIn:
        s = self.session

        def on_query(q: zenoh.Query) -> None:
            with self.lock:
                self.queries.append(str(q.key_expr))
            q.reply(q.key_expr, json.dumps({"ok": True, "verb": str(q.key_expr)}))

        def on_ground(sample: zenoh.Sample) -> None:
            with self.lock:
                put = sample.kind == zenoh.SampleKind.PUT
                self.ground_events.append("PUT" if put else "DELETE")

        self.telemetry = s.declare_publisher(f"missiond/{VID}/telemetry")
        self.decls += [
            self.telemetry,
            s.declare_queryable(f"missiond/{VID}/cmd/*", on_query),
            s.liveliness().declare_token(f"missiond/{VID}/alive"),
            s.liveliness().declare_subscriber(f"groundrobot/{VID}/alive", on_ground,
                                              history=True),
        ]
        return self

    def close(self) -> None:
        for d in reversed(self.decls):
            d.undeclare()
        self.session.close()

    def query_count(self) -> int:
        with self.lock:
            return len(self.queries)


@pytest.fixture
def stand_in(pki: Path) -> Iterator[Callable[..., StandIn]]:
    made: list[StandIn] = []

    def make(config_path: Path = DAEMON_CONFIG) -> StandIn:
        ep = f"tls/localhost:{free_port()}"
        cfg = shipped_config(config_path, pki, "missiond", listen=[ep])
        s = StandIn(zenoh.open(cfg), ep).open()
        made.append(s)
        return s

    yield make
    for s in made:
        s.close()


@pytest.fixture
def sessions() -> Iterator[Callable[[zenoh.Config], zenoh.Session]]:
    opened: list[zenoh.Session] = []

    def open_(cfg: zenoh.Config) -> zenoh.Session:
        s = zenoh.open(cfg)
        opened.append(s)
        return s

    yield open_
    for s in opened:
        s.close()


def replies(session: zenoh.Session, key: str, payload: str | None = None,
            timeout_s: float = ABSENCE_WAIT_S) -> list[str]:
    kwargs: dict[str, Any] = {"timeout": timeout_s, "target": zenoh.QueryTarget.ALL}
    if payload is not None:
        kwargs["payload"] = payload
    return [r.ok.payload.to_string() for r in session.get(key, **kwargs) if r.ok is not None]


def telemetry_reaches(daemon: StandIn, session: zenoh.Session) -> bool:
    got: list[bytes] = []
    sub = session.declare_subscriber(f"missiond/{VID}/telemetry",
                                     lambda s: got.append(s.payload.to_bytes()))
    try:
        # the publisher learns of the subscriber once its declaration passed the daemon's ACL
        if not wait_for(lambda: daemon.telemetry.matching_status.matching, LINK_TIMEOUT_S):
            return False
        return wait_for(lambda: (daemon.telemetry.put(b'{"t": 0}'), bool(got))[1], 2.0)
    finally:
        sub.undeclare()


# ---------------------------------------------------------------------------- tests


def test_ground_robot_commands_reach_the_queryable(stand_in, sessions, pki) -> None:
    d = stand_in()
    robot = sessions(shipped_config(ROBOT_CONFIG, pki, "groundrobot", connect=[d.endpoint]))
    assert linked(d.session, robot)
    assert any(link.auth_identifier == "groundrobot" for link in d.session.info.links())
    for verb in CMD_VERBS:
        got = replies(robot, f"missiond/{VID}/cmd/{verb}", json.dumps({}), timeout_s=5.0)
        assert got and json.loads(got[0])["ok"], verb
    assert d.query_count() == len(CMD_VERBS)


def test_ground_robot_reads_telemetry_and_its_liveliness_token_reaches_the_daemon(
    stand_in, sessions, pki
) -> None:
    d = stand_in()
    robot = sessions(shipped_config(ROBOT_CONFIG, pki, "groundrobot", connect=[d.endpoint]))
    assert linked(d.session, robot)
    assert telemetry_reaches(d, robot)
    tok = robot.liveliness().declare_token(f"groundrobot/{VID}/alive")
    assert wait_for(lambda: "PUT" in d.ground_events, LINK_TIMEOUT_S)
    tok.undeclare()
    assert wait_for(lambda: "DELETE" in d.ground_events, LINK_TIMEOUT_S)


def test_observer_with_another_common_name_never_reaches_the_command_queryable(
    stand_in, sessions, pki
) -> None:
    d = stand_in()
    observer = sessions(peer_config(pki, "observer", d.endpoint))
    assert linked(d.session, observer)
    assert any(link.auth_identifier == "observer" for link in d.session.info.links())
    for verb in CMD_VERBS:
        assert replies(observer, f"missiond/{VID}/cmd/{verb}", json.dumps({"target": [0, 0, 1]}),
                       timeout_s=0.2) == []
    assert replies(observer, f"missiond/{VID}/cmd/**") == []
    assert d.query_count() == 0
    # positive control on the same link: the observer does read telemetry
    assert telemetry_reaches(d, observer)
    assert d.query_count() == 0


def test_ingress_rule_alone_drops_an_observers_queries(stand_in, sessions, pki, tmp_path) -> None:
    """Defence in depth: even when the queryable is announced to everyone (the egress rule
    widened), the daemon's ingress rule drops queries from any identity but the robot's."""
    text = DAEMON_CONFIG.read_text()
    widened = text.replace(
        'rules: ["telemetry_out",', 'rules: ["commands_visible_to_robot", "telemetry_out",'
    )
    assert widened != text
    variant = tmp_path / "daemon-widened.json5"
    variant.write_text(widened)
    d = stand_in(variant)
    observer = sessions(peer_config(pki, "observer", d.endpoint))
    robot = sessions(shipped_config(ROBOT_CONFIG, pki, "groundrobot", connect=[d.endpoint]))
    assert linked(d.session, observer) and linked(d.session, robot)
    # the observer now knows the queryable exists (its get waits for it), yet nothing arrives
    assert replies(observer, f"missiond/{VID}/cmd/start", "{}") == []
    assert d.query_count() == 0
    assert replies(robot, f"missiond/{VID}/cmd/status", "{}", timeout_s=5.0)
    assert d.query_count() == 1


def test_observer_sees_the_daemon_alive_but_cannot_fake_the_ground_robot_token(
    stand_in, sessions, pki
) -> None:
    d = stand_in()
    observer = sessions(peer_config(pki, "observer", d.endpoint))
    assert linked(d.session, observer)
    alive = [str(r.ok.key_expr) for r in
             observer.liveliness().get(f"missiond/{VID}/alive", timeout=LINK_TIMEOUT_S)
             if r.ok is not None]
    assert alive == [f"missiond/{VID}/alive"]
    observer.liveliness().declare_token(f"groundrobot/{VID}/alive")
    assert not wait_for(lambda: bool(d.ground_events), ABSENCE_WAIT_S)
    # positive control: the robot's own token is seen at once
    robot = sessions(shipped_config(ROBOT_CONFIG, pki, "groundrobot", connect=[d.endpoint]))
    robot.liveliness().declare_token(f"groundrobot/{VID}/alive")
    assert wait_for(lambda: "PUT" in d.ground_events, LINK_TIMEOUT_S)


def test_peer_without_a_client_certificate_gets_no_link(stand_in, sessions, pki) -> None:
    d = stand_in()
    anonymous = sessions(peer_config(pki, None, d.endpoint))
    assert not linked(d.session, anonymous, timeout_s=ABSENCE_WAIT_S)
    assert replies(anonymous, f"missiond/{VID}/cmd/status") == []
    assert d.query_count() == 0


def test_certificate_from_another_ca_gets_no_link_even_when_named_groundrobot(
    stand_in, sessions, pki
) -> None:
    d = stand_in()
    # the impostor trusts the real CA (so it would accept the daemon) but its own
    # "groundrobot" certificate is signed by the rogue CA
    impostor = sessions(peer_config(pki, "rogue-groundrobot", d.endpoint))
    assert not linked(d.session, impostor, timeout_s=ABSENCE_WAIT_S)
    assert replies(impostor, f"missiond/{VID}/cmd/start") == []
    assert d.query_count() == 0


def test_plain_tcp_peer_gets_no_link(stand_in, sessions, pki) -> None:
    d = stand_in()
    plain = sessions(peer_config(pki, None, d.endpoint.replace("tls/", "tcp/"),
                                 protocol_tls=False))
    assert not linked(d.session, plain, timeout_s=ABSENCE_WAIT_S)
    assert d.query_count() == 0


def test_robot_ignores_a_fake_daemon_with_another_identity(sessions, pki) -> None:
    """The robot's own ACL: a peer of the same CA that is not ``missiond`` can neither answer
    the robot's commands nor feed it telemetry."""
    ep = f"tls/localhost:{free_port()}"
    fake = sessions(shipped_config(DAEMON_CONFIG, pki, "observer", listen=[ep]))
    hits: list[str] = []
    fake_q = fake.declare_queryable(f"missiond/{VID}/cmd/*",
                                    lambda q: (hits.append("q"), q.reply(q.key_expr, "{}")))
    fake_pub = fake.declare_publisher(f"missiond/{VID}/telemetry")
    robot = sessions(shipped_config(ROBOT_CONFIG, pki, "groundrobot", connect=[ep]))
    assert linked(fake, robot)
    got: list[bytes] = []
    sub = robot.declare_subscriber(f"missiond/{VID}/telemetry",
                                   lambda s: got.append(s.payload.to_bytes()))
    assert replies(robot, f"missiond/{VID}/cmd/status") == []
    assert not wait_for(lambda: fake_pub.matching_status.matching, ABSENCE_WAIT_S)
    fake_pub.put(b"{}")
    assert not wait_for(lambda: bool(got), 0.3)
    assert hits == []
    for o in (sub, fake_pub, fake_q):
        o.undeclare()


# ------------------------------------------------------------------- the real daemon


class TlsDaemon(DaemonProcess):
    """``missiond run`` with the shipped daemon config (certificate paths replaced) on a TLS
    endpoint; readiness is checked by the ground robot over TLS."""

    def __init__(self, workdir: Path, pki: Path) -> None:
        super().__init__(workdir)
        self.endpoint = f"tls/localhost:{free_port()}"
        zenoh_cfg = workdir / "daemon-mtls.json5"
        zenoh_cfg.write_text(DAEMON_CONFIG.read_text().replace("/etc/missiond/tls/", f"{pki}/"))
        self.robot_config = workdir / "robot-mtls.json5"
        self.robot_config.write_text(
            ROBOT_CONFIG.read_text().replace("/etc/groundrobot/tls/", f"{pki}/"))
        cfg = workdir / "missiond.yaml"
        cfg.write_text(f"zenoh:\n  config_file: {zenoh_cfg}\n")
        self.extra_args = ["--config", str(cfg)]

    def wait_ready(self, timeout_s: float = 30.0) -> None:
        deadline = time.monotonic() + timeout_s
        with self.robot() as c:
            while time.monotonic() < deadline:
                if self.proc is not None and self.proc.poll() is not None:
                    raise RuntimeError(f"missiond exited:\n{self.log()}")
                try:
                    if c.cmd("status", timeout_s=1.0).get("ok"):
                        return
                except TimeoutError:
                    pass
                time.sleep(0.1)  # retry interval while the daemon starts
        raise TimeoutError(f"missiond (TLS) did not answer within {timeout_s} s:\n{self.log()}")

    def robot(self) -> Client:
        return Client(self.vehicle_id, connect=[self.endpoint], config_file=str(self.robot_config))


@pytest.fixture
def tls_daemon(tmp_path: Path, pki: Path) -> Iterator[TlsDaemon]:
    d = TlsDaemon(tmp_path, pki)
    d.start()
    yield d
    if d.alive():
        try:
            d.terminate(15.0)
        except subprocess.TimeoutExpired:
            d.kill()


def test_real_daemon_answers_only_the_ground_robot(tls_daemon: TlsDaemon, sessions,
                                                    pki: Path) -> None:
    d = tls_daemon
    observer = sessions(peer_config(pki, "observer", d.endpoint))
    with d.robot() as robot:
        before = robot.cmd("status")
        assert before["ok"] and before["state"] == "loaded"
        # the observer tries every verb, some with payloads that would change the state
        for verb, args in [("plan", {}), ("start", {}), ("abort", {}), ("land", {}),
                           ("goto", {"target": [1.0, 1.0, 1.0]}), ("status", {})]:
            assert replies(observer, f"missiond/{VID}/cmd/{verb}", json.dumps(args),
                           timeout_s=0.3) == []
        after = robot.cmd("status")
        assert after["state"] == "loaded" and after["reason"] == before["reason"]
        # the observer reads telemetry all the same
        got: list[bytes] = []
        sub = observer.declare_subscriber(f"missiond/{VID}/telemetry",
                                          lambda s: got.append(s.payload.to_bytes()))
        assert wait_for(lambda: len(got) >= 3, 5.0)
        assert json.loads(got[-1])["state"] == "loaded"
        sub.undeclare()
        # the observer cannot stand in for the robot's liveliness token; the robot can
        present = "ground link: token groundrobot/uav/alive present"
        observer.liveliness().declare_token(f"groundrobot/{VID}/alive")
        assert not wait_for(lambda: present in d.log(), ABSENCE_WAIT_S)
        robot.declare_token(f"groundrobot/{VID}/alive")
        assert wait_for(lambda: present in d.log(), LINK_TIMEOUT_S), d.log()[-500:]
        # and the robot's commands act
        planned = robot.cmd("plan", {"wait_s": 0})
        assert planned["ok"], planned
    assert d.alive()
    # a plain client (no TLS) cannot even see the daemon
    with Client(VID, connect=[d.endpoint.replace("tls/", "tcp/")]) as plain:
        assert not plain.wait_for_daemon(ABSENCE_WAIT_S)


# ------------------------------------------------------------------- the ROS 2 face


def test_ros2_only_the_robot_calls_services_and_feeds_the_reel_pose_every_peer_reads(
    stand_in, sessions, pki
) -> None:
    """The shipped ACL's ``ros2_`` rules around the real ``Ros2Face`` on the daemon's session:
    the robot (CN groundrobot; its ROS 2 router has no ACL of ours) and an observer both see
    the ROS graph, a topic and the transient-local state (from the publisher's cache); only
    the robot's Trigger call and reel pose arrive. (Not exercised here: a late publisher found
    by its ``@adv`` liveliness token, the rule's ``liveliness_token`` grant.)"""
    d = stand_in()
    robot = sessions(peer_config(pki, "groundrobot", d.endpoint))
    observer = sessions(peer_config(pki, "observer", d.endpoint))
    assert linked(d.session, robot) and linked(d.session, observer)

    def key(name: str, ros_type: str) -> str:
        return wire.data_key(0, name, ros_type, KNOWN_HASHES[ros_type])

    pose_key, state_key = key("/uav/pose", "geometry_msgs/msg/PoseStamped"), key(
        "/uav/state", "std_msgs/msg/String")
    land_key = key("/uav/land", "std_srvs/srv/Trigger")
    reel_key = key("/robot/reel_pose", "geometry_msgs/msg/PoseStamped")
    sample = {"t": 1.0, "state": "executing", "position": [1.0, 2.0, 1.5], "contacts": []}

    async def main() -> None:
        calls: list[str] = []
        reel: list[tuple[float, float, float]] = []

        def answer(verb: str, args: dict[str, Any]) -> dict[str, Any]:
            calls.append(verb)
            return {"ok": True, "state": "landing", "reason": "land"}

        def keep(seen: dict[str, list[bytes]], kind: str) -> Callable[[zenoh.Sample], None]:
            return lambda x: seen.setdefault(kind, []).append(x.payload.to_bytes())

        face = Ros2Face(d.session, 0, "/uav")
        face.serve(answer)
        face.subscribe_pose("/robot/reel_pose", lambda t, xyz, frame: reel.append(xyz))
        face.publish_telemetry(sample)  # the state, latched before anyone listens
        got: dict[str, dict[str, list[bytes]]] = {"robot": {}, "observer": {}}
        decls: list[Any] = []
        try:
            for name, s in (("robot", robot), ("observer", observer)):
                decls.append(s.declare_subscriber(pose_key, keep(got[name], "pose")))
                decls.append(zenoh.ext.declare_advanced_subscriber(
                    s, state_key, keep(got[name], "state"),
                    history=zenoh.ext.HistoryConfig(detect_late_publishers=True)))
            for _ in range(250):  # publish until both have a pose and the state (<= 5 s)
                if all({"pose", "state"} <= set(g) for g in got.values()):
                    break
                face.publish_telemetry(sample)
                await asyncio.sleep(0.02)
            for name in got:
                assert {"pose", "state"} <= set(got[name]), (name, sorted(got[name]))
                assert decoder("std_msgs/msg/String")(got[name]["state"][0]).data == "executing"
                assert decoder("geometry_msgs/msg/PoseStamped")(
                    got[name]["pose"][0]).pose.position.z == 1.5
            for s in (robot, observer):  # the graph: the node and its services
                graph = {str(r.ok.key_expr) for r in
                         s.liveliness().get("@ros2_lv/0/**", timeout=LINK_TIMEOUT_S)
                         if r.ok is not None}
                assert face.node.token() in graph
                assert face.services["land"].token in graph
            # services: the observer's call is never answered, the robot's is
            assert await asyncio.to_thread(call, observer, land_key, TRIGGER_REQUEST, 1,
                                           bytes(16)) == []
            assert calls == []
            answered = await asyncio.to_thread(call, robot, land_key, TRIGGER_REQUEST, 2,
                                               bytes(16))
            assert calls == ["land"] and len(answered) == 1
            assert decoder("std_srvs/srv/Trigger_Response")(answered[0][1]).success
            # the reel pose: only the robot's arrives
            for s, x in ((observer, 9.0), (robot, 0.1)):
                pub = s.declare_publisher(reel_key)
                decls.append(pub)
                await asyncio.sleep(0.3)  # the daemon's subscription reached this peer
                pub.put(pose_stamped(x, 0.2, 0.0))
            await asyncio.sleep(ABSENCE_WAIT_S)
            assert reel == [(0.1, 0.2, 0.0)]
        finally:
            for decl in decls:
                decl.undeclare()
            face.close()

    asyncio.run(main())
