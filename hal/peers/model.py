"""The flight phase around the simulated world: what a peer's vehicle does on the ground, on
take-off and on landing. ``SimWorld`` only knows a hovering point mass on a tether; this adds
the pad it starts on, the take-off and landing manoeuvres and the refusals a real vehicle
answers with (a fault injected by tests: ``refuse_takeoff``).

Not thread-safe: the peer's thread owns it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from hal.sim.world import SimConfig, SimWorld
from hal.types import FlightPhase, TetherRates, TetherReading, TetherSetpoint
from planners.grid import OccupancyGrid
from planners.kinematics import tether_from_cartesian

Point = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class ModelConfig:
    """Pad, take-off hover and landing tolerances (metres, radians, seconds)."""

    # The pad: where the vehicle sits before take-off, relative to the reel.
    pad_offset_m: Point = (0.15, 0.15, 0.05)
    # Take-off hover in tether coordinates from the reel.
    takeoff_length_m: float = 0.9
    takeoff_elevation_rad: float = 0.75
    takeoff_azimuth_rad: float = math.pi / 4
    # Reached when the sensed length and angles are this close.
    arrive_length_m: float = 0.06
    arrive_angle_rad: float = 0.06
    # A manoeuvre that has not arrived in this time is declared done (gusts, sensor bias).
    manoeuvre_timeout_s: float = 12.0


class FlightModel:
    """A ``SimWorld`` with a flight phase. Commands return ``None`` when accepted and the
    vehicle's reason (text) when refused."""

    def __init__(self, world: SimWorld, config: ModelConfig | None = None) -> None:
        self.world = world
        self.config = config or ModelConfig()
        self.phase = FlightPhase.ON_GROUND
        self.refuse_takeoff: str | None = None  # fault injection: the reason to refuse with
        self.latest: TetherReading | None = None
        self._target: TetherSetpoint | None = None
        self._manoeuvre_started_s = 0.0
        world.hold()

    @classmethod
    def create(
        cls,
        grid: OccupancyGrid | None = None,
        *,
        tether_origin_m: Point = (0.0033, 0.0033, 0.0033),
        reel_length_m: float = 10.0,
        seed: int = 0,
        config: ModelConfig | None = None,
        sim_config: SimConfig | None = None,
    ) -> FlightModel:
        """A world with the vehicle on its pad next to the reel."""
        mc = config or ModelConfig()
        o, d = tether_origin_m, mc.pad_offset_m
        pad: Point = (o[0] + d[0], o[1] + d[1], o[2] + d[2])
        sc = replace(
            sim_config or SimConfig(),
            tether_origin_m=tether_origin_m,
            start_m=pad,
            reel_length_m=reel_length_m,
        )
        return cls(SimWorld(grid, config=sc, seed=seed), mc)

    # ------------------------------------------------------------ truth

    @property
    def t_s(self) -> float:
        return self.world.t_s

    def position_m(self) -> tuple[float, float, float]:
        p = self.world.uav_m
        return (float(p[0]), float(p[1]), float(p[2]))

    def reel_m(self) -> tuple[float, float, float]:
        """Where the reel is now (it moves along the world's ``reel_path``)."""
        o = self.world.reel_m
        return (float(o[0]), float(o[1]), float(o[2]))

    # ------------------------------------------------------------ commands

    def take_off(self) -> str | None:
        if self.refuse_takeoff is not None:
            return self.refuse_takeoff
        if self.phase not in (FlightPhase.ON_GROUND, FlightPhase.LANDED):
            return None  # already up: nothing to do
        c = self.config
        self._start(
            FlightPhase.TAKING_OFF,
            TetherSetpoint(c.takeoff_length_m, c.takeoff_elevation_rad, c.takeoff_azimuth_rad),
        )
        return None

    def land(self) -> str | None:
        if self.phase in (FlightPhase.ON_GROUND, FlightPhase.LANDED):
            return None
        pad = np.asarray(self.reel_m()) + np.asarray(self.config.pad_offset_m)
        top = self.world.contact_points_m()[-1]
        length, el, az = tether_from_cartesian(pad, top, 0.0)
        static = self.world.tether.static_length_m()
        self._start(
            FlightPhase.LANDING,
            TetherSetpoint(float(length) + static, float(el), float(az), static),
        )
        return None

    def motor_stop(self) -> None:
        """Propellers off: the vehicle settles where it is (on the floor if it was low)."""
        self.world.hold()
        self._target = None
        self.phase = FlightPhase.LANDED

    def command_rates(self, rates: TetherRates) -> str | None:
        if self.phase not in (FlightPhase.FLYING, FlightPhase.HOLDING):
            return f"not flying ({self.phase.value})"
        self.phase = FlightPhase.FLYING
        self.world.command_rates(rates)
        return None

    def command_setpoint(self, setpoint: TetherSetpoint) -> str | None:
        if self.phase not in (FlightPhase.FLYING, FlightPhase.HOLDING):
            return f"not flying ({self.phase.value})"
        self.phase = FlightPhase.FLYING
        self.world.command_setpoint(setpoint)
        return None

    def command_position(self, p_m: Point) -> str | None:
        """Fly to a world position (an autopilot's position controller): converted to a tether
        setpoint about the true top contact point, as the physical string runs."""
        if self.phase not in (FlightPhase.FLYING, FlightPhase.HOLDING):
            return f"not flying ({self.phase.value})"
        top = self.world.contact_points_m()[-1]
        static = self.world.tether.static_length_m()
        length, el, az = tether_from_cartesian(np.asarray(p_m), top, static)
        self.phase = FlightPhase.FLYING
        self.world.command_setpoint(TetherSetpoint(float(length), float(el), float(az), static))
        return None

    def hold(self) -> None:
        if self.phase in (FlightPhase.FLYING, FlightPhase.TAKING_OFF, FlightPhase.LANDING):
            self.phase = FlightPhase.HOLDING
            self._target = None
            self.world.hold()

    # ------------------------------------------------------------ time

    def step(self, dt_s: float) -> list[TetherReading]:
        readings = self.world.step(dt_s)
        if readings:
            self.latest = readings[-1]
        self._advance_manoeuvre()
        return readings

    def _start(self, phase: FlightPhase, target: TetherSetpoint) -> None:
        self.phase = phase
        self._target = target
        self._manoeuvre_started_s = self.world.t_s
        self.world.command_setpoint(target)

    def _advance_manoeuvre(self) -> None:
        target, last = self._target, self.latest
        if target is None or last is None:
            return
        c = self.config
        arrived = (
            abs(last.tether_length_m - target.tether_length_m) <= c.arrive_length_m
            and abs(last.elevation_rad - target.elevation_rad) <= c.arrive_angle_rad
            and abs(math.remainder(last.azimuth_rad - target.azimuth_rad, 2 * math.pi))
            <= c.arrive_angle_rad
        )
        timed_out = self.world.t_s - self._manoeuvre_started_s > c.manoeuvre_timeout_s
        if not (arrived or timed_out):
            return
        self._target = None
        if self.phase is FlightPhase.TAKING_OFF:
            self.phase = FlightPhase.HOLDING
            self.world.hold()
            self.world.start_reel_path()  # a scripted ground robot drives once the UAV is up
        elif self.phase is FlightPhase.LANDING:
            self.phase = FlightPhase.LANDED
            self.world.hold()
