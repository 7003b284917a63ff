"""``MavlinkLink``: the asyncio MAVLink endpoint on UDP that ``hal.mavlink.MavlinkVehicle`` and
``hal.mavsdk_backend.MavsdkVehicle`` share (the latter for what MAVSDK does not carry), with
their settings (``MavlinkSettings``) and URLs; ``LinkedVehicle``, the part of the ``Vehicle``
protocol both answer from the link alone.

The link reads the conventions of ``hal.mavlink_conventions`` (reel length, tether angles,
PX4 modes). Link loss: no ``HEARTBEAT`` from the autopilot (component 1) for
``heartbeat_timeout_s``; readings then carry ``Health.LINK_LOST`` and commands raise
``LinkLost`` until heartbeats resume.

URLs: ``udpout://host:port`` (send to the vehicle's MAVLink port, e.g. the simulated vehicle's
``--listen``; it answers every sender) and ``udpin://host:port`` (bind and answer whoever sends,
as a GCS listens for PX4 SITL on 14540).

Call from one event loop only.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
import urllib.parse
from collections.abc import AsyncIterator, Callable, Mapping
from dataclasses import dataclass, fields, replace
from typing import Any

from hal._settings import field_kinds, setting_number
from hal._tasks import cancel_tasks
from hal.camera import CameraPose
from hal.errors import (
    AIRBORNE,
    VehicleRejected,
    VehicleTimeout,
    carries_arguments,
    require_airborne,
    require_link,
)
from hal.mavlink_conventions import (
    AUTO_LOITER,
    NAME_AZIMUTH,
    NAME_ELEVATION,
    OFFBOARD,
    POSITION_YAW_TYPE_MASK,
    M,
    Point,
    command_name,
    gimbal_pitchyaw_params,
    pose_from_gimbal_status,
    px4_mode_name,
    result_name,
)
from hal.mavlink_state import AutopilotReport, TetherStream
from hal.types import FlightPhase, TetherRates, TetherReading, TetherSetpoint


def drop_partial_frame(parser: Any) -> None:
    """A UDP datagram carries whole frames: a frame cut at its end is noise, and must not eat
    the start of the next datagram (a stray 0xFD byte would otherwise swallow a heartbeat)."""
    parser.buf = bytearray()
    parser.buf_index = 0
    parser.expected_length = M.HEADER_LEN_V1 + 2
    parser.have_prefix_error = False


class MavlinkCodec:
    """Both directions of MAVLink over datagrams: ``mav`` encodes each ``*_send`` and writes
    it to ``out`` (pymavlink's file: anything with ``write(bytes)``); ``parse`` decodes one
    datagram with a parser of its own."""

    __slots__ = ("_parser", "mav")

    def __init__(self, out: Any, system_id: int, component_id: int) -> None:
        self.mav = M.MAVLink(out, system_id, component_id)
        self._parser = M.MAVLink(None)
        self._parser.robust_parsing = True

    def parse(self, data: bytes) -> list[Any]:
        """The messages of one datagram; raises what pymavlink raises on a corrupt one. Either
        way the parser starts the next datagram clean (``drop_partial_frame``)."""
        try:
            return self._parser.parse_buffer(data) or []
        finally:
            drop_partial_frame(self._parser)




# ---------------------------------------------------------------- settings and URLs


@dataclass(frozen=True, slots=True)
class MavlinkSettings:
    """Settings shared by the ``mavlink`` and ``mavsdk`` backends (SI units). The daemon's
    ``vehicle.settings`` maps onto these names."""

    tether_origin_m: Point = (0.0, 0.0, 0.0)   # world position of the reel
    local_origin_m: Point | None = None          # world position of local NED 0 (None: reel)
    heartbeat_timeout_s: float = 3.0             # PX4 sends 1 Hz; MAVSDK also uses 3 s
    telemetry_timeout_s: float = 1.0             # no WINCH_STATUS for this long: STALE
    command_timeout_s: float = 1.0               # per COMMAND_LONG attempt
    command_retries: int = 3
    setpoint_rate_hz: float = 20.0               # PX4 needs > 2 Hz in offboard
    mode_change_timeout_s: float = 3.0           # heartbeat must show the new mode by then
    source_system: int = 245
    source_component: int = M.MAV_COMP_ID_ONBOARD_COMPUTER
    target_system: int = 0                       # 0: the first autopilot heard
    reel_length_m: float = math.inf              # the winch's capacity (inf: unknown)

    @property
    def origin_m(self) -> Point:
        return self.local_origin_m if self.local_origin_m is not None else self.tether_origin_m


def settings_from_mapping(values: Mapping[str, Any]) -> MavlinkSettings:
    names = {f.name for f in fields(MavlinkSettings)}
    unknown = set(values) - names
    if unknown:
        raise ValueError(
            f"unknown mavlink setting(s) {', '.join(sorted(unknown))}; expected some of "
            f"{', '.join(sorted(names))}"
        )
    out: dict[str, Any] = {}
    kinds = field_kinds(MavlinkSettings)
    for k, v in values.items():
        if k in ("tether_origin_m", "local_origin_m"):
            if v is None and k == "local_origin_m":
                out[k] = None
                continue
            try:
                point = tuple(float(x) for x in v)
            except (TypeError, ValueError):
                point = ()
            if len(point) != 3 or not all(math.isfinite(x) for x in point):
                raise ValueError(f"mavlink setting {k}: expected [x, y, z] metres, got {v!r}")
            out[k] = point
            continue
        out[k] = setting_number("mavlink", k, v, kinds[k])
    return replace(MavlinkSettings(), **out)


@dataclass(frozen=True, slots=True)
class UdpEndpoint:
    mode: str   # "udpout" | "udpin"
    host: str
    port: int

    def __str__(self) -> str:
        return f"{self.mode}://{self.host}:{self.port}"


def parse_udp_url(url: str) -> UdpEndpoint:
    u = urllib.parse.urlsplit(url)
    if u.scheme not in ("udpout", "udpin") or u.port is None:
        raise ValueError(
            f"mavlink url {url!r}: expected udpout://host:port (the vehicle listens there, e.g. "
            "`missiond simulate mavlink --listen`) or udpin://host:port (we listen)"
        )
    return UdpEndpoint(u.scheme, u.hostname or "0.0.0.0", u.port)


# ---------------------------------------------------------------- the link


class _Datagram(asyncio.DatagramProtocol):
    def __init__(self, link: MavlinkLink) -> None:
        self.link = link

    def datagram_received(self, data: bytes, addr: tuple[str | Any, int]) -> None:
        self.link._datagram(data, addr)

    def error_received(self, exc: Exception) -> None:
        pass  # ICMP port unreachable while the vehicle is not up yet: keep trying


class MavlinkLink:
    """One MAVLink endpoint on UDP: our heartbeat at 1 Hz, the autopilot's heartbeat watched,
    ``COMMAND_LONG`` with ack and retries, ``STATUSTEXT`` kept as the vehicle's reasons, and
    tether readings from ``WINCH_STATUS`` + ``NAMED_VALUE_FLOAT``."""

    def __init__(self, url: str, settings: MavlinkSettings | None = None) -> None:
        self.url = url
        self.endpoint = parse_udp_url(url)
        self.settings = settings or MavlinkSettings()
        self._transport: asyncio.DatagramTransport | None = None
        self._peer: tuple[str, int] | None = None
        self._codec = MavlinkCodec(self, self.settings.source_system,
                                  self.settings.source_component)
        self._tasks: list[asyncio.Task[None]] = []
        self.target_system = self.settings.target_system
        self.target_component = M.MAV_COMP_ID_AUTOPILOT1
        self.autopilot = AutopilotReport()
        self.tether = TetherStream(self.settings.telemetry_timeout_s)
        self._acks: dict[int, asyncio.Future[Any]] = {}
        self.link_lost: str | None = None
        self.on_link_change: Callable[[bool], None] | None = None
        self.stats: dict[str, int] = {"messages": 0, "bad": 0}

    # ------------------------------------------------------------ the file pymavlink writes to

    def write(self, buf: bytes) -> None:
        if self._transport is not None and self._peer is not None:
            self._transport.sendto(buf, self._peer)

    @property
    def mav(self) -> Any:
        return self._codec.mav

    @property
    def heartbeat(self) -> Any:
        """The autopilot's last ``HEARTBEAT`` (None before the first)."""
        return self.autopilot.heartbeat

    # ------------------------------------------------------------ lifecycle

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        ep = self.endpoint
        if ep.mode == "udpout":
            self._peer = (ep.host, ep.port)
            transport, _ = await loop.create_datagram_endpoint(
                lambda: _Datagram(self), local_addr=("0.0.0.0" if ep.host != "127.0.0.1"
                                                      else "127.0.0.1", 0)
            )
        else:
            transport, _ = await loop.create_datagram_endpoint(
                lambda: _Datagram(self), local_addr=(ep.host, ep.port)
            )
        self._transport = transport
        self._tasks.append(loop.create_task(self._heartbeat_loop(), name="mavlink-heartbeat"))
        self._tasks.append(loop.create_task(self._watchdog(), name="mavlink-watchdog"))

    async def wait_heartbeat(self, timeout_s: float) -> None:
        try:
            async with asyncio.timeout(timeout_s):
                while self.autopilot.heartbeat is None:
                    self.autopilot.heard.clear()
                    await self.autopilot.heard.wait()
        except TimeoutError:
            raise VehicleTimeout(
                f"no HEARTBEAT from an autopilot on {self.endpoint} within {timeout_s} s; is "
                "the vehicle up and is its MAVLink port this one?",
                call="connect",
            ) from None

    async def wait_reading(self, timeout_s: float) -> None:
        try:
            async with asyncio.timeout(timeout_s):
                while self.tether.latest() is None:
                    self.tether.changed.clear()
                    await self.tether.changed.wait()
        except TimeoutError:
            raise VehicleTimeout(
                f"no tether reading (WINCH_STATUS + NAMED_VALUE_FLOAT {NAME_ELEVATION}/"
                f"{NAME_AZIMUTH}) from {self.endpoint} within {timeout_s} s; does the vehicle "
                "stream its reel and tether angles?",
                call="connect",
            ) from None

    async def close(self) -> None:
        await cancel_tasks(self._tasks, self.endpoint)
        for fut in self._acks.values():
            if not fut.done():
                fut.cancel()
        if self._transport is not None:
            self._transport.close()
            self._transport = None

    # ------------------------------------------------------------ receive

    def _datagram(self, data: bytes, addr: tuple[Any, int]) -> None:
        if self.endpoint.mode == "udpin":
            self._peer = (str(addr[0]), int(addr[1]))
        try:
            msgs = self._codec.parse(data)
        except Exception:  # a corrupt datagram must not kill the link
            self.stats["bad"] += 1
            msgs = []
        for msg in msgs:
            self.stats["messages"] += 1
            try:
                self._message(msg)
            except Exception:
                self.stats["bad"] += 1

    def _message(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            self.stats["bad"] += 1
            return
        src_sys, src_comp = msg.get_srcSystem(), msg.get_srcComponent()
        if self.target_system and src_sys != self.target_system:
            return
        loop = asyncio.get_running_loop()
        now = loop.time()
        if kind == "HEARTBEAT":
            if src_comp != M.MAV_COMP_ID_AUTOPILOT1 or msg.autopilot == M.MAV_AUTOPILOT_INVALID:
                return
            if not self.target_system:
                self.target_system = src_sys
            self.autopilot.beat(msg, now)
            if self.link_lost is not None:
                self.link_lost = None
                if self.on_link_change:
                    self.on_link_change(True)
        elif kind == "COMMAND_ACK":
            fut = self._acks.get(msg.command)
            if fut is not None and not fut.done() and msg.result != M.MAV_RESULT_IN_PROGRESS:
                fut.set_result(msg)
        elif kind == "STATUSTEXT":
            self.autopilot.statustext(msg, now)
        elif kind == "LOCAL_POSITION_NED":
            self.autopilot.local_position = msg
        elif kind == "EXTENDED_SYS_STATE":
            self.autopilot.landed_state = msg.landed_state
        elif kind == "GIMBAL_DEVICE_ATTITUDE_STATUS":
            self.autopilot.gimbal_status = msg
        elif kind == "WINCH_STATUS":
            self.tether.winch_status(msg, now)
        elif kind == "NAMED_VALUE_FLOAT":
            self.tether.named_value(msg, now, link_lost=self.link_lost is not None)

    # ------------------------------------------------------------ readings

    def latest(self) -> TetherReading | None:
        return self.tether.latest()

    def readings(self) -> AsyncIterator[TetherReading]:
        return self.tether.readings()

    # ------------------------------------------------------------ periodic

    async def _heartbeat_loop(self) -> None:
        while True:
            with contextlib.suppress(OSError):
                self._codec.mav.heartbeat_send(
                    M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0,
                    M.MAV_STATE_ACTIVE,
                )
            await asyncio.sleep(1.0)

    async def _watchdog(self) -> None:
        loop = asyncio.get_running_loop()
        timeout = self.settings.heartbeat_timeout_s
        while True:
            await asyncio.sleep(min(0.05, timeout / 10))
            if self.autopilot.heartbeat is None or self.link_lost is not None:
                continue
            silent = loop.time() - self.autopilot.heartbeat_t
            if silent > timeout:
                self.link_lost = f"no HEARTBEAT from {self.endpoint} for {timeout} s"
                self.tether.link_lost(loop.time())
                self.autopilot.heard.set()
                if self.on_link_change:
                    self.on_link_change(False)

    # ------------------------------------------------------------ commands

    def require_link(self, call: str) -> None:
        require_link(call, self.endpoint, connected=self._transport is not None,
                     lost=self.link_lost)

    def reason_since(self, t0: float) -> str:
        return self.autopilot.reason_since(t0)

    async def command_long(
        self, command: int, params: tuple[float, ...], *, call: str,
        timeout_s: float | None = None,
    ) -> None:
        """Send ``COMMAND_LONG`` and wait for its ``COMMAND_ACK``, retrying
        ``command_retries`` times. ACCEPTED returns; any other result raises
        ``VehicleRejected`` whose reason is the vehicle's ``STATUSTEXT`` (or the result name)."""
        self.require_link(call)
        s = self.settings
        p = (tuple(params) + (0.0,) * 7)[:7]
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        per_try = timeout_s if timeout_s is not None else s.command_timeout_s
        for attempt in range(max(1, s.command_retries)):
            fut: asyncio.Future[Any] = loop.create_future()
            self._acks[command] = fut
            self._codec.mav.command_long_send(
                self.target_system, self.target_component, command, attempt, *p
            )
            try:
                async with asyncio.timeout(per_try):
                    ack = await fut
            except TimeoutError:
                continue
            finally:
                self._acks.pop(command, None)
            if ack.result == M.MAV_RESULT_ACCEPTED:
                return
            await asyncio.sleep(0.05)  # the STATUSTEXT may trail the ack
            reason = self.reason_since(t0) or result_name(ack.result)
            raise VehicleRejected(
                f"{call}: {self.endpoint} answered {command_name(command)} with "
                f"{result_name(ack.result)}: {reason}",
                call=call, reason=reason,
            )
        raise VehicleTimeout(
            f"{call}: no COMMAND_ACK for {command_name(command)} from {self.endpoint} after "
            f"{max(1, s.command_retries)} tries of {per_try} s",
            call=call,
        )

    def custom_mode(self) -> int:
        return self.autopilot.custom_mode()

    def armed(self) -> bool:
        return self.autopilot.armed()

    async def wait_for(self, cond: Callable[[], bool], timeout_s: float, what: str,
                       call: str) -> None:
        """Wait (on heartbeats and readings) until ``cond()``; ``VehicleTimeout`` naming
        ``what`` at the deadline, ``LinkLost`` if the link goes."""
        try:
            async with asyncio.timeout(timeout_s):
                while not cond():
                    self.require_link(call)
                    await asyncio.sleep(0.05)
        except TimeoutError:
            raise VehicleTimeout(
                f"{call}: {what} not seen from {self.endpoint} within {timeout_s} s (mode "
                f"{px4_mode_name(self.custom_mode())}, armed {self.armed()})",
                call=call,
            ) from None

    # What PX4 shows at the end of each step; MavlinkVehicle and MavsdkVehicle wait on the same.

    async def wait_loitering_in_air(self, timeout_s: float) -> None:
        """The end of a take-off: AUTO_LOITER with the vehicle in the air."""
        await self.wait_for(
            lambda: self.custom_mode() == AUTO_LOITER and self.autopilot.in_air(),
            timeout_s, "AUTO_LOITER in the air after take-off", "take_off",
        )

    async def wait_landed_disarmed(self, timeout_s: float) -> None:
        """The end of a landing: on the ground and disarmed."""
        await self.wait_for(lambda: self.autopilot.landed_state == M.MAV_LANDED_STATE_ON_GROUND
                            and not self.armed(),
                            timeout_s, "landed and disarmed", "land")

    async def wait_offboard(self, call: str) -> None:
        """OFFBOARD in the heartbeat within ``mode_change_timeout_s``."""
        await self.wait_for(lambda: self.custom_mode() == OFFBOARD,
                            self.settings.mode_change_timeout_s,
                            "OFFBOARD in the heartbeat", call)

    def landed_phase(self) -> FlightPhase:
        """The phase a vehicle found on connect is in: FLYING when in the air."""
        return self.autopilot.landed_phase()

    def require_flying(self, phase: FlightPhase, call: str) -> None:
        """``LinkLost`` without a link; ``VehicleRejected`` unless ``phase`` is FLYING or
        HOLDING (a setpoint needs a vehicle in the air)."""
        self.require_link(call)
        require_airborne(call, phase)

    def send_command_long(self, command: int, params: tuple[float, ...]) -> None:
        """``COMMAND_LONG`` without waiting for its ack: for a command re-sent as a stream
        (the gimbal's aim), where the next one supersedes an unanswered one."""
        p = (tuple(params) + (0.0,) * 7)[:7]
        self._codec.mav.command_long_send(self.target_system, self.target_component, command,
                                          0, *p)

    def send_position_target(self, ned_m: Point, yaw_rad: float) -> None:
        self._codec.mav.set_position_target_local_ned_send(
            0, self.target_system, self.target_component, M.MAV_FRAME_LOCAL_NED,
            POSITION_YAW_TYPE_MASK, ned_m[0], ned_m[1], ned_m[2], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
            yaw_rad, 0.0,
        )


# the gimbal's aim (``LinkedVehicle.aim_camera``): at most this often, and an aim this close
# to the last one sent is sent again only after GIMBAL_REFRESH_S
GIMBAL_RATE_HZ = 10.0
GIMBAL_RESEND_RAD = math.radians(0.5)
GIMBAL_REFRESH_S = 1.0


class LinkedVehicle:
    """What the two PX4 backends do alike over their ``MavlinkLink``: the readings, the clock,
    the phase, the reel, ``steer`` (an autopilot takes position setpoints, not tether rates),
    and take-off and landing but for asking the autopilot (``_start_take_off``,
    ``_start_landing``). A subclass sets ``settings``, ``link`` and ``_phase`` and does the
    rest of the ``Vehicle`` protocol."""

    settings: MavlinkSettings
    link: MavlinkLink
    _phase: FlightPhase
    _aim_sent: tuple[CameraPose, float] | None = None  # the last aim sent, and when

    async def command(self, setpoint: TetherSetpoint) -> None:
        raise NotImplementedError

    async def _start_take_off(self, deadline_s: float) -> None:
        """Ask the autopilot to arm and take off, by the loop-time deadline ``deadline_s``."""
        raise NotImplementedError

    async def _start_landing(self, deadline_s: float) -> None:
        """Ask the autopilot to land, by the loop-time deadline ``deadline_s``."""
        raise NotImplementedError

    @carries_arguments
    async def take_off(self, *, timeout_s: float) -> None:
        """Arm and take off (the autopilot's own take-off); returns in AUTO_LOITER in the air."""
        self.link.require_link("take_off")
        if self._phase in AIRBORNE:
            return
        loop = asyncio.get_running_loop()
        deadline_s = loop.time() + timeout_s
        await self._start_take_off(deadline_s)
        self._phase = FlightPhase.TAKING_OFF
        await self.link.wait_loitering_in_air(max(0.0, deadline_s - loop.time()))
        self._phase = FlightPhase.HOLDING

    @carries_arguments
    async def land(self, *, timeout_s: float) -> None:
        """Land (the autopilot's own landing); returns on the ground and disarmed."""
        self.link.require_link("land")
        if self._phase in (FlightPhase.ON_GROUND, FlightPhase.LANDED):
            return
        loop = asyncio.get_running_loop()
        deadline_s = loop.time() + timeout_s
        await self._start_landing(deadline_s)
        self._phase = FlightPhase.LANDING
        await self.link.wait_landed_disarmed(max(0.0, deadline_s - loop.time()))
        self._phase = FlightPhase.LANDED

    @carries_arguments
    async def steer(self, rates: TetherRates, setpoint: TetherSetpoint | None) -> None:
        """The autopilot takes position setpoints, not tether rates."""
        if setpoint is not None:
            await self.command(setpoint)

    def readings(self) -> AsyncIterator[TetherReading]:
        return self.link.readings()

    def clock(self) -> float:
        return time.monotonic()  # the event loop's clock, which stamps the readings

    def latest(self) -> TetherReading | None:
        return self.link.latest()

    def phase(self) -> FlightPhase:
        return self._phase

    @carries_arguments
    async def aim_camera(self, pose: CameraPose) -> None:
        """Point the gimbal with ``MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW`` (gimbal protocol v2,
        PX4 and ArduPilot 4.3+), the yaw locked in the earth frame; at most
        ``GIMBAL_RATE_HZ``, an unchanged aim once a second; no wait for the ack: the aim is a
        stream and the next one supersedes it."""
        self.link.require_link("aim_camera")
        now = asyncio.get_running_loop().time()
        last = self._aim_sent
        if last is not None:
            sent, t = last
            moved = max(abs(math.remainder(pose.yaw_rad - sent.yaw_rad, 2 * math.pi)),
                        abs(pose.pitch_rad - sent.pitch_rad))
            if now - t < 1.0 / GIMBAL_RATE_HZ or (moved < GIMBAL_RESEND_RAD
                                                  and now - t < GIMBAL_REFRESH_S):
                return
        self.link.send_command_long(M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
                                    gimbal_pitchyaw_params(pose))
        self._aim_sent = (pose, now)

    def camera_pose(self) -> CameraPose | None:
        """From the newest ``GIMBAL_DEVICE_ATTITUDE_STATUS`` (None before one)."""
        msg = self.link.autopilot.gimbal_status
        if msg is None:
            return None
        return pose_from_gimbal_status(list(msg.q), int(msg.flags), float(msg.delta_yaw))

    def reel_length_m(self) -> float:
        """The ``reel_length_m`` setting (``math.inf``: unknown; MAVLink's WINCH_STATUS does
        not carry the capacity)."""
        return self.settings.reel_length_m
