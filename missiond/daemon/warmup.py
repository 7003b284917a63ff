"""Planner kernels compiled ahead, in a child process, while the daemon is idle.

A fresh install (or an upgrade that changed ``planners/``) has no compiled kernels: the first
plan would wait seconds on numba's compiler. At start-up the daemon starts a child process at
the lowest CPU priority (``python -m missiond.daemon.warmup``) that plans the bundled studio's
missions with both planners in the kernels (``planners.warmup.kernel_form_steps``; until
they are ready, small maps are planned in numpy and compile nothing), the plans once more on
a packed C-space (the forms a large map's plan reads bits with), and so fills the
on-disk kernel cache. Compiling holds the interpreter lock for seconds at a time (numba's passes and
LLVM): in the daemon's own process it would stall the control loop, in a flight that starts
meanwhile too; in a child it only takes a core the daemon leaves idle, and a plan the daemon
makes meanwhile (a return in flight) finds what the child has compiled. Then the daemon runs
the same steps in its planner thread, one at a time and only while idle (on the ground with
no planning job for ``IDLE_BEFORE_STEP_S``), which now load the kernels from the cache (~1 s
in all), and switches small maps to the kernels
(``planners.jit.use_kernels_for_small_maps``: a warm studio replan 13 ms instead of 66 ms).
Telemetry's ``kernels`` says how far it is (``compiling``: the child, ``loading``: the
daemon); the dashboard shows it. ``planner.warm_up: false`` turns it off.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import json
import logging
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from missiond.daemon.planning import Planner
from missiond.mission import data_dir, load_mission
from planners.warmup import WarmUpStep, kernel_form_steps

log = logging.getLogger("missiond.daemon")

# the bundled missions whose plans reach every stage of both planners (planners.warmup)
WARM_UP_MISSIONS = ("studio-raycast.yaml", "studio-relaxation.yaml")
# how long the daemon must have been idle before a step starts, and how often that is looked at
IDLE_BEFORE_STEP_S = 1.0
_IDLE_POLL_S = 0.25


@dataclass(slots=True)
class KernelWarmUp:
    """How far the warm-up is: ``pending`` (waiting for the daemon to be idle), ``compiling``
    (the child process: ``done`` of ``total`` steps), ``loading`` (the daemon loads what the
    child compiled, step by step), ``ready``, ``off`` (disabled) or ``failed`` (a step
    raised: the kernels compile on first use)."""

    state: str = "pending"
    done: int = 0
    total: int = 0
    seconds: dict[str, float] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        return {"state": self.state, "done": self.done, "total": self.total}


def bundled_steps() -> list[WarmUpStep]:
    """The warm-up steps for the bundled studio missions (reads them: a worker thread): the
    kernels a small map is planned with from then on (its numpy forms compile nothing)."""
    problems = [load_mission(data_dir() / name).problem() for name in WARM_UP_MISSIONS]
    return kernel_form_steps(problems)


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


async def compile_in_child(progress: KernelWarmUp) -> None:
    """Run the warm-up steps in a child process (``main``), ``progress`` following its
    report; ``RuntimeError`` with its last words when it fails. Cancelled, it kills the
    child."""
    proc = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "missiond.daemon.warmup", stdin=asyncio.subprocess.DEVNULL,
        stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE)
    assert proc.stdout is not None and proc.stderr is not None
    last_words: collections.deque[str] = collections.deque(maxlen=5)

    async def keep_stderr(stream: asyncio.StreamReader) -> None:
        async for raw in stream:
            last_words.append(raw.decode(errors="replace").strip())

    errors = asyncio.create_task(keep_stderr(proc.stderr))
    try:
        async for raw in proc.stdout:
            with contextlib.suppress(ValueError, KeyError, TypeError):
                line = json.loads(raw)
                progress.total = int(line["total"])
                progress.done = int(line["done"])
                progress.seconds[str(line["what"])] = float(line["s"])
        code = await proc.wait()
        await errors
    finally:
        if proc.returncode is None:
            proc.kill()
            await proc.wait()
        errors.cancel()
    if code != 0:
        said = "; ".join(w for w in last_words if w) or "no message"
        raise RuntimeError(f"the compiling process exited with status {code}: {said}")


async def warm_up(planner: Planner, progress: KernelWarmUp, idle: Callable[[], bool]) -> None:
    """Compile the bundled warm-up steps in a child process, then load them in the planner
    thread while the daemon is ``idle`` and no job runs (module docstring); a failure is
    logged, never raised."""
    t0 = time.monotonic()
    try:
        progress.state = "compiling"  # at once: the child shares no lock with the daemon
        await compile_in_child(progress)
        compiled = dict(progress.seconds)
        steps = await asyncio.to_thread(bundled_steps)
        progress.total, progress.done = len(steps), 0
        for _what, step in steps:
            progress.state = "pending"  # waiting for the daemon to be idle
            await until_idle(lambda: idle() and planner.job is None, IDLE_BEFORE_STEP_S)
            progress.state = "loading"
            await planner.run_in_thread(step)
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
    log.info("planning: planner kernels ready in %.1f s (compiled in a child process: %s)",
             time.monotonic() - t0, ", ".join(f"{k} {v:.2f} s" for k, v in compiled.items()))


def main() -> int:
    """The child process: every warm-up step in turn at the lowest CPU priority, one JSON
    line a step on stdout (``done``, ``total``, ``what``, ``s``)."""
    with contextlib.suppress(OSError):
        os.nice(19)
    steps = bundled_steps()
    for done, (what, step) in enumerate(steps, start=1):
        s0 = time.perf_counter()
        step()
        print(json.dumps({"done": done, "total": len(steps), "what": what,
                          "s": round(time.perf_counter() - s0, 3)}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
