"""Obstacle scenes for the simulated world, built with ``planners.grid.grid_from_boxes``."""

from __future__ import annotations

from planners.grid import Box, OccupancyGrid, grid_from_boxes

# The reference paper's MoCap studio as the lab's waypoint files imply: 3.3 x 3.3 x 2.97 m
# (ten 0.33 m cells a side, nine 0.33 m cells high), the reel at (0.0033, 0.0033, 0.0033), and
# a floor-to-ceiling cardboard shaft whose vertical edges carry the planned contact points
# (3.9, 5.1) and (5.1, 5.1) planner units, i.e. x, y in [1.287, 1.683] m.
LAB_STUDIO_REEL_M = (0.0033, 0.0033, 0.0033)
LAB_STUDIO_SHAFT = Box(min_m=(1.287, 1.287, 0.0), max_m=(1.683, 1.683, 2.97))


def lab_studio(resolution_m: float = 0.033) -> OccupancyGrid:
    """The lab's studio (see module constants) as an occupancy grid with its boxes."""
    return grid_from_boxes(
        bounds_min_m=(0.0, 0.0, 0.0),
        bounds_max_m=(3.3, 3.3, 2.97),
        resolution_m=resolution_m,
        boxes=(LAB_STUDIO_SHAFT,),
        name="lab-studio",
    )
