"""The one control step (``Steering``) and the real-time loop built on it (``run_executor``).

``Steering.step`` is the only place a reading becomes a vehicle command: the daemon's control
tick, ``run_executor`` and the simulated flights (``simulated.fly_simulated``, the calibration
replays) all call it.
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable, Coroutine
from typing import TYPE_CHECKING, Any, Protocol

from hal.types import TetherRates, TetherReading, TetherSetpoint
from missiond.executor.core import ExecutorCommand, ExecutorCore, ExecutorSnapshot, ExecutorState

if TYPE_CHECKING:
    from hal.vehicle import Vehicle

# call(what, coro) awaits one vehicle command ("hold" or "steer"); the daemon's turns vehicle
# errors into failsafe events
VehicleCall = Callable[[str, Coroutine[Any, Any, None]], Awaitable[None]]

MOTION_EPS = 1e-6  # a rate above this moves the vehicle


class Steered(Protocol):
    """What ``Steering`` commands: the two control-loop commands of ``hal.vehicle.Vehicle``."""

    async def steer(self, rates: TetherRates, setpoint: TetherSetpoint | None) -> None: ...

    async def hold(self) -> None: ...


async def _await(what: str, coro: Coroutine[Any, Any, None]) -> None:
    await coro


class Steering:
    """One control step shared by the daemon, fly and the tests: reading ->
    ``ExecutorCore.update`` -> the vehicle (``hold()`` once on entering a hold, else
    ``vehicle.steer(rates, setpoint)``).

    ``call(what, coro)`` awaits each vehicle command (default: a plain await); ``core`` may be
    replaced between steps (a new plan on the same vehicle: a hold already sent stands)."""

    def __init__(self, vehicle: Vehicle | Steered, core: ExecutorCore,
                 call: VehicleCall | None = None, *, motion_eps: float = MOTION_EPS) -> None:
        self.vehicle = vehicle
        self.core = core
        self._call = call or _await
        self._motion_eps = motion_eps
        self._holding = False
        self._commanding = False

    async def step(self, reading: TetherReading | None, now_s: float) -> ExecutorCommand:
        """``core.update(reading, now_s)``, sent to the vehicle; the command, with its events
        for the caller to act on."""
        cmd = self.core.update(reading, now_s)
        if cmd.hold:
            self._commanding = False
            if not self._holding:
                self._holding = True
                await self._call("hold", self.vehicle.hold())
        else:
            self._holding = False
            r = cmd.rates
            self._commanding = max(abs(r.length_rate_m_s), abs(r.elevation_rate_rad_s),
                                   abs(r.azimuth_rate_rad_s)) > self._motion_eps
            await self._call("steer", self.vehicle.steer(cmd.rates, cmd.setpoint))
        return cmd

    def release(self) -> None:
        """Forget the hold sent: the next hold is sent again (someone else commanded the
        vehicle meanwhile, e.g. a pause and resume)."""
        self._holding = False

    @property
    def commanding(self) -> bool:
        """The last command moved the vehicle (any rate above ``motion_eps``)."""
        return self._commanding


async def run_executor(
    vehicle: Vehicle,
    core: ExecutorCore,
    *,
    clock: Callable[[], float] | None = None,
    on_snapshot: Callable[[ExecutorSnapshot], None] | None = None,
) -> ExecutorState:
    """Fly ``core``'s plan on any ``Vehicle`` inside asyncio at the configured control rate,
    one ``Steering.step`` per period; ``hold()`` at the end. ``clock`` (default: the
    vehicle's ``clock()``) paces the loop and judges the readings' staleness, so it must be
    the clock their time stamps are on. Returns the final state; cancel to stop."""
    now = clock or vehicle.clock
    steering = Steering(vehicle, core)
    period = 1.0 / core.config.control_rate_hz
    next_t = now()
    while not core.done:
        await steering.step(vehicle.latest(), now())
        if on_snapshot is not None:
            on_snapshot(core.snapshot())
        next_t += period
        await asyncio.sleep(max(0.0, next_t - now()))
    await vehicle.hold()
    return core.state
