"""Maps and missions from YAML / npz: typed fields, anisotropic voxels, one-line errors that
name the file, the line, the field and the value."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from missiond.mission import load_map, load_mission, load_mission_text, parse_yaml_map
from planners.errors import InputError

REPO = Path(__file__).resolve().parents[2]

MAP = """\
name: room
resolution: [0.33, 0.33, 0.297]
bounds: {min: [0, 0, 0], max: [3.3, 3.3, 2.97]}
obstacles:
  - box: {min: [1.32, 1.32, 0.0], max: [1.65, 1.65, 2.97]}
"""

MISSION = """\
map: room.yaml
tether: {origin: [0.05, 0.05, 0.05], max_length: 8.0}
vehicle: {radius: 0.2}
start: [0.66, 2.805, 1.65]
goals:
  - [2.805, 0.66, 1.65]
  - [0.5, 2.8, 1.34]
planner: {kind: raycast, samples: 300, seed: 0}
"""


@pytest.fixture
def room(tmp_path: Path) -> Path:
    (tmp_path / "room.yaml").write_text(MAP)
    return tmp_path


def _mission(room: Path, text: str):
    return load_mission_text(text, base_dir=str(room), source="m.yaml")


def test_the_bundled_studio_is_the_papers_10_by_10_by_10_grid() -> None:
    g = load_map(str(REPO / "configs" / "studio-map.yaml"))
    assert g.shape == (10, 10, 10)
    assert np.allclose(g.resolution_m, [0.33, 0.33, 0.297])
    assert np.argwhere(g.occupied)[:, :2].tolist() == [[4, 4]] * 10


def test_a_mission_loads_typed_fields_and_remembers_their_lines(room: Path) -> None:
    m = _mission(room, MISSION)
    assert m.tether_origin_m == (0.05, 0.05, 0.05) and m.max_tether_length_m == 8.0
    assert m.goals_m == ((2.805, 0.66, 1.65), (0.5, 2.8, 1.34))
    assert m.planner.kind == "raycast" and m.planner.samples == 300
    assert m.where("start") == "m.yaml:4" and m.where("goals[1]") == "m.yaml:7"


def test_a_dense_npz_map_loads_with_per_axis_resolution(tmp_path: Path) -> None:
    occ = np.zeros((4, 5, 6), dtype=bool)
    occ[1, 2, 3] = True
    path = tmp_path / "dense.npz"
    np.savez_compressed(path, occupancy=occ, origin=np.array([1.0, 2.0, 0.0]),
                        resolution=np.array([0.1, 0.2, 0.3]))
    g = load_map(str(path))
    assert np.array_equal(g.occupied, occ) and np.allclose(g.resolution_m, [0.1, 0.2, 0.3])


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (MISSION.replace("max_length: 8.0}", "max_length: 8.0"),
         "m.yaml:3: YAML syntax error"),
        (MISSION.replace("vehicle:", "vehicel:"), "m.yaml:3: vehicel: unknown key"),
        (MISSION.replace("{radius: 0.2}", "{radius: 0.2, mass: 1}"),
         "m.yaml:3: vehicle.mass: unknown key"),
        (MISSION.replace("start: [0.66, 2.805, 1.65]\n", ""), "start: missing (required)"),
        (MISSION.replace("max_length: 8.0", "max_length: long"),
         "m.yaml:2: tether.max_length: expected a number, got 'long'"),
        (MISSION.replace("max_length: 8.0", "max_length: -1"),
         "m.yaml:2: tether.max_length: must be > 0, got -1"),
        (MISSION.replace("samples: 300", "samples: many"),
         "m.yaml:8: planner.samples: expected an integer, got 'many'"),
        (MISSION.replace("kind: raycast", "kind: rrt"),
         "m.yaml:8: planner.kind: unknown value 'rrt'"),
        (MISSION.replace("start: [0.66, 2.805, 1.65]", "start: [0.66, 2.805]"),
         "m.yaml:4: start: expected [x, y, z] in metres, got [0.66, 2.805]"),
        (MISSION.replace("start: [0.66, 2.805, 1.65]", "start: [9.66, 2.805, 1.65]"),
         "m.yaml:4: start: (9.66, 2.81, 1.65) m lies outside the map bounds"),
        (MISSION.replace("[0.5, 2.8, 1.34]", "[1.5, 1.5, 1.0]"),
         "m.yaml:7: goals[1]: (1.50, 1.50, 1.00) m lies inside an obstacle (voxel (4, 4, 3)"),
        (MISSION.replace("[0.5, 2.8, 1.34]", "[1.5, true, 1.0]"),
         "m.yaml:7: goals[1]: expected [x, y, z] in metres, got [1.5, True, 1.0]"),
        (MISSION.replace("map: room.yaml", "map: nowhere.yaml"), "m.yaml:1: map: no such file"),
        ("- just\n- a list\n", "m.yaml: document: expected a mapping"),
    ],
)
def test_bad_missions_raise_one_line_naming_file_line_field_and_value(
    room: Path, text: str, expected: str
) -> None:
    with pytest.raises(InputError) as info:
        _mission(room, text)
    message = str(info.value)
    assert expected in message and "\n" not in message


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (MAP.replace("resolution: [0.33, 0.33, 0.297]", "resolution: [0.33, 0, 0.297]"),
         "map.yaml:2: resolution: must be > 0 on every axis"),
        (MAP.replace("max: [3.3, 3.3, 2.97]", "max: [3.3, 3.3, -1]"), "map.yaml:3: bounds.max"),
        (MAP.replace("box:", "cube:"), "map.yaml:5: obstacles[0].cube: unknown key"),
        (MAP.replace("max: [1.65, 1.65, 2.97]", "max: [1.0, 1.65, 2.97]"),
         "map.yaml:5: obstacles[0].box.max: must exceed min"),
    ],
)
def test_bad_maps_raise_one_line_naming_file_line_field_and_value(text, expected) -> None:
    with pytest.raises(InputError) as info:
        parse_yaml_map(text, "map.yaml")
    assert expected in str(info.value) and "\n" not in str(info.value)


def test_a_dense_map_without_occupancy_names_the_missing_array(tmp_path: Path) -> None:
    path = tmp_path / "bad.npz"
    np.savez(path, origin=np.zeros(3), resolution=np.ones(3))
    with pytest.raises(InputError, match="bad.npz: occupancy: missing array"):
        load_map(str(path))


def test_an_unknown_map_format_lists_the_known_ones(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"unknown map format '\.pcd'; expected one of "
                       r"\.yaml, \.yml, \.npz, \.bt"):
        load_map(str(tmp_path / "hall.pcd"))


def test_a_mission_file_that_does_not_exist_is_named(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such mission file"):
        load_mission(tmp_path / "missing.yaml")


def test_a_path_with_a_control_character_keeps_the_message_on_one_line(tmp_path: Path) -> None:
    with pytest.raises(InputError) as info:
        load_mission(str(tmp_path / "odd\nname.yaml"))
    assert "\n" not in str(info.value) and "odd\\nname.yaml: no such mission file" in str(
        info.value
    )


@pytest.mark.parametrize(("setting", "words"), [
    ("samples: 100000000", "planner.samples: 100000000 is above the limit 200000"),
    ("k_nearest: 5000", "planner.k_nearest: 5000 is above the limit 100"),
    ("smoothing_attempts: 10000000", "planner.smoothing_attempts: 10000000 is above the limit"),
    ("timeout_s: 86400", "planner.timeout_s: 86400 s is above the limit 600 s"),
    ("waypoint_spacing: 0.000001", "planner.waypoint_spacing: 1e-06 m is below the limit"),
])
def test_planner_settings_beyond_their_bounds_are_refused_naming_the_field(
    setting: str, words: str
) -> None:
    from missiond.mission import data_dir, load_mission_text

    text = (data_dir() / "studio-relaxation.yaml").read_text()
    text = text.replace("planner: {kind: contact, samples: 1000, seed: 0}",
                        f"planner: {{kind: contact, seed: 0, {setting}}}")
    with pytest.raises(InputError, match=re.escape(words)):
        load_mission_text(text, str(data_dir()), "m.yaml")


def test_a_mission_restricted_to_directories_cannot_name_a_map_outside_them(tmp_path) -> None:
    from missiond.mission import data_dir, load_mission

    with pytest.raises(InputError, match="mission file outside the allowed directories"):
        load_mission("/etc/passwd", allowed_dirs=[tmp_path])
    m = tmp_path / "m.yaml"
    m.write_text((data_dir() / "studio-relaxation.yaml").read_text().replace(
        "map: studio-map.yaml", f"map: {data_dir() / 'studio-map.yaml'}"))
    with pytest.raises(InputError, match="map: .*map file outside the allowed directories"):
        load_mission(m, allowed_dirs=[tmp_path])
    assert load_mission(m, allowed_dirs=[tmp_path, data_dir()]).name
