"""Benchmark scenes: the bundled studio map and a seeded 40 x 40 x 10 m warehouse."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from planners.grid import Box, OccupancyGrid, grid_from_boxes

ROOT = Path(__file__).resolve().parent.parent
STUDIO_MAP = ROOT / "configs" / "studio-map.yaml"
STUDIO_MISSION = ROOT / "configs" / "studio-raycast.yaml"


def studio() -> OccupancyGrid:
    """The paper's studio as bundled (10 x 10 x 10 cells of 0.33 x 0.33 x 0.297 m)."""
    from missiond.mission import load_yaml_map

    return load_yaml_map(str(STUDIO_MAP))


def studio_fine(resolution_m: float = 0.05) -> OccupancyGrid:
    """The anchors' studio: 3.3 x 3.3 x 3.0 m at 0.05 m (66 x 66 x 60), a 0.35 x 0.35 x 2.0 m
    shaft in the middle, three boxes and a hanging plate."""
    boxes = [
        Box((1.475, 1.475, 0.0), (1.825, 1.825, 2.0)),
        Box((0.4, 2.3, 0.0), (0.9, 2.8, 0.6)),
        Box((2.4, 0.5, 0.0), (2.9, 1.1, 0.9)),
        Box((2.3, 2.3, 0.0), (2.8, 2.7, 1.2)),
        Box((0.6, 0.9, 1.8), (1.4, 1.5, 1.85)),
    ]
    return grid_from_boxes(
        bounds_min_m=(0, 0, 0), bounds_max_m=(3.3, 3.3, 3.0), resolution_m=resolution_m,
        boxes=boxes, name="studio-fine",
    )


def warehouse(seed: int = 0, n_boxes: int = 200) -> OccupancyGrid:
    """400 x 400 x 100 voxels at 0.1 m, ``n_boxes`` random boxes (footprint 0.5-3 m, height
    0.5-6 m) standing on the floor, about 11 % occupied."""
    rng = np.random.default_rng(seed)
    boxes = []
    for _ in range(n_boxes):
        w, d = rng.uniform(0.5, 3.0, size=2)
        h = rng.uniform(0.5, 6.0)
        x, y = rng.uniform(0.0, 40.0 - w), rng.uniform(0.0, 40.0 - d)
        boxes.append(Box((x, y, 0.0), (x + w, y + d, h)))
    return grid_from_boxes(
        bounds_min_m=(0, 0, 0), bounds_max_m=(40, 40, 10), resolution_m=0.1, boxes=boxes,
        name=f"warehouse-{seed}",
    )


WAREHOUSE_REEL_M = np.array([20.05, 20.05, 0.05])
STUDIO_REEL_M = np.array([0.05, 0.05, 0.05])
