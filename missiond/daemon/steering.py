"""The control step the daemon's tick takes, until ``missiond.executor.loop.Steering`` (the
one control loop shared by the daemon, ``fly`` and the tests) replaces it: the same
interface, so the switch is an import."""

from __future__ import annotations

from collections.abc import Awaitable, Callable, Coroutine
from typing import Any

from hal.types import TetherReading
from hal.vehicle import Vehicle
from missiond.executor import ExecutorCommand, ExecutorCore

VehicleCall = Callable[[str, Coroutine[Any, Any, None]], Awaitable[None]]

MOTION_EPS = 1e-6  # a rate above this moves the vehicle


async def _await(what: str, coro: Coroutine[Any, Any, None]) -> None:
    await coro


class Steering:
    """One control step: reading -> ``ExecutorCore.update`` -> the vehicle (``hold()`` once on
    entering a hold, else ``vehicle.steer(rates, setpoint)``), each vehicle command awaited
    through ``call`` (default: a plain await)."""

    def __init__(self, vehicle: Vehicle, core: ExecutorCore, call: VehicleCall | None = None,
                 *, motion_eps: float = MOTION_EPS) -> None:
        self.vehicle = vehicle
        self.core = core
        self._call = call or _await
        self._motion_eps = motion_eps
        self._holding = False
        self._commanding = False

    async def step(self, reading: TetherReading | None, now_s: float) -> ExecutorCommand:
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

    @property
    def commanding(self) -> bool:
        """The last command moved the vehicle (any rate above ``motion_eps``)."""
        return self._commanding


__all__ = ["MOTION_EPS", "Steering", "VehicleCall"]
