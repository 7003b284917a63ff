"""A simulated Fotokite Pro ground station: the simulated world behind the ASCII protocol of
``hal.fotokite_protocol``, on a pty (as a USB serial port appears) or a TCP port (as the lab's
bridge did).

What it does, as the lab's executor found the real one:

* a new TCP client first sees the shell prompt ``nsh> `` (no line end) that glues onto the
  next line; ``Pset`` is echoed as ``!Param``;
* it answers nothing until the client sends ``RemoteControl start`` (ground mode goes to
  REMOTE_CONTROLLED, 10); ``stop`` ends remote control and all streams;
* each ``Get_*`` starts its stream; ``Pset 117,rate`` sets its rate (0 stops all streams);
  telemetry lines go out as ``!Header v1,...\\r\\n`` on each fresh sensor sample of the world
  (10 Hz), several lines per write;
* ``Pos`` / ``PosV`` / ``PosH`` / ``PosL`` / ``Pos2`` set rates and reel the tether; a rate
  command older than ``command_timeout_s`` is dropped (the vehicle holds and the
  NO_SYNC_CMDS flag is raised);
* ``StartTakeoff`` from IDLE takes off (flight mode ANGLE during the climb, then ANGLE_RATE);
  a refused take-off shows as the flight mode of the reason (``refuse_takeoff``);
  ``MotorStop`` stops the propellers (IDLE);
* ``Yaw rate`` turns the vehicle (its camera heading) and ``Gimbal pitchRate,rollRate`` /
  ``GimbalPitch rate`` tilt the gimbal, at the airframe's and gimbal's rate limits
  (``hal.sim.camera.SimCamera``), dropped after ``command_timeout_s`` as the tether rates
  are; ``!Attitude`` reports the yaw in the initialisation frame, ``!Gimbal`` the pitch.

Faults for tests (thread-safe): ``set_silent`` (the port stays open, nothing is sent),
``inject`` (raw bytes, e.g. garbage), ``drop_mid_line`` (the next line is cut in half, then
silence), ``set_flags`` (``!FlightStatus`` flag bits), ``refuse_takeoff``.
"""

from __future__ import annotations

import contextlib
import math
import os
import select
import socket
import time
import tty
from dataclasses import dataclass, field

from hal import fotokite_protocol as fp
from hal.peers._thread import PeerThread
from hal.peers.model import FlightModel
from hal.sim.camera import SimCamera
from hal.types import FlightPhase, TetherRates, TetherReading


@dataclass(frozen=True, slots=True)
class PeerConfig:
    calibration: fp.Calibration = fp.Calibration()
    command_timeout_s: float = 0.5
    step_s: float = 0.01
    # the ground station's own reel loop on a PosL target: m/s per m of error
    reel_gain_per_s: float = 4.0
    ground_battery_v: float = 24.0
    backup_battery_v: float = 4.1
    time_scale: float = 1.0


@dataclass
class _Port:
    """The peer's end of the byte stream: a TCP listener and its one client, or a pty."""

    listener: socket.socket | None = None
    client: socket.socket | None = None
    pty_master: int | None = None
    pty_slave: int | None = None
    url: str = ""


@dataclass
class _Rates:
    """The rates as last commanded (the ground station's frame) and the reel's target."""

    elevation_rad_s: float = 0.0
    azimuth_rad_s: float = 0.0
    reel_velocity_m_s: float | None = None
    reel_target_m: float | None = None
    commanded_s: float = -math.inf   # monotonic time of the last rate command


@dataclass
class _Faults:
    """What the tests made the ground station do wrong."""

    silent: bool = False                 # send nothing (the port stays open)
    cut_next: bool = False               # cut the next telemetry line in half, then silence
    inject: list[bytes] = field(default_factory=list)  # raw bytes to send
    flags: int = 0                       # !FlightStatus flag bits
    refuse_mode: int | None = None       # refuse take-off showing this flight mode


class FotokitePeer(PeerThread[PeerConfig]):
    """One simulated ground station; serves one client at a time. Use as a context manager or
    ``start()`` / ``stop()``; ``stop()`` re-raises an exception of the peer thread."""

    peer_name = "fotokite peer"

    def __init__(self, model: FlightModel, config: PeerConfig | None = None) -> None:
        super().__init__()
        self.model = model
        self.config = config or PeerConfig()
        self.cal = self.config.calibration
        self._port = _Port()
        # protocol state
        self._splitter = fp.LineSplitter()
        self.remote_controlled = False
        self.streams: set[str] = set()
        self.telemetry_rate_hz = 10.0
        self.gs_tether_controller = True
        self.received: list[fp.Command] = []
        self.malformed_commands = 0
        self._rates = _Rates()
        self._started_s = time.monotonic()
        self._faults = _Faults()
        # the camera heading and gimbal pitch, world frame (``hal.camera``)
        self.camera = SimCamera(yaw_rate_max_rad_s=0.4, pitch_rate_max_rad_s=0.3)
        self._camera_commanded_s = -math.inf

    @property
    def url(self) -> str:
        """Where a driver connects: ``tcp://host:port`` or the pty's path ("" before)."""
        return self._port.url

    # ------------------------------------------------------------ transports

    def listen_tcp(self, host: str = "127.0.0.1", port: int = 0) -> str:
        """Listen on TCP (port 0: ephemeral); returns ``tcp://host:port``."""
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind((host, port))
        s.listen(1)
        s.setblocking(False)
        self._port.listener = s
        self._port.url = f"tcp://{host}:{s.getsockname()[1]}"
        return self.url

    def open_pty(self) -> str:
        """Open a pseudo-terminal in raw mode; returns the path a client opens as its serial
        port (``/dev/pts/N``)."""
        master, slave = os.openpty()
        tty.setraw(slave)
        tty.setraw(master)
        os.set_blocking(master, False)
        self._port.pty_master, self._port.pty_slave = master, slave
        self._port.url = os.ttyname(slave)
        return self.url

    # ------------------------------------------------------------ lifecycle (PeerThread)

    def _open_default(self) -> None:
        if not self.url:
            self.listen_tcp()

    def _close(self) -> None:
        for s in (self._port.client, self._port.listener):
            if s is not None:
                with contextlib.suppress(OSError):
                    s.close()
        for fd in (self._port.pty_master, self._port.pty_slave):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._port.client = self._port.listener = None
        self._port.pty_master = self._port.pty_slave = None

    # ------------------------------------------------------------ faults

    def set_silent(self, silent: bool = True) -> None:
        with self._lock:
            self._faults.silent = silent

    def inject(self, data: bytes) -> None:
        with self._lock:
            self._faults.inject.append(data)

    def drop_mid_line(self) -> None:
        """Send the first half of the next telemetry line, then fall silent."""
        with self._lock:
            self._faults.cut_next = True

    def set_flags(self, flags: int) -> None:
        with self._lock:
            self._faults.flags = int(flags)

    def refuse_takeoff(self, mode: fp.FlightMode | None) -> None:
        """Refuse ``StartTakeoff`` showing flight mode ``mode`` (None: accept again)."""
        with self._lock:
            self._faults.refuse_mode = None if mode is None else int(mode)
            self.model.refuse_takeoff = None if mode is None else fp.flight_mode_name(mode)

    # ------------------------------------------------------------ the thread

    def _fds(self) -> list[int]:
        fds = []
        if self._port.pty_master is not None:
            fds.append(self._port.pty_master)
        if self._port.listener is not None:
            fds.append(self._port.listener.fileno())
        if self._port.client is not None:
            fds.append(self._port.client.fileno())
        return fds

    def _io(self, timeout_s: float) -> None:
        readable, _, _ = select.select(self._fds(), [], [], timeout_s)
        for fd in readable:
            if self._port.listener is not None and fd == self._port.listener.fileno():
                conn, _ = self._port.listener.accept()
                conn.setblocking(False)
                conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                if self._port.client is not None:
                    self._port.client.close()
                self._port.client = conn
                with self._lock:
                    self._new_session()
            elif self._port.client is not None and fd == self._port.client.fileno():
                try:
                    data = self._port.client.recv(4096)
                except (BlockingIOError, InterruptedError):
                    continue
                except OSError:
                    data = b""
                if not data:
                    self._port.client.close()
                    self._port.client = None
                    with self._lock:
                        self._new_session()
                    continue
                with self._lock:
                    self._received(data)
            elif fd == self._port.pty_master:
                try:
                    data = os.read(fd, 4096)
                except (BlockingIOError, InterruptedError):
                    continue
                except OSError:  # no client has the slave open
                    time.sleep(timeout_s)
                    continue
                with self._lock:
                    self._received(data)

    def _send(self, data: bytes) -> None:
        if not data:
            return
        try:
            if self._port.client is not None:
                self._port.client.sendall(data)
            elif self._port.pty_master is not None:
                os.write(self._port.pty_master, data)
        except (BlockingIOError, BrokenPipeError, ConnectionResetError, OSError):
            pass  # a client that does not read loses telemetry, as on a real serial port

    # ------------------------------------------------------------ protocol (under the lock)

    def _new_session(self) -> None:
        # the shell prompt a previous client left (no line end): the driver must cope
        self._send(fp.SHELL_PROMPT.encode("ascii"))
        self._splitter = fp.LineSplitter()
        self.remote_controlled = False
        self.streams = set()
        self._faults.silent = False
        self._faults.cut_next = False
        self._zero_rates()

    def _received(self, data: bytes) -> None:
        for line in self._splitter.feed(data):
            cmd = fp.decode_command(line)
            if isinstance(cmd, fp.Malformed):
                self.malformed_commands += 1
                continue
            self.received.append(cmd)
            self._handle(cmd)

    def _zero_rates(self) -> None:
        self._rates.elevation_rad_s = self._rates.azimuth_rad_s = 0.0
        self._rates.reel_velocity_m_s = None
        self._rates.reel_target_m = None

    def _handle(self, cmd: fp.Command) -> None:
        v, a = cmd.verb, cmd.args
        now = time.monotonic()
        if v == "RemoteControl" and cmd.words[:1] == ("start",):
            self.remote_controlled = True
        elif v == "stop":
            self.remote_controlled = False
            self.streams = set()
            self._zero_rates()
            self.model.hold()
        elif not self.remote_controlled:
            return  # the real ground station ignores the client outside remote control
        elif v.startswith("Get_"):
            self.streams.add(v)
        elif v == "Pset":
            self._send(fp.encode_telemetry(fp.Param(f"{int(a[0])},{float(a[1])!r}")))
            if int(a[0]) == fp.PARAM_TELEMETRY_RATE_HZ:
                self.telemetry_rate_hz = float(a[1])
            elif int(a[0]) == fp.PARAM_GS_TETHER_CONTROLLER:
                self.gs_tether_controller = float(a[1]) != 0.0
        elif v in ("Pos", "PosV", "PosH", "PosL", "Pos2"):
            self._rate_command(v, a, now)
        elif v in ("Yaw", "Gimbal", "GimbalPitch"):
            self._camera_command(v, a, now)
        elif v == "StartTakeoff":
            self.model.take_off()
        elif v == "MotorStop":
            self._zero_rates()
            self.model.motor_stop()

    def _rate_command(self, verb: str, a: tuple[float | int, ...], now: float) -> None:
        length = self.model.latest.tether_length_m if self.model.latest else 0.0
        if verb == "Pos":
            self._rates.elevation_rad_s, self._rates.azimuth_rad_s = float(a[0]), float(a[1])
            self._reel_by(int(a[2]), length)
        elif verb == "PosV":
            self._rates.elevation_rad_s = float(a[0])
        elif verb == "PosH":
            self._rates.azimuth_rad_s = float(a[0])
        elif verb == "PosL":
            self._reel_by(int(a[0]), length)
        elif verb == "Pos2":
            self._rates.elevation_rad_s, self._rates.azimuth_rad_s = float(a[0]), float(a[1])
            # the reel's zero speed sits at -160 counts/s with an 80-count dead zone
            c = float(a[2]) - fp.POS2_REEL_STOP_COUNTS_S
            dead = fp.POS2_REEL_DEAD_ZONE_COUNTS_S
            c = 0.0 if abs(c) <= dead else c - math.copysign(dead, c)
            self._rates.reel_velocity_m_s = c * self.cal.m_per_tick
            self._rates.reel_target_m = None
        self._rates.commanded_s = now
        if self.model.phase in (FlightPhase.FLYING, FlightPhase.HOLDING):
            self._apply_rates()

    def _camera_command(self, verb: str, a: tuple[float | int, ...], now: float) -> None:
        """Yaw in the ground station's azimuth sense; gimbal pitch positive looking down."""
        if verb == "Yaw":
            self.camera.command_yaw_rate(self.cal.azimuth_sign * float(a[0]))
        else:
            self.camera.command_pitch_rate(-float(a[0]))
        self._camera_commanded_s = now

    def _reel_by(self, delta_counts: int, length_m: float) -> None:
        if delta_counts == 0 and self._rates.reel_target_m is None:
            return
        base = self._rates.reel_target_m if self._rates.reel_target_m is not None else length_m
        self._rates.reel_target_m = base + delta_counts * self.cal.m_per_tick
        self._rates.reel_velocity_m_s = None

    def _apply_rates(self) -> None:
        length = self.model.latest.tether_length_m if self.model.latest else 0.0
        if self._rates.reel_velocity_m_s is not None:
            length_rate = self._rates.reel_velocity_m_s
        elif self._rates.reel_target_m is not None:
            length_rate = self.config.reel_gain_per_s * (self._rates.reel_target_m - length)
        else:
            length_rate = 0.0
        rates = self._rates
        self.model.command_rates(TetherRates(
            length_rate, rates.elevation_rad_s, self.cal.azimuth_sign * rates.azimuth_rad_s))

    def _step(self, dt_s: float, now: float) -> None:
        readings = self.model.step(dt_s)
        flying = self.model.phase in (FlightPhase.FLYING, FlightPhase.HOLDING)
        if now - self._camera_commanded_s > self.config.command_timeout_s:
            self.camera.command_yaw_rate(0.0)
            self.camera.command_pitch_rate(0.0)
        if not flying:
            self.camera.command_yaw_rate(0.0)  # on its pad the airframe does not turn
        self.camera.step(dt_s)
        if flying and self._rates.commanded_s > -math.inf:
            if now - self._rates.commanded_s > self.config.command_timeout_s:
                self._zero_rates()
                self._rates.commanded_s = -math.inf
                self.model.hold()
            else:
                self._apply_rates()
        for data in self._faults.inject:
            self._send(data)
        self._faults.inject.clear()
        if readings and self.remote_controlled and self.telemetry_rate_hz > 0:
            self._telemetry(readings[-1], now)

    def flight_mode(self) -> int:
        if self._faults.refuse_mode is not None and self.model.phase in (
            FlightPhase.ON_GROUND,
            FlightPhase.LANDED,
        ):
            return self._faults.refuse_mode
        return {
            FlightPhase.ON_GROUND: fp.FlightMode.IDLE,
            FlightPhase.LANDED: fp.FlightMode.IDLE,
            FlightPhase.TAKING_OFF: fp.FlightMode.ANGLE,
            FlightPhase.LANDING: fp.FlightMode.ANGLE,
            FlightPhase.FLYING: fp.FlightMode.ANGLE_RATE,
            FlightPhase.HOLDING: fp.FlightMode.ANGLE_RATE,
        }[self.model.phase]

    def _telemetry(self, r: TetherReading, now: float) -> None:
        if self._faults.silent:
            return
        cal = self.cal
        runtime = round(now - self._started_s, 2)
        flags = self._faults.flags
        if self._rates.commanded_s == -math.inf and self.model.phase is FlightPhase.HOLDING:
            flags |= fp.FlightFlag.NO_SYNC_CMDS
        out: list[fp.Telemetry] = []
        if "Get_GroundStatus" in self.streams:
            counts = round(cal.counts(r.tether_length_m))
            out.append(
                fp.GSStatus(
                    int(fp.GroundMode.REMOTE_CONTROLLED), runtime,
                    self.config.ground_battery_v, float(counts),
                )
            )
        if "Get_Pos" in self.streams:
            out.append(
                fp.Pos(
                    round(cal.raw_elevation_rad(r.elevation_rad), 4),
                    round(cal.raw_azimuth_rad(r.azimuth_rad), 4),
                    round(self.model.position_m()[2], 3),
                )
            )
        if "Get_Att" in self.streams:
            att = fp.yaw_attitude(cal.raw_azimuth_rad(self.camera.yaw_rad))
            out.append(fp.Attitude(*(round(q, 5) for q in (att.qw, att.qx, att.qy, att.qz))))
        if "Get_Gimbal" in self.streams:
            g = fp.pitch_gimbal(self.camera.pitch_rad)
            out.append(fp.Gimbal(*(round(q, 5) for q in (g.qw, g.qx, g.qy, g.qz))))
        if "Get_FlightStatus" in self.streams:
            out.append(
                fp.FlightStatus(self.flight_mode(), runtime, self.config.backup_battery_v, flags)
            )
        data = b"".join(fp.encode_telemetry(m) for m in out)
        if self._faults.cut_next and data:
            self._send(data[: max(1, len(data) // 2 - 3)])
            self._faults.cut_next = False
            self._faults.silent = True
            return
        self._send(data)
