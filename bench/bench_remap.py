"""Replanning after a map update on the paper's studio: how soon ``map`` is answered.

The studio mission (``missiond/data/studio-relaxation.yaml``: the contact planner, 1000 PRM
samples, three goals round the cardboard shaft) gets a wall across the leg to its second goal
(``WALL``: x 1.98-3.3 m, y 2.31-2.64 m, floor to ceiling) while it flies.

* In process (``--positions``): the daemon's own steps for a map update, from waypoints along
  the mission's plan (each with its contact stack): read the YAML map and digest it
  (``remap.read_map``), the UAV-free space (``uav_space``), the verdict (``map_verdict``:
  the tether now, the remaining plan) and, where it says ``replan``, the replan itself
  (``planning.plan_goto`` from there to the goals ahead, as a ``REPLAN`` job). Per stage and
  in all: median, p90, max.
* Through the daemon (``--flights``): the real ``missiond run`` (simulated vehicle, loopback
  Zenoh) flies the mission; when it is on its way to the first goal the wall is sent
  (``map {"yaml": ..., "wait_s": 10}``) and the time to the reply (which comes once the
  replan is installed and flown) is measured, then the vehicle lands.

    .venv/bin/python bench/bench_remap.py [--positions 20] [--flights 3] [--json]

Target (issue 15): replanning after a map update answers within 1 s on the paper's studio.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from dataclasses import replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from bench.bench_daemon import daemon_process, pct, wait_ready  # noqa: E402
from missiond.daemon.events import PlanPurpose  # noqa: E402
from missiond.daemon.flight import pt  # noqa: E402
from missiond.daemon.planning import plan_goto, remaining_goals  # noqa: E402
from missiond.daemon.remap import FlightNow, map_verdict, read_map  # noqa: E402
from missiond.mission import (  # noqa: E402
    Mission,
    data_dir,
    default_mission_path,
    load_mission,
    plan_mission,
)
from missiond.wire.client import Client  # noqa: E402
from planners.grid import CSpace  # noqa: E402
from planners.inflation import uav_space  # noqa: E402

WALL = "{min: [1.98, 2.31, 0.0], max: [3.3, 2.64, 2.97]}"
WALL_MAP = f"""name: studio-wall
resolution: [0.33, 0.33, 0.297]
bounds: {{min: [0.0, 0.0, 0.0], max: [3.3, 3.3, 2.97]}}
obstacles:
  - box: {{min: [1.32, 1.32, 0.0], max: [1.65, 1.65, 2.97]}}
  - box: {WALL}
"""


def identity(grid: CSpace) -> CSpace:
    return grid


# the 16 M-voxel office floor: a cabinet dropped in the y corridor (x 25 m) on the way north
# to the first goal, leaving a 1.3 m gap at its east wall (``--map building``)
CABINET = ((23.8, 18.0, 0.0), (24.9, 19.0, 3.0))


def building_update(tmp: Path) -> tuple[Mission, str, str]:
    """The floor as a mission (``bench_reel.building_mission``) and a robot's new map of it,
    the floor with ``CABINET``, as an ``.npz`` in ``tmp``: (mission, map kind, value)."""
    from bench.bench_reel import building_mission
    from planners.grid import Box, grid_from_boxes

    sys.path.insert(0, str(REPO / "bench"))
    from building import FLOOR_M, building_boxes, resolution_for

    mission = building_mission()
    grid = grid_from_boxes(bounds_min_m=(0, 0, 0), bounds_max_m=FLOOR_M,
                           resolution_m=resolution_for(16e6),
                           boxes=[*building_boxes(), Box(*CABINET)], name="building-cabinet")
    path = tmp / "building-cabinet.npz"
    np.savez_compressed(path, occupancy=grid.occupied, origin=grid.origin_m,
                        resolution=grid.resolution_m)
    return mission, "path", str(path)


def in_process(positions: int, update: tuple[Mission, str, str] | None = None,
               legs: int = 33) -> dict[str, Any]:
    if update is None:
        mission, kind, value = load_mission(default_mission_path()), "yaml", WALL_MAP
    else:
        mission, kind, value = update
    plan = plan_mission(mission, seed=0).plan
    assert plan is not None
    n = len(plan.waypoints_m)
    stages: dict[str, list[float]] = {"read": [], "uav_space": [], "verdict": [], "replan": [],
                                      "total": []}
    verdicts: dict[str, int] = {}
    replanned = 0
    base = str(data_dir()) if kind == "yaml" else str(Path(value).parent)
    # the first leg and the one to the second goal: where the wall lies across what remains
    for k in np.linspace(1, min(n - 1, legs), positions).round().astype(int).tolist():
        t0 = time.perf_counter()
        new = read_map(kind, value, base, [base])
        t1 = time.perf_counter()
        updated = replace(mission, obstacles=new.grid, map_digest=new.digest)
        free = uav_space(new.grid, mission.vehicle_radius_m)
        t2 = time.perf_counter()
        here = pt(plan.waypoints_m[k])
        stack = tuple(pt(c) for c in plan.contact_stacks[k])
        now = FlightNow(True, plan, PlanPurpose.MISSION, k, here, stack)
        verdict, _ = map_verdict(now, updated, free)
        t3 = time.perf_counter()
        verdicts[verdict.value] = verdicts.get(verdict.value, 0) + 1
        if verdict.value != "replan":
            continue
        kwargs = {"seed": 0, "should_stop": lambda: False, "start_m": here,
                  "goals_m": remaining_goals(plan, k), "initial_contacts_m": stack}
        res = plan_goto(updated, kwargs, here, partial(identity, free))
        t4 = time.perf_counter()
        replanned += int(res.ok)
        for key, dt in (("read", t1 - t0), ("uav_space", t2 - t1), ("verdict", t3 - t2),
                        ("replan", t4 - t3), ("total", t4 - t0)):
            stages[key].append(dt)
    out: dict[str, Any] = {"positions": positions, "verdicts": verdicts, "replanned": replanned}
    for key, xs in stages.items():
        if xs:
            out[f"{key}_ms"] = {"p50": round(pct(xs, 50) * 1e3, 2),
                                "p90": round(pct(xs, 90) * 1e3, 2),
                                "max": round(max(xs) * 1e3, 2)}
    return out


def through_daemon(flights: int) -> dict[str, Any]:
    replies: list[float] = []
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-remap-") as tmp_name:
        tmp = Path(tmp_name)
        (tmp / "missiond.yaml").write_text(
            f"missions_dir: {tmp}\nvehicle: {{settings: {{time_scale: 2.0}}}}\n")
        with daemon_process(tmp, "--config", str(tmp / "missiond.yaml")) as endpoint, \
                Client("bench", connect=[endpoint]) as c:
            wait_ready(c)
            for _ in range(flights):
                rows.append(one_flight(c))
                replies.append(rows[-1]["reply_s"])
    return {"flights": rows, "reply_s": {"p50": round(pct(replies, 50), 3),
                                         "max": round(max(replies), 3)}}


def one_flight(c: Client) -> dict[str, Any]:
    path = str(default_mission_path())
    for verb, args in (("load", {"path": path}), ("plan", {"wait_s": 60}), ("start", {})):
        r = c.cmd(verb, args, timeout_s=70)
        if not r["ok"] and "rate limited" in r.get("error", ""):
            time.sleep(r["retry_after_s"])  # the daemon's advertised wait
            r = c.cmd(verb, args, timeout_s=70)
        assert r["ok"], r
    deadline = time.monotonic() + 90
    while True:
        s = c.cmd("status")
        if s["state"] == "executing" and 8 <= s["waypoint_index"] <= 25:
            break
        if time.monotonic() > deadline:
            raise SystemExit(f"not on the first legs within 90 s: {s['state']}")
        time.sleep(0.05)  # status polling interval
    t0 = time.perf_counter()
    r = c.cmd("map", {"yaml": WALL_MAP, "wait_s": 10}, timeout_s=20)
    reply_s = time.perf_counter() - t0
    assert r["ok"], r
    row = {"reply_s": round(reply_s, 3), "verdict": r["verdict"], "state": r["state"],
           "waypoint_index": s["waypoint_index"], "reason": r["reason"][:90]}
    assert c.cmd("land", {"emergency": True})["ok"]
    deadline = time.monotonic() + 60
    while c.cmd("status")["state"] != "landed":
        if time.monotonic() > deadline:
            raise SystemExit("not landed within 60 s")
        time.sleep(0.05)  # status polling interval
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--positions", type=int, default=20, help="in-process map updates")
    ap.add_argument("--flights", type=int, default=3, help="flights through the daemon (0: none)")
    ap.add_argument("--map", choices=("studio", "building"), default="studio",
                    help="the paper's studio, or the 16 M-voxel office floor (in process only)")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = ap.parse_args()
    figures: dict[str, Any] = {"load_average": [round(v, 2) for v in os.getloadavg()],
                               "map": args.map}
    if args.map == "building":
        with tempfile.TemporaryDirectory(prefix="bench-remap-") as tmp:
            update = building_update(Path(tmp))
            in_process(1, update, legs=200)  # warm-up
            figures["in_process"] = in_process(args.positions, update, legs=200)
        args.flights = 0
    else:
        in_process(3)  # warm-up: imports, compiled kernels
        figures["in_process"] = in_process(args.positions)
    if args.flights > 0:
        figures["daemon"] = through_daemon(args.flights)
    if args.json:
        print(json.dumps(figures))
    else:
        for key, value in figures.items():
            print(f"{key}: {json.dumps(value)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
