"""A new occupancy map at run time (the ``map`` verb): read it, swap it in, check the flight
against it, and tell the state machine what it means (``events.MapReplaced``).

Order of work, and why: the map is read and parsed off the loop (``read_map``, a worker
thread; a ``.bt`` in its own process); the running planning job is cancelled (it plans on the
old map; the state machine starts it again on the new one); the mission gets the new map
(every plan from now on uses it) and so does the simulated world, when the vehicle is the
in-process simulator (a wall the map adds is real for the simulated UAV and its tether), and
the journal keeps it (a restart flies on with it, ``map.npz``); then
the flight is checked in the planner thread (``map_verdict``: the tether now, then what
remains of the plan, against the new map and its UAV-free space, which is cached for the
replan) and the verdict is stepped. The checks and the replan together answer within a second
on the paper's studio (``bench/bench_remap.py``).
"""

from __future__ import annotations

import asyncio
import base64
import binascii
import logging
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from missiond.daemon import events as evt
from missiond.daemon.actions import VehicleActions
from missiond.daemon.events import MapVerdict, PlanPurpose
from missiond.daemon.flight import Flight, Point
from missiond.daemon.planning import Planner
from missiond.limits import MAX_NPZ_B64_CHARS
from missiond.mission import (
    Mission,
    check_inside,
    load_map,
    map_digest,
    npz_map_from_bytes,
    parse_yaml_map,
)
from missiond.safefile import shown
from missiond.wire.contract import error, ok
from missiond.yamlio import content_hidden
from planners.errors import InputError
from planners.grid import CSpace, OccupancyGrid
from planners.plan import Plan, fmt_point
from planners.plan_check import plan_problem
from planners.tether_checks import (
    contact_surface_problem,
    surface_tolerance_m,
    tether_penetration_m,
)

log = logging.getLogger("missiond.daemon")

MAP_SOURCES = ("path", "yaml", "npz_b64")
Feed = Callable[[evt.Event], tuple[evt.Effect, ...]]


@dataclass(frozen=True, slots=True)
class NewMap:
    grid: OccupancyGrid
    digest: str  # ``mission.map_digest``
    source: str  # the file, or ``<map yaml>`` / ``<map npz_b64>``


def read_map(kind: str, value: str, base_dir: str,
             allowed_dirs: Sequence[str | os.PathLike[str]]) -> NewMap:
    """The map a ``map`` command names (``kind`` is one of ``MAP_SOURCES``), read as ``load``
    reads a mission's: a file only inside ``allowed_dirs`` (relative to ``base_dir``), bounded,
    its content never shown in an error. Any thread but the loop's (it parses)."""
    with content_hidden():
        if kind == "path":
            full = value if Path(value).is_absolute() else str(Path(base_dir) / value)
            check_inside(full, allowed_dirs, "map file")
            grid = load_map(full, allowed_dirs)
            source = shown(full)
        elif kind == "yaml":
            source = "<map yaml>"
            grid = parse_yaml_map(value, source)
        elif kind == "npz_b64":
            source = "<map npz_b64>"
            grid = npz_map_from_bytes(decode_b64(value), source, "map")
        else:
            raise InputError(f"map: unknown source '{kind}'; expected one of "
                             f"{', '.join(MAP_SOURCES)}")
    return NewMap(grid, map_digest(grid), source)


def decode_b64(text: str) -> bytes:
    """Strict base64 (no stray characters) of at most ``MAX_NPZ_B64_CHARS`` characters."""
    if len(text) > MAX_NPZ_B64_CHARS:
        raise InputError(f"npz_b64: {len(text)} characters is above the limit "
                         f"{MAX_NPZ_B64_CHARS}")
    try:
        return base64.b64decode(text, validate=True)
    except (binascii.Error, ValueError):
        raise InputError("npz_b64: not base64 (A-Z, a-z, 0-9, +, / and = padding)") from None


def reel_problem(mission: Mission, grid: OccupancyGrid) -> str | None:
    """Why ``grid`` cannot be ``mission``'s map: the reel (the tether's origin, where every
    tether and plan starts) must lie inside it."""
    reel = np.asarray(mission.tether_origin_m, dtype=np.float64)
    if bool(grid.contains(reel)):
        return None
    return (f"tether origin {fmt_point(mission.tether_origin_m)} m lies outside the new map's "
            f"bounds {fmt_point(grid.origin_m.tolist())}-{fmt_point(grid.max_m.tolist())}; "
            "the map must hold the reel")


# ---------------------------------------------------------------- the check (planner thread)


@dataclass(frozen=True, slots=True)
class FlightNow:
    """What the check looks at, taken on the loop: the plan and how far it got, and in the
    air the vehicle's position estimate and the contact stack (reel first)."""

    airborne: bool
    plan: Plan | None
    purpose: PlanPurpose | None
    index: int
    position_m: Point | None
    contacts_m: tuple[Point, ...]


def flight_now(flight: Flight) -> FlightNow:
    st = flight.state
    if not flight.airborne:  # on the ground ``start`` flies the mission's own plan
        plan = flight.mission_plan if st.has_plan else None
        return FlightNow(False, plan, PlanPurpose.MISSION, 0, None, ())
    core = flight.core
    return FlightNow(True, flight.plan if core is not None else None, flight.plan_purpose,
                     core.index if core is not None else 0, flight.position_or_none(),
                     flight.contacts())


def tether_problem(grid: OccupancyGrid, now: FlightNow) -> str | None:
    """Why the tether or the vehicle, as they are now, disagree with ``grid``: a contact on no
    obstacle surface (``contact_surface_problem``), the vehicle's estimate in an occupied
    voxel, or the tether chain reel -> contacts -> vehicle through obstacles (more than the
    surface tolerance of it)."""
    why = contact_surface_problem(grid, now.contacts_m[1:])
    if why is not None or now.position_m is None:
        return why
    p = np.asarray(now.position_m, dtype=np.float64)
    if bool(grid.contains(p)) and bool(grid.occupied[grid.voxel_of(p)]):
        return (f"the vehicle's position estimate {fmt_point(now.position_m)} m lies in "
                f"occupied voxel {grid.voxel_of(p)} of map '{grid.name}'")
    inside = tether_penetration_m(grid, now.contacts_m, p) if now.contacts_m else 0.0
    if inside > surface_tolerance_m(grid):
        return (f"the tether from the reel through {len(now.contacts_m) - 1} contact(s) to the "
                f"vehicle at {fmt_point(now.position_m)} m runs {inside:.2f} m through "
                f"obstacles of map '{grid.name}'")
    return None


def plan_ahead(now: FlightNow, plan: Plan) -> tuple[int, Plan]:
    """What remains of ``plan`` to check: from the waypoint before the one being flown to
    (the leg under way too) when airborne, all of it on the ground; with its first index."""
    first = min(max(0, now.index - 1), len(plan.waypoints_m) - 1) if now.airborne else 0
    return first, Plan(waypoints_m=plan.waypoints_m[first:],
                       contact_stacks=plan.contact_stacks[first:],
                       goal_indices=tuple(i - first for i in plan.goal_indices if i >= first))


def map_verdict(now: FlightNow, mission: Mission, uav_free: CSpace
                ) -> tuple[MapVerdict, str]:
    """What the new map (``mission.obstacles``, its UAV-free space ``uav_free``) means for the
    flight: ``HOLD`` when the tether or the vehicle disagree with it (``tether_problem``),
    ``REPLAN`` when what remains of the plan does not clear it (``plan_check.plan_problem``
    from the waypoint before the one being flown to: the leg under way too), else ``CLEAR``;
    with the reason. A return retraces the flown path and is not rechecked (as
    ``planning.flyable_problem``). Planner thread."""
    grid = mission.obstacles
    if now.airborne:
        why = tether_problem(grid, now)
        if why is not None:
            return MapVerdict.HOLD, why
    plan = now.plan
    if plan is None:
        return MapVerdict.CLEAR, "no plan to check"
    if now.purpose is PlanPurpose.RETURN:
        return MapVerdict.CLEAR, "the return retraces the flown path (not rechecked)"
    n = len(plan.waypoints_m)
    first, rest = plan_ahead(now, plan)
    why = plan_problem(rest, grid, vehicle_radius_m=mission.vehicle_radius_m,
                       max_tether_length_m=mission.max_tether_length_m, uav_free=uav_free,
                       first_index=first)
    what = f"the plan's waypoints {first}-{n - 1}" if first else "the plan"
    if why is not None:
        return MapVerdict.REPLAN, f"{what} no longer clears it: {why}"
    return MapVerdict.CLEAR, f"{what} clear it"


def _check(now: FlightNow, mission: Mission, planner: Planner) -> tuple[MapVerdict, str]:
    return map_verdict(now, mission, planner.inflated_map(mission))


# ---------------------------------------------------------------- the swap (event loop)


async def replace_map(flight: Flight, planner: Planner, actions: VehicleActions, feed: Feed,
                      new: NewMap, *, wait_s: float,
                      journal: Callable[[OccupancyGrid], None] | None = None,
                      ) -> dict[str, Any]:
    """Make ``new`` the mission's map and step what it means (module docstring); the reply
    to ``map``, after the replan it started if that ends within ``wait_s``. ``journal``
    keeps the map for a restart (``JournalWriter.map``). Event loop."""
    mission = flight.mission
    if mission is None:
        return error("map: no mission loaded; send load first")
    why = reel_problem(mission, new.grid)
    if why is not None:
        return error(f"map: {why}")
    updated = replace(mission, obstacles=new.grid, map_path=new.source, map_digest=new.digest)
    try:  # first: a map the simulated world cannot take is refused, nothing changed
        sim = await actions.sim_map(updated)
    except InputError as exc:
        return error(f"map: {exc}")
    if flight.mission is not mission:
        return error("map: superseded while it was read (a load came first)")
    planner.cancel()  # it plans on the old map; the state machine starts it again
    flight.mission = updated
    if journal is not None:  # before the verdict's plan: a restart never flies the old map
        journal(new.grid)
    now = flight_now(flight)
    try:
        verdict, detail = await planner.call(partial(_check, now, updated, planner))
    except Exception as exc:  # a bug must not leave the flight unchecked on the new map
        log.exception("map: checking the flight against map %s failed", new.grid.name)
        verdict, detail = MapVerdict.HOLD, f"the flight could not be checked against it ({exc})"
    if flight.mission is not updated:
        return error("map: superseded while it was checked (a load or another map came "
                     "first)")
    reason = f"map update '{new.grid.name}' ({new.digest})"
    log.info("map: %s from %s: %s: %s", reason, new.source, verdict.value, detail)
    effects = feed(evt.MapReplaced(verdict, detail, reason))
    for e in effects:
        if isinstance(e, evt.Reject):
            return error(f"map: {e.reason}")
    st = flight.state
    if st.phase in evt.ON_GROUND and not st.has_plan:  # a plan the new map broke goes
        flight.plan = flight.mission_plan = None
        flight.core = None
        planner.finished.pop(PlanPurpose.MISSION, None)
    job = planner.job
    if job is not None and st.planning is not None and wait_s > 0:
        try:
            async with asyncio.timeout(wait_s):
                await job.done.wait()
        except TimeoutError:
            pass
    st = flight.state
    body = ok(reason=st.reason, map=new.grid.name, map_digest=new.digest,
              verdict=verdict.value, detail=detail,
              planning=st.planning.value if st.planning else None, simulated_world=sim)
    if flight.plan is not None:
        body["waypoint_count"] = len(flight.plan.waypoints_m)
    return body


__all__ = ["MAP_SOURCES", "FlightNow", "NewMap", "decode_b64", "flight_now", "map_verdict",
           "plan_ahead", "read_map", "reel_problem", "replace_map", "tether_problem"]
