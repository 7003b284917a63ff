"""Reading streams shared by the backends: the latest reading and a bounded queue per
subscriber."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from dataclasses import replace

from hal.types import Health, TetherReading

# A subscriber that falls behind loses the oldest readings: telemetry is only worth its newest
# sample, and a slow consumer must not stall the driver's reader (or the simulated world).
QUEUE_DEPTH = 64


class ReadingFanout:
    """``latest`` reading and one queue of ``depth`` readings per ``subscribe()`` iterator;
    ``publish`` drops a full queue's oldest reading instead of waiting (back-pressure: the
    slow subscriber loses samples, the publisher never blocks). Call from one event loop."""

    def __init__(self, depth: int = QUEUE_DEPTH) -> None:
        self.latest: TetherReading | None = None
        self._depth = depth
        self._queues: list[asyncio.Queue[TetherReading]] = []

    def publish(self, r: TetherReading) -> None:
        self.latest = r
        for q in self._queues:
            if q.full():
                q.get_nowait()  # drop the oldest
            q.put_nowait(r)

    def publish_link_lost(self, t_s: float) -> None:
        """Re-publish the latest reading (if any) stamped ``t_s`` and flagged LINK_LOST."""
        last = self.latest
        if last is not None:
            self.publish(replace(last, t_s=t_s, health=last.health | Health.LINK_LOST))

    async def subscribe(self) -> AsyncIterator[TetherReading]:
        """Every reading published from now on; the queue goes when the iterator closes."""
        q: asyncio.Queue[TetherReading] = asyncio.Queue(self._depth)
        self._queues.append(q)
        try:
            while True:
                yield await q.get()
        finally:
            self._queues.remove(q)
