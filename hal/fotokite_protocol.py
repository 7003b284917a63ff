"""The Fotokite Pro ground-station serial protocol as values: encode and decode lines, no I/O.

"Fotokite Pro 1 Remote Control Protocol v0.2" (as driven by the reference paper's lab executor,
``oredions/Fotokite``; see ``docs/drivers.md``). ASCII lines: commands from the client end in
``\\n``, telemetry from the ground station ends in ``\\r\\n`` and reads ``!Header v1,v2,...``.

Values stay in the protocol's own units and conventions here (elevation 0 = aligned with
gravity, azimuth relative to the vehicle's initialisation frame, tether length in encoder
counts relative to ground-station power-on); ``hal.fotokite`` converts them to the project's.

Decoding never raises: a line that does not parse comes back as ``Malformed`` with the reason,
so the driver can count and skip it. Encoding a non-finite number is misuse and raises
``ValueError``.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, fields

from planners.kinematics import wrap_angle_rad

# A real telemetry line is < 80 bytes; anything much longer is a lost line end.
MAX_LINE_BYTES = 256
# The NuttX shell prompt another client may leave on the port (it ends in no line end).
SHELL_PROMPT = "nsh> "


class GroundMode(enum.IntEnum):
    IDLE = 0
    MENU = 1
    LAIRD_SCREEN = 2
    REMOTE_CONTROLLED = 10


class FlightMode(enum.IntEnum):
    IDLE = 1
    ANGLE = 2
    ANGLE_RATE = 3
    MOTOR_LOW_LEVEL = 5
    EMERGENCY_LAND = 48
    MOTOR_STOP_RESTART = 49
    TIMEOUT = 50
    MOTOR_STOP_DISABLE = 52
    BATTERY_TOO_LOW_TO_START = 53
    NO_TETHER_POWER = 54
    HARD_KILL = 55


class FlightFlag(enum.IntFlag):
    """``!FlightStatus`` flag bits, bit 0 first."""

    MISSED_TICK = 1 << 0
    I2C_ERROR = 1 << 1
    CRIT_LOW_BATT = 1 << 2
    NO_SYNC_CMDS = 1 << 3
    LOW_LAUNCH_ANGLE = 1 << 4
    MOTOR_ERROR = 1 << 5
    LOW_BATT = 1 << 6
    LOW_BACKUP_BATT = 1 << 7
    EMERGENCY_LAND = 1 << 8
    NO_TETHER_DETECTED = 1 << 9
    HARD_KILL = 1 << 10
    OPTOFORCE_TEMP_INVALID = 1 << 11
    FLYAWAY_CANDIDATE = 1 << 12


# What the driver reads as the flight mode before the first ``!FlightStatus`` (no mode has 0).
NO_FLIGHT_MODE = 0


def flight_mode_name(mode: int) -> str:
    """``'BATTERY_TOO_LOW_TO_START (53)'``, or ``'unknown (7)'``."""
    try:
        return f"{FlightMode(mode).name} ({mode})"
    except ValueError:
        return f"unknown ({mode})"


# ------------------------------------------------------------------ telemetry values


@dataclass(frozen=True, slots=True)
class GSStatus:
    """``!GSStatus groundMode,runtime_s,groundBattery_V,tetherLength_counts``."""

    ground_mode: int
    runtime_s: float
    ground_battery_v: float
    tether_length_counts: float


@dataclass(frozen=True, slots=True)
class Pos:
    """``!Pos elevation,azimuth,baroAlt``: elevation rad with 0 along gravity (hanging down,
    so pi/2 is horizontal), azimuth rad in the vehicle's initialisation frame, altitude m."""

    elevation_rad: float
    azimuth_rad: float
    baro_altitude_m: float


@dataclass(frozen=True, slots=True)
class Attitude:
    """``!Attitude qw,qx,qy,qz``: vehicle attitude relative to the initialisation frame."""

    qw: float
    qx: float
    qy: float
    qz: float


@dataclass(frozen=True, slots=True)
class Gimbal:
    """``!Gimbal qw,qx,qy,qz``."""

    qw: float
    qx: float
    qy: float
    qz: float


@dataclass(frozen=True, slots=True)
class FlightStatus:
    """``!FlightStatus flightMode,onTime_s,backupBattery_V,flags``."""

    flight_mode: int
    on_time_s: float
    backup_battery_v: float
    flags: int


@dataclass(frozen=True, slots=True)
class Param:
    """``!Param ...``: a parameter echo; kept as text, ignored by the driver."""

    text: str


@dataclass(frozen=True, slots=True)
class Text:
    """A line that is not telemetry (``nsh>`` prompt, command echo, banner)."""

    text: str


@dataclass(frozen=True, slots=True)
class Malformed:
    """A line that did not parse, and why."""

    line: bytes
    reason: str


Telemetry = GSStatus | Pos | Attitude | Gimbal | FlightStatus | Param
Decoded = Telemetry | Text | Malformed

# header -> (type, field kinds: "i" integer, "f" float)
_TELEMETRY: dict[str, tuple[type, str]] = {
    "!GSStatus": (GSStatus, "ifff"),
    "!Pos": (Pos, "fff"),
    "!Attitude": (Attitude, "ffff"),
    "!Gimbal": (Gimbal, "ffff"),
    "!FlightStatus": (FlightStatus, "iffi"),
}
_HEADER_OF: dict[type, str] = {cls: header for header, (cls, _) in _TELEMETRY.items()}


# ------------------------------------------------------------------ numbers


def _fmt_float(x: float) -> str:
    if not math.isfinite(x):
        raise ValueError(f"cannot encode non-finite number {x!r}")
    # repr round-trips exactly; the ground station itself prints at most 6 decimals.
    return repr(float(x))


# The range of the ground station's integer fields (its reader's 32-bit int).
INT32_MIN = -(2**31)
INT32_MAX = 2**31 - 1


def _fmt_int(x: int) -> str:
    if not INT32_MIN <= int(x) <= INT32_MAX:
        raise ValueError(f"cannot encode integer {x!r}: outside the 32-bit range")
    return str(int(x))


def _parse_number(token: str, kind: str) -> float | int | None:
    token = token.strip()
    if not token or len(token) > 32:
        return None
    try:
        value = float(token)
    except ValueError:
        return None
    if not math.isfinite(value):
        return None
    if kind == "i":
        # The lab's C++ read ints with stoi, which accepts "10" and truncates "10.0"; we take
        # whole numbers only, in stoi's range (a 32-bit int: it throws beyond).
        if value != int(value) or not INT32_MIN <= value <= INT32_MAX:
            return None
        return int(value)
    return value


def _parse_fields(body: str, kinds: str) -> list[float | int] | str:
    tokens = body.split(",")
    if len(tokens) != len(kinds):
        return f"expected {len(kinds)} comma-separated fields, got {len(tokens)}"
    out: list[float | int] = []
    for i, (tok, kind) in enumerate(zip(tokens, kinds, strict=True)):
        v = _parse_number(tok, kind)
        if v is None:
            what = "an integer" if kind == "i" else "a finite number"
            return f"field {i + 1} {tok.strip()[:20]!r} is not {what}"
        out.append(v)
    return out


# ------------------------------------------------------------------ telemetry codec


def encode_telemetry(msg: Telemetry) -> bytes:
    """One telemetry line as the ground station sends it, ``\\r\\n`` included."""
    if isinstance(msg, Param):
        return f"!Param {msg.text}\r\n".encode("ascii")
    header = _HEADER_OF[type(msg)]
    _, kinds = _TELEMETRY[header]
    values = [getattr(msg, f.name) for f in fields(msg)]
    body = ",".join(
        _fmt_int(v) if k == "i" else _fmt_float(v) for v, k in zip(values, kinds, strict=True)
    )
    return f"{header} {body}\r\n".encode("ascii")


def _line_text(line: bytes) -> str | Malformed:
    """A line's text without its line end, or why it is no line (both directions)."""
    if len(line) > MAX_LINE_BYTES:
        return Malformed(line[:MAX_LINE_BYTES], f"line longer than {MAX_LINE_BYTES} bytes")
    try:
        text = line.decode("ascii")
    except UnicodeDecodeError:
        return Malformed(line, "not ASCII")
    text = text.rstrip("\r\n")
    if "\r" in text or "\n" in text or "\x00" in text:
        return Malformed(line, "control character inside the line")
    return text


def decode_telemetry(line: bytes) -> Decoded:
    """One line from the ground station (with or without its line end). Never raises."""
    text = _line_text(line)
    if isinstance(text, Malformed):
        return text
    # The ground station's shell prompt has no line end, so it glues onto the next line.
    while text.startswith(SHELL_PROMPT):
        text = text[len(SHELL_PROMPT):]
    if not text.startswith("!"):
        return Text(text)
    header, _, body = text.partition(" ")
    if header == "!Param":
        return Param(body)
    spec = _TELEMETRY.get(header)
    if spec is None:
        return Malformed(line, f"unknown telemetry header {header[:20]!r}")
    cls, kinds = spec
    fields = _parse_fields(body, kinds)
    if isinstance(fields, str):
        return Malformed(line, f"{header}: {fields}")
    return cls(*fields)  # type: ignore[no-any-return]


# ------------------------------------------------------------------ commands


@dataclass(frozen=True, slots=True)
class Command:
    """A client command: a verb and its arguments.

    ``args`` are numbers (``Pos 0.1,-0.05,3``), written comma-separated after one space; a few
    verbs take space-separated words (``RemoteControl start``, ``GSLowControl params 2 2``),
    which go in ``words``. Build them with the helpers below.
    """

    verb: str
    args: tuple[float | int, ...] = ()
    words: tuple[str, ...] = ()


# verb -> argument kinds for the numeric commands (None: takes words, not numbers)
_COMMANDS: dict[str, str | None] = {
    "Pos": "ffi",       # elevation rate rad/s, azimuth rate rad/s, tether length delta counts
    "Pos2": "fff",      # rates plus reel velocity counts/s
    "PosV": "f",
    "PosH": "f",
    "PosL": "i",
    "Yaw": "f",
    "Gimbal": "ff",
    "GimbalPitch": "f",
    "GimbalRoll": "f",
    "StartTakeoff": "",
    "MotorStop": "",
    "Pset": "if",
    "Pcommit": "",
    "Checksum": "i",
    "Get_GroundStatus": "i",
    "Get_Att": "i",
    "Get_Pos": "i",
    "Get_FlightStatus": "i",
    "Get_Gimbal": "i",
    "stop": "",
    "": "",             # the empty line the start-up sequence sends
    "RemoteControl": None,
    "GSLowControl": None,
}

# ``Pos2``'s reel velocity in counts/s: the reel stands still at -160 and does not move within
# 80 counts/s of that.
POS2_REEL_STOP_COUNTS_S = -160.0
POS2_REEL_DEAD_ZONE_COUNTS_S = 80.0

# Parameter ids used by the lab.
PARAM_TELEMETRY_RATE_HZ = 117
PARAM_DEBUG_OUTPUT = 119
PARAM_GS_TETHER_CONTROLLER = 79


def encode_command(cmd: Command) -> bytes:
    """One command line, ``\\n`` included. Raises ``ValueError`` for an unknown verb, a wrong
    argument count or a non-finite number (misuse, not line noise)."""
    if cmd.verb not in _COMMANDS:
        raise ValueError(f"unknown Fotokite command {cmd.verb!r}")
    kinds = _COMMANDS[cmd.verb]
    if kinds is None:
        if cmd.args or not cmd.words:
            raise ValueError(f"{cmd.verb} takes words, not numbers")
        for w in cmd.words:
            if not w or any(c.isspace() or not c.isprintable() or c == "," for c in w):
                raise ValueError(f"{cmd.verb}: bad word {w!r}")
        return (" ".join((cmd.verb, *cmd.words)) + "\n").encode("ascii")
    if cmd.words or len(cmd.args) != len(kinds):
        raise ValueError(f"{cmd.verb} takes {len(kinds)} numbers, got {len(cmd.args)}")
    if not kinds:
        return (cmd.verb + "\n").encode("ascii")
    body = ",".join(
        _fmt_int(int(a)) if k == "i" else _fmt_float(float(a))
        for a, k in zip(cmd.args, kinds, strict=True)
    )
    return f"{cmd.verb} {body}\n".encode("ascii")


def decode_command(line: bytes) -> Command | Malformed:
    """What the ground station (our simulated one) reads. Never raises."""
    text = _line_text(line)
    if isinstance(text, Malformed):
        return text
    verb, _, body = text.strip().partition(" ")
    if verb not in _COMMANDS:
        return Malformed(line, f"unknown command {verb[:20]!r}")
    kinds = _COMMANDS[verb]
    if kinds is None:
        words = tuple(body.split())
        if not words:
            return Malformed(line, f"{verb}: expected words after the verb")
        return Command(verb, words=words)
    if not kinds:
        if body.strip():
            return Malformed(line, f"{verb} takes no arguments")
        return Command(verb)
    fields = _parse_fields(body, kinds)
    if isinstance(fields, str):
        return Malformed(line, f"{verb}: {fields}")
    return Command(verb, tuple(fields))


# command helpers (names keep the protocol's verbs)


def pos(
    elevation_rate_rad_s: float, azimuth_rate_rad_s: float, length_delta_counts: int
) -> Command:
    return Command("Pos", (elevation_rate_rad_s, azimuth_rate_rad_s, int(length_delta_counts)))


def pos_l(length_delta_counts: int) -> Command:
    return Command("PosL", (int(length_delta_counts),))


def pos_v(elevation_rate_rad_s: float) -> Command:
    return Command("PosV", (elevation_rate_rad_s,))


def pos_h(azimuth_rate_rad_s: float) -> Command:
    return Command("PosH", (azimuth_rate_rad_s,))


def yaw(rate_rad_s: float) -> Command:
    return Command("Yaw", (rate_rad_s,))


def gimbal(pitch_rate_rad_s: float, roll_rate_rad_s: float = 0.0) -> Command:
    """``Gimbal pitchRate,rollRate``: positive pitch rate tilts the camera down (the sense of
    a rotation about the body's +y axis, as ``!Gimbal`` reports it)."""
    return Command("Gimbal", (pitch_rate_rad_s, roll_rate_rad_s))


# Camera angles from the attitude quaternions. ``!Attitude`` is the vehicle's attitude in its
# initialisation frame (the frame of ``!Pos``'s azimuth, z up): its yaw is the camera heading.
# ``!Gimbal`` is the gimbal's rotation relative to the body: its pitch about +y is positive
# looking down, so the camera's pitch (positive up, ``hal.camera``) is its negative.


def attitude_yaw_rad(att: Attitude) -> float:
    """Yaw (rad, about +z, counter-clockwise) of the vehicle attitude, in the init frame."""
    return math.atan2(2.0 * (att.qw * att.qz + att.qx * att.qy),
                      1.0 - 2.0 * (att.qy * att.qy + att.qz * att.qz))


def yaw_attitude(yaw_rad: float) -> Attitude:
    """The level attitude with yaw ``yaw_rad`` (the simulated ground station reports it)."""
    half = 0.5 * yaw_rad
    return Attitude(math.cos(half), 0.0, 0.0, math.sin(half))


def gimbal_pitch_rad(g: Gimbal) -> float:
    """The camera pitch (rad, positive up) of the gimbal quaternion."""
    s = 2.0 * (g.qw * g.qy - g.qz * g.qx)
    return -math.asin(max(-1.0, min(1.0, s)))


def pitch_gimbal(pitch_rad: float) -> Gimbal:
    """The gimbal quaternion of a camera pitch (rad, positive up)."""
    half = -0.5 * pitch_rad
    return Gimbal(math.cos(half), 0.0, math.sin(half), 0.0)


def pset(param_id: int, value: float) -> Command:
    return Command("Pset", (int(param_id), float(value)))


def startup_sequence(telemetry_rate_hz: float = 10.0) -> list[Command]:
    """The session start the lab sent, in order (see ``docs/drivers.md``)."""
    return [
        Command("stop"),
        *[Command("") for _ in range(5)],
        Command("GSLowControl", words=("params", "2", "2")),
        Command("RemoteControl", words=("start",)),
        Command("Checksum", (0,)),
        pset(PARAM_TELEMETRY_RATE_HZ, telemetry_rate_hz),
        Command("Pcommit"),
        pset(PARAM_DEBUG_OUTPUT, 0.0),
        Command("Pcommit"),
        Command("Get_GroundStatus", (0,)),
        Command("Get_Att", (0,)),
        Command("Get_Pos", (0,)),
        Command("Get_FlightStatus", (0,)),
        Command("Get_Gimbal", (0,)),
    ]


# ------------------------------------------------------------------ framing


class LineSplitter:
    """Bytes in, complete lines out (line end stripped). Either ``\\n`` or ``\\r\\n`` ends a
    line; a partial line waits for more bytes. A run longer than ``MAX_LINE_BYTES`` without a
    line end is dropped and counted in ``overlong`` (it is noise, not a line)."""

    def __init__(self, max_line_bytes: int = MAX_LINE_BYTES) -> None:
        self._buf = bytearray()
        self._max = max_line_bytes
        self._discarding = False
        self.overlong = 0

    def feed(self, data: bytes) -> list[bytes]:
        lines: list[bytes] = []
        self._buf += data
        while True:
            i = self._buf.find(b"\n")
            if i < 0:
                break
            line = bytes(self._buf[:i])
            del self._buf[: i + 1]
            if self._discarding:
                self._discarding = False
                continue
            if line.endswith(b"\r"):
                line = line[:-1]
            lines.append(line)
        if len(self._buf) > self._max:
            self._buf.clear()
            if not self._discarding:
                self.overlong += 1
            self._discarding = True
        return lines

    def pending(self) -> bytes:
        """The partial line waiting for its end."""
        return bytes(self._buf)


# ------------------------------------------------------------------ calibration


@dataclass(frozen=True, slots=True)
class Calibration:
    """How the ground station's numbers map to the project's (``hal.types``) convention.

    * length: ``tether_length_m = reel_offset_m + counts * m_per_tick``. The encoder counts
      from ground-station power-on, so ``reel_offset_m`` is the tether paid out at power-on
      (vehicle on its pad). 0.00285 m/tick is the lab's later calibration (0.406 m per 100
      ticks in an earlier build).
    * elevation: the ground station's 0 is along gravity (hanging straight down), so
      ``elevation_rad = pi/2 - raw``: 0 horizontal, +pi/2 straight up.
    * azimuth: ``azimuth_rad = wrap(azimuth_offset_rad + azimuth_sign * raw)``. The lab compared
      the raw azimuth with its ``phi_lab = atan2(-(Z - cZ), X - cX) = azimuth - pi/2``
      (``planners.kinematics.azimuth_from_lab``), hence the default offset of +pi/2.
    * rates: ``Pos`` elevation rate is taken in the above-horizontal sense (positive climbs),
      the azimuth rate in the ground station's azimuth sense (times ``azimuth_sign`` here).
    """

    m_per_tick: float = 0.00285
    reel_offset_m: float = 0.0
    azimuth_offset_rad: float = math.pi / 2
    azimuth_sign: float = 1.0

    def __post_init__(self) -> None:
        if not (self.m_per_tick > 0.0 and math.isfinite(self.m_per_tick)):
            raise ValueError(f"m_per_tick must be > 0, got {self.m_per_tick}")
        if self.azimuth_sign not in (1.0, -1.0):
            raise ValueError(f"azimuth_sign must be +1 or -1, got {self.azimuth_sign}")

    def length_m(self, counts: float) -> float:
        return self.reel_offset_m + counts * self.m_per_tick

    def counts(self, length_m: float) -> float:
        return (length_m - self.reel_offset_m) / self.m_per_tick

    @staticmethod
    def elevation_rad(raw_rad: float) -> float:
        return math.pi / 2 - raw_rad

    @staticmethod
    def raw_elevation_rad(elevation_rad: float) -> float:
        return math.pi / 2 - elevation_rad

    def azimuth_rad(self, raw_rad: float) -> float:
        return wrap_angle_rad(self.azimuth_offset_rad + self.azimuth_sign * raw_rad)

    def raw_azimuth_rad(self, azimuth_rad: float) -> float:
        return wrap_angle_rad(self.azimuth_sign * (azimuth_rad - self.azimuth_offset_rad))
