"""What a restart finds in the journal: the mission, its plan (and what for) and the progress.

The daemon's service installs what is read here and steps ``events.Restored``; a
mission that no longer loads means a fresh start, logged. Every field is checked before it is
used (``Journal`` reads each file bounded and validates its fields; here the files are
checked against each other): a bad file is quarantined (``Journal.quarantine``) and the
daemon starts without it, never crashes on it.
"""

from __future__ import annotations

import contextlib
import logging
from dataclasses import dataclass, replace

import numpy as np

from hal.types import FlightPhase
from hal.vehicle import Vehicle
from missiond.daemon.events import AIRBORNE, Phase, PlanPurpose
from missiond.daemon.journal import Journal, MissionRecord, Progress
from missiond.daemon.planning import flyable_problem
from missiond.mission import Mission, load_mission_text, map_digest
from planners.errors import InputError
from planners.plan import Plan

log = logging.getLogger("missiond.daemon")

# what a vehicle reports while in the air (a restored airborne mission flies on only then)
AIRBORNE_VEHICLE_PHASES = frozenset({FlightPhase.TAKING_OFF, FlightPhase.FLYING,
                                     FlightPhase.HOLDING})


@dataclass(frozen=True, slots=True)
class Journaled:
    rec: MissionRecord
    mission: Mission
    plan: Plan | None
    purpose: PlanPurpose  # what ``plan`` was for
    progress: Progress


def read_journal(journal: Journal) -> Journaled | None:
    """The journaled mission, plan and progress; None: start fresh."""
    rec = journal.read_mission()
    progress = journal.read_progress()
    if rec is None or progress is None or not progress.has_mission:
        return None
    try:
        mission = load_mission_text(rec.text, rec.base_dir, rec.source)
    except InputError as exc:
        log.error("journal: mission %s no longer loads (%s); starting fresh", rec.source, exc)
        return None
    grid = journal.read_map()  # a map a ``map`` command gave it: the one it flew with
    if grid is not None:
        if bool(grid.contains(np.asarray(mission.tether_origin_m, dtype=np.float64))):
            mission = replace(mission, obstacles=grid, map_path=str(journal.dir / journal.MAP),
                              map_digest=map_digest(grid))
        else:
            journal.quarantine(journal.MAP, "the mission's reel lies outside it")
    plan_rec = journal.read_plan() if progress.has_plan else None
    plan = None
    purpose = PlanPurpose.MISSION
    if plan_rec is not None and plan_rec.waypoints_m:
        n = len(plan_rec.waypoints_m)
        if progress.waypoint_index > n:
            journal.quarantine(journal.PLAN, f"{n} waypoints, but progress.json is at "
                               f"waypoint {progress.waypoint_index}")
        else:
            with contextlib.suppress(ValueError):
                purpose = PlanPurpose(plan_rec.purpose)
            try:
                plan = Plan(waypoints_m=np.asarray(plan_rec.waypoints_m, dtype=np.float64),
                            contact_stacks=plan_rec.contact_stacks,
                            goal_indices=plan_rec.goal_indices)
            except (ValueError, TypeError, InputError) as exc:
                journal.quarantine(journal.PLAN, f"not a plan ({exc})")
            why = None if plan is None else flyable_problem(plan, mission, purpose)
            if why is not None:  # never fly a plan the map no longer allows
                journal.quarantine(journal.PLAN, why)
                plan = None
    if plan is None and progress.has_plan:
        progress = replace(progress, has_plan=False)  # restored without it: plan again
    return Journaled(rec, mission, plan, purpose, progress)


def vehicle_down_problem(phase: Phase, vehicle: Vehicle | None) -> str | None:
    """Why ``resume`` or ``goto`` must not fly on from the airborne ``phase``: the vehicle
    does not report being in the air (a journal restored in flight while the vehicle is
    down). None when it does, or when ``phase`` is not airborne (the machine decides)."""
    if phase not in AIRBORNE or vehicle is None:
        return None
    reported = vehicle.phase()
    if reported in AIRBORNE_VEHICLE_PHASES:
        return None
    return (f"refused: the mission is {phase.value} but the vehicle reports {reported.value}; "
            "land or abort to end the restored flight")


__all__ = ["AIRBORNE_VEHICLE_PHASES", "Journaled", "read_journal", "vehicle_down_problem"]
