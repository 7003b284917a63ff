"""Every held-out mission loads with the project's loader and plans, and its plans hold up
against the exact box geometry of ``tests/truth.py`` (not the planner's own voxels).

The flights of these missions are checked elsewhere; this makes sure the missions themselves
are sound first, so that a violation found in a flight is the simulator's or the executor's.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from missiond.mission import load_mission, plan_mission
from tests import heldout, truth
from tests.heldout import HeldOut

HELD_OUT = heldout.MISSIONS
SEEDS = (0, 1)


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> dict[str, HeldOut]:
    return {h.name: h for h in heldout.build_all(tmp_path_factory.mktemp("heldout"))}


@pytest.fixture(scope="module")
def plans(built: dict[str, HeldOut]) -> dict[tuple[str, int], object]:
    """Each mission planned once per seed (module-wide: planning is the slow part)."""
    out: dict[tuple[str, int], object] = {}
    for name, h in built.items():
        mission = load_mission(h.mission_path)
        for seed in SEEDS:
            out[(name, seed)] = plan_mission(mission, planner=None, seed=seed)
    return out


def test_build_writes_every_mission_and_map(tmp_path: Path) -> None:
    hs = heldout.build_all(tmp_path)
    assert len({h.name for h in hs}) == len(hs) == len(HELD_OUT)
    kinds = {h.map_path.stem.removesuffix("-map") for h in hs}
    assert {"hall_pillars", "room_slab_partition", "corridor_maze", "paper_room",
            "anisotropic", "long_tether"} <= kinds
    assert any(not h.feasible for h in hs)
    for h in hs:
        assert h.mission_path.is_file() and h.map_path.is_file()
        assert 10**3 <= h.voxels <= 2.5 * 10**5, (h.name, h.voxels)
        if not h.feasible:
            assert h.needs_reel_m is not None and h.short_reel_m is not None
            assert h.short_reel_m < h.needs_reel_m <= h.max_length_m


@pytest.mark.parametrize("name", [m.name for m in HELD_OUT])
def test_mission_loads_as_written(built: dict[str, HeldOut], name: str) -> None:
    h = built[name]
    m = load_mission(h.mission_path)
    assert m.tether_origin_m == pytest.approx(h.reel_m)
    assert m.max_tether_length_m == h.max_length_m
    assert m.vehicle_radius_m == h.radius_m
    assert m.planner.kind == h.planner
    assert m.start_m == pytest.approx(h.start_m)
    assert np.allclose(m.goals_m, h.goals_m)
    grid = m.obstacles
    assert int(np.prod(grid.shape)) == h.voxels
    assert np.allclose(grid.origin_m, h.bounds_min) and np.allclose(grid.max_m, h.bounds_max)
    assert np.allclose(grid.resolution_m, h.resolution_m)
    got = sorted((tuple(b.min_m), tuple(b.max_m)) for b in grid.boxes)
    assert np.allclose(got, sorted(h.boxes))


@pytest.mark.parametrize("name", [m.name for m in HELD_OUT])
def test_straight_view_matches_the_planner_kind(built: dict[str, HeldOut], name: str) -> None:
    """Raycast missions have every goal in straight view of the reel; contact missions hide
    at least one goal, so their tether must wrap (exact geometry, not voxels)."""
    h = built[name]
    hidden = [truth.segment_box_penetration_m(h.reel_m, g, b) > 0.0
              for g in h.goals_m for b in h.boxes]
    if h.planner == "raycast":
        assert not any(hidden)
    else:
        assert any(hidden)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("name", [m.name for m in HELD_OUT])
def test_plan_is_clear_of_obstacles_by_exact_geometry(
    built: dict[str, HeldOut], plans: dict[tuple[str, int], object], name: str, seed: int
) -> None:
    h = built[name]
    result = plans[(name, seed)]
    assert result.ok, f"{name} seed {seed}: {result.status.value}: {result.detail}"
    plan = result.plan
    wps = np.asarray(plan.waypoints_m)
    # the planners' promise: the body clears every obstacle by the vehicle radius plus their
    # 0.1 m margin, and the centre stays inside the map (its bounds are no walls)
    body = h.radius_m + 0.1
    far = ((-1e9,) * 3, (1e9,) * 3)
    bad = np.flatnonzero(truth.spheres_violate(wps, body, h.boxes, *far)
                         | truth.spheres_violate(wps, 0.0, (), h.bounds_min, h.bounds_max))
    reasons = [f"waypoint {i}: " + str(truth.sphere_collides(wps[i], body, h.boxes, *far)
                                       or truth.sphere_collides(wps[i], 0.0, (), h.bounds_min,
                                                                h.bounds_max))
               for i in bad[:5]]
    assert not len(bad), f"{name} seed {seed}: {len(bad)} waypoints\n" + "\n".join(reasons)
    # and along the path between waypoints (the validator checks whole motions)
    dense = np.concatenate([np.linspace(a, b, 8, endpoint=False) for a, b in zip(wps[:-1], wps[1:],
                                                                                 strict=True)])
    assert not np.any(truth.spheres_violate(dense, body, h.boxes, *far)), name
    # the planned tether (reel -> contacts -> waypoint) never enters a box
    for i, (stack, wp) in enumerate(zip(plan.contact_stacks, wps, strict=True)):
        assert np.allclose(stack[0], h.reel_m)
        pen = truth.polyline_penetration_m([*stack, wp], h.boxes)
        assert pen <= 1e-9, f"{name} seed {seed}: waypoint {i} tether {pen:.4f} m deep"
    # within the tether: straight distance and the planned chain
    reel_dist = np.linalg.norm(wps - np.asarray(h.reel_m), axis=1)
    assert reel_dist.max() <= h.max_length_m + 1e-9
    assert plan.tether_lengths_m().max() <= h.max_length_m + 1e-9
    # every goal is reached at its goal index
    assert len(plan.goal_indices) == len(h.goals_m)
    for gi, goal in zip(plan.goal_indices, h.goals_m, strict=True):
        assert math.dist(wps[gi], goal) <= heldout.ACCEPTANCE_M
    assert math.dist(wps[0], h.start_m) <= heldout.ACCEPTANCE_M


@pytest.mark.parametrize("name", [m.name for m in HELD_OUT if not m.feasible])
def test_infeasible_mission_plans_but_needs_more_than_the_short_reel(
    built: dict[str, HeldOut], plans: dict[tuple[str, int], object], name: str
) -> None:
    """It must plan (max_length allows it), so only a reel check before take-off refuses it."""
    h = built[name]
    for seed in SEEDS:
        result = plans[(name, seed)]
        assert result.ok, result.detail
        need = float(result.plan.tether_lengths_m().max())
        assert need >= h.needs_reel_m - 1e-3
        assert need > h.short_reel_m + 1.0
