"""How missiond reads a MAVLink (PX4) vehicle with a reel: the tether-angle values, the frames
and PX4's flight modes, as values (no I/O); shared by the drivers (``hal.mavlink``,
``hal.mavsdk_backend``, through ``hal.mavlink_link``) and the simulated vehicle
(``hal.peers.mavlink_peer``).

Conventions (MAVLink has no tether-angle message; ``docs/drivers.md``):

* reel length: ``WINCH_STATUS.line_length`` (m; NaN = unknown), the total length paid out;
* tether angles: two ``NAMED_VALUE_FLOAT`` per sample with the same ``time_boot_ms``, in this
  order:

  - ``TETH_EL``: elevation of the free tether segment at its top contact point, rad,
    0 horizontal, +pi/2 straight up (the project's convention);
  - ``TETH_AZ``: its azimuth, rad in (-pi, pi], counter-clockwise from East seen from above
    (``atan2(dNorth, dEast)``: the project's ``atan2(dy, dx)`` with world x = East, y = North);

  a reading is published on each ``TETH_AZ`` whose ``TETH_EL`` came with the same time stamp;
* frames: the world (x, y, z up) is East-North-Up; local NED is
  ``(north, east, down) = (y - o_y, x - o_x, -(z - o_z))`` about the local origin ``o`` in world
  metres (default: the tether reel, where the vehicle's EKF origin is set);
* PX4 ``custom_mode`` is ``(main << 16) | (sub << 24)``.
"""

from __future__ import annotations

import math

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from hal.camera import CameraPose
from hal.types import TetherSetpoint
from planners.kinematics import cartesian_from_tether

M = mavlink
Point = tuple[float, float, float]

NAME_ELEVATION = "TETH_EL"
NAME_AZIMUTH = "TETH_AZ"

# SET_POSITION_TARGET_LOCAL_NED type_mask: fly to the position and yaw, ignore the velocity,
# acceleration and yaw rate fields
POSITION_YAW_TYPE_MASK = (
    M.POSITION_TARGET_TYPEMASK_VX_IGNORE | M.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | M.POSITION_TARGET_TYPEMASK_VZ_IGNORE | M.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | M.POSITION_TARGET_TYPEMASK_AY_IGNORE | M.POSITION_TARGET_TYPEMASK_AZ_IGNORE
    | M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
)
# the type_mask bits that would make a setpoint ignore its position
POSITION_IGNORED = (M.POSITION_TARGET_TYPEMASK_X_IGNORE | M.POSITION_TARGET_TYPEMASK_Y_IGNORE
                    | M.POSITION_TARGET_TYPEMASK_Z_IGNORE)

# ---------------------------------------------------------------- PX4 flight modes

PX4_MAIN_MANUAL = mavutil.PX4_CUSTOM_MAIN_MODE_MANUAL
PX4_MAIN_ALTCTL = mavutil.PX4_CUSTOM_MAIN_MODE_ALTCTL
PX4_MAIN_POSCTL = mavutil.PX4_CUSTOM_MAIN_MODE_POSCTL
PX4_MAIN_AUTO = mavutil.PX4_CUSTOM_MAIN_MODE_AUTO
PX4_MAIN_ACRO = mavutil.PX4_CUSTOM_MAIN_MODE_ACRO
PX4_MAIN_OFFBOARD = mavutil.PX4_CUSTOM_MAIN_MODE_OFFBOARD
PX4_MAIN_STABILIZED = mavutil.PX4_CUSTOM_MAIN_MODE_STABILIZED
PX4_AUTO_TAKEOFF = mavutil.PX4_CUSTOM_SUB_MODE_AUTO_TAKEOFF
PX4_AUTO_LOITER = mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LOITER
PX4_AUTO_MISSION = mavutil.PX4_CUSTOM_SUB_MODE_AUTO_MISSION
PX4_AUTO_RTL = mavutil.PX4_CUSTOM_SUB_MODE_AUTO_RTL
PX4_AUTO_LAND = mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LAND

_MAIN_NAMES = {PX4_MAIN_MANUAL: "MANUAL", PX4_MAIN_ALTCTL: "ALTCTL", PX4_MAIN_POSCTL: "POSCTL",
               PX4_MAIN_AUTO: "AUTO", PX4_MAIN_ACRO: "ACRO", PX4_MAIN_OFFBOARD: "OFFBOARD",
               PX4_MAIN_STABILIZED: "STABILIZED"}
_AUTO_NAMES = {PX4_AUTO_TAKEOFF: "TAKEOFF", PX4_AUTO_LOITER: "LOITER",
               PX4_AUTO_MISSION: "MISSION", PX4_AUTO_RTL: "RTL", PX4_AUTO_LAND: "LAND"}


def px4_custom_mode(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


def px4_mode_parts(custom_mode: int) -> tuple[int, int]:
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def px4_mode_name(custom_mode: int) -> str:
    main, sub = px4_mode_parts(custom_mode)
    name = _MAIN_NAMES.get(main, f"main{main}")
    if main == PX4_MAIN_AUTO:
        name += "_" + _AUTO_NAMES.get(sub, f"sub{sub}")
    return name


OFFBOARD = px4_custom_mode(PX4_MAIN_OFFBOARD)
AUTO_LOITER = px4_custom_mode(PX4_MAIN_AUTO, PX4_AUTO_LOITER)
AUTO_TAKEOFF = px4_custom_mode(PX4_MAIN_AUTO, PX4_AUTO_TAKEOFF)
AUTO_LAND = px4_custom_mode(PX4_MAIN_AUTO, PX4_AUTO_LAND)
POSCTL = px4_custom_mode(PX4_MAIN_POSCTL)


def set_mode_params(custom_mode: int) -> tuple[float, float, float]:
    """``MAV_CMD_DO_SET_MODE``'s parameters 1-3 for a PX4 ``custom_mode``."""
    main, sub = px4_mode_parts(custom_mode)
    return (float(M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(main), float(sub))


# ---------------------------------------------------------------- frames


def ned_from_world(p_m: Point, origin_m: Point) -> Point:
    """World ENU metres -> local NED metres about ``origin_m``."""
    return (p_m[1] - origin_m[1], p_m[0] - origin_m[0], -(p_m[2] - origin_m[2]))


def world_from_ned(ned_m: Point, origin_m: Point) -> Point:
    """Local NED metres about ``origin_m`` -> world ENU metres."""
    return (origin_m[0] + ned_m[1], origin_m[1] + ned_m[0], origin_m[2] - ned_m[2])


def yaw_deg_from_azimuth(azimuth_rad: float) -> float:
    """NED yaw (clockwise from North, degrees) facing along a project azimuth (CCW from East)."""
    return math.degrees(math.remainder(math.pi / 2 - azimuth_rad, 2 * math.pi))


def position_from_setpoint(setpoint: TetherSetpoint, tether_origin_m: Point) -> Point:
    """The world position a tether setpoint names: about the top of its contact stack (the reel
    when the stack is empty)."""
    top = setpoint.contact_points[-1] if setpoint.contact_points else tether_origin_m
    p = cartesian_from_tether(
        setpoint.tether_length_m, setpoint.elevation_rad, setpoint.azimuth_rad, top,
        setpoint.static_tether_length_m,
    )
    return (float(p[0]), float(p[1]), float(p[2]))


# ---------------------------------------------------------------- the gimbal (camera)

# MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW (gimbal protocol v2; PX4 and ArduPilot 4.3+): angles in
# degrees, yaw locked in the earth frame (clockwise from North), so the camera keeps looking
# where it was told while the airframe turns along the tether
GIMBAL_EARTH_FLAGS = M.GIMBAL_MANAGER_FLAGS_YAW_LOCK | M.GIMBAL_MANAGER_FLAGS_YAW_IN_EARTH_FRAME
_DEVICE_EARTH_FLAGS = M.GIMBAL_DEVICE_FLAGS_YAW_LOCK | M.GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME


def gimbal_pitchyaw_params(pose: CameraPose) -> tuple[float, ...]:
    """The 7 params of ``MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW`` for ``pose``: pitch (deg,
    positive up), yaw (deg, NED, earth frame), no rates (NaN), the earth-frame flags, the
    primary gimbal (device id 0)."""
    return (math.degrees(pose.pitch_rad), yaw_deg_from_azimuth(pose.yaw_rad), math.nan,
            math.nan, float(GIMBAL_EARTH_FLAGS), 0.0, 0.0)


def pose_from_pitchyaw_params(pitch_deg: float, yaw_deg: float) -> CameraPose:
    """The inverse of ``gimbal_pitchyaw_params`` (what the simulated autopilot reads)."""
    return CameraPose(math.remainder(math.pi / 2 - math.radians(yaw_deg), 2 * math.pi),
                      math.radians(pitch_deg))


def gimbal_quaternion(pose: CameraPose) -> tuple[float, float, float, float]:
    """The earth-frame NED quaternion (w, x, y, z) of ``GIMBAL_DEVICE_ATTITUDE_STATUS`` for
    ``pose``: yaw about down (clockwise from North), then pitch about the turned right axis
    (positive up, as in FRD)."""
    yaw = math.radians(yaw_deg_from_azimuth(pose.yaw_rad))
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    cp, sp = math.cos(pose.pitch_rad / 2), math.sin(pose.pitch_rad / 2)
    return (cy * cp, -sy * sp, cy * sp, sy * cp)


def pose_from_gimbal_status(q: tuple[float, ...] | list[float], flags: int,
                            delta_yaw_rad: float = math.nan) -> CameraPose | None:
    """The camera pose a ``GIMBAL_DEVICE_ATTITUDE_STATUS`` reports: its quaternion in the
    earth frame (yaw-lock flags), or in the vehicle frame turned by ``delta_yaw`` (the
    vehicle's heading, when the gimbal gives it); None when neither says where North is."""
    w, x, y, z = (float(v) for v in q)
    if not all(math.isfinite(v) for v in (w, x, y, z)):
        return None
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    if not flags & _DEVICE_EARTH_FLAGS:
        if not math.isfinite(delta_yaw_rad):
            return None
        yaw += delta_yaw_rad
    return CameraPose(math.remainder(math.pi / 2 - yaw, 2 * math.pi), pitch)


# ---------------------------------------------------------------- names for messages


def result_name(result: int) -> str:
    entry = M.enums["MAV_RESULT"].get(result)
    return entry.name if entry is not None else f"MAV_RESULT {result}"


def command_name(command: int) -> str:
    entry = M.enums["MAV_CMD"].get(command)
    return entry.name if entry is not None else f"MAV_CMD {command}"
