"""The daemon's ROS 2 node: the face (``missiond.ros2``, ``docs/ros2.md``) on the bus's session
and writer thread, fed by the telemetry loop, its services answered by the one command dispatch.

``open_node`` is the only place that imports the face (and with it rosbags' typestore, a few
hundred ms): with ``ros2.enabled: false`` nothing of it is loaded and nothing changes.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from missiond.config import DaemonConfig
from missiond.wire.contract import ReelSample
from missiond.wire.daemon_bus import DaemonBus
from planners.plan import Plan

if TYPE_CHECKING:
    from missiond.ros2 import Ros2Face

log = logging.getLogger("missiond.daemon")

DIAGNOSTICS_PERIOD_S = 1.0
# a ROS 2 service call in, the daemon's JSON reply out (``Api.answer``), on the event loop
VerbAnswer = Callable[[str, dict[str, Any]], Awaitable[dict[str, Any]]]
# the reel input's entry (``ReelFollower.sample``): a sample, or why it was refused
ReelFeed = Callable[["ReelSample | str"], None]
# the frame the reel pose must be in (the map's: the daemon does no transforms)
REEL_FRAME = "map"
_NO_PLAN_SENT = object()  # nothing on <ns>/path yet: the first sample sends the plan or none


@dataclass(frozen=True, slots=True)
class ReelPose:
    """The robot's reel pose as last received: its stamp (Unix s), its position (m) in
    ``frame_id``, and when it arrived (``time.monotonic``)."""

    stamp_unix_s: float
    position_m: tuple[float, float, float]
    frame_id: str
    received_s: float


class Ros2Node:
    """Feeds the face from the daemon: call ``publish`` with every telemetry sample, on the
    event loop. ``plan`` returns the plan being flown (or None); it is read each sample and
    sent on the transient-local ``<ns>/path`` when it is another object than last time."""

    def __init__(self, face: Ros2Face, plan: Callable[[], Plan | None],
                 diagnostics_period_s: float = DIAGNOSTICS_PERIOD_S,
                 on_reel: ReelFeed | None = None) -> None:
        self.face = face
        self._on_reel = on_reel
        self._plan = plan
        self._plan_sent: object = _NO_PLAN_SENT
        self._diagnostics_period_s = diagnostics_period_s
        self._diagnostics_due = 0.0
        self.reel_pose: ReelPose | None = None
        self.reel_pose_topic = ""

    def publish(self, sample: dict[str, Any]) -> None:
        """Pose, tether, contacts and (when it changed) state of ``sample``; the plan when it
        changed (an empty path when there is none); diagnostics once per period (at the
        telemetry rate when that is slower)."""
        self.face.publish_telemetry(sample)
        plan = self._plan()
        if plan is not self._plan_sent:
            self._plan_sent = plan
            self.face.publish_plan(plan.waypoints_m.tolist() if plan is not None else [])
        now = time.monotonic()
        if now >= self._diagnostics_due:
            self._diagnostics_due = now + self._diagnostics_period_s
            self.face.publish_diagnostics(sample)

    def on_reel_pose(self, stamp_unix_s: float, position_m: tuple[float, float, float],
                     frame_id: str) -> None:
        """The robot's reel pose: kept, and handed to the reel input as the JSON key's
        samples are (the same checks: inside the map, fresh, in order); a pose in another
        frame than the map's is refused. The first one is logged."""
        first = self.reel_pose is None
        self.reel_pose = ReelPose(stamp_unix_s, position_m, frame_id, time.monotonic())
        (log.info if first else log.debug)(
            "ros2: reel pose on %s: (%.3f, %.3f, %.3f) m in %r",
            self.reel_pose_topic, *position_m, frame_id)
        if self._on_reel is None:
            return
        if frame_id != REEL_FRAME:
            self._on_reel(f"reel pose on {self.reel_pose_topic}: frame_id '{frame_id[:40]}' "
                          f"is not '{REEL_FRAME}' (send the reel's position in the map frame)")
            return
        self._on_reel(ReelSample(position_m, stamp_unix_s))

    def close(self) -> None:
        self.face.close()


def open_node(cfg: DaemonConfig, bus: DaemonBus, answer: VerbAnswer,
              plan: Callable[[], Plan | None], on_reel: ReelFeed | None = None
              ) -> Ros2Node | None:
    """The ROS 2 node on ``bus``'s open session when ``cfg.ros2.enabled`` (else None): its
    topics declared, its services answered by ``answer`` (the daemon's command dispatch), the
    reel pose topic subscribed if one is configured (its poses fed to ``on_reel``, the
    reel input). Call on the event loop."""
    if not cfg.ros2.enabled:
        return None
    from missiond.ros2 import Ros2Face  # rosbags' typestore: paid only with the face on

    r = cfg.ros2
    face = Ros2Face(bus.session, r.domain_id, cfg.ros2_namespace, writer=bus.writer)
    node = Ros2Node(face, plan, on_reel=on_reel)
    face.serve(answer)
    if r.reel_pose_topic:
        node.reel_pose_topic = face.subscribe_pose(r.reel_pose_topic, node.on_reel_pose)
    ns = face.node.namespace.rstrip("/")
    log.info("ros2: node %s/%s in domain %d: topics %s/{%s}, services %s/{%s}%s", ns,
             face.node.name, r.domain_id, ns, ",".join(face.publishers), ns,
             ",".join(face.services),
             f", reel pose from {node.reel_pose_topic}" if node.reel_pose_topic else "")
    return node


__all__ = ["DIAGNOSTICS_PERIOD_S", "ReelPose", "Ros2Node", "VerbAnswer", "open_node"]
