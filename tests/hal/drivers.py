"""Helpers the driver tests share (``test_fotokite.py``, ``test_mavlink.py``,
``test_vehicle_contract.py``; ``until`` also the dashboard's)."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Coroutine
from typing import Any


def run(v: Any, coro: Coroutine[Any, Any, Any], timeout_s: float = 30.0) -> Any:
    """Run ``coro`` on a fresh event loop within ``timeout_s``, closing the vehicle after
    (on the same loop, within 10 s)."""

    async def bounded() -> Any:
        try:
            async with asyncio.timeout(timeout_s):
                return await coro
        finally:
            async with asyncio.timeout(10):
                await v.close()

    return asyncio.run(bounded())


async def until(cond: Any, timeout_s: float, what: str) -> float:
    """Seconds until ``cond()`` holds; AssertionError naming ``what`` at the deadline."""
    t0 = time.monotonic()
    try:
        async with asyncio.timeout(timeout_s):
            # polls state the peer's thread and the driver's tasks change; no one event to wait on
            while not cond():  # noqa: ASYNC110
                await asyncio.sleep(0.01)
    except TimeoutError:
        raise AssertionError(f"{what} not within {timeout_s} s") from None
    return time.monotonic() - t0
