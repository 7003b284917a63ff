"""The Fotokite driver against the simulated ground station: the start-up bytes, calibration,
clamps, health bits, and the serial faults (silence, garbage, a line cut in half), each
detected within the stated time and none fatal."""

from __future__ import annotations

import asyncio
import contextlib
import math
import socket
import time
from collections.abc import Iterator
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hal import fotokite_protocol as fp
from hal.errors import LinkLost, VehicleTimeout
from hal.fotokite import FotokiteSettings, FotokiteVehicle, parse_url, settings_from_mapping
from hal.peers.fotokite_peer import FotokitePeer, PeerConfig
from hal.peers.model import FlightModel
from hal.sim.scenes import LAB_STUDIO_REEL_M
from hal.types import Health, TetherRates, TetherReading
from tests.hal.drivers import run, until

TIMEOUT_S = 0.5
MARGIN_S = 0.4


@pytest.fixture
def peer() -> Iterator[FotokitePeer]:
    p = FotokitePeer(FlightModel.create(None, tether_origin_m=LAB_STUDIO_REEL_M),
                     PeerConfig(time_scale=2.0))
    p.listen_tcp()
    p.start()
    try:
        yield p
    finally:
        p.stop()


def vehicle(peer: FotokitePeer, **kw: Any) -> FotokiteVehicle:
    return FotokiteVehicle(peer.url, FotokiteSettings(**{"telemetry_timeout_s": TIMEOUT_S, **kw}))


@contextlib.contextmanager
def ground_station_socket() -> Iterator[tuple[socket.socket, FotokiteVehicle]]:
    """A listening TCP socket standing in for the ground station (the test decides whether it
    accepts, answers or hangs up) and a vehicle pointed at it."""
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen(1)
        yield server, FotokiteVehicle(f"tcp://127.0.0.1:{server.getsockname()[1]}")


def lost(v: FotokiteVehicle) -> bool:
    r = v.latest()
    return r is not None and bool(r.health & Health.LINK_LOST)


# ---------------------------------------------------------------- pure parts


def test_urls_name_tcp_serial_and_bare_device_paths() -> None:
    assert parse_url("tcp://127.0.0.1:5050").port == 5050
    ep = parse_url("serial:///dev/ttyUSB0?baud=57600")
    assert (ep.kind, ep.target, ep.baud) == ("serial", "/dev/ttyUSB0", 57600)
    assert parse_url("/dev/pts/4").baud == 115200
    with pytest.raises(ValueError, match="expected tcp://host:port"):
        parse_url("udp://x:1")


def test_settings_come_from_a_flat_mapping_and_unknown_names_are_refused() -> None:
    s = settings_from_mapping({"m_per_tick": 0.00406, "reel_offset_m": 0.2,
                               "telemetry_timeout_s": 0.8})
    assert s.calibration.m_per_tick == 0.00406 and s.telemetry_timeout_s == 0.8
    with pytest.raises(ValueError, match="unknown fotokite setting"):
        settings_from_mapping({"m_per_tik": 1})
    with pytest.raises(ValueError, match="telemetry_timeout_s: expected a number, got 'soon'"):
        settings_from_mapping({"telemetry_timeout_s": "soon"})
    with pytest.raises(ValueError, match="max_length_step_counts: expected an integer"):
        settings_from_mapping({"max_length_step_counts": 2.5})
    assert settings_from_mapping({"max_length_step_counts": 3}).max_length_step_counts == 3
    assert settings_from_mapping({}).time_scale == 1.0  # a real ground station's pace
    assert FotokiteVehicle("tcp://127.0.0.1:1", settings_from_mapping(
        {"time_scale": 4})).time_scale == 4.0
    with pytest.raises(ValueError, match="time_scale: expected a number > 0, got 0"):
        settings_from_mapping({"time_scale": 0})


def test_the_reel_length_is_a_setting_unknown_by_default_and_positive_when_given() -> None:
    assert FotokiteVehicle("tcp://127.0.0.1:1").reel_length_m() == math.inf
    s = settings_from_mapping({"reel_length_m": 7.5})
    assert FotokiteVehicle("tcp://127.0.0.1:1", s).reel_length_m() == 7.5
    for bad, words in ((0, "expected a number > 0, got 0"),
                       (-2.0, "expected a number > 0, got -2.0"),
                       ("long", "expected a number, got 'long'"),
                       (math.inf, "expected a number, got inf"), (True, "expected a number")):
        with pytest.raises(ValueError) as err:
            settings_from_mapping({"reel_length_m": bad})
        assert str(err.value).startswith(f"fotokite setting reel_length_m: {words}"), err.value


def test_calibration_is_the_labs_ticks_gravity_elevation_and_phi_lab_azimuth() -> None:
    cal = fp.Calibration(m_per_tick=0.00285, reel_offset_m=0.2)
    assert cal.length_m(100) == pytest.approx(0.485)
    assert cal.elevation_rad(math.pi / 2) == 0.0           # horizontal
    assert cal.elevation_rad(0.0) == pytest.approx(math.pi / 2)  # hanging "up" the gravity axis
    assert cal.azimuth_rad(0.0) == pytest.approx(math.pi / 2)    # phi_lab = azimuth - pi/2


@given(st.floats(-1e4, 1e4), st.floats(-3.0, 3.0), st.floats(-3.1, 3.1),
       st.sampled_from([1.0, -1.0]))
def test_calibration_round_trips(counts: float, el: float, az: float, sign: float) -> None:
    cal = fp.Calibration(reel_offset_m=0.3, azimuth_offset_rad=0.4, azimuth_sign=sign)
    assert cal.counts(cal.length_m(counts)) == pytest.approx(counts, abs=1e-6)
    assert cal.elevation_rad(cal.raw_elevation_rad(el)) == pytest.approx(el)
    assert math.remainder(cal.azimuth_rad(cal.raw_azimuth_rad(az)) - az, 2 * math.pi) == (
        pytest.approx(0.0, abs=1e-9)
    )


# ---------------------------------------------------------------- against the peer


def test_the_start_up_sequence_reaches_the_ground_station_in_order(peer: FotokitePeer) -> None:
    v = vehicle(peer)

    async def main() -> None:
        await v.connect(timeout_s=5.0)
        await asyncio.sleep(0.3)

    run(v, main())
    # the shell prompt glued onto the first line and the !Param echoes are no noise
    assert v.telemetry.stats["malformed"] == 0 and v.telemetry.stats["pos"] >= 2
    assert peer.received[: len(fp.startup_sequence())] == fp.startup_sequence()
    # close() ends remote control
    assert peer.wait_until(lambda: peer.received[-1] == fp.Command("stop"), 2.0)
    assert peer.malformed_commands == 0


def test_a_ground_station_that_never_answers_times_out_naming_the_port() -> None:
    with ground_station_socket() as (server, v):

        async def main() -> float:
            t0 = time.monotonic()
            with pytest.raises(VehicleTimeout, match="remote-control mode") as err:
                await v.connect(timeout_s=1.0)
            assert "no !Pos telemetry from 127.0.0.1:" in str(err.value)
            return time.monotonic() - t0

        assert run(v, main()) < 1.5


def test_rate_commands_are_clamped_to_the_labs_limits(peer: FotokitePeer) -> None:
    v = vehicle(peer, max_length_step_counts=10)

    async def main() -> None:
        await v.connect(timeout_s=5.0)
        await v.take_off(timeout_s=15.0)
        await v.command_rates(TetherRates(50.0, 3.0, -3.0))
        await v.yaw_rate(-9.0)
        await v.gimbal_rates(1.0, -0.1)

    run(v, main())
    for clamped in (fp.pos(0.25, -0.2, 10), fp.yaw(-0.4), fp.Command("Gimbal", (0.3, -0.1))):
        assert peer.wait_until(lambda c=clamped: c in peer.received, 2.0), peer.received[-5:]


@pytest.mark.parametrize("told", [2.0, 1.0])
def test_a_reel_rate_pays_out_per_second_of_the_stations_world_at_its_time_scale(
    peer: FotokitePeer, told: float,
) -> None:
    """The peer's world runs 2x the wall clock; a reel rate is per second of that world.
    Told the station's ``time_scale``, 0.15 m/s for 1 s of wall time (2 s of the station's)
    pays out 0.3 m; not told, the steps are half as long and it pays out half that."""
    v = vehicle(peer, time_scale=told)
    grown: list[float] = []

    async def main() -> None:
        await v.connect(timeout_s=5.0)
        await v.take_off(timeout_s=15.0)
        loop = asyncio.get_running_loop()
        await v.command_rates(TetherRates(0.0, 0.0, 0.0))
        await asyncio.sleep(0.3)
        r0 = v.latest()
        assert r0 is not None
        await v.command_rates(TetherRates(0.0, 0.0, 0.0))  # the steps count from here
        t0 = loop.time()
        while loop.time() - t0 < 1.0:
            await v.command_rates(TetherRates(0.15, 0.0, 0.0))
            await asyncio.sleep(0.05)  # the daemon's 20 Hz control rate
        for _ in range(6):  # the peer's reel reaches its target
            await v.command_rates(TetherRates(0.0, 0.0, 0.0))
            await asyncio.sleep(0.05)
        r1 = v.latest()
        assert r1 is not None
        grown.append(r1.tether_length_m - r0.tether_length_m)

    run(v, main())
    want = 0.15 * 2.0 * told / 2.0
    assert abs(grown[0] - want) < 0.25 * want, (grown, want)


def test_flag_bits_surface_as_health(peer: FotokitePeer) -> None:
    v = vehicle(peer)

    async def main() -> TetherReading:
        await v.connect(timeout_s=5.0)
        peer.set_flags(fp.FlightFlag.LOW_BATT | fp.FlightFlag.NO_TETHER_DETECTED)
        await until(lambda: v.latest() is not None and v.latest().health != Health.OK,  # type: ignore[union-attr]
                    2.0, "flag health")
        r = v.latest()
        assert r is not None
        return r

    r = run(v, main())
    assert r.health & Health.LOW_BATTERY and r.health & Health.NO_TETHER


def test_a_silent_ground_station_is_link_loss_within_the_telemetry_timeout(
    peer: FotokitePeer,
) -> None:
    v = vehicle(peer)

    async def main() -> float:
        await v.connect(timeout_s=5.0)
        peer.set_silent(True)
        detected_s = await until(lambda: lost(v), TIMEOUT_S + 2.0, "LINK_LOST")
        with pytest.raises(LinkLost, match="no !Pos telemetry"):
            await v.take_off(timeout_s=1.0)
        peer.set_silent(False)
        await until(lambda: not lost(v), 2.0, "link back")
        return detected_s

    assert run(v, main()) <= TIMEOUT_S + MARGIN_S


def test_garbage_on_the_line_is_counted_and_skipped_never_fatal(peer: FotokitePeer) -> None:
    v = vehicle(peer)
    noise = [b"\x00\xff\xfe garbage\r\n", b"!Pos 1.0,abc,2\r\n", b"!GSStatus 10,1\r\n",
             b"x" * 600, b"\r\n", b"!Unknown 1,2\r\n", b"nsh> \r\n", bytes(range(256))]

    async def main() -> None:
        await v.connect(timeout_s=5.0)
        before = v.telemetry.stats["pos"]
        for chunk in noise:
            peer.inject(chunk)
        await asyncio.sleep(1.0)
        assert v.telemetry.stats["malformed"] >= 5
        assert v.telemetry.stats["text"] >= 1
        assert v.telemetry.stats["pos"] >= before + 5   # telemetry kept flowing
        assert not lost(v)
        assert v.latest() is not None and v.latest().health == Health.OK  # type: ignore[union-attr]

    run(v, main())


def test_a_line_cut_in_half_then_silence_is_link_loss_and_the_torn_line_is_skipped(
    peer: FotokitePeer,
) -> None:
    v = vehicle(peer)

    async def main() -> float:
        await v.connect(timeout_s=5.0)
        malformed = v.telemetry.stats["malformed"]
        peer.drop_mid_line()
        detected_s = await until(lambda: lost(v), TIMEOUT_S + 2.0, "LINK_LOST")
        peer.set_silent(False)
        await until(lambda: not lost(v), 2.0, "link back")
        # the torn half joined with the next line's start: one malformed line, then clean
        assert v.telemetry.stats["malformed"] == malformed + 1
        return detected_s

    assert run(v, main()) <= TIMEOUT_S + MARGIN_S


def test_a_closed_connection_is_link_loss_at_once(peer: FotokitePeer) -> None:
    v = vehicle(peer, telemetry_timeout_s=5.0)

    async def main() -> float:
        await v.connect(timeout_s=5.0)
        t0 = time.monotonic()
        peer.stop()
        await until(lambda: lost(v), 2.0, "LINK_LOST")
        return time.monotonic() - t0

    assert run(v, main()) < 1.0


def test_a_serial_url_with_a_baud_rate_opens_the_pty_through_pyserial() -> None:
    peer = FotokitePeer(FlightModel.create(None, tether_origin_m=LAB_STUDIO_REEL_M))
    path = peer.open_pty()
    with peer:
        v = FotokiteVehicle(f"serial://{path}?baud=115200",
                            FotokiteSettings(telemetry_timeout_s=TIMEOUT_S))

        async def main() -> None:
            await v.connect(timeout_s=5.0)
            assert v.latest() is not None and v.telemetry.gs_status is not None

        run(v, main())


def test_a_missing_serial_device_is_a_lost_link_naming_it() -> None:
    v = FotokiteVehicle("/dev/ttyNOSUCH0")

    async def main() -> None:
        with pytest.raises(LinkLost, match="cannot open /dev/ttyNOSUCH0"):
            await v.connect(timeout_s=2.0)

    run(v, main())


def test_a_ground_station_that_hangs_up_during_connect_is_a_lost_link_at_once() -> None:
    with ground_station_socket() as (server, v):

        async def main() -> float:
            t0 = time.monotonic()
            loop = asyncio.get_running_loop()
            hang_up = loop.run_in_executor(None, lambda: server.accept()[0].close())
            # EOF, a reset or a failed write, whichever the hang-up shows first
            with pytest.raises(LinkLost, match="127.0.0.1:"):
                await v.connect(timeout_s=5.0)
            await hang_up
            return time.monotonic() - t0

        assert run(v, main()) < 2.0


@settings(max_examples=40, deadline=None)
@given(st.lists(st.one_of(
    st.builds(fp.Pos, st.floats(0.0, 3.1), st.floats(-3.1, 3.1), st.floats(0.0, 5.0)),
    st.binary(max_size=60).map(lambda b: b.replace(b"\n", b"") + b"\r\n"),
), max_size=30), st.data())
def test_the_driver_reads_every_good_pos_whatever_the_noise_and_read_boundaries(
    items: list[fp.Pos | bytes], data: st.DataObject,
) -> None:
    gs = fp.encode_telemetry(fp.GSStatus(10, 1.0, 24.0, 100.0))
    stream = gs + b"".join(fp.encode_telemetry(i) if isinstance(i, fp.Pos) else i for i in items)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=8)))
    good = sum(isinstance(i, fp.Pos) for i in items)
    noise_pos = sum(isinstance(i, bytes) and isinstance(fp.decode_telemetry(i), fp.Pos)
                    for i in items)
    v = FotokiteVehicle("tcp://127.0.0.1:9")

    async def main() -> None:
        reader = asyncio.StreamReader()
        prev = 0
        for c in [*cuts, len(stream)]:
            reader.feed_data(stream[prev:c])
            prev = c
        reader.feed_eof()
        v._reader = reader
        await v._read_loop()  # returns at EOF, having declared the link lost

    asyncio.run(main())
    assert v.telemetry.stats["pos"] == good + noise_pos
    assert v._link_lost == "the ground station closed the connection"


def test_the_camera_turns_to_an_aim_through_yaw_and_gimbal_rates_and_stops_when_not_renewed(
) -> None:
    """A calibration with the azimuth mirrored and offset: the yaw sense and frame must go
    through it both ways (command and ``!Attitude``)."""
    from hal.camera import CameraPose, wrap_rad

    cal = fp.Calibration(azimuth_offset_rad=0.3, azimuth_sign=-1.0)
    p = FotokitePeer(FlightModel.create(None, tether_origin_m=LAB_STUDIO_REEL_M),
                     PeerConfig(time_scale=4.0, calibration=cal))
    p.listen_tcp()
    p.start()
    v = FotokiteVehicle(p.url, FotokiteSettings(calibration=cal))
    aim = CameraPose(2.5, -0.6)

    def off(pose: CameraPose) -> float:
        return max(abs(wrap_rad(pose.yaw_rad - aim.yaw_rad)), abs(pose.pitch_rad - aim.pitch_rad))

    async def main() -> tuple[float, CameraPose | None]:
        await v.connect(timeout_s=5.0)
        await v.take_off(timeout_s=15.0)
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        while True:  # the daemon renews the aim every control tick
            await v.aim_camera(aim)
            seen = v.camera_pose()
            if seen is not None and off(seen) < math.radians(2.0):
                break
            assert loop.time() - t0 < 10.0, (seen, p.camera.pose)
            await asyncio.sleep(0.05)
        took = loop.time() - t0
        await asyncio.sleep(1.0)  # not renewed: the driver stops both rates
        return took, v.camera_pose()

    try:
        took_s, after = run(v, main())
        truth = p.camera.pose
        assert off(truth) < math.radians(3.0), truth  # the simulated airframe really turned
        assert fp.yaw(0.0) in p.received and fp.gimbal(0.0) in p.received
        assert after is not None and off(after) < math.radians(3.0)  # and then stopped
        # 2.5 rad at the airframe's 0.4 rad/s, at time scale 4: at least 1.5 s
        assert took_s > 2.5 / 0.4 / 4.0 * 0.9
        assert all(abs(float(c.args[0])) <= 0.4 for c in p.received if c.verb == "Yaw")
        assert all(abs(float(c.args[0])) <= 0.3 for c in p.received if c.verb == "Gimbal")
    finally:
        p.stop()
