"""What a restart finds in the journal: the mission, its plan (and what for) and the progress.

The daemon's service installs what is read here and steps ``events.Restored``; a
mission that no longer loads means a fresh start, logged.
"""

from __future__ import annotations

import contextlib
import logging
from dataclasses import dataclass

import numpy as np

from missiond.daemon.events import PlanPurpose
from missiond.daemon.journal import Journal, MissionRecord, Progress
from missiond.mission import Mission, load_mission_text
from planners.errors import InputError
from planners.plan import Plan

log = logging.getLogger("missiond.daemon")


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
    plan_rec = journal.read_plan() if progress.has_plan else None
    plan = None
    purpose = PlanPurpose.MISSION
    if plan_rec is not None and plan_rec.waypoints_m:
        with contextlib.suppress(ValueError):
            purpose = PlanPurpose(plan_rec.purpose)
        plan = Plan(waypoints_m=np.asarray(plan_rec.waypoints_m, dtype=np.float64),
                    contact_stacks=plan_rec.contact_stacks, goal_indices=plan_rec.goal_indices)
    return Journaled(rec, mission, plan, purpose, progress)


__all__ = ["Journaled", "read_journal"]
