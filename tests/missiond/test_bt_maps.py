"""OctoMap ``.bt`` maps, written by the binding itself (``octomap-python``) and read back as
``OccupancyGrid`` through ``load_map`` (the bounded child process), checked cell by cell
against the boxes inserted: the tree's cells are the voxels, its bounding box the bounds,
every occupied leaf (pruned ones too) fills the cells it spans."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from missiond.mission import load_map, load_mission_text, map_digest
from planners.errors import InputError
from planners.grid import Box, grid_from_boxes

octomap = pytest.importorskip("octomap")


def cells(box: Box, res: float) -> list[tuple[int, int, int]]:
    """The OctoMap cell indices (cell 0 spans [0, res)) whose interior the box covers."""
    lo = [round(v / res) for v in box.min_m]
    hi = [round(v / res) for v in box.max_m]
    return list(itertools.product(*(range(a, b) for a, b in zip(lo, hi, strict=True))))


def write_tree(path: Path, res: float, occupied: list[Box], free: list[Box]) -> Path:
    """A .bt with every cell of ``occupied`` occupied and of ``free`` free (free first, so an
    occupied box wins where both cover a cell)."""
    tree = octomap.OcTree(res)
    for boxes, hit in ((free, False), (occupied, True)):
        for box in boxes:
            for c in cells(box, res):
                centre = (np.asarray(c, dtype=np.float64) + 0.5) * res
                for _ in range(3):  # a few hits: clamped, as a scan would leave it
                    tree.updateNode(centre, hit, lazy_eval=True)
    tree.updateInnerOccupancy()
    assert tree.writeBinary(str(path).encode())
    return path


def expected_grid(res: float, bounds: Box, occupied: list[Box]):  # noqa: ANN201
    return grid_from_boxes(bounds_min_m=bounds.min_m, bounds_max_m=bounds.max_m,
                           resolution_m=res, boxes=occupied)


SHAPES = {
    # one cell; a 4-cell cube on the octree's lattice (pruned into one leaf of depth 14); a
    # wall off the lattice across negative coordinates; two boxes in a free room
    "one cell": (0.1, [Box((0.2, 0.3, 0.4), (0.3, 0.4, 0.5))],
                 Box((0.0, 0.0, 0.0), (0.8, 0.8, 0.8))),
    "pruned cube": (0.1, [Box((0.0, 0.0, 0.0), (0.4, 0.4, 0.4))],
                    Box((-0.4, 0.0, 0.0), (0.8, 0.4, 0.8))),
    "wall across zero": (0.05, [Box((-0.35, 0.5, 0.0), (0.45, 0.6, 0.75))],
                         Box((-0.5, -0.25, 0.0), (0.6, 1.0, 1.0))),
    "two boxes": (0.2, [Box((0.4, 0.4, 0.0), (0.8, 1.2, 2.0)),
                        Box((2.0, 0.0, 1.0), (2.6, 0.6, 1.6))],
                  Box((0.0, 0.0, 0.0), (3.0, 2.0, 2.4))),
}


@pytest.mark.parametrize("shape", SHAPES)
def test_a_bt_written_by_the_binding_reads_back_cell_for_cell(tmp_path, shape) -> None:
    res, occupied, bounds = SHAPES[shape]
    path = write_tree(tmp_path / "scan.bt", res, occupied, [bounds])
    grid = load_map(str(path))
    want = expected_grid(res, bounds, occupied)
    assert grid.name == "scan" and grid.boxes == ()
    np.testing.assert_allclose(grid.origin_m, bounds.min_m, atol=1e-12)
    np.testing.assert_allclose(grid.resolution_m, [res] * 3)
    np.testing.assert_allclose(grid.max_m, bounds.max_m, atol=1e-9)
    assert grid.shape == want.shape
    assert np.array_equal(grid.occupied, want.occupied), shape
    assert map_digest(grid) == map_digest(want)


def test_the_bounds_are_the_known_space_and_unknown_cells_inside_are_free(tmp_path) -> None:
    # two free corners and an occupied cell: the bounding box spans all three, the unknown
    # cells between them are free
    res = 0.25
    occupied = [Box((0.5, 0.5, 0.5), (0.75, 0.75, 0.75))]
    free = [Box((-0.5, 0.0, 0.0), (-0.25, 0.25, 0.25)), Box((1.75, 1.0, 1.25), (2.0, 1.25, 1.5))]
    grid = load_map(str(write_tree(tmp_path / "corners.bt", res, occupied, free)))
    np.testing.assert_allclose(grid.origin_m, (-0.5, 0.0, 0.0))
    np.testing.assert_allclose(grid.max_m, (2.0, 1.25, 1.5))
    assert grid.shape == (10, 5, 6)
    assert np.argwhere(grid.occupied).tolist() == [[4, 2, 2]]


def test_a_mission_names_a_bt_map(tmp_path) -> None:
    bounds = Box((0.0, 0.0, 0.0), (3.2, 3.2, 2.4))
    write_tree(tmp_path / "room.bt", 0.2, [Box((1.4, 1.4, 0.0), (1.8, 1.8, 2.4))], [bounds])
    m = load_mission_text("""
map: room.bt
tether: {origin: [0.1, 0.1, 0.1], max_length: 8.0}
start: [0.6, 2.6, 1.0]
goals: [[2.6, 0.6, 1.0]]
""", str(tmp_path), "m.yaml")
    assert m.obstacles.shape == (16, 16, 12) and int(m.obstacles.occupied.sum()) == 4 * 12
    assert m.map_digest == map_digest(m.obstacles) and len(m.map_digest) == 16


def test_bad_bt_files_are_refused_with_one_line(tmp_path) -> None:
    good = write_tree(tmp_path / "good.bt", 0.1, [Box((0.0, 0.0, 0.0), (0.2, 0.2, 0.2))],
                      [Box((0.0, 0.0, 0.0), (0.5, 0.5, 0.5))]).read_bytes()
    color = octomap.ColorOcTree(0.1)
    color.updateNode(np.array([0.05, 0.05, 0.05]), True)
    color_path = tmp_path / "color.bt"
    assert color.writeBinary(str(color_path).encode())
    cases = {
        "truncated.bt": (good[:-3], "the OctoMap reader refused the tree data"),
        "text.bt": (b"hello\n", "not an OctoMap binary tree"),
        "nodata.bt": (good.split(b"\ndata\n")[0], "no 'data' line"),
        "size.bt": (good.replace(b"\nsize ", b"\nsize 9"), "size: a node count"),
        "res.bt": (good.replace(b"\nres 0.1", b"\nres -0.1"), "res: expected a resolution"),
    }
    for name, (data, words) in cases.items():
        (tmp_path / name).write_bytes(data)
        with pytest.raises(InputError) as err:
            load_map(str(tmp_path / name))
        msg = str(err.value)
        assert msg.startswith(str(tmp_path / name)) and words in msg and "\n" not in msg, msg
    with pytest.raises(InputError, match="id: expected OcTree"):
        load_map(str(color_path))


def test_a_tree_whose_dense_grid_is_above_the_voxel_limit_is_refused(tmp_path) -> None:
    # two 1 cm cells 600 m apart on every axis: 6e4^3 cells, a few bytes of file
    tree = octomap.OcTree(0.01)
    tree.updateNode(np.array([0.005, 0.005, 0.005]), True)
    tree.updateNode(np.array([300.005, 300.005, 300.005]), False)
    tree.updateNode(np.array([-299.995, -299.995, -299.995]), False)
    path = tmp_path / "huge.bt"
    assert tree.writeBinary(str(path).encode())
    assert path.stat().st_size < 1000
    with pytest.raises(InputError, match=r"bounding box: .* voxels \(limit 2e\+08\)"):
        load_map(str(path))
