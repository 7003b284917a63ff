"""ROS 2 on the wire, end to end (issue 16): the real ``missiond run`` process with ``ros2``
enabled, and a ground robot that speaks rmw_zenoh on its own Zenoh session (rmw_zenoh's keys,
type hashes from the rmw_zenoh captures, attachments; ``tests/missiond/test_ros2_face.py``'s
helpers) and decodes every message with mcap-ros2-support, never with rosbags.

The robot finds the node and its services in the ROS graph, reads ``/uav/pose`` and the
transient-local ``/uav/state`` and ``/uav/path``, has ``/uav/land`` refused on the ground with
the daemon's own refusal, then lands the flying UAV with the same Trigger. The daemon's JSON
commands drive the rest (plan, start), so both faces act on one state, and draw on one set of
rate-limit buckets.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable
from pathlib import Path

import zenoh
import zenoh.ext

from missiond.mission import data_dir
from missiond.ros2 import wire
from missiond.wire.session import session_config
from tests.conftest import DaemonProcess, wait_status
from tests.missiond.test_ros2_face import TRIGGER_REQUEST, Recorder, call, decoder, pose_stamped
from tests.missiond.test_ros2_wire import KNOWN_HASHES
from tests.test_failsafe_daemon import configured_daemon, wait_log

# the straight-tether studio mission: a landing reels straight in wherever it is called
CONFIG = f"""
mission: {data_dir() / "studio-raycast.yaml"}
vehicle:
  settings: {{time_scale: 4.0}}
failsafe:
  on_complete: hold
ros2:
  enabled: true
  reel_pose_topic: /robot/reel_pose
"""
POSE = "geometry_msgs/msg/PoseStamped"
STRING = "std_msgs/msg/String"
TRIGGER = "std_srvs/srv/Trigger"
GRAPH_TIMEOUT_S = 5.0


def ros_key(name: str, ros_type: str) -> str:
    """The key a ROS 2 node computes for ``name``, with the hash rmw_zenoh announced."""
    return wire.data_key(0, name, ros_type, KNOWN_HASHES[ros_type])


def wait_for(pred: Callable[[], bool], timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() > deadline:
            raise TimeoutError(f"{what} not within {timeout_s} s")
        time.sleep(0.02)  # polling interval of a deadline-bounded wait


def graph(robot: zenoh.Session) -> set[str]:
    """The ROS graph's tokens of domain 0, as rmw_zenoh's graph cache queries them."""
    return {str(r.ok.key_expr) for r in robot.liveliness().get("@ros2_lv/0/**", timeout=2.0)
            if r.ok is not None}


def trigger(robot: zenoh.Session, name: str, seq: int) -> tuple[bool, str]:
    """``ros2 service call <name> std_srvs/srv/Trigger``: (success, message)."""
    gid = bytes(range(16))
    (key, payload, attachment), = call(robot, ros_key(name, TRIGGER), TRIGGER_REQUEST, seq, gid)
    assert key == ros_key(name, TRIGGER)
    assert wire.decode_attachment(attachment)[0::2] == (seq, gid)  # the client matches by these
    response = decoder("std_srvs/srv/Trigger_Response")(payload)
    return bool(response.success), str(response.message)


class LatchedStates:
    """A transient-local ``std_msgs/String`` subscription as rmw_zenoh declares one: an
    advanced subscriber that queries the publisher's cache and finds late publishers."""

    def __init__(self, robot: zenoh.Session, key: str) -> None:
        self.values: list[str] = []
        self._lock = threading.Lock()
        self._decode = decoder(STRING)
        self._sub = zenoh.ext.declare_advanced_subscriber(
            robot, key, self._on, history=zenoh.ext.HistoryConfig(detect_late_publishers=True))

    def _on(self, sample: zenoh.Sample) -> None:
        with self._lock:
            self.values.append(self._decode(sample.payload.to_bytes()).data)

    def seen(self) -> list[str]:
        with self._lock:
            return list(self.values)

    def close(self) -> None:
        self._sub.undeclare()


def test_a_ros2_robot_reads_pose_and_state_and_lands_the_uav_through_the_daemons_dispatch(
    daemon: Callable[..., DaemonProcess], tmp_path: Path,
) -> None:
    t0 = time.monotonic()
    d = configured_daemon(daemon, tmp_path, CONFIG)
    robot = zenoh.open(session_config(connect=[d.endpoint]))
    try:
        recorder = Recorder(robot, "0/uav/**")
        states = LatchedStates(robot, ros_key("/uav/state", STRING))
        with d.client() as c:
            # the graph: the node /uav/missiond and its land service (rmw_zenoh's tokens)
            land_token = ("/0/NN/%/%uav/missiond", "/SS/%/%uav/missiond/%uav%land/"
                          f"std_srvs::srv::dds_::Trigger_/{KNOWN_HASHES[TRIGGER]}/::,1000:,:,:,,")
            wait_for(lambda: all(any(t.startswith("@ros2_lv/0/") and part in t
                                     for t in graph(robot)) for part in land_token),
                     GRAPH_TIMEOUT_S, "the node and its land service in the ROS graph")
            pose_key = ros_key("/uav/pose", POSE)
            wait_for(lambda: bool(recorder.on(pose_key)), GRAPH_TIMEOUT_S, "a pose on /uav/pose")
            wait_for(lambda: "loaded" in states.seen(), GRAPH_TIMEOUT_S,
                     "the latched state 'loaded' on /uav/state")

            # on the ground, land is refused with the daemon's own words, as cmd/land is
            refused = c.cmd("land")
            assert not refused["ok"], refused
            assert trigger(robot, "/uav/land", 1) == \
                (False, f"{refused['state']}: {refused['error']}")

            # the robot's reel pose reaches the daemon's reel input: the tether's origin moves
            # (a pose in another frame is refused, naming it)
            reel = robot.declare_publisher(ros_key("/robot/reel_pose", POSE))
            # (zenoh 1.10's stub says matching_status is a bool; it is an object)
            wait_for(lambda: reel.matching_status.matching,  # type: ignore[attr-defined]
                     GRAPH_TIMEOUT_S,
                     "the daemon's reel pose subscription")
            reel.put(pose_stamped(0.3, 0.2, 0.0, frame="odom", stamp_s=int(time.time())),
                     attachment=wire.encode_attachment(1, time.time_ns(), bytes(16)))
            wait_log(d, "frame_id 'odom' is not 'map'", GRAPH_TIMEOUT_S)
            reel.put(pose_stamped(0.1, 0.2, 0.0, stamp_s=int(time.time())),
                     attachment=wire.encode_attachment(2, time.time_ns(), bytes(16)))
            wait_log(d, "reel: first position from the ground robot: (0.10, 0.20, 0.00) m",
                     GRAPH_TIMEOUT_S)
            moved = wait_status(c, lambda s: s.get("tether_origin") == [0.1, 0.2, 0.0],
                                GRAPH_TIMEOUT_S, "the reel pose as the tether's origin")
            assert moved["contacts"][0] == [0.1, 0.2, 0.0]
            reel.undeclare()

            # the JSON face plans and starts; the plan appears on the latched /uav/path
            assert c.cmd("plan", {"wait_s": 30}, timeout_s=40.0)["ok"]
            assert c.cmd("start")["ok"]
            flying = wait_status(c, lambda s: s["state"] == "executing"
                                 and (s["position"] or [0, 0, 0])[2] > 0.8, 30.0,
                                 "executing, 0.8 m up")
            path_prefix = "0/uav/path/nav_msgs::msg::dds_::Path_/RIHS01_"
            paths = [p for k, p, _ in recorder.samples if k.startswith(path_prefix)]
            path = decoder("nav_msgs/msg/Path")(paths[-1])
            assert len(path.poses) == flying["waypoint_count"] and path.header.frame_id == "map"

            # the Trigger lands the flying UAV
            t_land = time.monotonic()
            success, message = trigger(robot, "/uav/land", 2)
            assert success and message.startswith("landing: "), message
            assert "land command" in message
            landed = wait_status(c, lambda s: s["state"] == "landed", 30.0, "landed")
            land_s = time.monotonic() - t_land
            wait_for(lambda: states.seen()[-1:] == ["landed"], GRAPH_TIMEOUT_S,
                     "'landed' on /uav/state")

            # one set of rate-limit buckets: resume over JSON until its bucket is empty (each
            # costs a token, refused or not), and the next over ROS 2 is rate limited too
            for _ in range(20):
                r = c.cmd("resume")
                if "rate limited" in r.get("error", ""):
                    break
            assert "rate limited: 'resume'" in r["error"], r
            success, message = trigger(robot, "/uav/resume", 3)
            assert not success and message.startswith("landed: resume: rate limited: 'resume'")
        poses = [decoder(POSE)(p) for p, _ in recorder.on(pose_key)]
        assert max(m.pose.position.z for m in poses) > 0.8  # it flew, and /uav/pose showed it
        assert poses[-1].header.frame_id == "map"
        assert abs(poses[-1].pose.position.z - landed["position"][2]) < 0.3
        assert states.seen()[0] == "loaded" and "executing" in states.seen()
        # diagnostics once a second (the stamps are the telemetry samples' times)
        diag_prefix = "0/uav/diagnostics/diagnostic_msgs::msg::dds_::DiagnosticArray_/RIHS01_"
        diags = [decoder("diagnostic_msgs/msg/DiagnosticArray")(p)
                 for k, p, _ in recorder.samples if k.startswith(diag_prefix)]
        stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in diags]
        gaps = [b - a for a, b in zip(stamps, stamps[1:], strict=False)]
        assert len(diags) >= 2 and all(0.9 < g < 2.0 for g in gaps), gaps
        assert diags[-1].status[0].name == "/uav/missiond: health"
        states.close()
    finally:
        robot.close()
    assert d.terminate() == 0  # the node closes before the bus, cleanly
    log = d.log()
    assert "closing the ros2 node failed" not in log and "send failed" not in log, log[-2000:]
    print(json.dumps({"test_s": round(time.monotonic() - t0, 2),
                      "trigger_to_landed_s": round(land_s, 2),
                      "poses": len(poses), "states": states.seen()}))
