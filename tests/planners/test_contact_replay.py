"""The lab's real plans (fotokite-iros2018, flown for the reference paper): the contact stacks
their top-of-stack column implies, and our contact walk over their waypoints on the studio map
reproducing those stacks, with the contacts on the shaft's edges."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from missiond.mission import data_dir, load_yaml_map
from planners.contact import walk_contacts
from planners.plan import parse_legacy, stacks_from_top_contacts

WAYPOINTS = Path(__file__).resolve().parents[1] / "data" / "fotokite-iros2018" / "waypoints"
UNIT_M = 0.33
REEL_UNITS = (0.01, 0.01, 0.01)


def _load(name: str) -> tuple[np.ndarray, np.ndarray]:
    return parse_legacy((WAYPOINTS / f"{name}.txt").read_text(), source=name)


def _runs(stacks: tuple[tuple[tuple[float, float, float], ...], ...] | list) -> list:  # type: ignore[type-arg]
    out: list = []  # type: ignore[type-arg]
    for s in stacks:
        if not out or out[-1] != s:
            out.append(s)
    return out


def _units(stack: tuple[tuple[float, float, float], ...]) -> np.ndarray:
    return np.asarray(stack[1:], dtype=np.float64).reshape(-1, 3) / UNIT_M


@pytest.mark.parametrize(
    ("name", "rows", "expected_units"),
    [
        ("raycasting", 86, [[]]),
        ("relaxation", 701, [[], [(3.9, 5.1, 3.1833)], []]),
        ("two-contact-points", 761, [[], [(3.9, 5.1, 3.3737)],
                                     [(3.9, 5.1, 3.3737), (5.1, 5.1, 4.0772)]]),
    ],
)
def test_lab_plans_imply_the_stacks_the_executor_flew(
    name: str, rows: int, expected_units: list[list[tuple[float, float, float]]]
) -> None:
    waypoints, top = _load(name)
    assert waypoints.shape == (rows, 3)
    reel = np.asarray(REEL_UNITS) * UNIT_M
    np.testing.assert_allclose(top[0], reel)
    runs = _runs(stacks_from_top_contacts(top, reel))
    assert len(runs) == len(expected_units)
    for stack, want in zip(runs, expected_units, strict=True):
        np.testing.assert_allclose(stack[0], reel)
        np.testing.assert_allclose(_units(stack), np.asarray(want).reshape(-1, 3), atol=1e-6)


@pytest.mark.parametrize("relaxation", ["paper", "taut"])
@pytest.mark.parametrize("name", ["raycasting", "relaxation", "two-contact-points"])
def test_our_walk_over_the_lab_waypoints_forms_the_lab_contacts(name: str, relaxation: str) -> None:
    """Same stack sequence; each contact on the shaft edge the lab's contact sits beside (the
    lab put its contacts 0.1 unit outside the edge; ours lie on it) and at nearly its height."""
    grid = load_yaml_map(str(data_dir() / "studio-map.yaml"))
    waypoints, top = _load(name)
    reel = tuple(float(v) for v in np.asarray(REEL_UNITS) * UNIT_M)
    walk = walk_contacts(grid, waypoints, [reel], relaxation=relaxation)
    assert not walk.failure
    ours = _runs(walk.stacks)
    lab = _runs(stacks_from_top_contacts(top, reel))
    assert [len(s) for s in ours] == [len(s) for s in lab]
    shaft = grid.boxes[0]
    for mine, theirs in zip(ours, lab, strict=True):
        for c, d in zip(_units(mine), _units(theirs), strict=True):
            # on a vertical edge of the shaft (x and y on its faces)
            for ax in (0, 1):
                assert min(abs(c[ax] * UNIT_M - shaft.min_m[ax]),
                           abs(c[ax] * UNIT_M - shaft.max_m[ax])) < 1e-9
            assert np.all(np.abs(c[:2] - d[:2]) <= 0.1 + 1e-6)
            assert abs(c[2] - d[2]) < 0.1  # planner units: 3 cm


def test_our_walk_forms_and_relaxes_at_the_lab_waypoints() -> None:
    """Contacts form and relax within one waypoint of where the lab's planner put them."""
    grid = load_yaml_map(str(data_dir() / "studio-map.yaml"))
    reel = tuple(float(v) for v in np.asarray(REEL_UNITS) * UNIT_M)

    def changes(stacks) -> np.ndarray:  # type: ignore[no-untyped-def]
        return np.flatnonzero(np.diff([len(s) for s in stacks]))

    waypoints, top = _load("relaxation")
    lab = stacks_from_top_contacts(top, reel)
    ours = walk_contacts(grid, waypoints, [reel]).stacks
    assert list(changes(lab)) == [372, 517]
    assert np.all(np.abs(changes(ours) - changes(lab)) <= 1), changes(ours)

    waypoints, top = _load("two-contact-points")
    lab = stacks_from_top_contacts(top, reel)
    ours = walk_contacts(grid, waypoints, [reel]).stacks
    assert list(changes(lab)) == [267, 637]
    assert abs(changes(ours)[0] - 267) <= 1
    # our first contact lies on the shaft edge, the lab's 0.1 unit outside it, so our tether
    # meets the second edge earlier (waypoint 622); resumed from the lab's own first contact,
    # our walk forms the second one where the lab's planner did
    resumed = walk_contacts(grid, waypoints[300:], list(lab[300])).stacks
    assert abs(int(changes(resumed)[0]) + 300 - 637) <= 1
