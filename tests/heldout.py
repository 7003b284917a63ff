"""Held-out maps and missions: worlds none of the project's code was tuned on.

The bundled studio missions are what the planners and the simulator were developed against;
these are for proving that the simulated world never lets the UAV or its tether through an
obstacle on maps nobody looked at while writing that code: pillars, a shelf slab, a partition
with a gap, a serpentine of corridors, the paper's 10 x 10 x 10 room, anisotropic voxels, a
long tether, and a mission that must be refused before take-off because the reel is too short.

``build_all(out_dir)`` writes each map and mission as YAML (the formats of
``configs/studio-map.yaml`` and ``configs/studio-relaxation.yaml``) and returns ``HeldOut``
records with the exact geometry for ``tests/truth.py``. Every start and goal is checked here,
with exact box geometry, to keep clear of obstacles and inside the bounds, so a failure later
is the planner's or the simulator's and not a badly placed goal. Imports nothing from the
project (numpy only), like ``tests/truth.py``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

Point = tuple[float, float, float]
Box = tuple[Point, Point]

RADIUS_M = 0.2
ACCEPTANCE_M = 0.4
# goals keep this far from every obstacle (vehicle radius + 0.3 m) ...
GOAL_CLEARANCE_M = RADIUS_M + 0.3
# ... and from the map bounds (the vehicle sphere inside with 0.1 m to spare)
BOUNDS_CLEARANCE_M = RADIUS_M + 0.1
# the --reel-length to fly the infeasible mission with (its goal needs more than this)
SHORT_REEL_M = 10.0


@dataclass(frozen=True)
class HeldOut:
    """One held-out mission and what a test needs to judge a flight of it."""

    name: str
    mission_path: Path
    map_path: Path
    boxes: tuple[Box, ...]
    bounds_min: Point
    bounds_max: Point
    reel_m: Point
    radius_m: float
    max_length_m: float
    planner: str
    feasible: bool
    # infeasible missions: the tether length the farthest goal needs at least (straight from
    # the reel); flying with a reel shorter than this must be refused before take-off
    needs_reel_m: float | None
    start_m: Point = (0.0, 0.0, 0.0)
    goals_m: tuple[Point, ...] = ()
    resolution_m: Point = (0.0, 0.0, 0.0)
    voxels: int = 0
    # the reel length to fly an infeasible mission with (None for feasible ones)
    short_reel_m: float | None = None


@dataclass(frozen=True)
class _Map:
    name: str
    resolution_m: Point
    bounds_min: Point
    bounds_max: Point
    obstacles: tuple[tuple[str, Box], ...]

    @property
    def boxes(self) -> tuple[Box, ...]:
        return tuple(box for _, box in self.obstacles)

    @property
    def voxels(self) -> int:
        return int(np.prod([math.ceil((h - lo) / r - 1e-6) for lo, h, r in
                            zip(self.bounds_min, self.bounds_max, self.resolution_m,
                                strict=True)]))


@dataclass(frozen=True)
class _Mission:
    name: str
    comment: str
    map: _Map
    reel_m: Point
    max_length_m: float
    start_m: Point
    goals_m: tuple[Point, ...]
    planner: str
    samples: int = 1000
    feasible: bool = True


def _pillar(name: str, x0: float, y0: float, x1: float, y1: float, height: float
            ) -> tuple[str, Box]:
    return (name, ((x0, y0, 0.0), (x1, y1, height)))


# ---------------------------------------------------------------- the maps

HALL = _Map(
    "hall_pillars", (0.1, 0.1, 0.1), (0.0, 0.0, 0.0), (8.0, 6.0, 3.0),
    (
        # floor to ceiling; two are off the 0.1 m grid (0.45 m and 0.5 m wide, odd edges)
        _pillar("pillar A", 2.0, 1.5, 2.45, 1.95, 3.0),
        _pillar("pillar B", 2.0, 4.0, 2.4, 4.4, 3.0),
        _pillar("pillar C", 4.5, 2.6, 5.0, 3.1, 3.0),
        _pillar("pillar D", 6.0, 1.0, 6.4, 1.4, 3.0),
        _pillar("pillar E", 6.23, 4.27, 6.61, 4.69, 3.0),
    ),
)

ROOM = _Map(
    "room_slab_partition", (0.1, 0.1, 0.1), (0.0, 0.0, 0.0), (6.0, 5.0, 3.0),
    (
        # the partition leaves a 1.2 m gap at the y = 5 wall
        ("partition", ((3.0, 0.0, 0.0), (3.15, 3.8, 3.0))),
        # a shelf slab at mid height along the far walls, behind the partition
        ("shelf slab", ((4.2, 0.0, 1.45), (6.0, 2.0, 1.6))),
    ),
)

CORRIDORS = _Map(
    "corridor_maze", (0.2, 0.2, 0.2), (0.0, 0.0, 0.0), (20.0, 12.0, 3.0),
    (
        # a serpentine: gaps alternate between the y = 12 and the y = 0 walls
        ("wall 1", ((4.0, 0.0, 0.0), (4.4, 9.0, 3.0))),
        ("wall 2", ((9.0, 3.0, 0.0), (9.4, 12.0, 3.0))),
        ("wall 3", ((14.0, 0.0, 0.0), (14.4, 9.0, 3.0))),
    ),
)

PAPER = _Map(
    "paper_room", (0.33, 0.33, 0.33), (0.0, 0.0, 0.0), (3.3, 3.3, 3.3),
    (
        ("shaft 1", ((1.32, 1.32, 0.0), (1.65, 1.65, 3.3))),
        ("shaft 2", ((0.66, 2.31, 0.0), (0.99, 2.64, 3.3))),
    ),
)

ANISO = _Map(
    "anisotropic", (0.1, 0.25, 0.15), (0.0, 0.0, 0.0), (6.0, 5.0, 3.0),
    (
        ("pillar", ((2.0, 1.0, 0.0), (2.5, 2.2, 3.0))),
        # a table top off the 0.25 m and 0.15 m grid lines
        ("table", ((3.5, 2.6, 0.9), (5.0, 4.1, 1.05))),
    ),
)

OPEN_FLOOR = _Map(
    "long_tether", (0.25, 0.25, 0.25), (0.0, 0.0, 0.0), (30.0, 20.0, 4.0),
    (
        ("crate", ((10.0, 12.0, 0.0), (11.0, 13.0, 2.5))),
        ("column", ((20.0, 3.0, 0.0), (21.5, 4.0, 4.0))),
        ("bench", ((6.0, 15.0, 0.0), (8.0, 16.0, 1.5))),
    ),
)

LONG_ROOM = _Map(
    "reel_too_short", (0.2, 0.2, 0.2), (0.0, 0.0, 0.0), (16.0, 6.0, 3.0),
    (("cabinet", ((7.0, 4.4, 0.0), (8.0, 6.0, 2.0))),),
)

REEL: Point = (0.4, 0.4, 0.05)
START: Point = (0.4, 0.4, 0.65)

MISSIONS: tuple[_Mission, ...] = (
    _Mission(
        "hall_pillars_raycast",
        "Straight tether: every goal in straight view of the reel between the pillars.",
        HALL, REEL, 12.0, START, ((3.5, 1.0, 1.5), (7.2, 3.0, 2.0), (3.3, 3.6, 1.2)),
        "raycast",
    ),
    _Mission(
        "hall_pillars_contact",
        "The goal is hidden behind pillar C from the reel: the tether must wrap a pillar edge.",
        HALL, REEL, 12.0, START, ((5.5, 3.3, 1.5),), "contact",
    ),
    _Mission(
        "room_slab_partition",
        "Round the end of the partition through its gap, then under and over the shelf slab.",
        ROOM, REEL, 16.0, START, ((4.5, 1.0, 0.8), (5.2, 1.0, 2.3)), "contact",
    ),
    _Mission(
        "corridor_maze",
        "A serpentine of three walls: the tether wraps each wall end (via points in each "
        "corridor keep the route through the gaps).",
        CORRIDORS, (0.5, 0.5, 0.05), 40.0, (0.5, 0.5, 0.65),
        ((6.5, 10.5, 1.5), (11.5, 1.5, 1.5), (17.0, 1.5, 1.5)), "contact", samples=2000,
    ),
    _Mission(
        "paper_room",
        "The paper's 10 x 10 x 10 room (0.33 m cells) with two shafts; the goal is behind the "
        "middle shaft.",
        PAPER, (0.3, 0.3, 0.05), 8.0, (0.4, 0.4, 0.66), ((2.45, 2.45, 1.5), (1.65, 2.9, 2.4)),
        "contact",
    ),
    _Mission(
        "anisotropic",
        "Voxels of 0.1 x 0.25 x 0.15 m: behind a pillar, then under a table top.",
        ANISO, REEL, 12.0, START, ((3.3, 2.3, 1.6), (4.2, 3.3, 0.35)), "contact",
    ),
    _Mission(
        "long_tether",
        "A 36 m tether on an open floor: the last goal is 31 m from the reel.",
        OPEN_FLOOR, (0.5, 0.5, 0.05), 36.0, (0.5, 0.5, 0.65),
        ((15.0, 3.0, 2.0), (27.0, 17.0, 2.5)), "raycast",
    ),
    _Mission(
        "reel_too_short",
        f"Infeasible with a {SHORT_REEL_M:g} m reel: tether.max_length (15 m) lets it plan, but "
        "the goal is 12 m from the reel, so flying it with a shorter reel must be refused "
        "before take-off.",
        LONG_ROOM, (0.5, 0.5, 0.05), 15.0, (0.5, 0.5, 0.65), ((12.3, 2.5, 1.5),), "raycast",
        feasible=False,
    ),
)


# ---------------------------------------------------------------- YAML


def _num(v: float) -> str:
    return repr(float(v))


def _pt(p: Point) -> str:
    return "[" + ", ".join(_num(v) for v in p) + "]"


def map_yaml(m: _Map) -> str:
    lines = [
        f"# held-out map {m.name} ({m.voxels} voxels), written by tests/heldout.py",
        f"name: {m.name}",
        f"resolution: {_pt(m.resolution_m)}",
        f"bounds: {{min: {_pt(m.bounds_min)}, max: {_pt(m.bounds_max)}}}",
        "obstacles:",
    ]
    for name, (lo, hi) in m.obstacles:
        lines.append(f"  - name: {name}")
        lines.append(f"    box: {{min: {_pt(lo)}, max: {_pt(hi)}}}")
    return "\n".join(lines) + "\n"


def mission_yaml(ms: _Mission, map_file: str) -> str:
    goals = ", ".join(_pt(g) for g in ms.goals_m)
    return "\n".join([
        f"# {ms.comment}",
        f"name: {ms.name}",
        f"map: {map_file}",
        f"tether: {{origin: {_pt(ms.reel_m)}, max_length: {_num(ms.max_length_m)}}}",
        f"vehicle: {{radius: {_num(RADIUS_M)}}}",
        f"start: {_pt(ms.start_m)}",
        f"goals: [{goals}]",
        f"acceptance_radius: {_num(ACCEPTANCE_M)}",
        f"planner: {{kind: {ms.planner}, samples: {ms.samples}, seed: 0}}",
    ]) + "\n"


# ---------------------------------------------------------------- checks and building


def _clearance_problem(p: Point, m: _Map, clearance_m: float, bounds_m: float) -> str | None:
    """Why a start or goal is badly placed (exact box distances), or None."""
    q = np.asarray(p, dtype=np.float64)
    for name, (lo, hi) in m.obstacles:
        gap = np.maximum(np.maximum(np.asarray(lo) - q, q - np.asarray(hi)), 0.0)
        d = float(np.linalg.norm(gap))
        if d < clearance_m:
            return f"{p} is {d:.3f} m from {name} (needs {clearance_m:.2f} m)"
    lo_b, hi_b = np.asarray(m.bounds_min), np.asarray(m.bounds_max)
    if np.any(q < lo_b + bounds_m) or np.any(q > hi_b - bounds_m):
        return f"{p} is within {bounds_m:.2f} m of the map bounds"
    return None


def _validate(ms: _Mission) -> None:
    m = ms.map
    for g in ms.goals_m:
        why = _clearance_problem(g, m, GOAL_CLEARANCE_M, BOUNDS_CLEARANCE_M)
        if why:
            raise ValueError(f"{ms.name}: goal {why}")
    why = _clearance_problem(ms.start_m, m, GOAL_CLEARANCE_M, RADIUS_M)
    if why:
        raise ValueError(f"{ms.name}: start {why}")
    lo_b, hi_b = np.asarray(m.bounds_min), np.asarray(m.bounds_max)
    if np.any(np.asarray(ms.reel_m) < lo_b) or np.any(np.asarray(ms.reel_m) > hi_b):
        raise ValueError(f"{ms.name}: reel {ms.reel_m} outside the map")
    far = farthest_goal_m(ms.reel_m, ms.goals_m)
    if far > ms.max_length_m:
        raise ValueError(f"{ms.name}: a goal is {far:.2f} m from the reel, beyond max_length")
    if not ms.feasible and far <= SHORT_REEL_M:
        raise ValueError(f"{ms.name}: infeasible mission's goal is within the short reel")


def farthest_goal_m(reel_m: Point, goals_m: tuple[Point, ...]) -> float:
    """Straight distance from the reel to the farthest goal: no tether can be shorter."""
    return max(math.dist(reel_m, g) for g in goals_m)


def build_all(out_dir: Path) -> list[HeldOut]:
    """Write every held-out map and mission into ``out_dir``; one ``HeldOut`` per mission."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path] = {}
    out: list[HeldOut] = []
    for ms in MISSIONS:
        _validate(ms)
        m = ms.map
        map_path = written.get(m.name)
        if map_path is None:
            map_path = out_dir / f"{m.name}-map.yaml"
            map_path.write_text(map_yaml(m))
            written[m.name] = map_path
        mission_path = out_dir / f"{ms.name}.yaml"
        mission_path.write_text(mission_yaml(ms, map_path.name))
        out.append(HeldOut(
            name=ms.name, mission_path=mission_path, map_path=map_path, boxes=m.boxes,
            bounds_min=m.bounds_min, bounds_max=m.bounds_max, reel_m=ms.reel_m,
            radius_m=RADIUS_M, max_length_m=ms.max_length_m, planner=ms.planner,
            feasible=ms.feasible,
            needs_reel_m=None if ms.feasible else round(farthest_goal_m(ms.reel_m,
                                                                        ms.goals_m), 3),
            start_m=ms.start_m, goals_m=ms.goals_m, resolution_m=m.resolution_m,
            voxels=m.voxels, short_reel_m=None if ms.feasible else SHORT_REEL_M,
        ))
    return out


if __name__ == "__main__":
    import sys

    for h in build_all(Path(sys.argv[1] if len(sys.argv) > 1 else "heldout")):
        print(f"{h.name:22s} {h.planner:8s} {h.voxels:7d} voxels  tether {h.max_length_m:5.1f} m"
              f"  {'feasible' if h.feasible else f'infeasible (needs {h.needs_reel_m} m)'}"
              f"  {h.mission_path}")
