"""A generated office floor for the scale benchmarks: 50 x 50 x 3 m (60 M voxels at 0.05 m,
480 M at 0.025 m), rooms off two corridors joined by a third, a door per room, furniture.

Deterministic by seed: the same seed gives the same boxes, and the boxes do not depend on the
resolution, so one floor rasterised at several resolutions is the growth series.
"""

from __future__ import annotations

import numpy as np

from planners.grid import Box, OccupancyGrid, grid_from_boxes

FLOOR_M = (50.0, 50.0, 3.0)
WALL_M = 0.15            # wall thickness
DOOR_WIDTH_M = 1.2       # double doors, so a 0.2 m UAV passes at every resolution up to 0.2 m
DOOR_HEIGHT_M = 2.1      # a lintel closes the wall above
CORRIDOR_M = 2.4         # corridor width
# corridors: two along x (centre y), one along y (centre x) joining them
X_CORRIDORS_Y_M = (12.5, 37.5)
Y_CORRIDOR_X_M = 25.0
# the reel stands on the floor where the y corridor crosses the first x corridor
BUILDING_REEL_M = np.array([25.0, 12.5, 0.05])


def voxel_count(resolution_m: float) -> int:
    """Voxels of the floor's grid at a resolution."""
    n = [int(np.ceil(v / resolution_m - 1e-6)) for v in FLOOR_M]
    return n[0] * n[1] * n[2]


def resolution_for(voxels: float) -> float:
    """The resolution (m, rounded to 0.1 mm) whose grid holds about ``voxels`` voxels."""
    return round(float((FLOOR_M[0] * FLOOR_M[1] * FLOOR_M[2] / voxels) ** (1 / 3)), 4)


def _wall_x(x0: float, x1: float, y: float, doors: list[float]) -> list[Box]:
    """A wall along x at ``y`` (centre) from ``x0`` to ``x1`` with a door centred at each of
    ``doors``."""
    h = FLOOR_M[2]
    y0, y1 = y - WALL_M / 2, y + WALL_M / 2
    out: list[Box] = []
    at = x0
    for d in sorted(doors):
        a, b = d - DOOR_WIDTH_M / 2, d + DOOR_WIDTH_M / 2
        if a > at:
            out.append(Box((at, y0, 0.0), (a, y1, h)))
        out.append(Box((a, y0, DOOR_HEIGHT_M), (b, y1, h)))
        at = b
    if x1 > at:
        out.append(Box((at, y0, 0.0), (x1, y1, h)))
    return out


def _wall_y(x: float, y0: float, y1: float) -> Box:
    return Box((x - WALL_M / 2, y0, 0.0), (x + WALL_M / 2, y1, FLOOR_M[2]))


def _furniture(rng: np.random.Generator, x0: float, x1: float, y0: float, y1: float,
               door_side_y: float) -> list[Box]:
    """Two to five pieces in a room, kept 1.5 m off its door wall: desks, a table, shelves
    and cabinets against the back wall."""
    pieces = [(1.2, 0.6, 0.75), (1.6, 0.8, 0.75), (0.4, 1.5, 2.0), (0.5, 0.8, 1.2),
              (2.0, 1.0, 0.75)]
    back_lo = door_side_y < (y0 + y1) / 2  # the door is on the low-y wall
    ya, yb = (y0 + 1.5, y1 - 0.2) if back_lo else (y0 + 0.2, y1 - 1.5)
    out: list[Box] = []
    for _ in range(int(rng.integers(2, 6))):
        w, d, h = pieces[int(rng.integers(len(pieces)))]
        if rng.random() < 0.5:
            w, d = d, w
        if x1 - x0 - 0.4 <= w or yb - ya <= d:
            continue
        x = float(rng.uniform(x0 + 0.2, x1 - 0.2 - w))
        y = float(rng.uniform(ya, yb - d))
        out.append(Box((x, y, 0.0), (x + w, y + d, h)))
    return out


def building_boxes(seed: int = 0) -> list[Box]:
    """The floor's obstacle boxes: outer walls, corridor walls with a door per room, the
    walls between rooms (4-8 m wide, random), furniture."""
    rng = np.random.default_rng(seed)
    lx, ly, h = FLOOR_M
    t = WALL_M
    boxes = [Box((0, 0, 0), (t, ly, h)), Box((lx - t, 0, 0), (lx, ly, h)),
             Box((0, 0, 0), (lx, t, h)), Box((0, ly - t, 0), (lx, ly, h))]
    cx0, cx1 = Y_CORRIDOR_X_M - CORRIDOR_M / 2, Y_CORRIDOR_X_M + CORRIDOR_M / 2
    # room bands: (y0, y1, y of the corridor wall that holds the doors)
    c0, c1 = X_CORRIDORS_Y_M
    half = CORRIDOR_M / 2
    bands = [(t, c0 - half, c0 - half), (c0 + half, ly / 2, c0 + half),
             (ly / 2, c1 - half, c1 - half), (c1 + half, ly - t, c1 + half)]
    boxes.append(_wall_x(t, cx0, ly / 2, [])[0])      # back-to-back rooms: a wall at y = 25
    boxes.append(_wall_x(cx1, lx - t, ly / 2, [])[0])
    # the y corridor's walls (across the bands, open where it meets the x corridors)
    for y0, y1, _ in bands:
        boxes.append(_wall_y(cx0, y0, y1))
        boxes.append(_wall_y(cx1, y0, y1))
    for y0, y1, door_y in bands:
        for xa, xb in ((t, cx0), (cx1, lx - t)):
            # split [xa, xb] into rooms 4-8 m wide
            cuts = [xa]
            while xb - cuts[-1] > 8.0:
                cuts.append(cuts[-1] + float(rng.uniform(4.0, 8.0)))
            cuts.append(xb)
            doors = []
            for ra, rb in zip(cuts[:-1], cuts[1:], strict=True):
                doors.append(float(rng.uniform(ra + 0.3 + DOOR_WIDTH_M / 2,
                                               rb - 0.3 - DOOR_WIDTH_M / 2)))
                boxes.extend(_furniture(rng, ra + t / 2, rb - t / 2, y0, y1, door_y))
            boxes.extend(_wall_x(xa, xb, door_y, doors))
            boxes.extend(_wall_y(c, y0, y1) for c in cuts[1:-1])
    return boxes


def building(resolution_m: float = 0.05, seed: int = 0) -> OccupancyGrid:
    """The floor rasterised at ``resolution_m`` (0.05 m: 1000 x 1000 x 60 = 60 M voxels)."""
    return grid_from_boxes(bounds_min_m=(0, 0, 0), bounds_max_m=FLOOR_M,
                           resolution_m=resolution_m, boxes=building_boxes(seed),
                           name=f"building-{seed}@{resolution_m:g}m")
