"""``MavsdkVehicle``: the ``hal.vehicle.Vehicle`` backend for a PX4 vehicle with a reel, flown
with MAVSDK 4 (the native binding: ``Mavsdk``, ``add_any_connection``, ``first_autopilot``,
``ActionAsync``, ``OffboardAsync``), and pymavlink (``hal.mavlink_link.MavlinkLink``) alongside for
what MAVSDK does not carry: the reel length (``WINCH_STATUS``), the tether angles (the
``NAMED_VALUE_FLOAT`` convention of ``hal.mavlink``), the vehicle's ``STATUSTEXT`` reasons and
the heartbeat watchdog that declares link loss.

Tether setpoints become offboard position setpoints in local NED (``PositionNedYaw``) through
the contact stack the setpoint carries (``TetherSetpoint.contact_points``, top = current), the
NED origin being ``MavlinkSettings.origin_m`` (default: the reel); MAVSDK resends the latest at
20 Hz. ``hold`` stops offboard (PX4 Hold), take-off and landing are ``ActionAsync``.

URL: ``udpout://host:port``, the vehicle's MAVLink port; MAVSDK and the pymavlink side channel
both send there and the vehicle answers each (the simulated vehicle does; a real PX4 needs a
``mavlink-router`` endpoint or a second ``mavlink start`` instance per client).

MAVSDK calls block in a worker thread (``run_in_executor``); each is bounded here by
``command_timeout_s * command_retries`` so a silent vehicle cannot hang the caller.

Call from one event loop only.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Awaitable, Callable
from dataclasses import replace
from typing import Any, TypeVar

from hal.errors import LinkLost, VehicleRejected, VehicleTimeout, carries_arguments
from hal.mavlink_conventions import (
    OFFBOARD,
    ned_from_world,
    position_from_setpoint,
    yaw_deg_from_azimuth,
)
from hal.mavlink_link import LinkedVehicle, MavlinkLink, MavlinkSettings, parse_udp_url
from hal.types import FlightPhase, TetherSetpoint
from hal.vehicle import Vehicle

T = TypeVar("T")
_LOGS_SWALLOWED = False


def _swallow_mavsdk_logs() -> None:
    """libmavsdk prints coloured log lines to stdout; a library must not print."""
    global _LOGS_SWALLOWED
    if _LOGS_SWALLOWED:
        return
    from mavsdk import log_subscribe

    log_subscribe(lambda level, msg, file, line: True)
    _LOGS_SWALLOWED = True


class MavsdkVehicle(LinkedVehicle):
    """A PX4 vehicle through MAVSDK 4 plus a pymavlink side channel (see the module doc)."""

    def __init__(self, url: str, settings: MavlinkSettings | None = None) -> None:
        ep = parse_udp_url(url)
        if ep.mode != "udpout":
            raise ValueError(
                f"mavsdk url {url!r}: the mavsdk backend needs udpout://host:port (MAVSDK and "
                "its pymavlink side channel both talk to the vehicle's port); use the mavlink "
                "backend to listen with udpin://"
            )
        self.url = url
        self.settings = settings or MavlinkSettings()
        # the side channel is a second component of ours, so the vehicle tells them apart
        self.link = MavlinkLink(
            url, replace(self.settings, source_component=self.settings.source_component + 1)
        )
        self._mavsdk: Any = None
        self._system: Any = None
        self._action: Any = None
        self._offboard: Any = None
        self._phase = FlightPhase.ON_GROUND
        self._offboard_active = False

    # ------------------------------------------------------------ the Vehicle protocol

    @carries_arguments
    async def connect(self, *, timeout_s: float) -> None:
        from mavsdk.asyncio import ComponentType, Configuration, Mavsdk, MavsdkConnectionError
        from mavsdk.asyncio.plugins.action import ActionAsync
        from mavsdk.asyncio.plugins.offboard import OffboardAsync

        _swallow_mavsdk_logs()
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        cfg = Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER)
        self._mavsdk = Mavsdk(cfg)
        try:
            await self._bounded(self._mavsdk.add_any_connection(self.url), "connect", timeout_s)
        except MavsdkConnectionError as exc:
            raise LinkLost(f"MAVSDK cannot open {self.url}: {exc}", call="connect",
                           reason=str(exc)) from exc
        await self.link.open()
        await self.link.wait_heartbeat(max(0.0, deadline - loop.time()))
        system = await self._mavsdk.first_autopilot(timeout_s=max(0.1, deadline - loop.time()))
        if system is None:
            raise VehicleTimeout(
                f"MAVSDK found no autopilot on {self.url} within {timeout_s} s (the pymavlink "
                "side channel heard its HEARTBEAT; does the vehicle answer every sender?)",
                call="connect",
            )
        self._system = system
        self._action = ActionAsync(system)
        self._offboard = OffboardAsync(system)
        await self.link.wait_reading(max(0.0, deadline - loop.time()))
        self._phase = self.link.landed_phase()

    async def _start_take_off(self, deadline_s: float) -> None:
        loop = asyncio.get_running_loop()
        for what, step in (("arm", self._action.arm), ("takeoff", self._action.takeoff)):
            await self._refusable(step, "take_off", what, max(0.1, deadline_s - loop.time()))

    @carries_arguments
    async def command(self, setpoint: TetherSetpoint) -> None:
        from mavsdk.asyncio.plugins.offboard import PositionNedYaw

        self.link.require_flying(self._phase, "command")
        p = position_from_setpoint(setpoint, self.settings.tether_origin_m)
        n, e, d = ned_from_world(p, self.settings.origin_m)
        sp = PositionNedYaw(n, e, d, yaw_deg_from_azimuth(setpoint.azimuth_rad))
        await self._bounded(self._offboard.set_position_ned(sp), "command")
        self._phase = FlightPhase.FLYING
        if self._offboard_active and self.link.custom_mode() == OFFBOARD:
            return
        await self._refusable(self._offboard.start, "command", "offboard")
        self._offboard_active = True
        # MAVSDK stops streaming unless the heartbeat shows OFFBOARD within 3 s
        await self.link.wait_offboard("command")

    @carries_arguments
    async def hold(self) -> None:
        if self._phase in (FlightPhase.FLYING, FlightPhase.TAKING_OFF):
            self._phase = FlightPhase.HOLDING
        if self._system is None or self.link.link_lost is not None:
            self._offboard_active = False
            return
        if self._offboard_active:
            self._offboard_active = False
            await self._bounded(self._offboard.stop(), "hold")  # PX4: -> Hold
        else:
            await self._bounded(self._action.hold(), "hold")

    async def _start_landing(self, deadline_s: float) -> None:
        loop = asyncio.get_running_loop()
        await self._refusable(self._action.land, "land", "land",
                              max(0.1, deadline_s - loop.time()))
        self._offboard_active = False

    async def close(self) -> None:
        await self.link.close()
        if self._mavsdk is not None:
            m, self._mavsdk = self._mavsdk, None
            self._system = self._action = self._offboard = None
            with contextlib.suppress(Exception):
                m.destroy()

    # ------------------------------------------------------------ helpers

    async def _refusable(self, step: Callable[[], Awaitable[object]], call: str, what: str,
                         timeout_s: float | None = None) -> None:
        """Run a MAVSDK action or offboard ``step`` for ``call``, bounded; a refusal (MAVSDK's
        ``ActionError`` / ``OffboardError``) becomes ``VehicleRejected`` with the vehicle's
        ``STATUSTEXT`` as the reason (MAVSDK's result name when it sent none)."""
        from mavsdk.asyncio.plugins.action import ActionError
        from mavsdk.asyncio.plugins.offboard import OffboardError

        t0 = asyncio.get_running_loop().time()
        try:
            await self._bounded(step(), call, timeout_s)
        except (ActionError, OffboardError) as exc:
            await asyncio.sleep(0.05)  # the STATUSTEXT may trail the ack
            reason = self.link.reason_since(t0) or exc.result.name
            raise VehicleRejected(
                f"{call}: {self.url} refused {what}: {reason} (MAVSDK {exc.result.name})",
                call=call, reason=reason,
            ) from exc

    async def _bounded(self, aw: Awaitable[T], call: str, timeout_s: float | None = None) -> T:
        s = self.settings
        limit = timeout_s if timeout_s is not None else s.command_timeout_s * s.command_retries
        try:
            async with asyncio.timeout(limit):
                return await aw
        except TimeoutError:
            raise VehicleTimeout(f"{call}: MAVSDK got no answer from {self.url} within "
                                 f"{limit:.1f} s", call=call) from None


def _satisfies_the_vehicle_protocol(v: MavsdkVehicle) -> Vehicle:
    return v  # mypy checks the structural match here
