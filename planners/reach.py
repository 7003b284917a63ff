"""Reachability summary of a mission's map: straight tether vs kinked (contact) tether."""

from __future__ import annotations

from typing import Any

import numpy as np

from planners.inflation import uav_space
from planners.plan import PlanningProblem
from planners.raycast import straight_reachable
from planners.reach_contact import contact_reachable


def reachability(problem: PlanningProblem) -> dict[str, Any]:
    """Counts and fractions for ``missiond reach``; fractions are of UAV-free voxels.

    ``straight_*``: UAV-free voxels whose centre sees the reel within the tether length.
    ``contact_*``: UAV-free voxels connected to the start (26-connectivity) whose shortest
    obstacle-free distance from the reel is within the tether length (the contact planner's
    model, ``contact_reachable``).
    """
    g = problem.obstacles
    inflated = uav_space(g, problem.vehicle_radius_m)
    uav_free = inflated.free_mask()
    reel = np.asarray(problem.tether_origin_m, dtype=np.float64)
    straight = straight_reachable(g, uav_free, reel, problem.max_tether_length_m)
    contact = contact_reachable(
        g, uav_free, problem.tether_origin_m, problem.max_tether_length_m, problem.start_m
    )
    n_free = int(uav_free.sum())
    n_straight = int(straight.sum())
    n_contact = int(contact.sum())
    return {
        "voxels": int(g.occupied.size),
        "free_voxels": g.occupied.size - int(np.count_nonzero(g.occupied)),
        "uav_free_voxels": n_free,
        "straight_reachable": n_straight,
        "contact_reachable": n_contact,
        "straight_fraction": round(n_straight / n_free, 4) if n_free else 0.0,
        "contact_fraction": round(n_contact / n_free, 4) if n_free else None,
    }
