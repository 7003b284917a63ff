"""The `Vehicle` protocol every backend implements (structurally; backends don't inherit)."""

from __future__ import annotations

from collections.abc import AsyncIterator
from typing import Protocol

from hal.types import FlightPhase, TetherRates, TetherReading, TetherSetpoint


class Vehicle(Protocol):
    """A tethered vehicle missiond can command.

    Call from one event loop only. Every command completes or raises ``hal.errors.VehicleError``
    (``VehicleTimeout`` when the vehicle does not answer in time, ``VehicleRejected`` with the
    vehicle's reason, ``LinkLost`` when the link is gone), which carries the ``call``, the
    ``arguments`` it was asked and the vehicle's ``reason``.
    """

    async def connect(self, *, timeout_s: float) -> None:
        """Open the link and wait for the first valid reading."""

    async def take_off(self, *, timeout_s: float) -> None:
        """Take off and hover on a taut tether; returns when airborne."""

    async def command(self, setpoint: TetherSetpoint) -> None:
        """Fly towards a tether-coordinate setpoint (non-blocking: sets the target)."""

    async def steer(self, rates: TetherRates, setpoint: TetherSetpoint | None) -> None:
        """One control-loop command in the form this vehicle takes: the tether rates where it
        takes rates (the Fotokite ground station, the simulated world), else the setpoint
        (MAVLink autopilots; ``None``: nothing to send this tick)."""

    def readings(self) -> AsyncIterator[TetherReading]:
        """Stream of sensor readings as they arrive (reel length, elevation, azimuth, t)."""

    def latest(self) -> TetherReading | None:
        """The newest reading, or None before the first one."""

    def clock(self) -> float:
        """Now, in seconds on the clock the readings' ``t_s`` are stamped with (the event loop's
        monotonic clock on hardware, simulated time in the simulated world)."""

    def phase(self) -> FlightPhase:
        """What the vehicle reports it is doing."""

    async def hold(self) -> None:
        """Stop and hover where it is."""

    async def land(self, *, timeout_s: float) -> None:
        """Land (reel in on a tethered vehicle); returns when landed."""

    async def close(self) -> None:
        """Release the link; idempotent."""

    def reel_length_m(self) -> float:
        """The most tether the vehicle's reel pays out, metres (``math.inf`` when the backend
        cannot know): plans are checked against it before take-off."""
