"""One contract for every ``Vehicle`` backend, each against its protocol peer on loopback:

* ``sim``: ``SimVehicle`` in process;
* ``fotokite-tcp`` / ``fotokite-pty``: ``FotokiteVehicle`` against the simulated ground station;
* ``mavlink``: ``MavlinkVehicle`` (pymavlink) and ``mavsdk``: ``MavsdkVehicle`` (MAVSDK 4 +
  pymavlink) against the simulated PX4 vehicle on UDP.

The stated link-loss times: the Fotokite driver declares link loss after
``FOTOKITE_TIMEOUT_S`` without ``!Pos``; the MAVLink drivers after ``HEARTBEAT_TIMEOUT_S``
without a heartbeat (the peer beats at 4 Hz here). Each is asserted within ``LOSS_MARGIN_S``.

Peers run on ephemeral ports in their own threads, their errors re-raised at teardown; every
wait has a deadline.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable, Coroutine, Iterator
from dataclasses import dataclass, field, replace
from typing import Any

import pytest

from hal import fotokite_protocol as fp
from hal.errors import LinkLost, VehicleRejected
from hal.fotokite import FotokiteSettings, FotokiteVehicle
from hal.mavlink import MavlinkVehicle
from hal.mavlink_link import MavlinkSettings
from hal.peers.fotokite_peer import FotokitePeer, PeerConfig
from hal.peers.mavlink_peer import MavlinkPeer, MavlinkPeerConfig
from hal.peers.model import FlightModel, ModelConfig
from hal.sim.scenes import LAB_STUDIO_REEL_M, lab_studio
from hal.sim.vehicle import SimVehicle
from hal.sim.world import SimConfig
from hal.types import FlightPhase, Health, TetherRates, TetherReading, TetherSetpoint
from hal.vehicle import Vehicle
from tests.hal import drivers

TIME_SCALE = 2.0             # peers' simulated seconds per wall second
FOTOKITE_TIMEOUT_S = 0.5
HEARTBEAT_TIMEOUT_S = 1.0
LOSS_MARGIN_S = 0.4
GRID = lab_studio()
TARGET = TetherSetpoint(1.2, 0.9, 0.6, contact_points=(LAB_STUDIO_REEL_M,))


@dataclass
class Rig:
    name: str
    vehicle: Vehicle
    peer: FotokitePeer | MavlinkPeer | None = None
    loss_time_s: float = math.nan
    go_silent: Callable[[], None] = field(default=lambda: None)
    refuse_takeoff: Callable[[], str] | None = None


def _model() -> FlightModel:
    return FlightModel.create(GRID, tether_origin_m=LAB_STUDIO_REEL_M, config=ModelConfig())


def _fotokite_rig(transport: str) -> Rig:
    peer = FotokitePeer(_model(), PeerConfig(time_scale=TIME_SCALE))
    url = peer.listen_tcp() if transport == "tcp" else peer.open_pty()
    peer.start()
    vehicle = FotokiteVehicle(url, FotokiteSettings(telemetry_timeout_s=FOTOKITE_TIMEOUT_S))

    def refuse() -> str:
        peer.refuse_takeoff(fp.FlightMode.BATTERY_TOO_LOW_TO_START)
        return "BATTERY_TOO_LOW_TO_START"

    return Rig(f"fotokite-{transport}", vehicle, peer, FOTOKITE_TIMEOUT_S,
               lambda: peer.set_silent(True), refuse)


def _mavlink_rig(kind: str) -> Rig:
    peer = MavlinkPeer(_model(), MavlinkPeerConfig(heartbeat_rate_hz=4.0, time_scale=TIME_SCALE))
    url = peer.listen()
    peer.start()
    settings = MavlinkSettings(tether_origin_m=LAB_STUDIO_REEL_M,
                               heartbeat_timeout_s=HEARTBEAT_TIMEOUT_S)
    vehicle: Vehicle
    if kind == "mavsdk":
        from hal.mavsdk_backend import MavsdkVehicle

        vehicle = MavsdkVehicle(url, settings)
    else:
        vehicle = MavlinkVehicle(url, settings)

    def refuse() -> str:
        peer.refuse_arming("Arming denied: battery below 15%")
        return "Arming denied: battery below 15%"

    return Rig(kind, vehicle, peer, HEARTBEAT_TIMEOUT_S, lambda: peer.stop_heartbeat(), refuse)


def _sim_rig() -> Rig:
    pad = tuple(o + d for o, d in zip(LAB_STUDIO_REEL_M, ModelConfig().pad_offset_m, strict=True))
    cfg = replace(SimConfig(), tether_origin_m=LAB_STUDIO_REEL_M, start_m=pad)  # type: ignore[arg-type]
    return Rig("sim", SimVehicle(grid=GRID, config=cfg, time_scale=TIME_SCALE))


RIGS: dict[str, Callable[[], Rig]] = {
    "sim": _sim_rig,
    "fotokite-tcp": lambda: _fotokite_rig("tcp"),
    "fotokite-pty": lambda: _fotokite_rig("pty"),
    "mavlink": lambda: _mavlink_rig("mavlink"),
    "mavsdk": lambda: _mavlink_rig("mavsdk"),
}


@pytest.fixture(params=list(RIGS))
def rig(request: pytest.FixtureRequest) -> Iterator[Rig]:
    r = RIGS[request.param]()
    try:
        yield r
    finally:
        if r.peer is not None:
            r.peer.stop()  # re-raises an exception of the peer thread


def run(rig: Rig, coro: Coroutine[Any, Any, Any], timeout_s: float = 40.0) -> Any:
    """Run a test body with a deadline, closing the vehicle on the same loop."""
    return drivers.run(rig.vehicle, coro, timeout_s)


async def wait_reading(v: Vehicle, cond: Callable[[TetherReading], bool], timeout_s: float,
                       what: str) -> TetherReading:
    try:
        async with asyncio.timeout(timeout_s):
            while True:
                r = v.latest()
                if r is not None and cond(r):
                    return r
                await asyncio.sleep(0.02)
    except TimeoutError:
        raise AssertionError(f"{what} not within {timeout_s} s; latest {v.latest()}") from None


def near(r: TetherReading, sp: TetherSetpoint, length_m: float = 0.12,
         angle_rad: float = 0.12) -> bool:
    return (abs(r.tether_length_m - sp.tether_length_m) <= length_m
            and abs(r.elevation_rad - sp.elevation_rad) <= angle_rad
            and abs(math.remainder(r.azimuth_rad - sp.azimuth_rad, 2 * math.pi)) <= angle_rad)


# ---------------------------------------------------------------- the contract


def test_a_whole_flight_connect_take_off_fly_stream_hold_land(rig: Rig) -> None:
    v = rig.vehicle

    async def main() -> None:
        await v.connect(timeout_s=5.0)
        assert v.latest() is not None
        assert v.phase() is FlightPhase.ON_GROUND
        await v.take_off(timeout_s=15.0)
        assert v.phase() in (FlightPhase.FLYING, FlightPhase.HOLDING)
        assert v.latest().tether_length_m > 0.5  # type: ignore[union-attr]

        await v.command(TARGET)
        await wait_reading(v, lambda r: near(r, TARGET), 12.0, f"{rig.name}: reach {TARGET}")

        stream = v.readings()
        got = [await anext(stream) for _ in range(5)]
        await stream.aclose()
        assert all(b.t_s > a.t_s for a, b in zip(got, got[1:], strict=False))
        assert all(r.health == Health.OK for r in got)
        rate_hz = (len(got) - 1) / (got[-1].t_s - got[0].t_s)
        assert 5.0 <= rate_hz <= 60.0

        await v.hold()
        assert v.phase() is FlightPhase.HOLDING
        held = v.latest()
        assert held is not None
        await asyncio.sleep(0.5)
        # stopped where it was (the simulated gusts still push it a few centimetres)
        sp = TetherSetpoint(held.tether_length_m, held.elevation_rad, held.azimuth_rad)
        assert near(v.latest(), sp, 0.1, 0.1), (held, v.latest())  # type: ignore[arg-type]

        await v.land(timeout_s=20.0)
        assert v.phase() is FlightPhase.LANDED
        assert v.latest().tether_length_m < 0.5  # type: ignore[union-attr]

    run(rig, main(), 60.0)


def test_the_reel_length_is_positive_and_unknown_is_infinite(rig: Rig) -> None:
    # the drivers cannot ask the ground station or autopilot for the reel's capacity: it is a
    # setting (math.inf unless given); the simulated world knows its own reel
    want = SimConfig().reel_length_m if rig.name == "sim" else math.inf
    assert rig.vehicle.reel_length_m() == want


def test_a_command_before_take_off_is_rejected_with_a_reason(rig: Rig) -> None:
    v = rig.vehicle

    async def main() -> None:
        await v.connect(timeout_s=5.0)
        with pytest.raises(VehicleRejected) as err:
            await v.command(TARGET)
        assert err.value.reason == "on_ground"
        assert err.value.call == "command"

    run(rig, main())


def test_a_refused_take_off_raises_with_the_vehicles_reason(rig: Rig) -> None:
    if rig.refuse_takeoff is None:
        pytest.skip("the in-process simulator has no refusal to inject")
    v = rig.vehicle

    async def main() -> None:
        await v.connect(timeout_s=5.0)
        expected = rig.refuse_takeoff()  # type: ignore[misc]
        await asyncio.sleep(0.3)  # the refusal shows in the next telemetry
        with pytest.raises(VehicleRejected) as err:
            await v.take_off(timeout_s=5.0)
        assert expected in err.value.reason
        assert expected in str(err.value)
        assert v.phase() is FlightPhase.ON_GROUND

    run(rig, main())


def test_link_loss_is_detected_within_the_stated_time(rig: Rig) -> None:
    if rig.peer is None:
        pytest.skip("the in-process simulator has no link to lose")
    v = rig.vehicle

    async def main() -> None:
        await v.connect(timeout_s=5.0)
        t0 = time.monotonic()
        rig.go_silent()
        await wait_reading(v, lambda r: bool(r.health & Health.LINK_LOST),
                           rig.loss_time_s + 2.0, f"{rig.name}: LINK_LOST")
        detected_s = time.monotonic() - t0
        assert detected_s <= rig.loss_time_s + LOSS_MARGIN_S, detected_s
        with pytest.raises(LinkLost) as err:
            await v.take_off(timeout_s=2.0)
        assert "lost" in str(err.value)

    run(rig, main())


def _rates_towards(r: TetherReading, sp: TetherSetpoint, gain_per_s: float = 1.0) -> TetherRates:
    return TetherRates(gain_per_s * (sp.tether_length_m - r.tether_length_m),
                       gain_per_s * (sp.elevation_rad - r.elevation_rad),
                       gain_per_s * math.remainder(sp.azimuth_rad - r.azimuth_rad, 2 * math.pi))


def test_steer_flies_in_the_form_the_vehicle_takes_on_the_readings_clock(rig: Rig) -> None:
    # rates on the Fotokite and the simulated world, the setpoint on MAVLink: the control loop
    # hands both and each backend flies the one it takes
    v = rig.vehicle

    async def main() -> None:
        await v.connect(timeout_s=5.0)
        first = v.latest()
        assert first is not None
        assert abs(v.clock() - first.t_s) < 1.0  # the clock the readings are stamped with
        await v.take_off(timeout_s=15.0)
        try:
            async with asyncio.timeout(15.0):
                while not near(r := v.latest(), TARGET):  # type: ignore[arg-type]
                    await v.steer(_rates_towards(r, TARGET), TARGET)  # type: ignore[arg-type]
                    await asyncio.sleep(0.1)
        except TimeoutError:
            raise AssertionError(f"{rig.name}: steer to {TARGET}: {v.latest()}") from None
        assert v.phase() is FlightPhase.FLYING
        latest = v.latest()
        assert latest is not None and v.clock() >= latest.t_s
        await v.hold()
        await v.land(timeout_s=20.0)

    run(rig, main(), 60.0)


def test_a_refused_command_carries_the_call_and_what_it_was_asked(rig: Rig) -> None:
    v = rig.vehicle
    rates = TetherRates(0.1, 0.0, 0.0)

    async def main() -> None:
        await v.connect(timeout_s=5.0)
        with pytest.raises(VehicleRejected) as err:
            await v.steer(rates, TARGET)
        takes_rates = rig.name == "sim" or rig.name.startswith("fotokite")
        if takes_rates:
            assert (err.value.call, err.value.arguments) == ("command_rates", {"rates": rates})
        else:
            assert (err.value.call, err.value.arguments) == ("command", {"setpoint": TARGET})
        with pytest.raises(VehicleRejected) as err:
            await v.command(TARGET)
        assert err.value.arguments == {"setpoint": TARGET}

    run(rig, main())


def test_every_backend_is_a_camera_that_turns_to_an_aim(rig: Rig) -> None:
    """The camera of ``view``: each backend points where it is told, and the simulated
    vehicle behind it (the truth, not the driver's report) really turned there."""
    from hal.camera import Camera, CameraPose, wrap_rad

    v = rig.vehicle
    assert isinstance(v, Camera)
    aim = CameraPose(1.0, -0.5)

    def off(p: CameraPose) -> float:
        return max(abs(wrap_rad(p.yaw_rad - aim.yaw_rad)), abs(p.pitch_rad - aim.pitch_rad))

    async def main() -> None:
        await v.connect(timeout_s=5.0)
        await v.take_off(timeout_s=15.0)
        loop = asyncio.get_running_loop()
        deadline = loop.time() + 10.0
        while True:  # renewed as the daemon's control tick does
            await v.aim_camera(aim)
            seen = v.camera_pose()
            if seen is not None and off(seen) < math.radians(2.0):
                break
            assert loop.time() < deadline, (rig.name, seen)
            await asyncio.sleep(0.05)

    run(rig, main(), 30.0)
    truth = rig.peer.camera.pose if rig.peer is not None else v.camera.pose  # type: ignore[attr-defined]
    assert off(truth) < math.radians(3.0), (rig.name, truth)
