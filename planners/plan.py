"""Planning problems, outcomes and the paper's 6-D plan (waypoint + top-of-stack contact).

Everything here is pure: serialisers return text and parsers take text; the caller does I/O.
"""

from __future__ import annotations

import enum
import io
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planners.errors import InputError
from planners.grid import FloatArray, OccupancyGrid
from planners.kinematics import (
    Point,
    as_point,
    polyline_length_m,
    static_tether_length_m,
    update_contact_stack,
)

# Polled by a planner between its steps: True asks it to stop (the result is then TIMEOUT).
StopFlag = Callable[[], bool]


def never_stop() -> bool:
    """The ``StopFlag`` of a planner nobody stops."""
    return False


class PlanStatus(enum.Enum):
    """Planning outcomes are values (OMPL's PlannerStatus); misuse raises instead."""

    EXACT = "EXACT"
    INVALID_START = "INVALID_START"
    INVALID_GOAL = "INVALID_GOAL"
    UNREACHABLE = "UNREACHABLE"
    TIMEOUT = "TIMEOUT"


@dataclass(frozen=True, slots=True)
class PlannerSettings:
    kind: str = "contact"          # "raycast" | "contact"
    samples: int = 1000
    seed: int = 0
    k_nearest: int = 10
    waypoint_spacing_m: float = 0.1  # densification step of the flown path
    smoothing_attempts: int = 200
    relaxation: str = "paper"      # contact planner: "paper" | "taut"
    timeout_s: float = 30.0


@dataclass(frozen=True, slots=True)
class PlanningProblem:
    """A mission reduced to what the planners need. ``obstacles`` is the original map."""

    obstacles: OccupancyGrid
    tether_origin_m: Point
    max_tether_length_m: float
    vehicle_radius_m: float
    start_m: Point
    goals_m: tuple[Point, ...]
    settings: PlannerSettings = field(default_factory=PlannerSettings)
    # contact stack to start from (reel first); () means just the reel (a fresh mission)
    initial_contacts_m: tuple[Point, ...] = ()


@dataclass(frozen=True, slots=True)
class Plan:
    """Waypoints (n, 3) and, per waypoint, the full contact stack (reel first)."""

    waypoints_m: FloatArray
    contact_stacks: tuple[tuple[Point, ...], ...]
    goal_indices: tuple[int, ...]
    contacts_formed: int = 0
    contacts_relaxed: int = 0

    def top_contacts(self) -> FloatArray:
        return np.asarray([stack[-1] for stack in self.contact_stacks], dtype=np.float64)

    def static_lengths_m(self) -> FloatArray:
        return np.asarray([static_tether_length_m(stack) for stack in self.contact_stacks])

    def tether_lengths_m(self) -> FloatArray:
        top = self.top_contacts()
        lengths: FloatArray = self.static_lengths_m() + np.linalg.norm(self.waypoints_m - top,
                                                                       axis=1)
        return lengths

    def max_contact_depth(self) -> int:
        return max((len(s) - 1 for s in self.contact_stacks), default=0)


@dataclass(frozen=True, slots=True)
class PlanResult:
    status: PlanStatus
    detail: str = ""
    plan: Plan | None = None
    timings_s: dict[str, float] = field(default_factory=dict)
    stats: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status is PlanStatus.EXACT and self.plan is not None


def fmt_point(p: Sequence[float]) -> str:
    return "(" + ", ".join(f"{float(v):.2f}" for v in p) + ")"


# ---------------------------------------------------------------- 6-D CSV and JSON

CSV_HEADER = "x,y,z,cp_x,cp_y,cp_z"


def plan_to_csv(plan: Plan) -> str:
    """The paper's 6-D file: one row per waypoint, top-of-stack contact, 0.1 mm precision."""
    out = io.StringIO()
    out.write(CSV_HEADER + "\n")
    for wp, stack in zip(plan.waypoints_m, plan.contact_stacks, strict=True):
        cp = stack[-1]
        out.write(",".join(f"{v:.4f}" for v in (*wp, *cp)) + "\n")
    return out.getvalue()


def parse_plan_csv(text: str, *, source: str = "plan") -> tuple[FloatArray, FloatArray]:
    """Parse a 6-D CSV into (waypoints, top contacts); errors name the line and field."""
    lines = [ln for ln in text.splitlines()]
    if not lines or lines[0].strip().replace(" ", "") != CSV_HEADER:
        got = lines[0].strip() if lines else ""
        raise InputError(f"{source}:1: header: expected '{CSV_HEADER}', got '{got}'")
    rows: list[list[float]] = []
    names = CSV_HEADER.split(",")
    for n, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        cells = line.split(",")
        if len(cells) != 6:
            raise InputError(f"{source}:{n}: expected 6 columns, got {len(cells)}: '{line}'")
        row = []
        for name, cell in zip(names, cells, strict=True):
            try:
                v = float(cell)
            except ValueError:
                raise InputError(f"{source}:{n}: {name}: not a number: '{cell.strip()}'") from None
            if not math.isfinite(v):
                raise InputError(f"{source}:{n}: {name}: not finite: '{cell.strip()}'")
            row.append(v)
        rows.append(row)
    if not rows:
        raise InputError(f"{source}: no waypoints after the header")
    arr = np.asarray(rows, dtype=np.float64)
    return arr[:, :3], arr[:, 3:]


def stacks_from_top_contacts(
    top_contacts_m: FloatArray, tether_origin_m: Sequence[float], *, tolerance_m: float = 1e-3
) -> tuple[tuple[Point, ...], ...]:
    """Rebuild per-waypoint contact stacks from a top-of-stack column with the lab executor's
    rule (its ``updateContactPoints``): the current top changes nothing, the point second from
    the top pops (relaxation), any other point is pushed. Points compare within a tolerance."""
    reel = as_point(tether_origin_m)
    stack: tuple[Point, ...] = (reel,)
    out: list[tuple[Point, ...]] = []
    for cp in np.asarray(top_contacts_m, dtype=np.float64):
        stack, _ = update_contact_stack(stack, cp, tolerance_m=tolerance_m)
        out.append(stack)
    return tuple(out)


def plan_metadata(
    result: PlanResult, problem: PlanningProblem, *, extra: dict[str, Any] | None = None
) -> dict[str, Any]:
    """The JSON beside the CSV: provenance, outcome, and the full contact stack per waypoint."""
    s = problem.settings
    meta: dict[str, Any] = {
        "format": "missiond-plan/1",
        "status": result.status.value,
        "detail": result.detail,
        "map": {
            "name": problem.obstacles.name,
            "digest": problem.obstacles.digest(),
            "shape": list(problem.obstacles.shape),
            "resolution_m": [float(v) for v in problem.obstacles.resolution_m],
            "origin_m": [float(v) for v in problem.obstacles.origin_m],
        },
        "planner": {
            "kind": s.kind,
            "samples": s.samples,
            "seed": s.seed,
            "k_nearest": s.k_nearest,
            "waypoint_spacing_m": s.waypoint_spacing_m,
            "relaxation": s.relaxation,
        },
        "tether": {
            "origin_m": list(problem.tether_origin_m),
            "max_length_m": problem.max_tether_length_m,
        },
        "vehicle_radius_m": problem.vehicle_radius_m,
        "start_m": list(problem.start_m),
        "goals_m": [list(g) for g in problem.goals_m],
        "timings_s": {k: round(v, 6) for k, v in result.timings_s.items()},
        "stats": result.stats,
    }
    plan = result.plan
    if plan is not None:
        lengths = plan.tether_lengths_m()
        meta.update(
            {
                "waypoint_count": int(len(plan.waypoints_m)),
                "goal_indices": list(plan.goal_indices),
                "contacts_formed": plan.contacts_formed,
                "contacts_relaxed": plan.contacts_relaxed,
                "max_contact_depth": plan.max_contact_depth(),
                "max_tether_length_m": round(float(lengths.max()), 4) if len(lengths) else 0.0,
                "path_length_m": round(polyline_length_m(plan.waypoints_m), 4),
                "waypoints": [
                    {
                        "p": [round(float(v), 4) for v in wp],
                        "contacts": [[round(float(v), 4) for v in c] for c in stack],
                        "static_length_m": round(static_tether_length_m(stack), 4),
                    }
                    for wp, stack in zip(plan.waypoints_m, plan.contact_stacks, strict=True)
                ],
            }
        )
    if extra:
        meta.update(extra)
    return meta


def plan_to_json(meta: dict[str, Any]) -> str:
    return json.dumps(meta, indent=1) + "\n"


def plan_from_json(text: str, *, source: str = "plan.json") -> Plan:
    """Rebuild a Plan (with full stacks) from the JSON written by ``plan_metadata``."""
    try:
        meta = json.loads(text)
        wps = meta["waypoints"]
        waypoints = np.asarray([w["p"] for w in wps], dtype=np.float64)
        stacks = tuple(tuple(tuple(float(v) for v in c) for c in w["contacts"]) for w in wps)
        goals = tuple(int(i) for i in meta.get("goal_indices", [len(wps) - 1]))
    except (ValueError, KeyError, TypeError) as exc:
        raise InputError(f"{source}: not a missiond plan JSON ({exc})") from None
    return Plan(
        waypoints_m=waypoints,
        contact_stacks=stacks,  # type: ignore[arg-type]
        goal_indices=goals,
        contacts_formed=int(meta.get("contacts_formed", 0)),
        contacts_relaxed=int(meta.get("contacts_relaxed", 0)),
    )


# ---------------------------------------------------------------- the lab's legacy format


@dataclass(frozen=True, slots=True)
class LegacyFormat:
    """The lab's waypoint files: six space-separated columns ``x y z cx cy cz`` in planner
    units. ``scale_m`` is metres per unit and ``axis_map[i]`` the legacy column feeding world
    axis i (identity for the IROS 2018 files: their planner frame is x, y horizontal and z up;
    the executor's own y-up frame is handled in ``planners.kinematics``)."""

    scale_m: float = 0.33
    axis_map: tuple[int, int, int] = (0, 1, 2)
    sign: tuple[float, float, float] = (1.0, 1.0, 1.0)


IROS2018 = LegacyFormat()


def parse_legacy(
    text: str, fmt: LegacyFormat = IROS2018, *, source: str = "waypoints"
) -> tuple[FloatArray, FloatArray]:
    """Legacy 6-column text -> (waypoints, top contacts) in world metres."""
    rows: list[list[float]] = []
    for n, line in enumerate(text.splitlines(), start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        cells = line.split()
        if len(cells) != 6:
            raise InputError(f"{source}:{n}: expected 6 columns, got {len(cells)}: '{line}'")
        try:
            vals = [float(c) for c in cells]
        except ValueError:
            raise InputError(f"{source}:{n}: not a number in '{line.strip()}'") from None
        if not all(math.isfinite(v) for v in vals):
            raise InputError(f"{source}:{n}: non-finite value in '{line.strip()}'")
        rows.append(vals)
    if not rows:
        raise InputError(f"{source}: no waypoints")
    arr = np.asarray(rows, dtype=np.float64)
    return _from_legacy(arr[:, :3], fmt), _from_legacy(arr[:, 3:], fmt)


def _from_legacy(units: FloatArray, fmt: LegacyFormat) -> FloatArray:
    out = np.empty_like(units)
    for world_axis, col in enumerate(fmt.axis_map):
        out[:, world_axis] = units[:, col] * fmt.scale_m * fmt.sign[world_axis]
    return out


def to_legacy(plan: Plan, fmt: LegacyFormat = IROS2018) -> str:
    """World-metre plan -> legacy text (inverse of ``parse_legacy``)."""
    def conv(p: Sequence[float]) -> list[float]:
        units = [0.0, 0.0, 0.0]
        for world_axis, col in enumerate(fmt.axis_map):
            units[col] = float(p[world_axis]) / fmt.scale_m * fmt.sign[world_axis]
        return units

    lines = []
    for wp, stack in zip(plan.waypoints_m, plan.contact_stacks, strict=True):
        vals = conv(wp) + conv(stack[-1])
        lines.append(" ".join(f"{v:.6g}" for v in vals))
    return "\n".join(lines) + "\n"


def required_tether_length_m(plan: Plan) -> float:
    """The most tether the plan pays out: over waypoints, the chain reel -> contacts -> UAV
    (between two waypoints with one stack the free length is convex, so its maximum is at a
    waypoint)."""
    best = 0.0
    for p, stack in zip(plan.waypoints_m, plan.contact_stacks, strict=True):
        chain = [*stack, as_point(p)]
        length = sum(math.dist(a, b) for a, b in zip(chain[:-1], chain[1:], strict=True))
        best = max(best, length)
    return best


def tether_fit_problem(
    plan: Plan, *, mission_max_m: float, reel_m: float, sag_margin_m: float = 0.0
) -> str | None:
    """Why the plan does not fit the tether, or None: it needs at most min(mission
    ``tether.max_length``, the vehicle's reel) less ``sag_margin_m`` (a sagging span pays out
    more than its chord). The sentence names both lengths."""
    need = required_tether_length_m(plan)
    limit = min(mission_max_m, reel_m)
    if need + sag_margin_m <= limit + 1e-9:
        return None
    reel = "unknown" if math.isinf(reel_m) else f"{reel_m:.2f} m"
    return (f"plan needs {need:.2f} m of tether (+ {sag_margin_m:.2f} m for sag) but "
            f"tether.max_length is {mission_max_m:.2f} m and the vehicle's reel holds {reel}")
