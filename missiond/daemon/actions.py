"""The vehicle's actions and what their errors mean for the mission.

Take-off and landing run as tasks and report back to the state machine (``TakeOffDone``,
``Landed``, ``VehicleFailed``); every other command (hold, steer) goes through ``call``, which
turns a lost link into the failsafe monitor's input, a refusal for a collision into the
mission's collision sentence and any other refusal into a warning event.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable, Coroutine
from typing import Any, Protocol, runtime_checkable

from hal.errors import LinkLost, VehicleError, VehicleRejected
from hal.types import TetherRates
from hal.vehicle import Vehicle
from missiond.config import VehicleConfig
from missiond.daemon import events as evt
from missiond.daemon.events import Phase
from missiond.daemon.failsafe import COLLISION_DETAIL
from missiond.daemon.flight import Flight
from missiond.daemon.lifecycle import Vehicles
from missiond.daemon.senses import Senses
from missiond.daemon.telemetry import Events
from missiond.mission import Mission
from planners.errors import InputError
from planners.grid import Box, OccupancyGrid
from planners.raycast import voxel_boxes

log = logging.getLogger("missiond.daemon")


@runtime_checkable
class TakesNewMap(Protocol):
    """A simulated vehicle whose world can be given a new map (``hal.sim.SimVehicle``)."""

    def replace_map(self, grid: OccupancyGrid, boxes: tuple[Box, ...] | None = None
                    ) -> None: ...

Feed = Callable[[evt.Event], tuple[evt.Effect, ...]]


class VehicleActions:
    """Commands to the vehicle of ``flight`` (module docstring). ``airborne`` is called when a
    take-off ends, before ``TakeOffDone`` is fed."""

    def __init__(self, cfg: VehicleConfig, flight: Flight, vehicles: Vehicles, *,
                 senses: Senses, events: Events, feed: Feed,
                 airborne: Callable[[], None]) -> None:
        self._cfg = cfg
        self._flight = flight
        self.vehicles = vehicles
        self._senses = senses
        self._events = events
        self._feed = feed
        self._airborne = airborne

    async def take_off(self) -> None:
        vehicle = self._flight.connected()
        if await self._flight_phase("take-off", vehicle.take_off(
                timeout_s=self._cfg.takeoff_timeout_s)):
            self._airborne()
            self._feed(evt.TakeOffDone())

    async def land(self) -> None:
        vehicle = self._flight.connected()
        if await self._flight_phase("land", vehicle.land(timeout_s=self._cfg.land_timeout_s)):
            self._feed(evt.Landed())

    async def _flight_phase(self, what: str, coro: Coroutine[Any, Any, None]) -> bool:
        """Await a take-off or landing; False when the vehicle refused or failed it (a
        collision is kept for the monitor, anything else is ``VehicleFailed``)."""
        try:
            await coro
        except VehicleError as exc:
            if not self.note_collision(exc):
                self._feed(evt.VehicleFailed(f"{what}: {exc}"))
            return False
        return True

    async def call(self, what: str, coro: Coroutine[Any, Any, None]) -> None:
        """Await one vehicle command: a lost link becomes the monitor's, a collision its
        sentence, any other refusal a warning event."""
        try:
            await coro
        except LinkLost:
            self._senses.link_lost()
        except VehicleError as exc:
            if self.note_collision(exc):
                return
            log.warning("vehicle: %s failed: %s", what, exc)
            self._events.warning(f"vehicle {what} failed: {exc}")

    def note_collision(self, exc: VehicleError) -> bool:
        """True when ``exc`` is the vehicle refusing because it collided: its sentence is kept
        for the failsafe monitor, which fails the mission on the next control tick."""
        if not (isinstance(exc, VehicleRejected) and exc.reason == "collision"):
            return False
        if self._flight.collision is None or self._flight.collision == COLLISION_DETAIL:
            self._flight.collision = str(exc)
            log.error("vehicle: collision: %s", exc)
        return True

    async def collision_sentence(self, vehicle: Vehicle) -> str:
        """A reading flags COLLISION: stop (zero rates) and take the vehicle's own sentence
        from its refusal; the generic one when it has none."""
        try:
            await vehicle.steer(TetherRates(0.0, 0.0, 0.0), None)
        except VehicleError as exc:
            if self.note_collision(exc) and self._flight.collision is not None:
                return self._flight.collision
        return self._flight.collision or COLLISION_DETAIL

    async def renew_sim(self, mission: Mission, *, loading: bool) -> None:
        """The simulated world is built from the mission (map, reel, vehicle radius): another
        one needs a new world (``loading``), and so does a vehicle that collided (terminal)."""
        if self._cfg.backend != "sim":
            return
        flight = self._flight
        stale = not self.vehicles.built_for(mission) if loading else (
            flight.state.phase is Phase.FAILED)
        if not (stale or flight.collided()):
            return
        old = flight.connected()
        new = self.vehicles.make(mission, None)
        await new.connect(timeout_s=self._cfg.connect_timeout_s)
        flight.vehicle = new
        await old.close()
        log.info("vehicle: simulated world rebuilt for map %s", mission.obstacles.name)

    async def sim_map(self, mission: Mission) -> bool:
        """A new map at run time (``map``; ``mission`` has it): the in-process simulated
        world takes it too, so what the map adds is real for the simulated UAV and its tether
        (a real vehicle is in the real world). A voxel-only map's voxels become boxes in a
        worker thread. True when the world took it; ``InputError`` when it cannot."""
        vehicle = self._flight.vehicle
        if self._cfg.backend != "sim" or not isinstance(vehicle, TakesNewMap):
            return False
        grid = mission.obstacles
        boxes = grid.boxes
        if not boxes and grid.occupied.any():
            merged = await asyncio.to_thread(voxel_boxes, grid)
            if merged is None:
                raise InputError(f"map '{grid.name}': more voxel boxes than the simulated "
                                 "world models (a real vehicle takes it)")
            boxes = merged
        vehicle.replace_map(grid, boxes)
        self.vehicles.now_for(mission)  # a later load of the mission's own map rebuilds it
        log.info("vehicle: the simulated world now has map %s", mission.obstacles.name)
        return True


__all__ = ["Feed", "TakesNewMap", "VehicleActions"]
