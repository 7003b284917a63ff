"""Value types that cross the vehicle boundary.

Frames and sign conventions (written down once, used everywhere in missiond):

* World frame: metres, right-handed, x and y horizontal, z up (the map's frame).
* Tether coordinates of a point p relative to the top contact point c of the tether
  (the reel when the tether is straight):

  - ``r_eff_m = |p - c|``
  - ``elevation_rad = asin((p_z - c_z) / r_eff_m)``: 0 horizontal, +pi/2 straight up.
  - ``azimuth_rad = atan2(p_y - c_y, p_x - c_x)``: 0 along +x, +pi/2 along +y
    (counter-clockwise seen from above), in (-pi, pi].
  - ``tether_length_m = static_tether_length_m + r_eff_m``: the total length paid out by the
    reel, where the static length is the chain reel -> CP1 -> ... -> CPn.

The paper's y-up formulas and the lab executor's azimuth are converted at the edges
(``planners.kinematics``), never inside the core.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field


class Health(enum.Flag):
    """Health bits of a reading or of the vehicle link; ``OK`` is the empty set."""

    OK = 0
    STALE = enum.auto()          # reading older than the configured staleness bound
    STUCK = enum.auto()          # sensor value frozen while commanded to move
    DROPOUT = enum.auto()        # sensor reported no value
    ENCODER_SPIKE = enum.auto()  # reel encoder jump beyond physical reel speed
    LOW_BATTERY = enum.auto()
    NO_TETHER = enum.auto()      # ground station detects no tether
    EMERGENCY_LAND = enum.auto()
    LINK_LOST = enum.auto()
    COLLISION = enum.auto()      # the vehicle touched an obstacle or left the map (terminal)
    END_STOP = enum.auto()       # the reel is at its end stop: no more tether to pay out


@dataclass(frozen=True, slots=True)
class TetherReading:
    """One sensor sample: reel encoder length and tether angles at the reel/top contact.

    ``t_s`` is the vehicle clock (monotonic seconds) at which the sample was taken.
    """

    t_s: float
    tether_length_m: float
    elevation_rad: float
    azimuth_rad: float
    health: Health = Health.OK


@dataclass(frozen=True, slots=True)
class TetherSetpoint:
    """A position target in tether coordinates relative to the top contact point.

    ``tether_length_m`` includes ``static_tether_length_m``. ``contact_points`` is the
    planned stack, reel first, world metres; backends that fly in Cartesian
    (MAVLink offboard) need it to convert the setpoint back to a position.
    """

    tether_length_m: float
    elevation_rad: float
    azimuth_rad: float
    static_tether_length_m: float = 0.0
    contact_points: tuple[tuple[float, float, float], ...] = field(default_factory=tuple)


@dataclass(frozen=True, slots=True)
class TetherRates:
    """Rate command (what the Fotokite ground station accepts): m/s and rad/s."""

    length_rate_m_s: float
    elevation_rate_rad_s: float
    azimuth_rate_rad_s: float


class FlightPhase(enum.Enum):
    """What the vehicle reports it is doing."""

    ON_GROUND = "on_ground"
    TAKING_OFF = "taking_off"
    FLYING = "flying"
    HOLDING = "holding"
    LANDING = "landing"
    LANDED = "landed"
