"""``MavlinkVehicle``: the ``hal.vehicle.Vehicle`` backend for a MAVLink (PX4) autopilot with a
reel, in pure pymavlink, over ``hal.mavlink_link.MavlinkLink`` and the conventions of
``hal.mavlink_conventions`` (``docs/drivers.md``).

Camera (``hal.camera.Camera``, in ``hal.mavlink_link.LinkedVehicle``, shared with the MAVSDK
backend's side channel): ``aim_camera`` sends ``MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW``
(gimbal protocol v2, which PX4 and ArduPilot 4.3+ accept) with the yaw locked in the earth
frame, at most ``GIMBAL_RATE_HZ`` and only when the aim moved or a second passed (the
autopilot's gimbal manager points the gimbal itself); ``camera_pose`` reads
``GIMBAL_DEVICE_ATTITUDE_STATUS``.

Call from one event loop only.
"""

from __future__ import annotations

import asyncio
import contextlib
import math

from hal.errors import carries_arguments
from hal.mavlink_conventions import (
    AUTO_LOITER,
    OFFBOARD,
    M,
    Point,
    ned_from_world,
    position_from_setpoint,
    set_mode_params,
    yaw_deg_from_azimuth,
)
from hal.mavlink_link import LinkedVehicle, MavlinkLink, MavlinkSettings
from hal.types import FlightPhase, TetherSetpoint
from hal.vehicle import Vehicle


class MavlinkVehicle(LinkedVehicle):
    """A PX4 vehicle with a reel, over pymavlink only. Take-off and landing are the autopilot's
    (``MAV_CMD_NAV_TAKEOFF`` / ``MAV_CMD_NAV_LAND``); tether setpoints are flown in OFFBOARD as
    ``SET_POSITION_TARGET_LOCAL_NED`` streamed at ``setpoint_rate_hz``; ``hold`` is AUTO_LOITER."""

    def __init__(self, url: str, settings: MavlinkSettings | None = None) -> None:
        self.settings = settings or MavlinkSettings()
        self.link = MavlinkLink(url, self.settings)
        self._phase = FlightPhase.ON_GROUND
        self._target_ned: Point | None = None
        self._target_yaw_rad = 0.0
        self._streamer: asyncio.Task[None] | None = None

    @property
    def url(self) -> str:
        return self.link.url

    @carries_arguments
    async def connect(self, *, timeout_s: float) -> None:
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        await self.link.open()
        await self.link.wait_heartbeat(timeout_s)
        await self.link.wait_reading(max(0.0, deadline - loop.time()))
        self._phase = self.link.landed_phase()

    async def _start_take_off(self, deadline_s: float) -> None:
        await self.link.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), call="take_off")
        await self.link.command_long(
            M.MAV_CMD_NAV_TAKEOFF,
            # NaN position and altitude: here, at the vehicle's own take-off altitude
            # (PX4 MIS_TAKEOFF_ALT), as MAVSDK's Action.takeoff sends it
            (0.0, 0.0, 0.0, math.nan, math.nan, math.nan, math.nan),
            call="take_off",
        )

    @carries_arguments
    async def command(self, setpoint: TetherSetpoint) -> None:
        self.link.require_flying(self._phase, "command")
        p = position_from_setpoint(setpoint, self.settings.tether_origin_m)
        self._target_ned = ned_from_world(p, self.settings.origin_m)
        self._target_yaw_rad = math.radians(yaw_deg_from_azimuth(setpoint.azimuth_rad))
        if self._streamer is None or self._streamer.done():
            self._streamer = asyncio.get_running_loop().create_task(
                self._stream(), name="mavlink-setpoints"
            )
        self._phase = FlightPhase.FLYING
        if self.link.custom_mode() != OFFBOARD:
            self.link.send_position_target(self._target_ned, self._target_yaw_rad)
            await self.link.command_long(
                M.MAV_CMD_DO_SET_MODE, set_mode_params(OFFBOARD), call="command"
            )
            await self.link.wait_offboard("command")

    async def _stream(self) -> None:
        period = 1.0 / self.settings.setpoint_rate_hz
        while self._target_ned is not None:
            if self.link.link_lost is None:
                with contextlib.suppress(OSError):
                    self.link.send_position_target(self._target_ned, self._target_yaw_rad)
            await asyncio.sleep(period)

    @carries_arguments
    async def hold(self) -> None:
        self._stop_stream()
        if self._phase in (FlightPhase.FLYING, FlightPhase.TAKING_OFF):
            self._phase = FlightPhase.HOLDING
        if self.link.link_lost is None and self.link.heartbeat is not None:
            await self.link.command_long(
                M.MAV_CMD_DO_SET_MODE, set_mode_params(AUTO_LOITER), call="hold"
            )

    async def _start_landing(self, deadline_s: float) -> None:
        self._stop_stream()
        await self.link.command_long(M.MAV_CMD_NAV_LAND, (), call="land")

    async def close(self) -> None:
        self._stop_stream()
        await self.link.close()

    def _stop_stream(self) -> None:
        self._target_ned = None
        if self._streamer is not None:
            self._streamer.cancel()
            self._streamer = None


def _satisfies_the_vehicle_protocol(v: MavlinkVehicle) -> Vehicle:
    return v  # mypy checks the structural match here
