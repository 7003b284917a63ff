"""Tether kinematics: round trips (hypothesis), the paper's and the lab's formulas, and the lab's
real flight logs reproducing their own positions."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, event, given, settings
from hypothesis import strategies as st

from missiond.commands.replay_log import replay
from missiond.lablog import parse_lab_log
from planners.kinematics import (
    StackAction,
    azimuth_from_lab,
    cartesian_from_tether,
    lab_azimuth_from_azimuth,
    lab_from_planner_units,
    lab_from_world,
    lab_tether_from_cartesian,
    paper_from_world,
    paper_tether_from_cartesian,
    static_tether_length_m,
    tether_from_cartesian,
    update_contact_stack,
    world_from_lab,
)

DATA = Path(__file__).resolve().parents[1] / "data" / "fotokite-iros2018"

coord = st.floats(-20.0, 20.0, allow_nan=False)
point = st.tuples(coord, coord, coord)


def _far_enough(p: tuple[float, ...], c: tuple[float, ...]) -> bool:
    return math.dist(p, c) > 1e-3


@st.composite
def point_and_contact(draw: st.DrawFn) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """A point and a contact: independent (hypothesis often draws them equal), or within a
    millimetre of each other, where the angles degenerate (independent draws never are)."""
    p = draw(point)
    if draw(st.booleans()):
        return p, draw(point)
    offset = draw(st.tuples(*[st.floats(-1e-3, 1e-3, allow_nan=False)] * 3))
    return p, tuple(x + o for x, o in zip(p, offset, strict=True))


@settings(max_examples=300, deadline=None)
@given(pc=point_and_contact(), static=st.floats(0.0, 50.0))
def test_cartesian_to_tether_and_back_is_identity(pc, static) -> None:
    p, c = pc
    length, el, az = tether_from_cartesian(p, c, static)
    back = cartesian_from_tether(length, el, az, c, static)
    # the round trip holds everywhere, the contact itself and its millimetre included
    assert np.allclose(back, p, atol=1e-9)
    assert -math.pi / 2 <= float(el) <= math.pi / 2
    assert -math.pi <= float(az) <= math.pi
    assert float(length) == pytest.approx(static + math.dist(p, c), abs=1e-9)
    if p == c:
        event("p is the contact")
        # documented: below the minimum effective length the elevation reads straight up
        # and the azimuth 0
        assert float(length) == static
        assert float(el) == math.pi / 2
        assert float(az) == 0.0
    elif not _far_enough(p, c):
        event("p within 1 mm of the contact")
    else:
        event("p farther than 1 mm from the contact")


@settings(max_examples=300, deadline=None)
@given(
    r_eff=st.floats(0.01, 50.0),
    el=st.floats(-1.5, 1.5),
    az=st.floats(-3.14, 3.14),
    c=point,
    static=st.floats(0.0, 50.0),
)
def test_tether_to_cartesian_and_back_is_identity(r_eff, el, az, c, static) -> None:
    p = cartesian_from_tether(static + r_eff, el, az, c, static)
    length, el2, az2 = tether_from_cartesian(p, c, static)
    assert float(length) == pytest.approx(static + r_eff, abs=1e-9)
    assert float(el2) == pytest.approx(el, abs=1e-7)
    assert float(az2) == pytest.approx(az, abs=1e-7)


@settings(max_examples=200, deadline=None)
@given(
    c=point,
    # straight above or below the contact (the azimuth undefined) drawn on purpose too
    offset=st.one_of(point, st.tuples(st.just(0.0), st.just(0.0), st.one_of(
        st.floats(-20.0, -0.002), st.floats(0.002, 20.0)))),
    static=st.floats(0.0, 10.0),
)
def test_paper_and_lab_formulas_agree_with_the_project_convention(c, offset, static) -> None:
    # p drawn as c + offset: independent draws of p and c coincide in a third of the examples
    p = tuple(x + o for x, o in zip(c, offset, strict=True))
    # the paper's and the lab's formulas divide by |p - c|: they say nothing at the contact
    assume(_far_enough(p, c))
    length, el, az = tether_from_cartesian(p, c, static)
    r_p, th_p, ph_p = paper_tether_from_cartesian(paper_from_world(p), paper_from_world(c), static)
    assert r_p == pytest.approx(float(length), abs=1e-9)
    assert th_p == pytest.approx(float(el), abs=1e-7)  # asin is ill-conditioned near +-pi/2
    r_l, th_l, ph_l = lab_tether_from_cartesian(lab_from_world(p), lab_from_world(c), static)
    assert r_l == pytest.approx(float(length), abs=1e-9)
    assert th_l == pytest.approx(float(el), abs=1e-7)
    assert np.allclose(world_from_lab(lab_from_world(p)), p)
    horizontal = math.hypot(p[0] - c[0], p[1] - c[1])
    if horizontal < 1e-6:
        # straight above or below the contact: azimuth undefined, the elevation is vertical
        event("straight above or below the contact")
        assert abs(float(el)) == pytest.approx(math.pi / 2, abs=1e-3)
    else:
        event("azimuth defined")
        assert math.cos(ph_p - float(az)) == pytest.approx(1.0, abs=1e-9)
        assert math.cos(ph_l - float(lab_azimuth_from_azimuth(az))) == pytest.approx(
            1.0, abs=1e-9
        )
        assert math.cos(float(azimuth_from_lab(ph_l)) - float(az)) == pytest.approx(
            1.0, abs=1e-9
        )


def test_lab_planner_units_map_to_lab_metres_as_the_executor_did() -> None:
    assert np.allclose(lab_from_planner_units((3.9, 5.1, 3.1833)), (1.683, 1.050489, 1.287))


def test_stack_rule_keeps_the_top_pops_the_second_and_pushes_anything_else() -> None:
    reel = (0.0, 0.0, 0.0)
    a, b = (1.0, 2.0, 1.0), (2.0, 2.0, 1.5)
    s, act = update_contact_stack((reel,), (0.0, 0.0, 0.0005))
    assert act is StackAction.KEEP and s == (reel,)
    s, act = update_contact_stack(s, a)
    assert act is StackAction.PUSH and s == (reel, a)
    s, act = update_contact_stack(s, (1.0, 2.0, 1.0 + 1e-6))
    assert act is StackAction.KEEP
    s, act = update_contact_stack(s, b)
    assert act is StackAction.PUSH and len(s) == 3
    assert static_tether_length_m(s) == pytest.approx(math.dist(reel, a) + math.dist(a, b))
    s, act = update_contact_stack(s, a)
    assert act is StackAction.POP and s == (reel, a)


LOGS = sorted((DATA / "logs").glob("*.txt"))


def test_all_eleven_lab_logs_are_present() -> None:
    assert len(LOGS) == 11


@pytest.mark.parametrize("log", LOGS, ids=[p.stem for p in LOGS])
def test_lab_log_positions_follow_from_tether_readings_and_contacts(log: Path) -> None:
    res = replay(parse_lab_log(log.read_text(), source=str(log)))
    # the log prints six significant digits, so 0.1 mm is the floor of agreement
    assert res.worst_residual_m < 1e-4
    assert res.mean_residual_m < 2e-5
    assert res.pops <= res.pushes <= 2


def test_angles_below_the_minimum_length_read_straight_up_and_azimuth_zero() -> None:
    """A UAV closer to its contact than 1e-12 m: the angles are undefined, the documented
    values are reported whatever the tiny offset's direction (it used to leak into azimuth)."""
    c = np.array([1.0, 2.0, 0.5])
    offsets = np.array([[1e-13, 1e-13, 0.0], [-1e-13, 0.0, 0.0], [0.0, -1e-13, 1e-14]])
    length, el, az = tether_from_cartesian(c + offsets, c, 2.0)
    assert np.all(el == math.pi / 2) and np.all(az == 0.0)
    assert np.allclose(length, 2.0, atol=1e-12)
