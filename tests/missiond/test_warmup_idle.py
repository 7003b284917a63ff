"""The kernel warm-up waits for the daemon to be idle for a while before each step: a
flight (or a plan) that starts meanwhile makes it wait again from the start."""

from __future__ import annotations

import asyncio
import time

from missiond.daemon.warmup import until_idle


def test_until_idle_waits_for_the_whole_idle_period_and_restarts_it_when_busy() -> None:
    async def main() -> tuple[float, float]:
        busy = True
        t0 = time.monotonic()

        async def flight() -> None:
            nonlocal busy
            await asyncio.sleep(0.3)
            busy = False  # landed
            await asyncio.sleep(0.3)
            busy = True  # took off again before the idle period was over
            await asyncio.sleep(0.3)
            busy = False

        task = asyncio.create_task(flight())
        await until_idle(lambda: not busy, 0.6)
        await task
        return time.monotonic() - t0, 0.9 + 0.6

    took, earliest = asyncio.run(main())
    # idle from 0.9 s on; the short idle spell at 0.3-0.6 s did not count
    assert took >= earliest
