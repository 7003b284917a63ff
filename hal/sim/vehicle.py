"""``SimVehicle``: the ``hal.vehicle.Vehicle`` backend over the in-process ``SimWorld``.

Two clocks:
* real time (``realtime=True``, the daemon): a task on the running loop steps the world every
  ``step_s`` of loop time (times ``time_scale``; a host stall passes one for one, see
  ``hal.sim.pace``); reading time stamps are loop time
  (``loop.time()``), so staleness is judged against the loop's clock;
* simulated (``realtime=False``): nothing runs by itself; ``await advance(dt_s)`` steps the
  world and time stamps are the world's clock (``clock()``). ``fly``, ``experiment`` and the
  benchmarks use ``missiond.executor.simulated.fly_simulated`` on ``.world`` directly, which
  is faster still.

Call from one event loop only.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
from collections.abc import AsyncIterator
from dataclasses import replace

from hal._streams import ReadingFanout
from hal.camera import CameraPose
from hal.errors import LinkLost, VehicleRejected, VehicleTimeout, carries_arguments
from hal.sim.camera import SimCamera
from hal.sim.pace import world_advance_s
from hal.sim.world import SimConfig, SimWorld
from hal.types import FlightPhase, TetherRates, TetherReading, TetherSetpoint
from planners.grid import Box, OccupancyGrid


class SimVehicle:
    """A simulated tethered UAV. ``world`` is exposed for scoring (true position) and tests."""

    def __init__(
        self,
        world: SimWorld | None = None,
        *,
        grid: OccupancyGrid | None = None,
        config: SimConfig | None = None,
        seed: int = 0,
        realtime: bool = True,
        time_scale: float = 1.0,
        step_s: float = 0.01,
        link_timeout_s: float = 1.0,
    ) -> None:
        self.world = world or SimWorld(grid, config=config, seed=seed)
        self.realtime = realtime
        self.time_scale = time_scale
        self.step_s = step_s
        self._phase = FlightPhase.ON_GROUND
        self._stream = ReadingFanout()
        self._task: asyncio.Task[None] | None = None
        self._t0_loop = 0.0
        self._connected = False
        self.link_timeout_s = link_timeout_s
        self._refusal: str | None = None
        self._silent_since: float | None = None
        self._link_lost = False
        self.camera = SimCamera()  # yaw and gimbal pitch, rate limited (``hal.camera.Camera``)

    # ------------------------------------------------------------ fault injection (tests)

    def refuse_take_off(self, reason: str) -> None:
        """Make the next ``take_off`` fail with ``VehicleRejected`` carrying ``reason``."""
        self._refusal = reason

    def replace_map(self, grid: OccupancyGrid, boxes: tuple[Box, ...] | None = None) -> None:
        """A map update at run time: the world collides with ``grid`` (its boxes, or
        ``boxes``) and its tether wraps on them from now on (``SimWorld.replace_map``). A
        sim-only hook: the daemon calls it when its vehicle is this in-process simulator."""
        self.world.replace_map(grid, boxes=boxes)

    def go_silent(self) -> None:
        """Cut the link: no more readings; after ``link_timeout_s`` the latest reading is
        re-published flagged ``LINK_LOST`` and commands raise ``LinkLost``."""
        self._silent_since = self.clock()

    # ------------------------------------------------------------ clock

    def clock(self) -> float:
        """The time base of reading time stamps (loop time, or world time when simulated)."""
        if self.realtime:
            return asyncio.get_running_loop().time()
        return self.world.t_s

    def _stamp(self, r: TetherReading) -> TetherReading:
        if not self.realtime:
            return r
        return replace(r, t_s=self._t0_loop + r.t_s / self.time_scale)

    def _publish(self, readings: list[TetherReading]) -> None:
        if self._silent_since is not None:
            if not self._link_lost and self.clock() - self._silent_since > self.link_timeout_s:
                self._link_lost = True
                last = self._stream.latest
                if last is not None:  # keeps its stamp (the drivers stamp the time of loss)
                    self._stream.publish_link_lost(last.t_s)
            return
        for r in readings:
            self._stream.publish(self._stamp(r))

    async def advance(self, dt_s: float) -> None:
        """Simulated mode: step the world by ``dt_s`` of simulated time."""
        self._publish(self.world.step(dt_s))
        self.camera.step(dt_s)
        await asyncio.sleep(0)

    async def _run(self) -> None:
        loop = asyncio.get_running_loop()
        last = loop.time()
        while True:
            await asyncio.sleep(self.step_s)
            now = loop.time()
            advance_s = world_advance_s(now - last, self.time_scale)
            # a stall passed one for one: shift the stamp base so readings stay current
            self._t0_loop += (now - last) - advance_s / self.time_scale
            self._publish(self.world.step(advance_s))
            self.camera.step(advance_s)
            last = now

    # ------------------------------------------------------------ the Vehicle protocol

    @carries_arguments
    async def connect(self, *, timeout_s: float) -> None:
        if self._connected:
            return
        loop = asyncio.get_running_loop()
        self._t0_loop = loop.time() - self.world.t_s / self.time_scale
        self._connected = True
        if self.realtime:
            self._task = loop.create_task(self._run())
            deadline = loop.time() + timeout_s
            while self._stream.latest is None:
                if loop.time() > deadline:
                    raise VehicleTimeout(
                        f"no reading from the simulated world within {timeout_s} s",
                        call="connect",
                    )
                await asyncio.sleep(0.01)
        else:
            while self._stream.latest is None:
                await self.advance(0.1)
        self._phase = FlightPhase.FLYING if self.world.uav_m[2] > 0.3 else FlightPhase.ON_GROUND

    def reel_length_m(self) -> float:
        return self.world.config.reel_length_m

    @carries_arguments
    async def take_off(self, *, timeout_s: float) -> None:
        self._require_connected("take_off")
        self._require_intact("take_off")
        if self.world.tether.wraps:
            raise VehicleRejected(
                f"cannot take off with the tether wrapped on {len(self.world.tether.wraps)} "
                "edge(s): it must run straight from the reel", call="take_off",
                reason="tether not straight")
        if self._refusal is not None:
            reason, self._refusal = self._refusal, None
            raise VehicleRejected(f"simulated vehicle refused take-off: {reason}",
                                  call="take_off", reason=reason)
        self._phase = FlightPhase.TAKING_OFF
        # a stabilised climb, as a Fotokite takes off: the onboard regulator holds the tether
        # near the vertical while the reel pays out (open-loop rates drift with the gusts,
        # out of a map whose reel sits in a corner)
        # leaning 0.15 rad off the vertical towards the middle of the map: straight above the
        # reel the azimuth is undefined and a regulator holding it wanders
        last = self._stream.latest
        az = last.azimuth_rad if last is not None else 0.0
        bounds = self.world.bounds_m
        if bounds is not None:
            mid = 0.5 * (bounds[0] + bounds[1])
            reel = self.world.tether.reel_m
            az = math.atan2(float(mid[1] - reel[1]), float(mid[0] - reel[0]))
        el = min(self.world.config.max_elevation_rad, 1.42)
        self.world.command_setpoint(TetherSetpoint(0.75, el, az))
        await self._wait(lambda: self.world.tether.length_m() >= 0.7, timeout_s, "take_off")
        self._hold_here()
        self.world.start_reel_path()  # a scripted ground robot drives once the UAV is up
        self._phase = FlightPhase.FLYING

    def _hold_here(self) -> None:
        """Hover where the vehicle is: the onboard regulator on the latest reading."""
        last = self._stream.latest
        if last is None:
            self.world.hold()
            return
        self.world.command_setpoint(TetherSetpoint(last.tether_length_m, last.elevation_rad,
                                                   last.azimuth_rad))

    @carries_arguments
    async def command(self, setpoint: TetherSetpoint) -> None:
        self._require_flying("command")
        self._require_intact("command")
        self.world.command_setpoint(setpoint)

    @carries_arguments
    async def command_rates(self, rates: TetherRates) -> None:
        """Rate command (the Fotokite ground station's native form)."""
        self._require_flying("command_rates")
        self._require_intact("command_rates")
        self._phase = FlightPhase.FLYING
        self.world.command_rates(rates)

    @carries_arguments
    async def steer(self, rates: TetherRates, setpoint: TetherSetpoint | None) -> None:
        """The simulated Fotokite takes rates, as the real ground station does."""
        await self.command_rates(rates)

    @carries_arguments
    async def aim_camera(self, pose: CameraPose) -> None:
        """Turn the simulated camera towards ``pose`` at its rate limits."""
        self._require_connected("aim_camera")
        self.camera.aim(pose)

    def camera_pose(self) -> CameraPose | None:
        return self.camera.pose if self._connected else None

    def readings(self) -> AsyncIterator[TetherReading]:
        return self._stream.subscribe()

    def latest(self) -> TetherReading | None:
        return self._stream.latest

    def phase(self) -> FlightPhase:
        return self._phase

    @carries_arguments
    async def hold(self) -> None:
        self.world.hold()
        if self._phase is FlightPhase.FLYING:
            self._phase = FlightPhase.HOLDING

    @carries_arguments
    async def land(self, *, timeout_s: float) -> None:
        """Reel in. With the tether wrapped this pulls the UAV towards the top contact, as a
        real reel would (the caller retraces to a straight tether first)."""
        self._require_intact("land")
        self._phase = FlightPhase.LANDING
        tether = self.world.tether
        last = self._stream.latest
        if last is not None:  # reel in along the tether, the angles held by the regulator
            self.world.command_setpoint(TetherSetpoint(
                tether.static_length_m(), last.elevation_rad, last.azimuth_rad))
        else:
            self.world.command_rates(TetherRates(-0.3, 0.0, 0.0))
        floor = self.world.floor_z_m
        await self._wait(lambda: self.world.collided
                         or (not tether.wraps
                             and (tether.length_m() <= 0.1
                                  or self.world.uav_m[2] <= floor + 0.06)),
                         timeout_s, "land")
        self.world.hold()
        self._require_intact("land")
        self._phase = FlightPhase.LANDED

    async def close(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None
        self._connected = False
        self.world.close()

    # ------------------------------------------------------------ helpers

    def _require_connected(self, call: str) -> None:
        if self._link_lost:
            raise LinkLost(f"link to the simulated vehicle lost (no reading for "
                           f"{self.link_timeout_s} s)", call=call, reason="link lost")
        if not self._connected:
            raise VehicleRejected("simulated vehicle is not connected", call=call,
                                  reason="not connected")

    def _require_intact(self, call: str) -> None:
        if self.world.collision is not None:
            raise VehicleRejected(self.world.collision, call=call, reason="collision")

    def _require_flying(self, call: str) -> None:
        self._require_connected(call)
        if self._phase in (FlightPhase.ON_GROUND, FlightPhase.LANDED, FlightPhase.LANDING):
            raise VehicleRejected(f"cannot {call} while {self._phase.value}", call=call,
                                  reason=self._phase.value)

    async def _wait(self, cond: object, timeout_s: float, call: str) -> None:
        assert callable(cond)
        waited = 0.0
        while not cond():
            if waited > timeout_s:
                raise VehicleTimeout(f"simulated {call} not done within {timeout_s} s",
                                     call=call)
            if self.realtime:
                await asyncio.sleep(0.05)
                waited += 0.05
            else:
                await self.advance(0.05)
                waited += 0.05
