"""Contact planner (Algorithm 1): physical tethers on random box maps, re-checked by code that
shares nothing with the planner (slab-method segment-vs-box, 2-D clipping for confinement)."""

from __future__ import annotations

import os
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, note, settings
from hypothesis import strategies as st
from scipy import ndimage

from planners.collision import segment_blocked
from planners.confined import is_obstacle_confined, sweep_first_block
from planners.contact import plan_contact, walk_contacts
from planners.grid import Box, OccupancyGrid, grid_from_boxes
from planners.inflation import inflate, inflation_offsets, offset_boxes, uav_space
from planners.plan import PlannerSettings, PlanningProblem, PlanStatus
from planners.straight import plan_raycast

# ---------------------------------------------------------------- independent geometry

SURFACE_TOL_M = 1e-6


def segment_crosses_box(a: np.ndarray, b: np.ndarray, box: Box, eps: float = 1e-7) -> bool:
    """Slab method: does segment a-b pass through the open box shrunk by eps (so touching a
    face, edge or corner is not a crossing)?"""
    lo = np.asarray(box.min_m) + eps
    hi = np.asarray(box.max_m) - eps
    d = b - a
    t0, t1 = 0.0, 1.0
    for ax in range(3):
        if abs(d[ax]) < 1e-15:
            if not (lo[ax] < a[ax] < hi[ax]):
                return False
            continue
        ta = (lo[ax] - a[ax]) / d[ax]
        tb = (hi[ax] - a[ax]) / d[ax]
        if ta > tb:
            ta, tb = tb, ta
        t0 = max(t0, ta)
        t1 = min(t1, tb)
        if t0 >= t1:
            return False
    return True


def segment_enters_union(a: np.ndarray, b: np.ndarray, boxes: tuple[Box, ...]) -> bool:
    """Points of a-b deep inside the union of boxes (all probes around them inside some
    box): catches a segment running along the face two boxes share, which no single box's
    slab test sees."""
    probes = 1e-5 * np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    for t in np.linspace(0.0, 1.0, 41)[1:-1]:
        p = a + t * (b - a)
        if all(any(bool(np.all(q >= bx.min_m) and np.all(q <= bx.max_m)) for bx in boxes)
               for q in p + probes):
            return True
    return False


def distance_to_box(p: np.ndarray, box: Box) -> float:
    q = np.clip(p, box.min_m, box.max_m)
    return float(np.linalg.norm(p - q))


def inside_union(p: np.ndarray, boxes: tuple[Box, ...], eps: float) -> bool:
    return any(
        bool(np.all(p > np.asarray(b.min_m) + eps) and np.all(p < np.asarray(b.max_m) - eps))
        for b in boxes
    )


def _clip_segment_2d(p: np.ndarray, q: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Does the closed 2-D segment p-q meet the closed rectangle [lo, hi]? (Liang-Barsky)"""
    d = q - p
    t0, t1 = 0.0, 1.0
    for ax in range(2):
        if abs(d[ax]) < 1e-15:
            if p[ax] < lo[ax] or p[ax] > hi[ax]:
                return False
            continue
        ta, tb = (lo[ax] - p[ax]) / d[ax], (hi[ax] - p[ax]) / d[ax]
        if ta > tb:
            ta, tb = tb, ta
        t0, t1 = max(t0, ta), min(t1, tb)
        if t0 > t1:
            return False
    return True


def _point_in_triangle_2d(x: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> bool:
    def cross(o: np.ndarray, p: np.ndarray, q: np.ndarray) -> float:
        return float((p[0] - o[0]) * (q[1] - o[1]) - (p[1] - o[1]) * (q[0] - o[0]))

    d1, d2, d3 = cross(a, b, x), cross(b, c, x), cross(c, a, x)
    neg = d1 < 0 or d2 < 0 or d3 < 0
    pos = d1 > 0 or d2 > 0 or d3 > 0
    return not (neg and pos)


def square_meets_triangle(lo: np.ndarray, hi: np.ndarray, tri: np.ndarray, eps: float) -> bool:
    """Open square (shrunk by eps, then closed) against a closed, possibly flat, triangle:
    an edge of the triangle meets the square, or the square lies inside the triangle."""
    lo, hi = lo + eps, hi - eps
    for e in range(3):
        if _clip_segment_2d(tri[e], tri[(e + 1) % 3], lo, hi):
            return True
    return _point_in_triangle_2d(0.5 * (lo + hi), tri[0], tri[1], tri[2])


def confined_voxels_reference(grid: OccupancyGrid, a, b, c) -> bool:  # type: ignore[no-untyped-def]
    """The paper's ObstacleConfined by brute force over every occupied voxel (world metres)."""
    tri = np.asarray([a, b, c], dtype=np.float64)
    for idx in np.argwhere(grid.occupied):
        lo = grid.origin_m + idx * grid.resolution_m
        hi = lo + grid.resolution_m
        eps = 1e-7 * float(np.min(grid.resolution_m))
        if all(
            square_meets_triangle(lo[list(pl)], hi[list(pl)], tri[:, list(pl)], eps)
            for pl in ((0, 1), (1, 2), (0, 2))
        ):
            return True
    return False


def to_u(grid: OccupancyGrid, p) -> np.ndarray:  # type: ignore[no-untyped-def]
    u = (np.asarray(p, dtype=np.float64) - grid.origin_m) / grid.resolution_m
    return np.ascontiguousarray(u)


# ---------------------------------------------------------------- random box maps

# CI keeps example counts modest; MISSIOND_PROPERTY_SCALE=20 runs a soak
SCALE = int(os.environ.get("MISSIOND_PROPERTY_SCALE", "1"))

RES = 0.1
N = 24  # voxels per side: 2.4 m cube


@st.composite
def box_maps(draw: st.DrawFn) -> OccupancyGrid:
    n_boxes = draw(st.integers(1, 5))
    boxes = []
    for _ in range(n_boxes):
        lo = [draw(st.integers(2, N - 6)) for _ in range(3)]
        size = [draw(st.integers(1, 6)) for _ in range(3)]
        hi = [min(lo[i] + size[i], N - 1) for i in range(3)]
        boxes.append(Box(tuple(v * RES for v in lo), tuple(v * RES for v in hi)))  # type: ignore[arg-type]
    return grid_from_boxes(
        bounds_min_m=(0, 0, 0), bounds_max_m=(N * RES,) * 3, resolution_m=RES, boxes=boxes,
        name="random",
    )


def free_points(grid: OccupancyGrid, inflated: OccupancyGrid, rng: np.random.Generator, k: int):  # type: ignore[no-untyped-def]
    free = np.argwhere(~inflated.occupied)
    pick = free[rng.choice(len(free), size=k, replace=False)]
    jitter = rng.uniform(-0.3, 0.3, size=(k, 3))
    centres = grid.voxel_centre(pick) + jitter * RES
    return [tuple(float(v) for v in c) for c in centres]


def check_physical_plan(problem: PlanningProblem, result) -> None:  # type: ignore[no-untyped-def]
    g = problem.obstacles
    boxes = g.boxes
    plan = result.plan
    reel = tuple(problem.tether_origin_m)
    lengths = plan.tether_lengths_m()
    assert lengths.max() <= problem.max_tether_length_m + 1e-9
    seen: set[tuple[float, ...]] = set()
    for wp, stack in zip(plan.waypoints_m, plan.contact_stacks, strict=True):
        assert tuple(stack[0]) == reel
        chain = [np.asarray(c) for c in stack] + [np.asarray(wp)]
        for a, b in zip(chain[:-1], chain[1:], strict=True):
            for box in boxes:
                assert not segment_crosses_box(a, b, box), (a, b, box)
            assert not segment_enters_union(a, b, boxes), (a, b)
            assert bool(np.all(g.contains(np.stack([a, b]))))
        for c in stack[1:]:
            if c in seen:
                continue
            seen.add(c)
            p = np.asarray(c)
            assert min(distance_to_box(p, b) for b in boxes) < SURFACE_TOL_M, c
            assert not inside_union(p, boxes, SURFACE_TOL_M), c
            # on the boundary of the union, not on a face between two boxes
            probes = p + 1e-4 * np.array(
                [[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
            )
            assert any(not inside_union(q, boxes, 0.0) for q in probes), c


def make_problem(grid: OccupancyGrid, seed: int, relaxation: str, max_len: float = 50.0):  # type: ignore[no-untyped-def]
    """A start the reel sees, then goals hidden from it (contacts must form) and a last goal in
    view again (contacts may relax), when the map has such points."""
    rng = np.random.default_rng(seed)
    inflated = uav_space(grid, 0.05)  # where the planners accept a start or goal
    reel = free_points(grid, grid, rng, 1)[0]
    cands = free_points(grid, inflated, rng, 60)
    sees = [not segment_blocked(grid.occupied, to_u(grid, reel), to_u(grid, q)) for q in cands]
    seen = [q for q, v in zip(cands, sees, strict=True) if v]
    hidden = [q for q, v in zip(cands, sees, strict=True) if not v]
    start = seen[0] if seen else reel
    goals = (hidden[:2] + seen[1:2]) if hidden else cands[:3]
    return PlanningProblem(
        obstacles=grid,
        tether_origin_m=reel,
        max_tether_length_m=max_len,
        vehicle_radius_m=0.05,
        start_m=start,
        goals_m=tuple(goals),
        settings=PlannerSettings(
            kind="contact", samples=300, seed=seed, waypoint_spacing_m=0.1,
            relaxation=relaxation, smoothing_attempts=50,
        ),
    )


def make_straight_problem(grid: OccupancyGrid, seed: int):  # type: ignore[no-untyped-def]
    """``make_problem``'s map and reel with a start and two goals the reel sees: a problem
    for the straight-tether planner."""
    problem = make_problem(grid, seed, "paper")
    rng = np.random.default_rng(seed + 1)
    reel = problem.tether_origin_m
    cands = free_points(grid, uav_space(grid, 0.05), rng, 60)
    seen = [q for q in cands
            if not segment_blocked(grid.occupied, to_u(grid, reel), to_u(grid, q))]
    assume(len(seen) >= 3)
    return replace(problem, start_m=seen[0], goals_m=tuple(seen[1:3]))


def assume_planned(result) -> None:  # type: ignore[no-untyped-def]
    """The random problems give a 50 m tether in a 2.4 m cube: the one acceptable failure is
    a roadmap that misses a pocket of free space (rare); anything else fails the test, and
    the example is kept only when a plan came back."""
    if not result.ok:
        assert result.status is PlanStatus.UNREACHABLE, (result.status, result.detail)
        assert "in the roadmap" in result.detail, result.detail
    note(f"{result.status.name}: {result.detail}")
    assume(result.ok)


PROPS = settings(
    max_examples=25 * SCALE, deadline=None, suppress_health_check=[HealthCheck.too_slow],
)


@PROPS
@given(grid=box_maps(), seed=st.integers(0, 1000), relaxation=st.sampled_from(["paper", "taut"]))
def test_every_tether_chain_is_obstacle_free_and_contacts_lie_on_surfaces(
    grid: OccupancyGrid, seed: int, relaxation: str
) -> None:
    problem = make_problem(grid, seed, relaxation)
    result = plan_contact(problem)
    assume_planned(result)
    check_physical_plan(problem, result)


@PROPS
@given(grid=box_maps(), seed=st.integers(0, 1000))
def test_a_relaxed_contact_leaves_no_obstacle_confined(grid: OccupancyGrid, seed: int) -> None:
    problem = make_problem(grid, seed, "paper")
    result = plan_contact(problem)
    assume_planned(result)
    plan = result.plan
    checked = 0
    for n in range(1, len(plan.waypoints_m)):
        before, after = plan.contact_stacks[n - 1], plan.contact_stacks[n]
        if len(after) == len(before) - 1 and after == before[:-1]:
            current, last = before[-1], after[-1]
            assert not confined_voxels_reference(grid, plan.waypoints_m[n], last, current)
            checked += 1
    # the paper rule relaxes one contact in a step and wraps none in it: every relaxation
    # the plan counts is one of the steps checked above
    assert checked == plan.contacts_relaxed
    assume(checked > 0)  # keep the examples where a contact relaxed


@settings(max_examples=15 * SCALE, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(grid=box_maps(), seed=st.integers(0, 1000), max_len=st.floats(0.5, 3.0))
def test_the_tether_never_exceeds_its_length(
    grid: OccupancyGrid, seed: int, max_len: float
) -> None:
    problem = make_problem(grid, seed, "paper", max_len=max_len)
    result = plan_contact(problem)
    if result.ok:
        assert result.plan.tether_lengths_m().max() <= max_len + 1e-9
    else:
        assert result.status in (PlanStatus.UNREACHABLE, PlanStatus.INVALID_START)
        assert "tether" in result.detail or "roadmap" in result.detail, result.detail


@settings(max_examples=10 * SCALE, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(grid=box_maps(), seed=st.integers(0, 1000))
def test_straight_tether_plans_carry_only_the_reel(grid: OccupancyGrid, seed: int) -> None:
    # goals behind an obstacle (make_problem's first goal, when the map hides one): refused
    hidden = make_problem(grid, seed, "paper")
    reel = tuple(hidden.tether_origin_m)
    if hidden.start_m != reel and segment_blocked(grid.occupied, to_u(grid, reel),
                                                  to_u(grid, hidden.goals_m[0])):
        refused = plan_raycast(hidden)
        assert refused.status is PlanStatus.UNREACHABLE, refused.detail
        assert refused.detail.startswith("goal 1 ") and "hidden from the reel" in refused.detail
    # goals the reel sees: planned, with the reel alone in every stack and every straight
    # tether reel -> waypoint clear of the boxes
    problem = make_straight_problem(grid, seed)
    result = plan_raycast(problem)
    assume_planned(result)
    plan = result.plan
    assert all(s == (reel,) for s in plan.contact_stacks)
    assert plan.contacts_formed == plan.contacts_relaxed == 0
    assert np.allclose(plan.waypoints_m[list(plan.goal_indices)], problem.goals_m)
    a = np.asarray(reel)
    for wp in plan.waypoints_m:
        assert not any(segment_crosses_box(a, wp, box) for box in grid.boxes), wp
        assert not segment_enters_union(a, wp, grid.boxes), wp


def test_contact_planner_on_an_empty_map_keeps_only_the_reel() -> None:
    grid = grid_from_boxes(bounds_min_m=(0, 0, 0), bounds_max_m=(3, 3, 3), resolution_m=0.1,
                           boxes=[])
    problem = PlanningProblem(
        obstacles=grid, tether_origin_m=(0.05, 0.05, 0.05), max_tether_length_m=10.0,
        vehicle_radius_m=0.1, start_m=(0.5, 0.5, 0.5), goals_m=((2.5, 2.5, 2.5), (0.5, 2.5, 1)),
    )
    result = plan_contact(problem)
    assert result.ok
    assert all(len(s) == 1 for s in result.plan.contact_stacks)
    assert result.plan.contacts_formed == result.plan.contacts_relaxed == 0


# ---------------------------------------------------------------- the kernels, exactly


@settings(max_examples=60 * SCALE, deadline=None)
@given(grid=box_maps(), seed=st.integers(0, 10_000))
def test_the_sweep_finds_the_first_blocked_tether_position(grid: OccupancyGrid, seed: int) -> None:
    rng = np.random.default_rng(seed)
    free = np.argwhere(~grid.occupied)
    c, p, w = (free[i] + rng.uniform(0.05, 0.95, 3) for i in rng.choice(len(free), 3))
    occ = grid.occupied
    # preconditions of a walk step: the tether sees p, and the UAV moves freely
    assume(not (segment_blocked(occ, c, p) or segment_blocked(occ, p, w)))
    t_star, x = sweep_first_block(occ, c, p, w)
    ts = np.linspace(0.0, 1.0, 801)
    blocked = np.array([segment_blocked(occ, c, p + t * (w - p)) for t in ts])
    if t_star < 0:
        assert not blocked.any()
        return
    assert not blocked[ts < t_star - 1e-9].any()
    q = p + t_star * (w - p)
    assert not segment_blocked(occ, c, q)
    # the wrap point is on the tether at t*, on an occupied-voxel edge, and both new
    # segments are free
    assert np.all(np.isfinite(x))
    assert np.sum(np.abs(x - np.round(x)) < 1e-9) >= 2
    assert not segment_blocked(occ, c, x) and not segment_blocked(occ, x, q)
    cross = np.cross(q - c, x - c)
    assert np.linalg.norm(cross) <= 1e-6 * np.linalg.norm(q - c) ** 2


@settings(max_examples=40 * SCALE, deadline=None)
@given(grid=box_maps(), seed=st.integers(0, 10_000))
def test_obstacle_confined_matches_a_brute_force_over_voxels(
    grid: OccupancyGrid, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    tri = rng.uniform(0.0, N * RES, size=(3, 3))
    if seed % 3 == 0:  # thin triangles: two vertices a fraction of a voxel apart
        tri[2] = tri[1] + rng.normal(size=3) * 0.02 * RES
    got = is_obstacle_confined(grid.occupied, *(to_u(grid, v) for v in tri))
    assert got == confined_voxels_reference(grid, *tri)


def test_a_thin_triangle_through_a_voxel_without_its_centre_is_confined() -> None:
    grid = grid_from_boxes(bounds_min_m=(0, 0, 0), bounds_max_m=(1, 1, 1), resolution_m=0.1,
                           boxes=[Box((0.5, 0.5, 0.5), (0.6, 0.6, 0.6))])
    # a sliver crossing voxel (5, 5, 5) near a corner, far from its centre (0.55, 0.55, 0.55)
    a, b, c = (0.0, 0.0, 0.51), (1.0, 1.0, 0.52), (1.0, 1.0, 0.521)
    occ = grid.occupied
    assert is_obstacle_confined(occ, *(to_u(grid, v) for v in (a, b, c)))
    assert confined_voxels_reference(grid, a, b, c)


def test_a_triangle_touching_an_obstacle_corner_is_not_confined() -> None:
    grid = grid_from_boxes(bounds_min_m=(0, 0, 0), bounds_max_m=(1, 1, 1), resolution_m=0.1,
                           boxes=[Box((0.5, 0.5, 0.0), (0.6, 0.6, 1.0))])
    # vertex on the box's vertical edge (0.5, 0.5, z), triangle opening away from the box
    a, b, c = (0.5, 0.5, 0.5), (0.1, 0.9, 0.5), (0.1, 0.2, 0.5)
    occ = grid.occupied
    assert not is_obstacle_confined(occ, *(to_u(grid, v) for v in (a, b, c)))
    assert not confined_voxels_reference(grid, a, b, c)


# ---------------------------------------------------------------- contact placement scenarios


def _pillar_world() -> OccupancyGrid:
    # one 2 x 2 m pillar, full height, in a 10 m cube at 1 m: a 2-D problem in every z-plane
    return grid_from_boxes(bounds_min_m=(0, 0, 0), bounds_max_m=(10, 10, 10), resolution_m=1.0,
                           boxes=[Box((4, 4, 0), (6, 6, 10))])


def test_one_step_that_wraps_two_edges_pushes_both_contacts() -> None:
    grid = _pillar_world()
    reel = (2.0, 5.0, 5.0)
    walk = walk_contacts(grid, np.array([[2.0, 8.0, 5.0], [9.0, 5.0, 5.0]]), [reel])
    assert not walk.failure
    assert walk.stacks[0] == (reel,)
    assert walk.stacks[1] == (reel, (4.0, 6.0, 5.0), (6.0, 6.0, 5.0))
    assert walk.formed == 2


@pytest.mark.parametrize("relaxation", ["paper", "taut"])
def test_repeated_form_and_relax_cycles(relaxation: str) -> None:
    grid = _pillar_world()
    reel = (1.0, 5.0, 5.0)
    front, behind = np.array([3.0, 8.5, 5.0]), np.array([8.5, 6.5, 5.0])
    legs = [front, behind, front, behind, front]
    path = np.concatenate(
        [
            a + (b - a) * np.linspace(0, 1, 40)[:, None]
            for a, b in zip(legs[:-1], legs[1:], strict=True)
        ]
    )
    walk = walk_contacts(grid, path, [reel], relaxation=relaxation)
    assert not walk.failure
    assert walk.formed == 2 and walk.relaxed == 2
    depths = [len(s) - 1 for s in walk.stacks]
    changes = [d for i, d in enumerate(depths) if i == 0 or d != depths[i - 1]]
    assert changes == [0, 1, 0, 1, 0]
    assert all(s[1:] in ((), ((4.0, 6.0, 5.0),)) for s in walk.stacks)


def test_paper_rule_keeps_a_confined_contact_that_taut_relaxes() -> None:
    # Fig. 6c: the last contact (the reel) sees the waypoint and the triangle (contact, reel,
    # waypoint) crosses no obstacle, but a cube lies inside it in all three projections xy,
    # yz, xz: the paper keeps the contact, the taut rule pops it
    pillar, cube = Box((4, 4, 0), (6, 6, 5)), Box((3, 4, 2), (4, 5, 3))
    grid = grid_from_boxes(bounds_min_m=(0, 0, 0), bounds_max_m=(10, 10, 10), resolution_m=1.0,
                           boxes=[pillar, cube])
    reel, cp = (1.0, 5.0, 1.0), (4.0, 6.0, 3.0)  # cp on the pillar's vertical edge
    prev, w = np.array([3.0, 2.0, 8.5]), np.array([3.0, 2.0, 9.0])
    occ = grid.occupied
    assert not segment_blocked(occ, to_u(grid, reel), to_u(grid, w))
    assert confined_voxels_reference(grid, cp, reel, w)
    assert sweep_first_block(occ, to_u(grid, reel), to_u(grid, cp), to_u(grid, w))[0] < 0
    path = np.stack([prev, w])
    paper = walk_contacts(grid, path, [reel, cp], relaxation="paper")
    taut = walk_contacts(grid, path, [reel, cp], relaxation="taut")
    assert paper.stacks[-1] == (reel, cp) and paper.relaxed == 0
    assert taut.stacks[-1] == (reel,) and taut.relaxed == 1


def test_a_goal_only_a_kinked_tether_reaches_is_planned() -> None:
    grid = _pillar_world()
    problem = PlanningProblem(
        obstacles=grid, tether_origin_m=(1.0, 5.0, 5.5), max_tether_length_m=30.0,
        vehicle_radius_m=0.3, start_m=(2.0, 8.0, 5.5), goals_m=((8.5, 5.0, 5.5),),
        settings=PlannerSettings(samples=300, waypoint_spacing_m=0.25),
    )
    assert plan_raycast(problem).status is PlanStatus.UNREACHABLE
    result = plan_contact(problem)
    assert result.ok, result.detail
    assert result.plan.max_contact_depth() >= 1
    check_physical_plan(problem, result)


def test_too_short_a_tether_is_unreachable_and_says_where() -> None:
    grid = _pillar_world()
    problem = PlanningProblem(
        obstacles=grid, tether_origin_m=(1.0, 5.0, 5.5), max_tether_length_m=7.7,
        vehicle_radius_m=0.3, start_m=(2.0, 8.0, 5.5), goals_m=((8.5, 5.0, 5.5),),
        settings=PlannerSettings(samples=300, waypoint_spacing_m=0.25),
    )
    result = plan_contact(problem)
    assert result.status is PlanStatus.UNREACHABLE
    assert "tether needs" in result.detail and "waypoint" in result.detail
    assert "max_length 7.70 m" in result.detail


def test_a_start_hidden_from_the_reel_needs_initial_contacts() -> None:
    grid = _pillar_world()
    base = dict(
        obstacles=grid, tether_origin_m=(1.0, 5.0, 5.5), max_tether_length_m=30.0,
        vehicle_radius_m=0.3, start_m=(8.5, 5.0, 5.5), goals_m=((2.0, 8.0, 5.5),),
        settings=PlannerSettings(samples=300, waypoint_spacing_m=0.25),
    )
    result = plan_contact(PlanningProblem(**base))  # type: ignore[arg-type]
    assert result.status is PlanStatus.INVALID_START
    assert "initial contacts" in result.detail
    resumed = plan_contact(
        PlanningProblem(**base, initial_contacts_m=((4.0, 6.0, 5.5), (6.0, 6.0, 5.5)))  # type: ignore[arg-type]
    )
    assert resumed.ok, resumed.detail
    assert resumed.plan.contact_stacks[0] == ((1.0, 5.0, 5.5), (4.0, 6.0, 5.5), (6.0, 6.0, 5.5))
    assert resumed.plan.contact_stacks[-1] == ((1.0, 5.0, 5.5),)


def test_invalid_goal_names_the_voxel() -> None:
    grid = _pillar_world()
    problem = PlanningProblem(
        obstacles=grid, tether_origin_m=(1.0, 5.0, 5.5), max_tether_length_m=30.0,
        vehicle_radius_m=0.3, start_m=(2.0, 8.0, 5.5), goals_m=((5.0, 5.0, 5.0),),
    )
    result = plan_contact(problem)
    assert result.status is PlanStatus.INVALID_GOAL
    assert "occupied voxel (5, 5, 5)" in result.detail


def test_should_stop_times_out() -> None:
    grid = _pillar_world()
    problem = PlanningProblem(
        obstacles=grid, tether_origin_m=(1.0, 5.0, 5.5), max_tether_length_m=30.0,
        vehicle_radius_m=0.3, start_m=(2.0, 8.0, 5.5), goals_m=((8.5, 5.0, 5.5),),
    )
    assert plan_contact(problem, should_stop=lambda: True).status is PlanStatus.TIMEOUT


# ---------------------------------------------------------------- fast inflation


def _dilate_reference(g: OccupancyGrid, radius: float) -> np.ndarray:
    """Inflation as one 3-D binary dilation by the ball of ``inflation_offsets``."""
    if radius <= 0.0:
        return g.occupied.copy()
    offsets = inflation_offsets(g.resolution_m, radius)
    lo = offsets.min(axis=0)
    structure = np.zeros(tuple(int(s) for s in offsets.max(axis=0) - lo + 1), dtype=bool)
    structure[tuple((offsets - lo).T)] = True
    return np.asarray(ndimage.binary_dilation(g.occupied, structure=structure), dtype=bool)


@settings(max_examples=30 * SCALE, deadline=None)
@given(
    grid=box_maps(),
    radius=st.floats(0.0, 0.35),
    aniso=st.sampled_from([(0.1, 0.1, 0.1), (0.1, 0.15, 0.07)]),
    voxel_only=st.booleans(),
)
def test_fast_inflation_equals_the_reference_dilation(
    grid: OccupancyGrid, radius: float, aniso: tuple[float, float, float], voxel_only: bool
) -> None:
    g = grid_from_boxes(bounds_min_m=(0, 0, 0), bounds_max_m=(2.4, 2.4, 2.4), resolution_m=aniso,
                        boxes=list(grid.boxes))
    if voxel_only:
        g = g.with_occupied(g.occupied)
    np.testing.assert_array_equal(inflate(g, radius).occupied, _dilate_reference(g, radius))


def test_offset_boxes_cover_exactly_the_ball() -> None:
    for res, r in [((0.1, 0.1, 0.1), 0.2), ((0.05, 0.05, 0.05), 0.3), ((0.33, 0.33, 0.297), 0.2)]:
        offs = inflation_offsets(np.asarray(res), r)
        covered = set()
        for a, b, h in offset_boxes(offs):
            for x in range(-a, a + 1):
                for y in range(-b, b + 1):
                    for z in range(-h, h + 1):
                        covered.add((x, y, z))
        assert covered == {tuple(int(v) for v in o) for o in offs}

