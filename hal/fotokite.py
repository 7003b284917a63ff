"""``FotokiteVehicle``: the ``hal.vehicle.Vehicle`` backend for a Fotokite Pro ground station.

The protocol (``hal.fotokite_protocol``) runs over the ground station's USB serial port
(pyserial-asyncio) or a TCP bridge. URLs (``docs/drivers.md``):

* ``serial:///dev/ttyACM0?baud=115200`` or a bare path (``/dev/ttyACM0``, a pty's
  ``/dev/pts/7``): serial, 115200 8N1 unless ``baud`` says otherwise;
* ``tcp://host:port``: the same byte stream over TCP.

Control: on each fresh ``!Pos`` (about 10 Hz) the driver sends one ``Pos`` rate command. With a
tether setpoint (``command``) it runs the lab's proportional angle control and a proportional,
step-limited reel; with rates (``steer``, what the control loop
``missiond.executor.loop.Steering`` sends, or ``command_rates``) it passes them through. Rates
are clamped to the lab's limits (0.25 rad/s elevation, 0.2 rad/s azimuth) and the reel to
``max_length_step_counts`` per command.

Camera (``hal.camera.Camera``): ``aim_camera`` sets a pose; on each fresh ``!Pos`` the
driver sends a proportional ``Yaw`` rate (the airframe turns: it is the camera's heading)
and a ``Gimbal`` pitch rate towards it, from the yaw of ``!Attitude`` and the pitch of
``!Gimbal``, clamped to the lab's 0.4 and 0.3 rad/s. An aim not renewed within
``camera_aim_hold_s`` stops both rates (the ground station keeps the last rate otherwise).

Timeouts everywhere (the lab's executor waited forever): the first telemetry, every write,
take-off, landing; no ``!Pos`` for ``telemetry_timeout_s`` is link loss (readings carry
``Health.LINK_LOST``, commands raise ``LinkLost``) until telemetry resumes. Malformed or
truncated lines are counted in ``telemetry.stats`` and skipped.

Call from one event loop only.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
import urllib.parse
from collections.abc import AsyncIterator, Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any

from hal import fotokite_protocol as fp
from hal._settings import field_kinds, setting_number
from hal._tasks import cancel_tasks
from hal.camera import CameraPose, yaw_rate_towards
from hal.errors import (
    LinkLost,
    VehicleError,
    VehicleRejected,
    VehicleTimeout,
    carries_arguments,
    require_airborne,
    require_link,
)
from hal.fotokite_state import GroundStationTelemetry, ReelSteps
from hal.types import FlightPhase, TetherRates, TetherReading, TetherSetpoint
from hal.vehicle import Vehicle

# Flight modes in which the vehicle will not (or can no longer) fly.
_REFUSING_MODES = frozenset(
    {
        fp.FlightMode.EMERGENCY_LAND,
        fp.FlightMode.MOTOR_STOP_DISABLE,
        fp.FlightMode.BATTERY_TOO_LOW_TO_START,
        fp.FlightMode.NO_TETHER_POWER,
        fp.FlightMode.HARD_KILL,
        fp.FlightMode.TIMEOUT,
    }
)
_AIRBORNE_MODES = frozenset({fp.FlightMode.ANGLE, fp.FlightMode.ANGLE_RATE})


@dataclass(frozen=True, slots=True)
class FotokiteSettings:
    """Driver settings (SI units, radians). ``vehicle.settings`` in the daemon config maps
    onto these names, and the calibration's (``m_per_tick``, ``reel_offset_m``,
    ``azimuth_offset_rad``, ``azimuth_sign``)."""

    calibration: fp.Calibration = field(default_factory=fp.Calibration)
    telemetry_rate_hz: float = 10.0
    telemetry_timeout_s: float = 1.0      # no !Pos for this long: link lost
    write_timeout_s: float = 1.0
    startup_line_interval_s: float = 0.005
    # lab clamps
    max_elevation_rate_rad_s: float = 0.25
    max_azimuth_rate_rad_s: float = 0.2
    max_length_step_counts: int = 10      # per Pos command (the lab bang-banged +-3)
    max_yaw_rate_rad_s: float = 0.4
    max_gimbal_rate_rad_s: float = 0.3
    # camera pointing: proportional gains on the yaw and pitch errors, and how long an aim
    # stands without being renewed
    kp_yaw_per_s: float = 1.5
    kp_gimbal_per_s: float = 1.5
    camera_aim_hold_s: float = 0.5
    # setpoint control (the lab used Kp 0.25 / 0.2; these converge in seconds, not tens)
    kp_elevation_per_s: float = 1.0
    kp_azimuth_per_s: float = 1.0
    kp_length_per_s: float = 2.0
    # take-off and landing
    takeoff_refusal_wait_s: float = 0.5   # a refusing vehicle shows it within this time
    land_length_m: float = 0.3            # reel in to this length, then stop the motors
    motor_stop_repeats: int = 10          # the lab sent MotorStop 50 times at 50 ms
    motor_stop_interval_s: float = 0.05
    # the reel's capacity (the ground station does not report it): inf, unknown
    reel_length_m: float = math.inf
    # how much faster than the wall clock the station's world runs: 1 for a real one; a
    # simulated station's ``--time-scale`` (``missiond simulate fotokite``). Its rates are per
    # second of that world, while a ground robot stamps its reel samples in Unix time
    time_scale: float = 1.0


def settings_from_mapping(values: Mapping[str, Any]) -> FotokiteSettings:
    """``FotokiteSettings`` from a flat mapping (the daemon's ``vehicle.settings``); unknown
    names raise ``ValueError`` naming the known ones."""
    cal_names = {f.name for f in fields(fp.Calibration)}
    own_names = {f.name for f in fields(FotokiteSettings)} - {"calibration"}
    unknown = set(values) - cal_names - own_names
    if unknown:
        raise ValueError(
            f"unknown fotokite setting(s) {', '.join(sorted(unknown))}; "
            f"expected some of {', '.join(sorted(cal_names | own_names))}"
        )
    kinds = field_kinds(FotokiteSettings)
    cal = fp.Calibration(
        **{k: setting_number("fotokite", k, v, float) for k, v in values.items()
           if k in cal_names}
    )
    own = {k: setting_number("fotokite", k, v, kinds[k]) for k, v in values.items()
           if k in own_names}
    return replace(FotokiteSettings(calibration=cal), **own)


@dataclass(frozen=True, slots=True)
class Endpoint:
    kind: str        # "serial" | "tcp"
    target: str      # device path or host
    port: int = 0
    baud: int = 115200

    def __str__(self) -> str:
        return f"{self.target}:{self.port}" if self.kind == "tcp" else self.target


def parse_url(url: str) -> Endpoint:
    """``tcp://host:port``, ``serial:///dev/ttyX?baud=N`` or a bare device path."""
    if url.startswith("/"):
        return Endpoint("serial", url)
    u = urllib.parse.urlsplit(url)
    if u.scheme == "tcp":
        if not u.hostname or u.port is None:
            raise ValueError(f"fotokite url {url!r}: expected tcp://host:port")
        return Endpoint("tcp", u.hostname, u.port)
    if u.scheme == "serial":
        if not u.path:
            raise ValueError(f"fotokite url {url!r}: expected serial:///dev/ttyACM0?baud=115200")
        q = urllib.parse.parse_qs(u.query)
        try:
            baud = int(q.get("baud", ["115200"])[0])
        except ValueError:
            raise ValueError(f"fotokite url {url!r}: baud must be an integer") from None
        return Endpoint("serial", u.path, baud=baud)
    raise ValueError(
        f"fotokite url {url!r}: expected tcp://host:port, serial:///dev/ttyACM0?baud=115200 "
        "or a device path"
    )


class FotokiteVehicle:
    """A Fotokite Pro through its ground station. ``telemetry`` is what it last said
    (``hal.fotokite_state.GroundStationTelemetry``: values, readings, line counts)."""

    def __init__(self, url: str, settings: FotokiteSettings | None = None) -> None:
        self.url = url
        self.endpoint = parse_url(url)
        self.settings = settings or FotokiteSettings()
        self.telemetry = GroundStationTelemetry(self.settings.calibration,
                                                self.settings.telemetry_timeout_s)
        self.reel = ReelSteps()
        self._reader: asyncio.StreamReader | None = None
        self._writer: asyncio.StreamWriter | None = None
        self._tasks: list[asyncio.Task[None]] = []
        self._phase = FlightPhase.ON_GROUND
        self._link_lost: str | None = None
        self._target: TetherSetpoint | None = None
        self._landing = False
        self._closed = False
        self._aim: CameraPose | None = None
        self._aim_t = -math.inf

    @property
    def cal(self) -> fp.Calibration:
        return self.settings.calibration

    # ------------------------------------------------------------ the Vehicle protocol

    @carries_arguments
    async def connect(self, *, timeout_s: float) -> None:
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        try:
            async with asyncio.timeout(timeout_s):
                self._reader, self._writer = await self._open()
        except TimeoutError:
            raise VehicleTimeout(
                f"could not open {self.endpoint} within {timeout_s} s", call="connect"
            ) from None
        except OSError as exc:
            raise LinkLost(f"cannot open {self.endpoint}: {exc}", call="connect",
                           reason=str(exc)) from exc
        tm = self.telemetry
        self._tasks.append(loop.create_task(self._read_loop(), name="fotokite-reader"))
        for cmd in fp.startup_sequence(self.settings.telemetry_rate_hz):
            await self._send(cmd, call="connect")
            await asyncio.sleep(self.settings.startup_line_interval_s)
        try:
            async with asyncio.timeout(max(0.0, deadline - loop.time())):
                while tm.latest() is None or tm.flight_status is None:
                    if self._link_lost is not None:
                        raise LinkLost(f"connect: {self.endpoint}: {self._link_lost}",
                                       call="connect", reason=self._link_lost)
                    tm.any_line.clear()
                    await tm.any_line.wait()
        except TimeoutError:
            what = "!Pos" if tm.latest() is None else "!FlightStatus"
            raise VehicleTimeout(
                f"no {what} telemetry from {self.endpoint} within {timeout_s} s; is the ground "
                f"station in remote-control mode? ({tm.stats['lines']} lines received, "
                f"{tm.stats['malformed']} malformed)",
                call="connect",
            ) from None
        self._tasks.append(loop.create_task(self._watchdog(), name="fotokite-watchdog"))
        mode = tm.flight_mode()
        self._phase = (
            FlightPhase.FLYING if mode in _AIRBORNE_MODES else FlightPhase.ON_GROUND
        )

    @carries_arguments
    async def take_off(self, *, timeout_s: float) -> None:
        self._require_link("take_off")
        self._refuse_if_refusing("take_off")
        if self._phase in (FlightPhase.FLYING, FlightPhase.HOLDING):
            return
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        # the ground station's own tether controller flies the take-off
        await self._send(fp.pset(fp.PARAM_GS_TETHER_CONTROLLER, 1.0), call="take_off")
        await self._send(fp.Command("Pcommit"), call="take_off")
        await self._send(fp.Command("StartTakeoff"), call="take_off")
        self._phase = FlightPhase.TAKING_OFF
        try:
            async with asyncio.timeout(timeout_s):
                while True:
                    await self._next_pos("take_off")
                    mode = self._mode()
                    if mode in _REFUSING_MODES:
                        self._phase = FlightPhase.ON_GROUND
                        self._refuse_if_refusing("take_off")
                    if mode == fp.FlightMode.ANGLE_RATE:
                        break
                    if (
                        mode == fp.FlightMode.IDLE
                        and loop.time() - t0 > self.settings.takeoff_refusal_wait_s
                        and loop.time() - t0 > 3 * self.settings.telemetry_timeout_s
                    ):
                        self._phase = FlightPhase.ON_GROUND
                        raise VehicleRejected(
                            f"{self.endpoint} stayed in flight mode IDLE after StartTakeoff",
                            call="take_off", reason=fp.flight_mode_name(mode),
                        )
        except TimeoutError:
            if self._mode() == fp.FlightMode.IDLE:
                self._phase = FlightPhase.ON_GROUND
            raise VehicleTimeout(
                f"take-off not complete within {timeout_s} s (flight mode "
                f"{fp.flight_mode_name(self._mode())})",
                call="take_off",
            ) from None
        await self._send(fp.pset(fp.PARAM_GS_TETHER_CONTROLLER, 0.0), call="take_off")
        await self._send(fp.Command("Pcommit"), call="take_off")
        self._phase = FlightPhase.HOLDING

    @carries_arguments
    async def command(self, setpoint: TetherSetpoint) -> None:
        self._require_flying("command")
        self._target = setpoint
        self._phase = FlightPhase.FLYING

    @carries_arguments
    async def command_rates(self, rates: TetherRates) -> None:
        """Send one ``Pos`` now: rates clamped to the lab's limits; the reel rate becomes a
        length step in counts over the time since the previous rate command, in the
        station's seconds (``time_scale`` of them per wall-clock second: the rates are per
        second of the station's world, and a station X times faster takes X times the step
        in a command, as many as it would over the same world time at its own pace)."""
        self._require_flying("command_rates")
        self._target = None
        self._phase = FlightPhase.FLYING
        now = asyncio.get_running_loop().time()
        scale = self.settings.time_scale
        dt = self.reel.interval_s(now) * scale
        await self._send_rates(
            rates.elevation_rate_rad_s, rates.azimuth_rate_rad_s, rates.length_rate_m_s * dt,
            call="command_rates",
            max_counts=max(1, round(self.settings.max_length_step_counts * scale)),
        )

    def readings(self) -> AsyncIterator[TetherReading]:
        return self.telemetry.readings()

    @carries_arguments
    async def steer(self, rates: TetherRates, setpoint: TetherSetpoint | None) -> None:
        """The ground station takes rates natively."""
        await self.command_rates(rates)

    def clock(self) -> float:
        return time.monotonic()  # the event loop's clock, which stamps the readings

    def latest(self) -> TetherReading | None:
        return self.telemetry.latest()

    def phase(self) -> FlightPhase:
        return self._phase

    def reel_length_m(self) -> float:
        """The ``reel_length_m`` setting (``math.inf``: unknown)."""
        return self.settings.reel_length_m

    @property
    def time_scale(self) -> float:
        """The ``time_scale`` setting: seconds of the station's world per wall-clock second
        (1 on hardware), as the in-process simulated vehicle's ``time_scale``."""
        return self.settings.time_scale

    @carries_arguments
    async def hold(self) -> None:
        self._target = None
        self.reel.restart()
        if self._phase in (FlightPhase.FLYING, FlightPhase.TAKING_OFF):
            self._phase = FlightPhase.HOLDING
        if self._writer is not None and self._link_lost is None:
            await self._send(fp.pos(0.0, 0.0, 0), call="hold")

    @carries_arguments
    async def land(self, *, timeout_s: float) -> None:
        self._require_link("land")
        if self._phase in (FlightPhase.ON_GROUND, FlightPhase.LANDED):
            return
        self._target = None
        self._landing = True
        self._phase = FlightPhase.LANDING
        s = self.settings
        try:
            async with asyncio.timeout(timeout_s):
                await self._send(fp.pset(fp.PARAM_GS_TETHER_CONTROLLER, 1.0), call="land")
                await self._send(fp.Command("Pcommit"), call="land")
                while True:
                    r = await self._next_pos("land")
                    if r.tether_length_m <= s.land_length_m or self._mode() == fp.FlightMode.IDLE:
                        break
                    await self._send(fp.pos(0.0, 0.0, -s.max_length_step_counts), call="land")
                await self.motor_stop()
                self._phase = FlightPhase.LANDING
                while self._mode() != fp.FlightMode.IDLE:
                    await self._next_pos("land")
        except TimeoutError:
            last = self.telemetry.latest()
            raise VehicleTimeout(
                f"landing not complete within {timeout_s} s (tether "
                f"{last.tether_length_m if last else math.nan:.2f} m, flight "
                f"mode {fp.flight_mode_name(self._mode())})",
                call="land",
            ) from None
        finally:
            self._landing = False
        self._phase = FlightPhase.LANDED

    @carries_arguments
    async def motor_stop(self) -> None:
        """Stop the propellers now, wherever the vehicle is (``MotorStop``, repeated as the lab
        did). An emergency action: a vehicle in the air falls."""
        s = self.settings
        for _ in range(s.motor_stop_repeats):
            await self._send(fp.Command("MotorStop"), call="motor_stop")
            await asyncio.sleep(s.motor_stop_interval_s)
        self._target = None
        self._phase = FlightPhase.LANDED

    @carries_arguments
    async def yaw_rate(self, rate_rad_s: float) -> None:
        """Vehicle yaw rate (``Yaw``), clamped to ``max_yaw_rate_rad_s``."""
        lim = self.settings.max_yaw_rate_rad_s
        await self._send(fp.yaw(round(max(-lim, min(lim, rate_rad_s)), 4)), call="yaw_rate")

    @carries_arguments
    async def gimbal_rates(self, pitch_rate_rad_s: float, roll_rate_rad_s: float) -> None:
        """Gimbal rates (``Gimbal pitch,roll``), clamped to ``max_gimbal_rate_rad_s``."""
        lim = self.settings.max_gimbal_rate_rad_s
        p = round(max(-lim, min(lim, pitch_rate_rad_s)), 4)
        r = round(max(-lim, min(lim, roll_rate_rad_s)), 4)
        await self._send(fp.Command("Gimbal", (p, r)), call="gimbal_rates")

    @carries_arguments
    async def aim_camera(self, pose: CameraPose) -> None:
        """Point the camera at ``pose`` (module docstring: sent on the next ``!Pos``)."""
        self._require_link("aim_camera")
        self._aim = pose
        self._aim_t = asyncio.get_running_loop().time()

    def camera_pose(self) -> CameraPose | None:
        """The heading from ``!Attitude`` and the pitch from ``!Gimbal`` (None before both)."""
        att, g = self.telemetry.attitude, self.telemetry.gimbal
        if att is None or g is None:
            return None
        return CameraPose(self.cal.azimuth_rad(fp.attitude_yaw_rad(att)), fp.gimbal_pitch_rad(g))

    async def _point_camera(self, now: float) -> None:
        aim, s = self._aim, self.settings
        if aim is None:
            return
        if now - self._aim_t > s.camera_aim_hold_s:
            self._aim = None
            await self.yaw_rate(0.0)
            await self.gimbal_rates(0.0, 0.0)
            return
        pose = self.camera_pose()
        if pose is None:
            return
        turn = yaw_rate_towards(pose.yaw_rad, aim.yaw_rad, gain_per_s=s.kp_yaw_per_s,
                                max_rate_rad_s=s.max_yaw_rate_rad_s)
        tilt_up = s.kp_gimbal_per_s * (aim.pitch_rad - pose.pitch_rad)
        await self.yaw_rate(self.cal.azimuth_sign * turn)  # in the ground station's sense
        await self.gimbal_rates(-tilt_up, 0.0)  # positive tilts down

    async def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        w = self._writer
        if w is not None and not w.is_closing():
            with contextlib.suppress(Exception):
                w.write(fp.encode_command(fp.Command("stop")))
                async with asyncio.timeout(self.settings.write_timeout_s):
                    await w.drain()
        await cancel_tasks(self._tasks, self.endpoint)
        if w is not None:
            w.close()
            with contextlib.suppress(Exception):
                async with asyncio.timeout(self.settings.write_timeout_s):
                    await w.wait_closed()
        self._writer = self._reader = None

    # ------------------------------------------------------------ I/O

    async def _open(self) -> tuple[asyncio.StreamReader, asyncio.StreamWriter]:
        ep = self.endpoint
        if ep.kind == "tcp":
            return await asyncio.open_connection(ep.target, ep.port)
        import serial_asyncio  # lazy: only serial users need it

        r, w = await serial_asyncio.open_serial_connection(url=ep.target, baudrate=ep.baud)
        return r, w

    async def _send(self, cmd: fp.Command, *, call: str) -> None:
        w = self._writer
        if w is None or w.is_closing():
            why = self._link_lost or "not connected"
            raise LinkLost(f"{call}: {self.endpoint} is not open: {why}", call=call, reason=why)
        w.write(fp.encode_command(cmd))
        try:
            async with asyncio.timeout(self.settings.write_timeout_s):
                await w.drain()
        except TimeoutError:
            raise VehicleTimeout(
                f"write to {self.endpoint} blocked for {self.settings.write_timeout_s} s",
                call=call,
            ) from None
        except (ConnectionError, OSError) as exc:
            self._lose_link(f"write failed: {exc}")
            raise LinkLost(f"write to {self.endpoint} failed: {exc}", call=call,
                           reason=str(exc)) from exc

    async def _send_rates(
        self, elevation_rate: float, azimuth_rate: float, length_delta_m: float, *, call: str,
        max_counts: int | None = None,
    ) -> None:
        s = self.settings
        er = max(-s.max_elevation_rate_rad_s, min(s.max_elevation_rate_rad_s, elevation_rate))
        ar = max(-s.max_azimuth_rate_rad_s, min(s.max_azimuth_rate_rad_s, azimuth_rate))
        step = self.reel.step(length_delta_m, self.cal.m_per_tick,
                              s.max_length_step_counts if max_counts is None else max_counts)
        if not (math.isfinite(er) and math.isfinite(ar)):
            raise VehicleRejected(f"non-finite rate command ({elevation_rate}, {azimuth_rate})",
                                  call=call, reason="non-finite rate")
        await self._send(
            fp.pos(round(er, 4), round(self.cal.azimuth_sign * ar, 4), step), call=call
        )

    async def _read_loop(self) -> None:
        assert self._reader is not None
        reader = self._reader
        try:
            while True:
                data = await reader.read(4096)
                if not data:
                    self._lose_link("the ground station closed the connection")
                    return
                for line in self.telemetry.lines(data):
                    await self._line(line)
        except (ConnectionError, OSError) as exc:
            self._lose_link(f"read failed: {exc}")

    async def _line(self, line: bytes) -> None:
        now = asyncio.get_running_loop().time()
        msg = self.telemetry.line(line, now)
        if isinstance(msg, fp.FlightStatus):
            self._reconcile_phase(msg.flight_mode)
        elif isinstance(msg, fp.Pos):
            r = self.telemetry.reading(msg, now)
            if r is None:
                return  # no length yet: not a reading
            self._link_lost = None
            if self._target is not None and not self._landing:
                try:
                    await self._control(r, self._target)
                except VehicleError:
                    pass  # the watchdog reports a dead link; the next !Pos retries
            try:
                await self._point_camera(now)
            except VehicleError:
                pass  # as for the control: the next !Pos retries

    async def _control(self, r: TetherReading, sp: TetherSetpoint) -> None:
        s = self.settings
        dt = 1.0 / max(1.0, s.telemetry_rate_hz)
        e_el = sp.elevation_rad - r.elevation_rad
        e_az = math.remainder(sp.azimuth_rad - r.azimuth_rad, 2 * math.pi)
        e_len = sp.tether_length_m - r.tether_length_m
        await self._send_rates(
            s.kp_elevation_per_s * e_el, s.kp_azimuth_per_s * e_az,
            s.kp_length_per_s * e_len * dt, call="command",
        )

    async def _watchdog(self) -> None:
        period = min(0.05, self.settings.telemetry_timeout_s / 4)
        loop = asyncio.get_running_loop()
        while True:
            await asyncio.sleep(period)
            silent_s = loop.time() - self.telemetry.reading_t
            if self._link_lost is None and silent_s > self.settings.telemetry_timeout_s:
                self._lose_link(
                    f"no !Pos telemetry from {self.endpoint} for "
                    f"{self.settings.telemetry_timeout_s} s"
                )

    def _lose_link(self, why: str) -> None:
        if self._link_lost is not None:
            return
        self._link_lost = why
        now = time.monotonic()
        try:
            now = asyncio.get_running_loop().time()
        except RuntimeError:
            pass
        self.telemetry.link_lost(now)

    def _reconcile_phase(self, mode: int) -> None:
        if mode == fp.FlightMode.IDLE and self._phase in (
            FlightPhase.FLYING, FlightPhase.HOLDING
        ):
            self._phase = FlightPhase.LANDED  # the motors stopped under us

    # ------------------------------------------------------------ helpers

    def _mode(self) -> int:
        return self.telemetry.flight_mode()

    async def _next_pos(self, call: str) -> TetherReading:
        fresh = self.telemetry.fresh_reading
        fresh.clear()
        await fresh.wait()
        self._require_link(call)
        latest = self.telemetry.latest()
        assert latest is not None
        return latest

    def _require_link(self, call: str) -> None:
        require_link(call, self.endpoint, connected=self._writer is not None,
                     lost=self._link_lost)

    def _refuse_if_refusing(self, call: str) -> None:
        mode = self._mode()
        if mode in _REFUSING_MODES:
            name = fp.flight_mode_name(mode)
            raise VehicleRejected(
                f"{call} refused by {self.endpoint}: flight mode {name}", call=call, reason=name
            )

    def _require_flying(self, call: str) -> None:
        self._require_link(call)
        require_airborne(call, self._phase)


def _satisfies_the_vehicle_protocol(v: FotokiteVehicle) -> Vehicle:
    return v  # mypy checks the structural match here
