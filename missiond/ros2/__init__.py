"""missiond's ROS 2 face: the rmw_zenoh wire format on the daemon's Zenoh session."""

from missiond.ros2.face import Ros2Error, Ros2Face

__all__ = ["Ros2Error", "Ros2Face"]
