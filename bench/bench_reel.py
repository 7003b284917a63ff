"""Replanning after a reel move on the paper's studio: how soon the daemon has a new plan.

The studio mission (``missiond/data/studio-relaxation.yaml``: the contact planner, 1000 PRM
samples, three goals round the cardboard shaft) is planned from its reel; then, from
waypoints along that plan (each with its contact stack), the reel is moved by each of
``OFFSETS`` (the ground robot drove it) and the daemon's own steps are timed: the check from
the new origin (``reel.reel_verdict``: the tether now, what remains of the plan with its stacks
starting there; the UAV-free space is cached per map, as in the daemon) and the replan itself
(``planning.plan_goto`` from there to the goals ahead from the new origin with the current
contacts, as a ``REPLAN`` job), whatever the verdict, so the figure is the worst case: a
replan every time. Per stage and in all (check + replan): median, p90, max, and the verdicts.

    .venv/bin/python bench/bench_reel.py [--positions 20] [--map studio|building] [--json]

``--map building``: the same on the generated office floor (``bench/building.py``) at
0.078 m, 16 M voxels (640 x 640 x 38), tether 80 m, three goals in rooms hidden from the reel
(``bench_scale.py``'s), 10 000 PRM samples. Target (issue 15): replanning after a reel move
answers within 1 s on the paper's studio and within 3 s on a 16 M-voxel map.
The daemon adds its hand-offs to this (a reel sample reaches the loop in well under a
control period; the check waits at most ``reel.RECHECK_S``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from bench.bench_daemon import pct  # noqa: E402
from missiond.daemon.events import PlanPurpose  # noqa: E402
from missiond.daemon.flight import pt  # noqa: E402
from missiond.daemon.planning import plan_goto, remaining_goals  # noqa: E402
from missiond.daemon.reel import reel_verdict  # noqa: E402
from missiond.daemon.remap import FlightNow  # noqa: E402
from missiond.mission import (  # noqa: E402
    Mission,
    default_mission_path,
    load_mission,
    plan_mission,
)
from planners.inflation import uav_space  # noqa: E402

# where the robot drove the reel from its corner (metres, map frame): along each wall
OFFSETS = ((0.5, 0.0, 0.0), (0.0, 0.5, 0.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0))


def building_mission() -> Mission:
    """The office floor at 16 M voxels as a mission (the contact planner, 10 000 samples)."""
    sys.path.insert(0, str(REPO / "bench"))
    from bench_scale import GOALS_M, RADIUS_M, START_M, TETHER_M, _free_near
    from building import BUILDING_REEL_M, building, resolution_for

    studio = load_mission(default_mission_path())
    grid = building(resolution_for(16e6))
    inflated = uav_space(grid, RADIUS_M)
    return replace(
        studio, name="building-16M", obstacles=grid,
        tether_origin_m=pt(BUILDING_REEL_M), max_tether_length_m=TETHER_M,
        vehicle_radius_m=RADIUS_M, start_m=pt(_free_near(inflated, START_M)),
        goals_m=tuple(pt(_free_near(inflated, q)) for q in GOALS_M),
        planner=replace(studio.planner, samples=10_000), map_digest="", reel_path=())


def in_process(positions: int, mission: Mission | None = None) -> dict[str, Any]:
    mission = mission or load_mission(default_mission_path())
    plan = plan_mission(mission, seed=0).plan
    assert plan is not None
    free = uav_space(mission.obstacles, mission.vehicle_radius_m)  # cached by the daemon
    n = len(plan.waypoints_m)
    stages: dict[str, list[float]] = {"check": [], "replan": [], "total": []}
    verdicts: dict[str, int] = {}
    replanned = 0
    for k in np.linspace(1, n - 2, positions).round().astype(int).tolist():
        here = pt(plan.waypoints_m[k])
        for off in OFFSETS:
            origin = pt(np.asarray(mission.tether_origin_m) + np.asarray(off))
            moved = replace(mission, tether_origin_m=origin)
            stack = (origin, *(pt(c) for c in plan.contact_stacks[k][1:]))
            now = FlightNow(True, plan, PlanPurpose.MISSION, k, here, stack)
            t0 = time.perf_counter()
            verdict, _ = reel_verdict(now, moved, free)
            t1 = time.perf_counter()
            verdicts[verdict.value] = verdicts.get(verdict.value, 0) + 1
            kwargs = {"seed": 0, "should_stop": lambda: False, "start_m": here,
                      "goals_m": remaining_goals(plan, k), "initial_contacts_m": stack}
            res = plan_goto(moved, kwargs, here, lambda: free)
            t2 = time.perf_counter()
            replanned += int(res.ok)
            for key, dt in (("check", t1 - t0), ("replan", t2 - t1), ("total", t2 - t0)):
                stages[key].append(dt)
    out: dict[str, Any] = {"positions": positions, "offsets": len(OFFSETS),
                           "verdicts": verdicts, "replans_found": replanned,
                           "replans": len(stages["replan"])}
    for key, xs in stages.items():
        out[f"{key}_ms"] = {"p50": round(pct(xs, 50) * 1e3, 2),
                            "p90": round(pct(xs, 90) * 1e3, 2),
                            "max": round(max(xs) * 1e3, 2)}
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--positions", type=int, default=20, help="positions along the plan")
    ap.add_argument("--map", choices=("studio", "building"), default="studio",
                    help="the paper's studio, or the 16 M-voxel office floor")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = ap.parse_args()
    figures: dict[str, Any] = {"load_average": [round(v, 2) for v in os.getloadavg()]}
    mission = building_mission() if args.map == "building" else None
    in_process(2, mission)  # warm-up: imports, compiled kernels
    figures["map"] = args.map
    figures["in_process"] = in_process(args.positions, mission)
    if args.json:
        print(json.dumps(figures))
    else:
        for key, value in figures.items():
            print(f"{key}: {json.dumps(value)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
