"""The daemon's ROS 2 node between the telemetry loop and the face: what it sends when (no
Zenoh here: the face is a recorder; the face on the wire is tests/missiond/test_ros2_face.py)."""

from __future__ import annotations

from typing import Any

import numpy as np

from missiond.config import DaemonConfig
from missiond.daemon.ros2_node import Ros2Node, open_node
from planners.plan import Plan


class FaceRecorder:
    def __init__(self) -> None:
        self.calls: list[tuple[str, Any]] = []

    def publish_telemetry(self, sample: dict[str, Any]) -> None:
        self.calls.append(("telemetry", sample["state"]))

    def publish_plan(self, waypoints: list[list[float]]) -> None:
        self.calls.append(("plan", waypoints))

    def publish_diagnostics(self, sample: dict[str, Any]) -> None:
        self.calls.append(("diagnostics", sample["state"]))

    def kinds(self, kind: str) -> list[Any]:
        return [v for k, v in self.calls if k == kind]


def plan_of(*points: tuple[float, float, float]) -> Plan:
    reel = (0.0, 0.0, 0.0)
    return Plan(np.asarray(points, dtype=np.float64), tuple((reel,) for _ in points), (0,))


def test_every_sample_goes_out_the_plan_when_it_changes_diagnostics_once_a_period() -> None:
    face = FaceRecorder()
    current: list[Plan | None] = [None]
    node = Ros2Node(face, lambda: current[0])  # type: ignore[arg-type]
    for state in ("loaded", "loaded"):
        node.publish({"state": state})
    first = plan_of((1.0, 1.0, 1.0), (2.0, 1.0, 1.5))
    current[0] = first
    node.publish({"state": "planned"})
    node.publish({"state": "planned"})
    current[0] = plan_of((1.0, 1.0, 1.0), (2.0, 1.0, 1.5))  # equal, but another plan: sent
    node.publish({"state": "executing"})
    current[0] = None
    node.publish({"state": "loaded"})
    assert face.kinds("telemetry") == ["loaded", "loaded", "planned", "planned", "executing",
                                       "loaded"]
    assert face.kinds("plan") == [[], [[1.0, 1.0, 1.0], [2.0, 1.0, 1.5]],
                                  [[1.0, 1.0, 1.0], [2.0, 1.0, 1.5]], []]
    assert face.kinds("diagnostics") == ["loaded"]  # 1 s has not passed


def test_with_a_zero_period_diagnostics_follow_every_sample_and_the_reel_pose_is_kept() -> None:
    face = FaceRecorder()
    node = Ros2Node(face, lambda: None, diagnostics_period_s=0.0)  # type: ignore[arg-type]
    node.publish({"state": "loaded"})
    node.publish({"state": "planned"})
    assert face.kinds("diagnostics") == ["loaded", "planned"]
    assert node.reel_pose is None
    node.on_reel_pose(1797174080.5, (0.1, 0.2, 0.0), "map")
    node.on_reel_pose(1797174081.0, (0.3, 0.2, 0.0), "map")
    assert node.reel_pose is not None
    assert (node.reel_pose.stamp_unix_s, node.reel_pose.position_m, node.reel_pose.frame_id) \
        == (1797174081.0, (0.3, 0.2, 0.0), "map")


def test_disabled_there_is_no_node() -> None:
    assert open_node(DaemonConfig(), None, None, lambda: None) is None  # type: ignore[arg-type]
