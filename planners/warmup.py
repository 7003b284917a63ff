"""Compile (or load from numba's cache) the planner kernels ahead of the first plan.

The daemon runs ``warm_up_steps`` in its planner thread after start-up, one step at a time
while no planning job is waiting, so that its first plan does not wait on the compiler. It
plans the given problems with both planners and runs the reachability counts, so every
kernel a plan or a ``reach`` of such a map calls is compiled for the argument types it is
called with. Pass the bundled studio's raycast and relaxation missions: between them they
reach every stage of both planners (a raycast plan of the relaxation mission stops early: its
goals are out of straight reach); they are small maps, so a big map's parallel kernels still
compile on its first plan.
Pure: the caller loads the problems.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from functools import partial

from planners.plan import PlanningProblem

# (step done, steps in all, what was done) after each step
ProgressCallback = Callable[[int, int, str], None]


WarmUpStep = tuple[str, Callable[[], object]]


def warm_up_steps(problems: Sequence[PlanningProblem]) -> list[WarmUpStep]:
    """(what, run it) for each step of the warm-up: each problem planned with the raycast
    and the contact planner, then its reachable space counted. A caller that has other work
    (the daemon's planner thread) runs them one at a time, between its jobs."""
    from planners.contact import plan_contact
    from planners.reach import reachability
    from planners.straight import plan_raycast

    planners: tuple[tuple[str, Callable[[PlanningProblem], object]], ...] = (
        ("raycast", plan_raycast), ("contact", plan_contact))
    steps: list[WarmUpStep] = []
    for n, problem in enumerate(problems):
        for kind, plan in planners:
            p = replace(problem, settings=replace(problem.settings, kind=kind))
            steps.append((f"problem {n}: {kind} plan", partial(plan, p)))
        steps.append((f"problem {n}: reachability", partial(reachability, problem)))
    return steps


def kernel_form_steps(problems: Sequence[PlanningProblem]) -> list[WarmUpStep]:
    """``warm_up_steps`` run with the kernels for small maps (``jit.use_kernels_for_small_maps``)
    and switched back after each, so that a job between two of them uses the numpy forms
    (which need no compiling); after the last, small maps stay on the kernels (all compiled
    now)."""
    from planners import jit

    steps = warm_up_steps(problems) + packed_steps(problems)

    def with_kernels(step: Callable[[], object], last: bool) -> None:
        jit.use_kernels_for_small_maps(True)
        try:
            step()
        except BaseException:
            # a failed step leaves kernels uncompiled: small maps stay on the numpy forms
            jit.use_kernels_for_small_maps(False)
            raise
        jit.use_kernels_for_small_maps(last)

    return [(f"{what} (kernels)", partial(with_kernels, step, n == len(steps) - 1))
            for n, (what, step) in enumerate(steps)]


def packed_steps(problems: Sequence[PlanningProblem]) -> list[WarmUpStep]:
    """Each problem planned with both planners on a packed C-space (``planners.grid.PackedGrid``,
    ``inflation.pack_every_cspace``): the forms of the walk and validator kernels a large map's
    plan reads bits with. Packing is switched off again after each step."""
    from planners import inflation
    from planners.contact import plan_contact
    from planners.straight import plan_raycast

    def packed(plan: Callable[[PlanningProblem], object], p: PlanningProblem) -> None:
        inflation.pack_every_cspace(True)
        try:
            plan(p)
        finally:
            inflation.pack_every_cspace(False)

    steps: list[WarmUpStep] = []
    for n, problem in enumerate(problems):
        for kind, plan in (("raycast", plan_raycast), ("contact", plan_contact)):
            p = replace(problem, settings=replace(problem.settings, kind=kind))
            steps.append((f"problem {n}: {kind} plan, packed C-space",
                          partial(packed, plan, p)))
    return steps


def compile_kernels(
    problems: Sequence[PlanningProblem], progress_cb: ProgressCallback | None = None
) -> dict[str, float]:
    """Run ``warm_up_steps`` in turn; returns the seconds each step took (a cold cache
    compiles, a warm one loads)."""
    steps = warm_up_steps(problems)
    took: dict[str, float] = {}
    for done, (what, step) in enumerate(steps, start=1):
        t0 = time.perf_counter()
        step()
        took[what] = time.perf_counter() - t0
        if progress_cb is not None:
            progress_cb(done, len(steps), what)
    return took
