"""Flights on the simulated world's clock (as fast as the CPU allows): ``fly_simulated`` steps
``hal.sim.world.SimWorld`` between control steps, each one a ``loop.Steering.step``."""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from hal.sim.world import SimWorld
from hal.types import TetherRates, TetherReading, TetherSetpoint
from missiond.executor.core import ExecutorCore, ExecutorEvent, ExecutorState
from missiond.executor.loop import Steering
from missiond.executor.path import FloatArray, cross_track_m
from planners.kinematics import Point

FIRST_READING_S = 0.15  # simulated time before the first control step: the first reading


class WorldControls:
    """The simulated world's inputs as ``Steering`` commands them: the rates (what the
    simulated Fotokite takes, as ``hal.sim.vehicle.SimVehicle.steer``) and the hold. On the
    world's clock, without ``SimVehicle``'s connect and flight-phase checks: the flight starts
    airborne wherever the world put the UAV, on whatever the sensors delivered by then."""

    def __init__(self, world: SimWorld) -> None:
        self.world = world

    async def steer(self, rates: TetherRates, setpoint: TetherSetpoint | None) -> None:
        self.world.command_rates(rates)

    async def hold(self) -> None:
        self.world.hold()


@dataclass(slots=True)
class FlightSample:
    t_s: float
    true_m: FloatArray
    estimate_m: FloatArray
    setpoint: tuple[float, float, float]
    reading: tuple[float, float, float]
    depth: int
    true_depth: int
    waypoint_index: int
    true_contacts: tuple[Point, ...] = ()  # the physical wrap points, reel excluded
    collision: bool = False


@dataclass(slots=True)
class FlightResult:
    completed: bool
    duration_s: float
    samples: list[FlightSample] = field(default_factory=list)
    events: list[ExecutorEvent] = field(default_factory=list)
    contacts_formed: int = 0      # pushes by the executor
    contacts_relaxed: int = 0     # pops by the executor
    true_contacts_formed: int = 0  # wraps of the physical tether
    true_contacts_relaxed: int = 0
    collision: str | None = None   # the world's first collision, as a sentence
    max_tether_penetration_m: float = 0.0  # the world's own check
    reel_end_stop_hits: int = 0

    def cross_track(self, path_m: FloatArray) -> FloatArray:
        return np.asarray([cross_track_m(s.true_m, path_m) for s in self.samples])


def _sample(world: SimWorld, core: ExecutorCore, latest: TetherReading | None) -> FlightSample:
    return FlightSample(
        t_s=world.t_s,
        true_m=world.uav_m.copy(),
        estimate_m=core.estimate_m.copy(),
        setpoint=core.setpoint,
        reading=(latest.tether_length_m, latest.elevation_rad, latest.azimuth_rad)
        if latest else (math.nan, math.nan, math.nan),
        depth=len(core.stack) - 1,
        true_depth=len(world.tether.wraps),
        waypoint_index=core.index,
        true_contacts=tuple((float(w.point_m[0]), float(w.point_m[1]), float(w.point_m[2]))
                            for w in world.tether.wraps),
        collision=world.collided,
    )


def fly_simulated(
    world: SimWorld,
    core: ExecutorCore,
    *,
    max_duration_s: float = 1800.0,
    sample_every: int = 2,
    on_sample: Callable[[FlightSample], None] | None = None,
) -> FlightResult:
    """Fly ``core``'s plan in ``world`` on the simulated clock (as fast as the CPU allows).

    The executor runs at its control rate; the world integrates physics in between and
    delivers its 10 Hz readings; every ``sample_every``-th control step is recorded."""
    result = FlightResult(completed=False, duration_s=0.0)
    # filled in, not returned: asyncio.run would repr its result (every sample) on the way out
    asyncio.run(_fly(world, core, result, max_duration_s, sample_every, on_sample))
    return result


async def _fly(world: SimWorld, core: ExecutorCore, result: FlightResult, max_duration_s: float,
               sample_every: int, on_sample: Callable[[FlightSample], None] | None) -> None:
    steering = Steering(WorldControls(world), core)
    dt = 1.0 / core.config.control_rate_hz
    latest: TetherReading | None = None
    t0 = world.t_s
    for r in world.step(FIRST_READING_S):
        latest = r
    n = 0
    while not core.done and world.t_s - t0 < max_duration_s and not world.collided:
        await steering.step(latest, world.t_s)
        if n % sample_every == 0:
            s = _sample(world, core, latest)
            result.samples.append(s)
            if on_sample is not None:
                on_sample(s)
        n += 1
        for r in world.step(dt):
            latest = r
    if world.collided:  # the sample at the crash, so that the log shows it
        result.samples.append(_sample(world, core, latest))
    result.completed = core.state is ExecutorState.COMPLETED and not world.collided
    result.collision = world.collision
    result.max_tether_penetration_m = world.max_tether_penetration_m
    result.reel_end_stop_hits = world.end_stop_hits
    result.duration_s = world.t_s - t0
    result.events = list(core.events)
    result.contacts_formed = core.pushes
    result.contacts_relaxed = core.pops
    result.true_contacts_formed = world.tether.formed
    result.true_contacts_relaxed = world.tether.relaxed
