"""Where to look at a point from: the viewpoint chooser of the ``view`` verb. Pure, no I/O.

Candidates lie on a sphere of radius ``standoff_m`` around the target (a Fibonacci lattice,
evenly spread, deterministic). A candidate is kept when the UAV may be there (the ``goto``
target check: UAV-free voxel, off the walls, away from the reel, within the tether), when it
sees the target (the straight segment to it crosses no obstacle interior of the *uninflated*
map: the same exact voxel walk the planners use), when the camera's gimbal can pitch to it,
when the UAV can fly there (26-connected through the UAV-free voxels from where it is) and
when the current tether state reaches it (below). Kept candidates are ranked by the contacts
the tether would hold there, then by room round them (``roomy``), by seeing where a moving
target is heading (``ahead_m``), by keeping the target in sight on the straight way there
(a moving target is mostly watched from the way between viewpoints), by line of sight that
survives the UAV's position error (``los_margin_m``), then by flight length.

Contacts at a candidate: the tether unwinds as far as it can, so the candidate costs ``k``
contacts when the first ``k`` contacts of the current stack (reel first) end in a contact
that sees it along a straight tether within the tether length (0: the reel sees it). A
candidate no contact of the stack sees costs one contact more than the stack holds, and is
only kept when a new contact may form (``allow_new_contact``: the contact planner).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from planners.collision import segments_are_free
from planners.grid import CSpace, FloatArray, OccupancyGrid
from planners.kinematics import static_tether_length_m
from planners.plan_check import target_problem
from planners.reach_contact import geodesic_sweeps

Point = tuple[float, float, float]

DEFAULT_CANDIDATES = 256
# the gimbal's pitch range (rad): straight down to a little above the horizon, as on a
# Fotokite Pro and the common PX4/ArduPilot gimbals
PITCH_LIMITS_RAD = (-math.pi / 2, math.radians(30.0))


@dataclass(frozen=True, slots=True)
class Viewpoint:
    """A chosen viewpoint: where to fly, the contacts the tether holds there, the flight
    length to it through the UAV-free voxels and whether its line of sight survives the
    position error."""

    point_m: Point
    contacts: int
    flight_m: float
    robust: bool


@dataclass(frozen=True, slots=True)
class ViewChoice:
    """The chooser's answer: the viewpoint (None: none) and a sentence on what was kept."""

    viewpoint: Viewpoint | None
    detail: str


def sphere_points(centre_m: npt.ArrayLike, radius_m: float,
                  n: int = DEFAULT_CANDIDATES) -> FloatArray:
    """``n`` points evenly spread on the sphere (Fibonacci lattice), shape (n, 3)."""
    i = np.arange(n, dtype=np.float64) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    phi = i * math.pi * (3.0 - math.sqrt(5.0))
    unit = np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)
    out: FloatArray = np.asarray(centre_m, dtype=np.float64) + radius_m * unit
    return out


def line_of_sight(obstacles: OccupancyGrid, eye_m: Sequence[float],
                  target_m: Sequence[float]) -> bool:
    """True when the straight segment eye-target crosses no obstacle interior (touching a
    surface is seeing past it) and stays inside the map."""
    return bool(segments_are_free(obstacles, np.asarray([eye_m], dtype=np.float64),
                                  np.asarray([target_m], dtype=np.float64))[0])


def pitch_to(eye_m: npt.ArrayLike, target_m: npt.ArrayLike) -> float:
    """Elevation (rad) of the target seen from the eye: 0 level, negative below."""
    d = np.asarray(target_m, dtype=np.float64) - np.asarray(eye_m, dtype=np.float64)
    return math.atan2(float(d[2]), math.hypot(float(d[0]), float(d[1])))


def flight_distances_m(uav_free: CSpace, start_m: Sequence[float]) -> FloatArray:
    """Shortest 26-neighbour flight (m) from the start's voxel to every UAV-free voxel
    centre (inf: not connected). The start voxel seeds the sweep even if a gust put the
    estimate in the margin."""
    g = uav_free
    dist = np.full(g.shape, np.inf)
    start = np.clip(np.asarray(start_m, dtype=np.float64), g.origin_m, g.max_m - 1e-9)
    s = g.voxel_of(start)
    dist[s] = float(np.linalg.norm(g.voxel_centre(np.asarray(s)) - start))
    todo = g.free_mask()
    todo[s] = False
    out, _ = geodesic_sweeps(dist, todo, np.asarray(g.resolution_m, dtype=np.float64))
    return np.asarray(out, dtype=np.float64)


def choose_viewpoint(
    obstacles: OccupancyGrid,
    uav_free: CSpace,
    target_m: npt.ArrayLike,
    *,
    standoff_m: float,
    position_m: Sequence[float],
    contacts_m: Sequence[Sequence[float]],
    vehicle_radius_m: float,
    max_tether_length_m: float,
    max_contacts: int | None = None,
    allow_new_contact: bool = False,
    los_margin_m: float = 0.2,
    ahead_m: Sequence[Sequence[float]] = (),
    roomy: CSpace | None = None,
    avoid_m: Sequence[Sequence[float]] = (),
    avoid_radius_m: float = 0.3,
    pitch_limits_rad: tuple[float, float] = PITCH_LIMITS_RAD,
    candidates: int = DEFAULT_CANDIDATES,
) -> ViewChoice:
    """The best viewpoint of ``target_m`` at ``standoff_m`` (module docstring).

    ``obstacles`` is the map, ``uav_free`` its ``uav_space``; ``contacts_m`` the current
    stack, reel first; ``position_m`` where the UAV is. ``ahead_m``: where a moving target is
    expected next; candidates that see those points too rank first among equal contacts.
    ``roomy``: the map inflated by more than ``uav_free`` is; candidates free in it rank
    first of all among equal contacts (a gust near an obstacle is a collision).
    ``avoid_m``: viewpoints no flight could be planned to; candidates within
    ``avoid_radius_m`` of one are dropped.
    Deterministic: the same inputs give the same viewpoint."""
    stack = np.asarray(contacts_m, dtype=np.float64).reshape(-1, 3)
    if len(stack) == 0:
        raise ValueError("contacts_m: expected the stack with the reel first, got none")
    target = np.asarray(target_m, dtype=np.float64)
    pts = sphere_points(target, standoff_m, candidates)
    n_cur = len(stack) - 1
    counts = {"placement": 0, "line of sight": 0, "gimbal pitch": 0, "flight": 0,
              "tether": 0, "max_contacts": 0, "a failed flight": 0}

    keep = np.array([target_problem(uav_free, p, reel_m=stack[0],
                                    vehicle_radius_m=vehicle_radius_m,
                                    max_tether_length_m=max_tether_length_m) is None
                     for p in pts], dtype=np.bool_)
    counts["placement"] = int((~keep).sum())
    idx = np.flatnonzero(keep)
    if len(idx):
        seen = segments_are_free(obstacles, pts[idx], np.broadcast_to(target, (len(idx), 3)))
        counts["line of sight"] = int((~seen).sum())
        idx = idx[seen]
    if len(idx):
        lo, hi = pitch_limits_rad
        pitch_ok = np.array([lo <= pitch_to(pts[i], target) <= hi for i in idx], dtype=np.bool_)
        counts["gimbal pitch"] = int((~pitch_ok).sum())
        idx = idx[pitch_ok]
    flight = np.full(len(pts), np.inf)
    if len(idx):
        dist = flight_distances_m(uav_free, position_m)
        vox = uav_free.world_to_voxel(pts[idx])
        flight[idx] = dist[vox[:, 0], vox[:, 1], vox[:, 2]]
        flies = np.isfinite(flight[idx])
        counts["flight"] = int((~flies).sum())
        idx = idx[flies]

    # contacts the tether holds at each candidate: the shortest stack prefix that sees it
    contacts = np.full(len(pts), -1, dtype=np.int64)
    for k in range(len(stack)):
        todo = idx[contacts[idx] < 0]
        if not len(todo):
            break
        top = stack[k]
        length = static_tether_length_m(stack[:k + 1]) + np.linalg.norm(pts[todo] - top, axis=1)
        sees = segments_are_free(obstacles, np.broadcast_to(top, (len(todo), 3)), pts[todo])
        contacts[todo[sees & (length <= max_tether_length_m)]] = k
    if allow_new_contact:
        contacts[idx[contacts[idx] < 0]] = n_cur + 1
    held = contacts[idx] >= 0
    counts["tether"] = int((~held).sum())
    idx = idx[held]
    if max_contacts is not None and len(idx):
        within = contacts[idx] <= max_contacts
        counts["max_contacts"] = int((~within).sum())
        idx = idx[within]
    for q in np.asarray(avoid_m, dtype=np.float64).reshape(-1, 3):
        if not len(idx):
            break
        far = np.linalg.norm(pts[idx] - q, axis=1) > avoid_radius_m
        counts["a failed flight"] += int((~far).sum())
        idx = idx[far]

    dropped = ", ".join(f"{v} by {k}" for k, v in counts.items() if v)
    head = f"{candidates} candidates at {standoff_m:g} m"
    if not len(idx):
        return ViewChoice(None, f"no viewpoint: {head}, all dropped: {dropped}")
    robust = np.array([_robust(obstacles, pts[i], target, los_margin_m) for i in idx])
    ahead = np.asarray(ahead_m, dtype=np.float64).reshape(-1, 3)
    sees_ahead = np.ones(len(idx), dtype=np.bool_)
    for q in ahead:
        sees_ahead &= segments_are_free(obstacles, pts[idx], np.broadcast_to(q, (len(idx), 3)))
    spacious = np.ones(len(idx), dtype=np.bool_)
    if roomy is not None:
        rv = roomy.world_to_voxel(pts[idx])
        spacious = ~roomy.voxels_occupied(rv)
    here = np.asarray(position_m, dtype=np.float64)
    on_way = np.ones(len(idx), dtype=np.bool_)
    for f in (0.25, 0.5, 0.75):
        way = here + f * (pts[idx] - here)
        on_way &= segments_are_free(obstacles, way, np.broadcast_to(target, (len(idx), 3)))
    order = sorted(range(len(idx)),
                   key=lambda j: (int(contacts[idx[j]]), not spacious[j], not sees_ahead[j],
                                  not on_way[j], not robust[j], float(flight[idx[j]]),
                                  int(idx[j])))
    best = order[0]
    i = int(idx[best])
    p = pts[i]
    vp = Viewpoint((float(p[0]), float(p[1]), float(p[2])), int(contacts[i]),
                   float(flight[i]), bool(robust[best]))
    return ViewChoice(vp, f"{head}, {len(idx)} kept" + (f"; dropped {dropped}" if dropped
                                                          else ""))


def _robust(obstacles: OccupancyGrid, eye: FloatArray, target: FloatArray,
            margin_m: float) -> bool:
    """Line of sight from the six points ``margin_m`` off the eye along the axes too."""
    if margin_m <= 0.0:
        return True
    offsets = np.vstack([np.eye(3), -np.eye(3)]) * margin_m
    eyes = eye + offsets
    inside = obstacles.contains(eyes)
    if not bool(np.all(inside)):
        return False
    return bool(np.all(segments_are_free(obstacles, eyes, np.broadcast_to(target, (6, 3)))))


__all__ = ["DEFAULT_CANDIDATES", "PITCH_LIMITS_RAD", "ViewChoice", "Viewpoint",
           "choose_viewpoint", "flight_distances_m", "line_of_sight", "pitch_to",
           "sphere_points"]
