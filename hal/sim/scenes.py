"""Obstacle scenes for the simulated world, built with ``planners.grid.grid_from_boxes``."""

from __future__ import annotations

from planners.grid import Box, OccupancyGrid, grid_from_boxes

# The reference paper's MoCap studio as the lab's waypoint files imply (and as
# ``missiond/data/studio-map.yaml`` has it): 3.3 x 3.3 x 2.97 m, a floor-to-ceiling cardboard
# shaft in grid cell (4, 4) of 0.33 m cells, x, y in [1.32, 1.65] m. The lab's planned contact
# points, (3.9, 5.1) and (5.1, 5.1) planner units = (1.287, 1.683) and (1.683, 1.683) m, lie
# 0.033 m outside the shaft's vertical edges (its inflation), so a physical tether touches
# about 0.047 m from where the plan says: one of the paper's error sources.
LAB_STUDIO_REEL_M = (0.0033, 0.0033, 0.0033)
LAB_STUDIO_SHAFT = Box(min_m=(1.32, 1.32, 0.0), max_m=(1.65, 1.65, 2.97))


def lab_studio() -> OccupancyGrid:
    """The studio (see the module constants) as an occupancy grid that keeps its boxes."""
    return grid_from_boxes(
        bounds_min_m=(0.0, 0.0, 0.0),
        bounds_max_m=(3.3, 3.3, 2.97),
        resolution_m=(0.33, 0.33, 0.297),
        boxes=(LAB_STUDIO_SHAFT,),
        name="lab-studio",
    )
