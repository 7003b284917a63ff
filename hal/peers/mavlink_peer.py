"""A simulated MAVLink vehicle: the simulated world as a PX4 autopilot with a reel, on UDP.

It listens on one UDP port and answers every sender it has heard from in the last few
seconds, so MAVSDK and a pymavlink side channel can share it. What it sends (what MAVSDK needs
from a peer, ``docs/drivers.md``):

* ``HEARTBEAT`` from component 1 as ``MAV_AUTOPILOT_PX4`` / ``MAV_TYPE_QUADROTOR``,
  ``base_mode`` with ``CUSTOM_MODE_ENABLED`` (+ ``SAFETY_ARMED``), PX4 ``custom_mode``;
* ``COMMAND_ACK`` for every ``COMMAND_LONG`` (``DO_SET_MODE``, ``COMPONENT_ARM_DISARM``,
  ``NAV_TAKEOFF``, ``NAV_LAND``; ``REQUEST_MESSAGE`` / ``SET_MESSAGE_INTERVAL`` accepted, others
  UNSUPPORTED); a refusal is a ``STATUSTEXT`` with the reason, then the ack;
* on each fresh sensor sample (10 Hz): ``LOCAL_POSITION_NED`` (truth, about the reel),
  ``EXTENDED_SYS_STATE``, ``WINCH_STATUS`` (sensed reel length) and ``NAMED_VALUE_FLOAT``
  ``TETH_EL`` then ``TETH_AZ`` (sensed angles), the convention of ``hal.mavlink_conventions``,
  and ``GIMBAL_DEVICE_ATTITUDE_STATUS`` (the gimbal's earth-frame attitude);
* ``MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW`` points the gimbal, which turns at its rate limits
  (``hal.sim.camera.SimCamera``).

It flies ``SET_POSITION_TARGET_LOCAL_NED`` in OFFBOARD (holding if setpoints stop for
``offboard_loss_s``, as PX4's ``COM_OF_LOSS_T``), takes off to AUTO_LOITER and lands to
disarmed.

Faults (thread-safe): ``stop_heartbeat``, ``set_silent``, ``refuse_arming``.
"""

from __future__ import annotations

import contextlib
import math
import select
import socket
import time
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from hal.mavlink_conventions import (
    AUTO_LAND,
    AUTO_LOITER,
    AUTO_TAKEOFF,
    NAME_AZIMUTH,
    NAME_ELEVATION,
    OFFBOARD,
    POSCTL,
    POSITION_IGNORED,
    gimbal_quaternion,
    ned_from_world,
    pose_from_pitchyaw_params,
    px4_custom_mode,
    world_from_ned,
)
from hal.mavlink_link import MavlinkCodec
from hal.peers._thread import PeerThread
from hal.peers.model import FlightModel
from hal.sim.camera import SimCamera
from hal.types import FlightPhase, TetherReading

M = mavlink
_CLIENT_TTL_S = 5.0
_TEMPERATURE_UNKNOWN = 32767  # WINCH_STATUS.temperature: INT16_MAX, "unknown"


@dataclass(frozen=True, slots=True)
class MavlinkPeerConfig:
    system_id: int = 1
    heartbeat_rate_hz: float = 2.0
    offboard_loss_s: float = 1.0
    step_s: float = 0.01
    time_scale: float = 1.0


@dataclass
class _Port:
    """The peer's UDP socket and the clients heard from (address -> monotonic time)."""

    sock: socket.socket | None = None
    clients: dict[tuple[str, int], float] = field(default_factory=dict)
    url: str = ""


@dataclass
class _Setpoint:
    """The last offboard position setpoint, local NED metres, and when it came."""

    ned_m: tuple[float, float, float] | None = None
    received_s: float = -math.inf


@dataclass
class _Velocity:
    """The last position sent, for the velocity of the next ``LOCAL_POSITION_NED``."""

    ned_m: tuple[float, float, float] | None = None
    t_s: float = 0.0


@dataclass
class _Faults:
    """What the tests made the autopilot do wrong."""

    heartbeat: bool = True              # False: the heartbeat stopped
    silent: bool = False                # send nothing at all
    refuse_arming: str | None = None    # deny arming with this STATUSTEXT


class MavlinkPeer(PeerThread[MavlinkPeerConfig]):
    """One simulated autopilot. ``start()`` / ``stop()`` or a context manager; ``stop()``
    re-raises an exception of the peer thread."""

    peer_name = "mavlink peer"

    def __init__(self, model: FlightModel, config: MavlinkPeerConfig | None = None) -> None:
        super().__init__()
        self.model = model
        self.config = config or MavlinkPeerConfig()
        self.origin_m = model.reel_m()
        self._port = _Port()
        self._codec = MavlinkCodec(self, self.config.system_id, M.MAV_COMP_ID_AUTOPILOT1)
        self.custom_mode = POSCTL
        self.armed = False
        self._t0 = time.monotonic()
        self._next_heartbeat = 0.0
        self._setpoint = _Setpoint()
        self._velocity = _Velocity()
        self.commands: list[tuple[int, int]] = []   # (command, result) as answered
        self.setpoints_received = 0
        self.modes_seen: set[int] = set()          # custom modes as heartbeats showed them
        self._faults = _Faults()
        self.camera = SimCamera()  # the gimbal, world frame (``hal.camera``)

    @property
    def url(self) -> str:
        """``udpout://host:port`` for the drivers ("" before ``listen``)."""
        return self._port.url

    # ------------------------------------------------------------ lifecycle

    def listen(self, host: str = "127.0.0.1", port: int = 0) -> str:
        """Bind UDP (port 0: ephemeral); returns ``udpout://host:port`` for the drivers."""
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind((host, port))
        s.setblocking(False)
        self._port.sock = s
        self._port.url = f"udpout://{host}:{s.getsockname()[1]}"
        return self.url

    def _open_default(self) -> None:
        if self._port.sock is None:
            self.listen()

    def _close(self) -> None:
        if self._port.sock is not None:
            with contextlib.suppress(OSError):
                self._port.sock.close()
            self._port.sock = None

    # ------------------------------------------------------------ faults

    def stop_heartbeat(self, stopped: bool = True) -> None:
        with self._lock:
            self._faults.heartbeat = not stopped

    def set_silent(self, silent: bool = True) -> None:
        with self._lock:
            self._faults.silent = silent

    def refuse_arming(self, reason: str | None) -> None:
        """Deny arming with this ``STATUSTEXT`` (None: arm again)."""
        with self._lock:
            self._faults.refuse_arming = reason

    # ------------------------------------------------------------ I/O

    def write(self, buf: bytes) -> None:
        """pymavlink's output file: one datagram to every live client."""
        if self._port.sock is None or self._faults.silent:
            return
        now = time.monotonic()
        for addr, seen in list(self._port.clients.items()):
            if now - seen > _CLIENT_TTL_S:
                del self._port.clients[addr]
                continue
            with contextlib.suppress(OSError):
                self._port.sock.sendto(buf, addr)

    def _io(self, timeout_s: float) -> None:
        assert self._port.sock is not None
        readable, _, _ = select.select([self._port.sock], [], [], timeout_s)
        if readable:
            self._receive()

    def _receive(self) -> None:
        assert self._port.sock is not None
        while True:
            try:
                data, addr = self._port.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # ICMP unreachable from a client that went away
                continue
            with self._lock:
                self._port.clients[(str(addr[0]), int(addr[1]))] = time.monotonic()
                try:
                    msgs = self._codec.parse(data)
                except Exception:
                    msgs = []
                for msg in msgs:
                    self._message(msg)

    # ------------------------------------------------------------ protocol (under the lock)

    def _time_boot_ms(self) -> int:
        return int((time.monotonic() - self._t0) * 1000) & 0xFFFFFFFF

    def _message(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "COMMAND_LONG":
            if msg.target_system not in (0, self.config.system_id):
                return
            self._command(msg)
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            if msg.target_system not in (0, self.config.system_id):
                return
            self.setpoints_received += 1
            self._setpoint.received_s = time.monotonic()
            position = not msg.type_mask & POSITION_IGNORED
            if position and msg.coordinate_frame == M.MAV_FRAME_LOCAL_NED:
                self._setpoint.ned_m = (float(msg.x), float(msg.y), float(msg.z))
                if self.custom_mode == OFFBOARD:
                    self._fly_setpoint()

    def _ack(self, command: int, result: int, reason: str = "") -> None:
        if reason:
            self._codec.mav.statustext_send(M.MAV_SEVERITY_CRITICAL, reason.encode()[:50])
        self._codec.mav.command_ack_send(command, result)
        self.commands.append((command, result))

    def _command(self, msg: Any) -> None:
        c = msg.command
        if c == M.MAV_CMD_DO_SET_MODE:
            mode = px4_custom_mode(int(msg.param2), int(msg.param3))
            if mode == OFFBOARD and time.monotonic() - self._setpoint.received_s > 0.5:
                self._ack(c, M.MAV_RESULT_DENIED, "Offboard: no setpoints received")
                return
            self._ack(c, M.MAV_RESULT_ACCEPTED)
            self.custom_mode = mode
            if mode == OFFBOARD:
                self._fly_setpoint()
            elif mode == AUTO_LOITER:
                self.model.hold()
            elif mode == AUTO_LAND:
                self.model.land()
        elif c == M.MAV_CMD_COMPONENT_ARM_DISARM:
            if msg.param1 >= 0.5:
                if self._faults.refuse_arming is not None:
                    self._ack(c, M.MAV_RESULT_DENIED, self._faults.refuse_arming)
                    return
                self.armed = True
            else:
                if self.model.phase not in (FlightPhase.ON_GROUND, FlightPhase.LANDED):
                    self._ack(c, M.MAV_RESULT_DENIED, "Disarming denied: not landed")
                    return
                self.armed = False
            self._ack(c, M.MAV_RESULT_ACCEPTED)
        elif c == M.MAV_CMD_NAV_TAKEOFF:
            if not self.armed:
                self._ack(c, M.MAV_RESULT_DENIED, "Takeoff denied: disarmed")
                return
            reason = self.model.take_off()
            if reason is not None:
                self._ack(c, M.MAV_RESULT_DENIED, f"Takeoff denied: {reason}")
                return
            self._ack(c, M.MAV_RESULT_ACCEPTED)
            self.custom_mode = AUTO_TAKEOFF
        elif c == M.MAV_CMD_NAV_LAND:
            self._ack(c, M.MAV_RESULT_ACCEPTED)
            self.custom_mode = AUTO_LAND
            self.model.land()
        elif c in (M.MAV_CMD_REQUEST_MESSAGE, M.MAV_CMD_SET_MESSAGE_INTERVAL):
            self._ack(c, M.MAV_RESULT_ACCEPTED)
        elif c == M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW:
            if not all(math.isfinite(v) for v in (msg.param1, msg.param2)):
                self._ack(c, M.MAV_RESULT_DENIED, "Gimbal: pitch and yaw angles required")
                return
            self._ack(c, M.MAV_RESULT_ACCEPTED)
            self.camera.aim(pose_from_pitchyaw_params(float(msg.param1), float(msg.param2)))
        else:
            self._ack(c, M.MAV_RESULT_UNSUPPORTED)

    def _fly_setpoint(self) -> None:
        if self._setpoint.ned_m is None or not self.armed:
            return
        if self.model.phase in (FlightPhase.FLYING, FlightPhase.HOLDING):
            self.model.command_position(world_from_ned(self._setpoint.ned_m, self.origin_m))

    def _step(self, dt_s: float, now: float) -> None:
        readings = self.model.step(dt_s)
        self.camera.step(dt_s)
        phase = self.model.phase
        # PX4 leaves AUTO_TAKEOFF for Hold, and disarms after landing
        if self.custom_mode == AUTO_TAKEOFF and phase is FlightPhase.HOLDING:
            self.custom_mode = AUTO_LOITER
        if phase is FlightPhase.LANDED and self.armed:
            self.armed = False
            self.custom_mode = AUTO_LOITER
        if self.custom_mode == OFFBOARD:
            if now - self._setpoint.received_s > self.config.offboard_loss_s:
                self.custom_mode = AUTO_LOITER  # COM_OF_LOSS_T failsafe: hold
                self.model.hold()
            elif phase is FlightPhase.HOLDING and self._setpoint.ned_m is not None:
                self._fly_setpoint()
        if self._faults.heartbeat and now >= self._next_heartbeat:
            self._next_heartbeat = now + 1.0 / self.config.heartbeat_rate_hz
            self._send_heartbeat()
        if readings:
            self._telemetry(readings[-1], now)

    def _send_heartbeat(self) -> None:
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        flying = self.model.phase not in (FlightPhase.ON_GROUND, FlightPhase.LANDED)
        self.modes_seen.add(self.custom_mode)
        self._codec.mav.heartbeat_send(
            M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base, self.custom_mode,
            M.MAV_STATE_ACTIVE if flying else M.MAV_STATE_STANDBY,
        )

    def landed_state(self) -> int:
        return int({
            FlightPhase.ON_GROUND: M.MAV_LANDED_STATE_ON_GROUND,
            FlightPhase.LANDED: M.MAV_LANDED_STATE_ON_GROUND,
            FlightPhase.TAKING_OFF: M.MAV_LANDED_STATE_TAKEOFF,
            FlightPhase.LANDING: M.MAV_LANDED_STATE_LANDING,
            FlightPhase.FLYING: M.MAV_LANDED_STATE_IN_AIR,
            FlightPhase.HOLDING: M.MAV_LANDED_STATE_IN_AIR,
        }[self.model.phase])

    def _telemetry(self, r: TetherReading, now: float) -> None:
        t_ms = self._time_boot_ms()
        ned = ned_from_world(self.model.position_m(), self.origin_m)
        if self._velocity.ned_m is not None and now > self._velocity.t_s:
            dt = now - self._velocity.t_s
            vel = tuple((a - b) / dt for a, b in zip(ned, self._velocity.ned_m, strict=True))
        else:
            vel = (0.0, 0.0, 0.0)
        self._velocity.ned_m, self._velocity.t_s = ned, now
        self._codec.mav.local_position_ned_send(t_ms, *ned, *vel)
        self._codec.mav.extended_sys_state_send(M.MAV_VTOL_STATE_MC, self.landed_state())
        self._codec.mav.winch_status_send(
            t_ms * 1000, r.tether_length_m, 0.0, math.nan, math.nan, math.nan,
            _TEMPERATURE_UNKNOWN,
            M.MAV_WINCH_STATUS_HEALTHY,
        )
        self._codec.mav.named_value_float_send(t_ms, NAME_ELEVATION.encode(), r.elevation_rad)
        self._codec.mav.named_value_float_send(t_ms, NAME_AZIMUTH.encode(), r.azimuth_rad)
        self._codec.mav.gimbal_device_attitude_status_send(
            0, 0, t_ms, M.GIMBAL_DEVICE_FLAGS_YAW_LOCK | M.GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME,
            list(gimbal_quaternion(self.camera.pose)), math.nan, math.nan, math.nan, 0)
