"""SimVehicle's injectable link faults (a refused take-off, a lost link) and its pace when the
host stalls."""

from __future__ import annotations

import asyncio
import time

import pytest
from hypothesis import given
from hypothesis import strategies as st

from hal.errors import LinkLost, VehicleRejected
from hal.sim.pace import STALL_S, world_advance_s
from hal.sim.vehicle import SimVehicle
from hal.sim.world import SimConfig
from hal.types import FlightPhase, Health


def test_a_refused_take_off_raises_with_the_reason() -> None:
    async def main() -> None:
        v = SimVehicle(config=SimConfig(start_m=(0.05, 0.05, 0.11)), time_scale=2.0)
        await v.connect(timeout_s=2.0)
        try:
            assert v.phase() is FlightPhase.ON_GROUND
            v.refuse_take_off("low battery")
            with pytest.raises(VehicleRejected) as err:
                await v.take_off(timeout_s=2.0)
            assert err.value.reason == "low battery" and "low battery" in str(err.value)
            assert v.phase() is FlightPhase.ON_GROUND
            await v.take_off(timeout_s=10.0)  # the refusal was for one attempt
            assert v.phase() is FlightPhase.FLYING
        finally:
            await v.close()

    asyncio.run(main())


def test_link_loss_is_flagged_within_the_link_timeout_and_commands_raise() -> None:
    async def main() -> None:
        v = SimVehicle(config=SimConfig(start_m=(0.5, 0.0, 0.8)), link_timeout_s=0.5)
        await v.connect(timeout_s=2.0)
        try:
            t0 = time.monotonic()
            v.go_silent()
            async with asyncio.timeout(3.0):
                while True:
                    r = v.latest()
                    if r is not None and r.health & Health.LINK_LOST:
                        break
                    await asyncio.sleep(0.02)
            assert time.monotonic() - t0 < 0.5 + 0.3
            with pytest.raises(LinkLost, match="lost"):
                await v.take_off(timeout_s=1.0)
        finally:
            await v.close()

    asyncio.run(main())


@given(st.floats(0.0, 5.0), st.floats(0.1, 20.0))
def test_a_host_stall_costs_the_world_what_it_costs_a_real_vehicle(wall_s: float,
                                                                   scale: float) -> None:
    advance_s = world_advance_s(wall_s, scale)
    assert advance_s <= wall_s * max(scale, 1.0) + 1e-12
    if scale <= 1.0 or wall_s <= STALL_S:
        assert advance_s == pytest.approx(wall_s * scale)
    else:  # scaled up to the stall threshold, one for one beyond it
        assert advance_s == pytest.approx(STALL_S * scale + wall_s - STALL_S)


def test_a_blocked_loop_at_time_scale_4_moves_the_world_one_for_one_and_readings_stay_fresh(
) -> None:
    async def main() -> None:
        v = SimVehicle(config=SimConfig(start_m=(0.5, 0.0, 0.8)), time_scale=4.0)
        await v.connect(timeout_s=2.0)
        try:
            await asyncio.sleep(0.1)
            t_world0, t_loop0 = v.world.t_s, v.clock()
            time.sleep(0.5)  # noqa: ASYNC251 -- the host stalls the loop, on purpose
            await asyncio.sleep(0.1)
            wall_s = v.clock() - t_loop0
            world_s = v.world.t_s - t_world0
            # scaled, the stall alone would be 2 s of flight on the last command
            assert world_s < wall_s * 4.0 - 1.0, (world_s, wall_s)
            assert world_s >= wall_s - 0.05, (world_s, wall_s)
            latest = v.latest()
            assert latest is not None and v.clock() - latest.t_s < 0.2  # not stale
        finally:
            await v.close()

    asyncio.run(main())
