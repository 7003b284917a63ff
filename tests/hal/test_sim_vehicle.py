"""SimVehicle's injectable link faults: a refused take-off and a lost link."""

from __future__ import annotations

import asyncio
import time

import pytest

from hal.errors import LinkLost, VehicleRejected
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
