"""The background tasks of a driver (reader, watchdog, heartbeat): stopped at close."""

from __future__ import annotations

import asyncio
import logging

log = logging.getLogger("hal")


async def cancel_tasks(tasks: list[asyncio.Task[None]], owner: object) -> None:
    """Cancel every task, then wait for each, newest first; a task that had failed is logged
    naming ``owner`` (close must go on: the link is going away anyway). Empties ``tasks``."""
    for t in tasks:
        t.cancel()
    for t in reversed(tasks):
        try:
            await t
        except asyncio.CancelledError:
            pass
        except Exception as exc:
            log.warning("%s: task %s had failed: %s: %s", owner, t.get_name(),
                        type(exc).__name__, exc)
    tasks.clear()
