"""The daemon's planning thread leaves a core to the control loop: numba's thread count is
per calling thread, so bounding it there leaves the rest of the process at full width."""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numba

from missiond.daemon.planning import leave_a_core_to_the_loop, planner_threads


def test_the_planner_keeps_one_core_free_and_never_drops_below_one_thread() -> None:
    assert planner_threads(1) == 1
    assert planner_threads(2) == 1
    assert planner_threads(8) == 7


def test_only_the_planning_thread_is_narrowed() -> None:
    before = numba.get_num_threads()
    with ThreadPoolExecutor(1, initializer=leave_a_core_to_the_loop) as pool:
        in_planner = pool.submit(numba.get_num_threads).result()
    cores = len(os.sched_getaffinity(0))
    assert in_planner == min(before, planner_threads(cores))
    if before > 1:
        assert in_planner < before
    assert numba.get_num_threads() == before  # the caller's threads are untouched
