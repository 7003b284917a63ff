"""The MAVLink drivers' conventions and faults against the simulated PX4 vehicle: frames,
setpoints through the contact stack, the heartbeat watchdog, a vehicle that is not there, and
the vehicle's STATUSTEXT as the reason of a refusal."""

from __future__ import annotations

import asyncio
import math
import socket
import time
from collections.abc import Iterator

import pytest
from hypothesis import given
from hypothesis import strategies as st

from hal.errors import LinkLost, VehicleRejected, VehicleTimeout
from hal.mavlink import MavlinkVehicle
from hal.mavlink_conventions import (
    ned_from_world,
    position_from_setpoint,
    px4_custom_mode,
    px4_mode_name,
    world_from_ned,
    yaw_deg_from_azimuth,
)
from hal.mavlink_link import MavlinkLink, MavlinkSettings, parse_udp_url, settings_from_mapping
from hal.peers.mavlink_peer import MavlinkPeer, MavlinkPeerConfig
from hal.peers.model import FlightModel
from hal.sim.scenes import LAB_STUDIO_REEL_M
from hal.types import Health, TetherSetpoint
from planners.kinematics import tether_from_cartesian
from tests.hal.drivers import run, until

HEARTBEAT_TIMEOUT_S = 1.0
MARGIN_S = 0.4
coord = st.floats(-100.0, 100.0)


@pytest.fixture
def peer() -> Iterator[MavlinkPeer]:
    p = MavlinkPeer(FlightModel.create(None, tether_origin_m=LAB_STUDIO_REEL_M),
                    MavlinkPeerConfig(heartbeat_rate_hz=4.0, time_scale=2.0))
    p.listen()
    p.start()
    try:
        yield p
    finally:
        p.stop()


def settings() -> MavlinkSettings:
    return MavlinkSettings(tether_origin_m=LAB_STUDIO_REEL_M,
                           heartbeat_timeout_s=HEARTBEAT_TIMEOUT_S)


# ---------------------------------------------------------------- pure conventions


@given(coord, coord, coord)
def test_world_enu_and_local_ned_round_trip(x: float, y: float, z: float) -> None:
    origin = (1.0, -2.0, 0.5)
    ned = ned_from_world((x, y, z), origin)
    assert ned == pytest.approx((y + 2.0, x - 1.0, -(z - 0.5)))
    assert world_from_ned(ned, origin) == pytest.approx((x, y, z))


def test_yaw_faces_along_the_azimuth() -> None:
    assert yaw_deg_from_azimuth(0.0) == pytest.approx(90.0)         # East
    assert yaw_deg_from_azimuth(math.pi / 2) == pytest.approx(0.0)  # North
    assert px4_mode_name(px4_custom_mode(4, 3)) == "AUTO_LOITER"
    assert px4_custom_mode(6) == 6 << 16


def test_a_setpoint_is_placed_about_the_top_of_its_contact_stack() -> None:
    reel, cp = (0.0, 0.0, 0.0), (2.0, 0.0, 0.0)
    sp = TetherSetpoint(3.0, 0.0, math.pi / 2, static_tether_length_m=2.0,
                        contact_points=(reel, cp))
    assert position_from_setpoint(sp, reel) == pytest.approx((2.0, 1.0, 0.0))
    p = (1.0, 1.0, 1.0)
    length, el, az = tether_from_cartesian(p, reel, 0.0)
    straight = TetherSetpoint(float(length), float(el), float(az))
    assert position_from_setpoint(straight, reel) == pytest.approx(p)


def test_urls_and_settings_are_checked() -> None:
    assert parse_udp_url("udpout://127.0.0.1:14540").port == 14540
    assert parse_udp_url("udpin://0.0.0.0:14550").mode == "udpin"
    with pytest.raises(ValueError, match="expected udpout://host:port"):
        parse_udp_url("udp://:14540")
    s = settings_from_mapping({"tether_origin_m": [1, 2, 3], "heartbeat_timeout_s": 2})
    assert s.origin_m == (1.0, 2.0, 3.0)
    with pytest.raises(ValueError, match="unknown mavlink setting"):
        settings_from_mapping({"heartbeat": 1})
    with pytest.raises(ValueError, match=r"tether_origin_m: expected \[x, y, z\]"):
        settings_from_mapping({"tether_origin_m": [1, 2]})
    with pytest.raises(ValueError, match="heartbeat_timeout_s: expected a number"):
        settings_from_mapping({"heartbeat_timeout_s": "3 s"})
    assert settings_from_mapping({"command_retries": 5}).command_retries == 5


def test_the_reel_length_is_a_setting_unknown_by_default_and_positive_when_given() -> None:
    from hal.mavsdk_backend import MavsdkVehicle

    url = "udpout://127.0.0.1:9"
    assert MavlinkVehicle(url).reel_length_m() == math.inf
    assert MavsdkVehicle(url).reel_length_m() == math.inf
    s = settings_from_mapping({"reel_length_m": 12})
    assert s.reel_length_m == 12.0 and isinstance(s.reel_length_m, float)
    assert MavlinkVehicle(url, s).reel_length_m() == 12.0
    assert MavsdkVehicle(url, s).reel_length_m() == 12.0
    for bad in (0, -1.5, "12 m", math.nan, False):
        with pytest.raises(ValueError, match="mavlink setting reel_length_m: expected a number"):
            settings_from_mapping({"reel_length_m": bad})


# ---------------------------------------------------------------- against the peer


def test_no_vehicle_on_the_port_times_out_naming_it() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        v = MavlinkVehicle(f"udpout://127.0.0.1:{s.getsockname()[1]}", settings())

        async def main() -> float:
            t0 = time.monotonic()
            with pytest.raises(VehicleTimeout, match="no HEARTBEAT from an autopilot on udpout"):
                await v.connect(timeout_s=1.0)
            return time.monotonic() - t0

        assert run(v, main()) < 1.5


def test_a_stopped_heartbeat_is_link_loss_within_the_timeout_and_heals(
    peer: MavlinkPeer,
) -> None:
    v = MavlinkVehicle(peer.url, settings())

    def lost() -> bool:
        r = v.latest()
        return r is not None and bool(r.health & Health.LINK_LOST)

    async def main() -> float:
        await v.connect(timeout_s=5.0)
        peer.stop_heartbeat()
        detected_s = await until(lost, HEARTBEAT_TIMEOUT_S + 2.0, "LINK_LOST")
        with pytest.raises(LinkLost, match="no HEARTBEAT"):
            await v.take_off(timeout_s=1.0)
        peer.stop_heartbeat(False)
        await until(lambda: not lost(), 2.0, "link back")
        return detected_s

    assert run(v, main()) <= HEARTBEAT_TIMEOUT_S + MARGIN_S


def test_a_refusal_carries_the_vehicles_statustext(peer: MavlinkPeer) -> None:
    v = MavlinkVehicle(peer.url, settings())

    async def main() -> None:
        await v.connect(timeout_s=5.0)
        peer.refuse_arming("Preflight Fail: tether tension low")
        with pytest.raises(VehicleRejected) as err:
            await v.take_off(timeout_s=5.0)
        assert err.value.reason == "Preflight Fail: tether tension low"
        assert "MAV_CMD_COMPONENT_ARM_DISARM with MAV_RESULT_DENIED" in str(err.value)

    run(v, main())


def test_offboard_setpoints_stop_and_the_vehicle_holds(peer: MavlinkPeer) -> None:
    """PX4's COM_OF_LOSS_T: setpoints that stop for a second leave OFFBOARD for Hold."""
    v = MavlinkVehicle(peer.url, settings())

    async def main() -> None:
        await v.connect(timeout_s=5.0)
        await v.take_off(timeout_s=15.0)
        await v.command(TetherSetpoint(1.0, 0.8, 0.7, contact_points=(LAB_STUDIO_REEL_M,)))
        assert v.link.custom_mode() == px4_custom_mode(6)
        v._stop_stream()  # the companion dies without a word
        await until(lambda: v.link.custom_mode() == px4_custom_mode(4, 3), 3.0, "Hold")

    run(v, main())


def test_udpin_binds_and_answers_the_vehicle_that_sends_to_it() -> None:
    """As a GCS listens for PX4 SITL: the vehicle sends first, we answer its address."""
    from pymavlink.dialects.v20 import common as mavlink

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    link = MavlinkLink(f"udpin://127.0.0.1:{port}", settings())
    vehicle_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle_sock.bind(("127.0.0.1", 0))
    vehicle_sock.settimeout(3.0)

    class Out:
        def write(self, buf: bytes) -> None:
            vehicle_sock.sendto(buf, ("127.0.0.1", port))

    mav = mavlink.MAVLink(Out(), 1, 1)

    async def main() -> None:
        await link.open()
        mav.heartbeat_send(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4,
                           mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 3 << 16,
                           mavlink.MAV_STATE_STANDBY)
        await link.wait_heartbeat(2.0)
        assert link.target_system == 1 and link.custom_mode() == 3 << 16
        # our own 1 Hz heartbeat now goes to the vehicle's address
        data = await asyncio.get_running_loop().run_in_executor(None, vehicle_sock.recv, 280)
        msgs = mavlink.MAVLink(None).parse_buffer(data) or []
        assert [m.get_type() for m in msgs] == ["HEARTBEAT"]
        assert msgs[0].get_srcSystem() == 245

    try:
        run(link, main())
    finally:
        vehicle_sock.close()


@given(st.lists(st.binary(min_size=1, max_size=300), min_size=1, max_size=20))
def test_garbage_datagrams_are_counted_never_fatal_and_good_messages_still_parse(
    noise: list[bytes],
) -> None:
    from pymavlink.dialects.v20 import common as mavlink

    out: list[bytes] = []

    class Buf:
        def write(self, b: bytes) -> None:
            out.append(bytes(b))

    mav = mavlink.MAVLink(Buf(), 1, 1)
    link = MavlinkLink("udpout://127.0.0.1:9", settings())

    async def main() -> None:
        for junk in noise:
            link._datagram(junk, ("127.0.0.1", 9))
            mav.heartbeat_send(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0, 0)
            link._datagram(out[-1], ("127.0.0.1", 9))

    asyncio.run(main())
    # each datagram is parsed on its own (a partial frame left by junk is dropped), so every
    # heartbeat parses whatever junk came before it (junk may add BAD_DATA messages too)
    assert link.heartbeat is not None
    assert link.stats["messages"] >= len(noise), (link.stats, len(noise))


@given(st.floats(-math.pi + 1e-6, math.pi), st.floats(-1.5, 0.5))
def test_the_gimbal_command_and_status_carry_the_pose_in_ned_degrees(
    yaw: float, pitch: float,
) -> None:
    from hal.camera import CameraPose, camera_axis
    from hal.mavlink_conventions import (
        GIMBAL_EARTH_FLAGS,
        gimbal_pitchyaw_params,
        gimbal_quaternion,
        pose_from_gimbal_status,
        pose_from_pitchyaw_params,
    )

    pose = CameraPose(yaw, pitch)
    p = gimbal_pitchyaw_params(pose)
    assert p[0] == pytest.approx(math.degrees(pitch))
    assert p[1] == pytest.approx(yaw_deg_from_azimuth(yaw)) and int(p[4]) == GIMBAL_EARTH_FLAGS
    back = pose_from_pitchyaw_params(p[0], p[1])
    assert math.remainder(back.yaw_rad - yaw, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
    assert back.pitch_rad == pytest.approx(pitch)
    # the quaternion turns NED's forward axis onto the camera axis (in NED)
    w, x, y, z = gimbal_quaternion(pose)
    fwd = (1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y))
    e, n, u = camera_axis(pose)
    assert fwd == pytest.approx((n, e, -u), abs=1e-9)
    seen = pose_from_gimbal_status([w, x, y, z], M_EARTH)
    assert seen is not None and seen.pitch_rad == pytest.approx(pitch, abs=1e-9)
    assert math.remainder(seen.yaw_rad - yaw, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
    # in the vehicle frame without the vehicle's heading: North is unknown
    assert pose_from_gimbal_status([w, x, y, z], 0) is None


M_EARTH = 64  # GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME


def test_the_gimbal_turns_to_an_aim_and_reports_it(peer: MavlinkPeer) -> None:
    from hal.camera import CameraPose, wrap_rad
    from hal.mavlink_conventions import M

    v = MavlinkVehicle(peer.url, settings())
    aim = CameraPose(-2.0, -0.7)

    async def main() -> CameraPose | None:
        await v.connect(timeout_s=5.0)
        await v.take_off(timeout_s=15.0)
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        while True:  # the daemon aims every control tick; the driver thins it out
            await v.aim_camera(aim)
            seen = v.camera_pose()
            if seen is not None and abs(wrap_rad(seen.yaw_rad - aim.yaw_rad)) < 0.02 and abs(
                    seen.pitch_rad - aim.pitch_rad) < 0.02:
                return seen
            assert loop.time() - t0 < 5.0, (seen, peer.camera.pose)
            await asyncio.sleep(0.02)

    run(v, main())
    truth = peer.camera.pose
    assert abs(wrap_rad(truth.yaw_rad - aim.yaw_rad)) < 0.03
    sent = [r for c, r in peer.commands if c == M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW]
    assert sent and all(r == M.MAV_RESULT_ACCEPTED for r in sent)
    assert len(sent) <= 3, len(sent)  # one aim, not one per call: at most a refresh or two
