"""Planner kernels compiled ahead while the daemon is idle.

A fresh install (or an upgrade that changed ``planners/``) has no compiled kernels: the first
plan would wait seconds on numba's compiler. After start-up the daemon plans the bundled
studio's missions with both planners (``planners.warmup.warm_up_steps``) in its planner
thread, one step at a time and only while it is idle (on the ground with no planning job, for
``IDLE_BEFORE_STEP_S``): a job never waits behind more than one step (which compiles what
that job needs anyway), and a flight never shares its cores with the warm-up. With a warm cache
the steps load kernels (~1 s in all). Its second half compiles the kernels that small maps
are then planned with (``planners.jit.use_kernels_for_small_maps``): a fresh process plans
the studio with numpy forms to save compiling them, a daemon that has them replans 5x
faster. Telemetry's ``kernels`` says how far it is; the dashboard shows it.
``planner.warm_up: false`` turns it off.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from missiond.daemon.planning import Planner
from missiond.mission import data_dir, load_mission
from planners.warmup import WarmUpStep, kernel_form_steps, warm_up_steps

log = logging.getLogger("missiond.daemon")

# the bundled missions whose plans reach every stage of both planners (planners.warmup)
WARM_UP_MISSIONS = ("studio-raycast.yaml", "studio-relaxation.yaml")
# how long the daemon must have been idle before a step starts, and how often that is looked at
IDLE_BEFORE_STEP_S = 1.0
_IDLE_POLL_S = 0.25


@dataclass(slots=True)
class KernelWarmUp:
    """How far the warm-up is: ``pending`` (waiting for the daemon to be idle), ``compiling``
    (a step runs), ``ready``, ``off`` (disabled) or ``failed`` (a step raised: the kernels
    compile on first use)."""

    state: str = "pending"
    done: int = 0
    total: int = 0
    seconds: dict[str, float] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        return {"state": self.state, "done": self.done, "total": self.total}


def bundled_steps() -> list[WarmUpStep]:
    """The warm-up steps for the bundled studio missions (reads them: a worker thread): the
    forms a first plan uses, then the kernels a small map is planned with from then on."""
    problems = [load_mission(data_dir() / name).problem() for name in WARM_UP_MISSIONS]
    return warm_up_steps(problems) + kernel_form_steps(problems)


async def until_idle(idle: Callable[[], bool], for_s: float) -> None:
    """Return once ``idle()`` has held for ``for_s`` seconds (polled: it is the daemon's
    state, which nothing signals)."""
    since: float | None = None
    while True:
        now = time.monotonic()
        if not idle():
            since = None
        elif since is None:
            since = now
        elif now - since >= for_s:
            return
        await asyncio.sleep(_IDLE_POLL_S)


async def warm_up(planner: Planner, progress: KernelWarmUp, idle: Callable[[], bool]) -> None:
    """Run the bundled warm-up steps in the planner thread while the daemon is ``idle`` and
    no job runs (module docstring); a failure is logged, never raised."""
    t0 = time.monotonic()
    try:
        steps = await asyncio.to_thread(bundled_steps)
        progress.total = len(steps)
        for what, step in steps:
            progress.state = "pending"  # waiting for the daemon to be idle
            await until_idle(lambda: idle() and planner.job is None, IDLE_BEFORE_STEP_S)
            progress.state = "compiling"
            s0 = time.monotonic()
            await planner.run_in_thread(step)
            progress.seconds[what] = time.monotonic() - s0
            progress.done += 1
    except asyncio.CancelledError:
        raise
    except Exception as exc:  # the warm-up is an optimisation: never take the daemon down
        progress.state = "failed"
        log.warning("planning: kernel warm-up failed at step %d of %d (%s: %s); kernels "
                    "compile on first use", progress.done + 1, progress.total,
                    type(exc).__name__, exc)
        return
    progress.state = "ready"
    log.info("planning: planner kernels ready in %.1f s (%s)", time.monotonic() - t0,
             ", ".join(f"{k} {v:.2f} s" for k, v in progress.seconds.items()))
