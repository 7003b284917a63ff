"""missiond's ROS 2 face: the rmw_zenoh wire format on the daemon's Zenoh session.

``Ros2Face`` and ``Ros2Error`` are imported on first use: the face pulls in rosbags' typestore
(a few hundred ms), which a daemon with ``ros2.enabled: false`` and the config reader (which
checks names with the pure ``missiond.ros2.wire``) must not pay for.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from missiond.ros2.face import Ros2Error, Ros2Face

__all__ = ["Ros2Error", "Ros2Face"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from missiond.ros2 import face

        return getattr(face, name)
    raise AttributeError(f"module 'missiond.ros2' has no attribute {name!r}")
