"""The camera law and the simulated camera: pointing from the UAV at the target, measured
with rotation matrices built independently of ``hal.camera``, and the rate limits a real
gimbal and airframe have."""

from __future__ import annotations

import asyncio
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hal.camera import (
    PITCH_MAX_RAD,
    PITCH_MIN_RAD,
    Camera,
    CameraPose,
    aim_at,
    camera_error_deg,
    yaw_rate_towards,
)
from hal.sim.camera import PITCH_RATE_MAX_RAD_S, YAW_RATE_MAX_RAD_S, SimCamera
from hal.sim.vehicle import SimVehicle
from planners.grid import Box, grid_from_boxes

coord = st.floats(-10.0, 10.0)
points = st.tuples(coord, coord, coord)


def axis_by_rotation(pose: CameraPose) -> np.ndarray:
    """+x turned up by the pitch (about -y), then about z by the yaw."""
    y, p = pose.yaw_rad, pose.pitch_rad
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    ry = np.array([[math.cos(p), 0, -math.sin(p)], [0, 1, 0], [math.sin(p), 0, math.cos(p)]])
    return np.asarray(rz @ ry @ np.array([1.0, 0.0, 0.0]))


def angle_deg(u: np.ndarray, v: np.ndarray) -> float:
    return math.degrees(math.atan2(float(np.linalg.norm(np.cross(u, v))), float(np.dot(u, v))))


@given(eye=points, target=points)
def test_aiming_at_the_target_points_the_axis_at_it_within_the_gimbal_range(
    eye: tuple[float, float, float], target: tuple[float, float, float],
) -> None:
    d = np.subtract(target, eye)
    if np.linalg.norm(d) < 1e-3:
        return
    pose = aim_at(eye, target)
    assert PITCH_MIN_RAD <= pose.pitch_rad <= PITCH_MAX_RAD
    true_pitch = math.atan2(d[2], math.hypot(d[0], d[1]))
    expected = angle_deg(axis_by_rotation(pose), d)
    assert camera_error_deg(pose, eye, target) == pytest.approx(expected, abs=1e-6)
    if PITCH_MIN_RAD <= true_pitch <= PITCH_MAX_RAD:
        assert expected < 1e-4
    else:  # above the gimbal's reach: off by the pitch it cannot make
        assert expected == pytest.approx(math.degrees(true_pitch - PITCH_MAX_RAD), abs=1e-4)


@given(pose=st.builds(CameraPose, st.floats(-math.pi, math.pi), st.floats(-1.5, 0.5)),
       eye=points, target=points)
def test_camera_error_is_the_angle_between_axis_and_target(
    pose: CameraPose, eye: tuple[float, float, float], target: tuple[float, float, float],
) -> None:
    d = np.subtract(target, eye)
    if np.linalg.norm(d) < 1e-3:
        return
    assert camera_error_deg(pose, eye, target) == pytest.approx(
        angle_deg(axis_by_rotation(pose), d), abs=1e-6)


def test_the_simulated_camera_turns_at_its_rate_limits_the_short_way_round() -> None:
    cam = SimCamera(yaw_rad=math.radians(170.0), pitch_rad=0.0)
    cam.aim(CameraPose(math.radians(-170.0), -math.pi / 2))
    dt = 0.01
    yaws, pitches = [cam.yaw_rad], [cam.pitch_rad]
    for _ in range(300):
        cam.step(dt)
        yaws.append(cam.yaw_rad)
        pitches.append(cam.pitch_rad)
    turns = [math.remainder(b - a, 2 * math.pi) for a, b in zip(yaws, yaws[1:], strict=False)]
    assert all(t >= 0.0 for t in turns)  # through 180, not back through 0
    assert max(turns) <= YAW_RATE_MAX_RAD_S * dt + 1e-12
    assert max(abs(b - a) for a, b in zip(pitches, pitches[1:], strict=False)) <= (
        PITCH_RATE_MAX_RAD_S * dt + 1e-12)
    # 20 degrees of yaw take 0.22 s at 90 deg/s; 90 degrees of pitch 1.5 s at 60 deg/s
    assert math.degrees(math.remainder(yaws[23] - math.radians(-170.0), 2 * math.pi)) == (
        pytest.approx(0.0, abs=1e-9))
    assert abs(pitches[140] + math.pi / 2) > 0.01 and pitches[160] == pytest.approx(-math.pi / 2)


def test_a_yaw_rate_command_turns_the_short_way_and_saturates() -> None:
    assert yaw_rate_towards(math.radians(170), math.radians(-170), gain_per_s=2.0,
                            max_rate_rad_s=1.0) == pytest.approx(2.0 * math.radians(20))
    assert yaw_rate_towards(0.0, 3.0, gain_per_s=2.0, max_rate_rad_s=1.0) == 1.0
    cam = SimCamera()
    cam.command_yaw_rate(10.0)  # beyond the airframe's rate
    cam.step(0.1)
    assert cam.yaw_rad == pytest.approx(YAW_RATE_MAX_RAD_S * 0.1)


def test_the_simulated_vehicle_is_a_camera_that_turns_as_its_world_steps() -> None:
    grid = grid_from_boxes(bounds_min_m=[0, 0, 0], bounds_max_m=[3, 3, 3],
                           resolution_m=[0.25] * 3, boxes=[Box((1, 1, 0), (2, 2, 1))])

    async def run() -> tuple[CameraPose | None, CameraPose | None]:
        v = SimVehicle(grid=grid, realtime=False)
        assert isinstance(v, Camera)
        await v.connect(timeout_s=1.0)
        await v.aim_camera(CameraPose(1.0, -0.5))
        before = v.camera_pose()
        for _ in range(10):
            await v.advance(0.1)
        after = v.camera_pose()
        await v.close()
        return before, after

    before, after = asyncio.run(run())
    assert before is not None and after is not None
    assert before.yaw_rad == pytest.approx(0.0, abs=1e-6)  # nothing turned without time
    assert after.yaw_rad == pytest.approx(1.0) and after.pitch_rad == pytest.approx(-0.5)


def test_cmd_view_takes_a_point_or_robot_then_key_values() -> None:
    from missiond.commands.cmd import build_payload
    from planners.errors import InputError

    assert build_payload("view", ["robot", "standoff_m=2"]) == {"target": "robot",
                                                                 "standoff_m": 2}
    assert build_payload("view", ["1", "2.5", "0.8", "max_contacts=0"]) == {
        "target": [1.0, 2.5, 0.8], "max_contacts": 0}
    with pytest.raises(InputError, match="expected 'robot' or X Y Z"):
        build_payload("view", ["a", "b", "c"])


@given(yaw=st.floats(-math.pi + 1e-6, math.pi), pitch=st.floats(-1.5, 1.5))
def test_the_ground_stations_quaternions_carry_yaw_and_pitch_both_ways(
    yaw: float, pitch: float,
) -> None:
    from hal import fotokite_protocol as fp

    assert fp.attitude_yaw_rad(fp.yaw_attitude(yaw)) == pytest.approx(yaw, abs=1e-9)
    g = fp.pitch_gimbal(pitch)
    assert fp.gimbal_pitch_rad(g) == pytest.approx(pitch, abs=1e-9)
    # the quaternion turns +x the way the pose says (rotation matrix of (qw, 0, qy, 0))
    qw, qy = g.qw, g.qy
    x_turned = np.array([1 - 2 * qy * qy, 0.0, -2 * qw * qy])
    assert x_turned == pytest.approx(axis_by_rotation(CameraPose(0.0, pitch)), abs=1e-9)
