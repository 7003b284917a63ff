"""The daemon's JSON (telemetry samples, status, plans; ``docs/protocol.md``) as ROS 2 messages.

Pure: each function takes plain values and returns a rosbags message object, or None when the
sample has nothing to say (no position yet). Frame ``map`` everywhere (x, y horizontal, z up,
metres); orientations are the identity quaternion: missiond estimates no attitude.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from missiond.ros2.types import MSG

FRAME_ID = "map"
# std_msgs/Float64MultiArray on <ns>/tether: one dimension, these four values in this order
TETHER_LAYOUT = ("length", "elevation", "azimuth", "static_length")
TETHER_LABEL = ",".join(TETHER_LAYOUT)

# diagnostic_msgs/DiagnosticStatus levels
OK, WARN, ERROR, STALE = 0, 1, 2, 3

_Time = MSG["builtin_interfaces/msg/Time"]
_Header = MSG["std_msgs/msg/Header"]
_Point = MSG["geometry_msgs/msg/Point"]
_Quaternion = MSG["geometry_msgs/msg/Quaternion"]
_Pose = MSG["geometry_msgs/msg/Pose"]
_PoseStamped = MSG["geometry_msgs/msg/PoseStamped"]
_PoseArray = MSG["geometry_msgs/msg/PoseArray"]
_Path = MSG["nav_msgs/msg/Path"]
_Float64MultiArray = MSG["std_msgs/msg/Float64MultiArray"]
_MultiArrayLayout = MSG["std_msgs/msg/MultiArrayLayout"]
_MultiArrayDimension = MSG["std_msgs/msg/MultiArrayDimension"]
_String = MSG["std_msgs/msg/String"]
_DiagnosticArray = MSG["diagnostic_msgs/msg/DiagnosticArray"]
_DiagnosticStatus = MSG["diagnostic_msgs/msg/DiagnosticStatus"]
_KeyValue = MSG["diagnostic_msgs/msg/KeyValue"]

_TETHER_LAYOUT_MSG = _MultiArrayLayout(
    dim=[_MultiArrayDimension(label=TETHER_LABEL, size=len(TETHER_LAYOUT),
                              stride=len(TETHER_LAYOUT))],
    data_offset=0,
)


def header(t_unix_s: float | None) -> Any:
    """A ``map`` header stamped with a Unix time in seconds (0 when unknown)."""
    t = float(t_unix_s) if t_unix_s is not None and math.isfinite(t_unix_s) else 0.0
    sec = math.floor(t)
    nanosec = min(int(round((t - sec) * 1e9)), 999_999_999)
    return _Header(stamp=_Time(sec=int(sec), nanosec=nanosec), frame_id=FRAME_ID)


def pose(xyz: Sequence[float]) -> Any:
    x, y, z = (float(v) for v in xyz)
    return _Pose(position=_Point(x=x, y=y, z=z),
                 orientation=_Quaternion(x=0.0, y=0.0, z=0.0, w=1.0))


def pose_stamped(t_unix_s: float | None, xyz: Sequence[float]) -> Any:
    return _PoseStamped(header=header(t_unix_s), pose=pose(xyz))


def pose_from_sample(sample: Mapping[str, Any]) -> Any | None:
    """``position`` as a PoseStamped; None while the position is unknown."""
    position = sample.get("position")
    return None if position is None else pose_stamped(sample.get("t"), position)


def tether_from_sample(sample: Mapping[str, Any]) -> Any:
    """[reel length r (m), elevation (rad), azimuth (rad), static length (m)] from ``reading``
    and ``static_length``; NaN for what is not known."""
    reading = sample.get("reading") or {}
    values = [reading.get("r"), reading.get("elevation"), reading.get("azimuth"),
              sample.get("static_length")]
    data = np.array([math.nan if v is None else float(v) for v in values], dtype=np.float64)
    return _Float64MultiArray(layout=_TETHER_LAYOUT_MSG, data=data)


def contacts_from_sample(sample: Mapping[str, Any]) -> Any:
    """The contact stack, reel first, top contact last, as poses."""
    return _PoseArray(header=header(sample.get("t")),
                      poses=[pose(c) for c in sample.get("contacts") or ()])


def state_message(state: str) -> Any:
    return _String(data=state)


def path_message(waypoints: Sequence[Sequence[float]], t_unix_s: float | None) -> Any:
    """The plan: one PoseStamped per waypoint position [x, y, z]."""
    stamp = header(t_unix_s)
    return _Path(header=stamp, poses=[_PoseStamped(header=stamp, pose=pose(w)) for w in waypoints])


def _status(level: int, name: str, message: str, hardware_id: str,
            values: Mapping[str, Any]) -> Any:
    return _DiagnosticStatus(
        level=level, name=name, message=message,
        hardware_id=hardware_id,
        values=[_KeyValue(key=str(k), value=_text(v)) for k, v in values.items()],
    )


def _text(value: Any) -> str:
    if isinstance(value, (list, tuple)):
        return ",".join(str(v) for v in value)
    return "" if value is None else str(value)


def diagnostics_message(status: Mapping[str, Any], hardware_id: str) -> Any:
    """Two statuses: ``<hw>: health`` (OK when health is ["ok"], else WARN with the active
    conditions) and ``<hw>: failsafe`` (OK without a cause, else ERROR with the causes)."""
    health = [str(h) for h in status.get("health") or ["ok"]]
    failsafe = [str(f) for f in status.get("failsafe") or ()]
    common = {"state": status.get("state"), "reason": status.get("reason"),
              "vehicle_phase": status.get("vehicle_phase"), "executor": status.get("executor")}
    healthy = health == ["ok"]
    return _DiagnosticArray(
        header=header(status.get("t")),
        status=[
            _status(OK if healthy else WARN, f"{hardware_id}: health",
                    "ok" if healthy else ", ".join(health), hardware_id,
                    {**common, "health": health}),
            _status(ERROR if failsafe else OK, f"{hardware_id}: failsafe",
                    ", ".join(failsafe) if failsafe else "no failsafe cause", hardware_id,
                    {"failsafe": failsafe}),
        ],
    )
