"""Flying plans in the simulated world and scoring the flights (shared by ``fly``,
``experiment`` and the benchmark). Pure apart from the caller's file reads: parsers take text,
the run log is returned as text.
"""

from __future__ import annotations

import io
import json
import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from hal.sim.world import SimConfig, SimWorld
from missiond.executor.config import ExecutorConfig
from missiond.executor.core import ExecutorCore
from missiond.executor.simulated import FlightResult, fly_simulated
from planners.errors import InputError
from planners.grid import FloatArray, OccupancyGrid, box_edges
from planners.plan import (
    CSV_HEADER,
    Plan,
    parse_legacy,
    parse_plan_csv,
    plan_from_json,
    stacks_from_top_contacts,
)


def parse_plan_text(text: str, *, source: str, tether_origin_m: tuple[float, float, float]
                    | None = None) -> Plan:
    """A plan file in any format missiond knows, auto-detected: the plan JSON (full stacks),
    the 6-D CSV (``x,y,z,cp_x,cp_y,cp_z``) or the lab's legacy 6-column planner-unit files.

    For the top-contact formats the stacks are rebuilt with the lab's push / pop rule; the
    reel is ``tether_origin_m`` or, when None, the first row's contact point."""
    stripped = text.lstrip()
    if stripped.startswith("{"):
        return plan_from_json(text, source=source)
    first = stripped.splitlines()[0].replace(" ", "") if stripped else ""
    if first == CSV_HEADER:
        waypoints, tops = parse_plan_csv(text, source=source)
    elif "," in first:
        raise InputError(f"{source}:1: header: expected '{CSV_HEADER}', got '{first}'")
    else:
        waypoints, tops = parse_legacy(text, source=source)
    reel = tether_origin_m if tether_origin_m is not None else (
        float(tops[0][0]), float(tops[0][1]), float(tops[0][2]))
    return plan_from_top_contacts(waypoints, tops, reel)


def plan_from_top_contacts(waypoints_m: FloatArray, tops_m: FloatArray,
                           reel_m: tuple[float, float, float]) -> Plan:
    """A plan from its waypoints and each one's top contact: the stacks rebuilt with the lab's
    push / pop rule from the reel, the contacts formed and relaxed counted, the last waypoint
    the goal."""
    stacks = stacks_from_top_contacts(tops_m, reel_m)
    depth = [len(s) for s in stacks]
    formed = sum(1 for a, b in zip(depth[:-1], depth[1:], strict=True) if b > a)
    relaxed = sum(1 for a, b in zip(depth[:-1], depth[1:], strict=True) if b < a)
    return Plan(waypoints_m=waypoints_m, contact_stacks=stacks,
                goal_indices=(len(waypoints_m) - 1,), contacts_formed=formed,
                contacts_relaxed=relaxed)


@dataclass(frozen=True, slots=True)
class Flight:
    plan: Plan
    result: FlightResult
    world: SimWorld
    cross_track_m: FloatArray  # per recorded sample, true position against the planned path


def simulate_plan(
    plan: Plan,
    grid: OccupancyGrid,
    *,
    seed: int,
    executor: ExecutorConfig | None = None,
    sim: SimConfig | None = None,
    reel_length_m: float | None = None,
    vehicle_radius_m: float | None = None,
    max_duration_s: float = 1800.0,
) -> Flight:
    """Fly ``plan`` in a fresh simulated world over ``grid`` on the simulated clock, from its
    first waypoint (the UAV hovering there on the plan's first contact stack)."""
    reel = plan.contact_stacks[0][0]
    start = tuple(float(v) for v in plan.waypoints_m[0])
    cfg = replace(sim or SimConfig(), tether_origin_m=reel, start_m=start)  # type: ignore[arg-type]
    if reel_length_m is not None:
        cfg = replace(cfg, reel_length_m=reel_length_m)
    if vehicle_radius_m is not None:
        cfg = replace(cfg, vehicle_radius_m=vehicle_radius_m)
    world = SimWorld(grid, config=cfg, seed=seed)
    core = ExecutorCore(plan, executor or ExecutorConfig(), edges_m=box_edges(grid.boxes))
    result = fly_simulated(world, core, max_duration_s=max_duration_s)
    return Flight(plan=plan, result=result, world=world,
                  cross_track_m=result.cross_track(plan.waypoints_m))


def summarize(flight: Flight) -> dict[str, Any]:
    """Completed, duration, mean / max cross-track error (true position against the planned
    path) and mean error per executor contact count."""
    ct = flight.cross_track_m
    depths = np.asarray([s.depth for s in flight.result.samples], dtype=np.int64)
    per_depth = {
        d: round(float(ct[depths == d].mean()), 4) for d in sorted(set(depths.tolist()))
    } if len(ct) else {}  # not np.unique: its first call imports numpy.ma (10 ms of a fly)
    world = flight.world
    return {
        "completed": flight.result.completed,
        "duration_s": round(flight.result.duration_s, 2),
        "waypoints": int(len(flight.plan.waypoints_m)),
        "mean_cross_track_m": round(float(ct.mean()), 4) if len(ct) else math.nan,
        "max_cross_track_m": round(float(ct.max()), 4) if len(ct) else math.nan,
        "cross_track_by_contacts_m": per_depth,
        "contacts_formed": flight.result.contacts_formed,
        "contacts_relaxed": flight.result.contacts_relaxed,
        "tether_wraps_formed": flight.result.true_contacts_formed,
        "tether_wraps_released": flight.result.true_contacts_relaxed,
        "final_true_contacts_m": [[round(float(v), 4) for v in p]
                                  for p in world.contact_points_m()[1:]],
        "collisions": 1 if flight.result.collision else 0,
        "collision": flight.result.collision,
        "max_tether_penetration_m": round(flight.result.max_tether_penetration_m, 6),
        "reel_end_stop_hits": flight.result.reel_end_stop_hits,
        "events": [{"t_s": round(e.t_s, 2), "kind": e.kind, "detail": e.detail}
                   for e in flight.result.events if e.kind != "waypoint"],
    }


RUN_LOG_HEADER = (
    "t_s,true_x,true_y,true_z,est_x,est_y,est_z,sp_r,sp_elevation,sp_azimuth,"
    "rd_r,rd_elevation,rd_azimuth,stack_depth,true_depth,waypoint_index,cross_track_m,"
    "true_contacts,collision"
)


def run_log_csv(flight: Flight) -> str:
    """The run log: time, true and estimated position, setpoint, reading, stack depth, and the
    ground truth of the tether (``true_contacts``: the physical wrap points between reel and
    UAV, world metres, each ``x y z``, joined by ``|``, empty when straight) and ``collision``
    (0/1)."""
    out = io.StringIO()
    out.write(RUN_LOG_HEADER + "\n")
    for s, ct in zip(flight.result.samples, flight.cross_track_m, strict=True):
        vals = [s.t_s, *s.true_m, *s.estimate_m, *s.setpoint, *s.reading]
        out.write(",".join(f"{v:.4f}" for v in vals))
        contacts = "|".join(" ".join(f"{v:.6f}" for v in c) for c in s.true_contacts)
        out.write(f",{s.depth},{s.true_depth},{s.waypoint_index},{ct:.4f},{contacts},"
                  f"{int(s.collision)}\n")
    return out.getvalue()


def to_json(obj: Any) -> str:
    return json.dumps(obj, indent=1)
