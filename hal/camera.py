"""The camera a vehicle may carry: its pose, the ``Camera`` protocol and the pointing law.

Frames (``hal.types``): world metres, z up. The camera axis has a yaw (the heading, 0 along
+x, counter-clockwise seen from above, in (-pi, pi]) and a gimbal pitch (0 level, negative
looking down). A Fotokite turns its body to yaw (the ground station takes a yaw rate) and
pitches a one-axis gimbal; a MAVLink autopilot points its gimbal (yaw and pitch) itself.
``Camera`` is separate from ``hal.vehicle.Vehicle``: a backend without a camera is still a
vehicle, and the daemon asks ``isinstance(vehicle, Camera)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

# the gimbal's pitch range (rad), as ``planners.viewpoint`` chooses viewpoints for
PITCH_MIN_RAD = -math.pi / 2
PITCH_MAX_RAD = math.radians(30.0)


@dataclass(frozen=True, slots=True)
class CameraPose:
    """Where the camera looks: yaw (rad, world frame) and gimbal pitch (rad, negative down)."""

    yaw_rad: float
    pitch_rad: float


@runtime_checkable
class Camera(Protocol):
    """A vehicle whose camera missiond can point."""

    async def aim_camera(self, pose: CameraPose) -> None:
        """Turn the camera towards ``pose`` (non-blocking: sets the target; the vehicle
        turns at its own rate limits)."""

    def camera_pose(self) -> CameraPose | None:
        """The pose the vehicle reports, or None before the first report."""


def aim_at(eye_m: Sequence[float], target_m: Sequence[float]) -> CameraPose:
    """The pose that looks from ``eye_m`` straight at ``target_m`` (pitch clamped to the
    gimbal's range; straight above or below, the yaw is 0)."""
    dx, dy, dz = (float(t) - float(e) for e, t in zip(eye_m, target_m, strict=True))
    horiz = math.hypot(dx, dy)
    yaw = math.atan2(dy, dx) if horiz > 1e-9 else 0.0
    pitch = math.atan2(dz, horiz)
    return CameraPose(yaw, min(PITCH_MAX_RAD, max(PITCH_MIN_RAD, pitch)))


def camera_axis(pose: CameraPose) -> tuple[float, float, float]:
    """Unit vector of the camera axis."""
    c = math.cos(pose.pitch_rad)
    return (c * math.cos(pose.yaw_rad), c * math.sin(pose.yaw_rad), math.sin(pose.pitch_rad))


def camera_error_deg(pose: CameraPose, eye_m: Sequence[float],
                     target_m: Sequence[float]) -> float:
    """Angle (degrees) between the camera axis and the direction from the eye to the
    target; 0 when the eye is at the target."""
    d = [float(t) - float(e) for e, t in zip(eye_m, target_m, strict=True)]
    n = math.sqrt(sum(v * v for v in d))
    if n < 1e-9:
        return 0.0
    a = camera_axis(pose)
    dot = sum(x * y for x, y in zip(a, d, strict=True))
    cross = (a[1] * d[2] - a[2] * d[1], a[2] * d[0] - a[0] * d[2], a[0] * d[1] - a[1] * d[0])
    # atan2 of |a x d| and a . d: accurate near 0 where acos of the cosine is not
    return math.degrees(math.atan2(math.sqrt(sum(c * c for c in cross)), dot))


def wrap_rad(a: float) -> float:
    """``a`` wrapped into (-pi, pi]."""
    w = math.remainder(a, 2.0 * math.pi)
    return math.pi if w == -math.pi else w


def yaw_rate_towards(current_rad: float, desired_rad: float, *, gain_per_s: float,
                     max_rate_rad_s: float) -> float:
    """A proportional yaw-rate command (rad/s) turning the short way round, saturated: how a
    vehicle that takes yaw rates (the Fotokite ground station) is pointed."""
    err = wrap_rad(desired_rad - current_rad)
    return max(-max_rate_rad_s, min(max_rate_rad_s, gain_per_s * err))


__all__ = ["PITCH_MAX_RAD", "PITCH_MIN_RAD", "Camera", "CameraPose", "aim_at", "camera_axis",
           "camera_error_deg", "wrap_rad", "yaw_rate_towards"]
