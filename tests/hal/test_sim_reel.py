"""The simulated world's moving reel: the physical tether wraps and unwraps at its reel end
as it does at the UAV's, and the vehicle keeps its tether coordinates about the top contact
(a straight tether carries it along with the reel)."""

from __future__ import annotations

import numpy as np

from hal.sim.geometry import boxes_array, polyline_penetration_m
from hal.sim.tether import PhysicalTether
from hal.sim.world import SimConfig, SimWorld, reel_along
from planners.grid import Box

SHAFT = Box((1.0, 1.0, 0.0), (1.5, 1.5, 3.0))


def test_a_reel_driven_behind_a_shaft_wraps_the_tether_on_its_edge_and_unwraps_driving_back(
) -> None:
    # the string runs from the reel at (0, 2) to the UAV at (2.5, 2); driving the reel to
    # (0, 0.2) swings its first segment across the shaft's corner at (1.0, 1.5)
    t = PhysicalTether((0.0, 2.0, 0.5), [SHAFT], np.array([2.5, 2.0, 1.5]))
    lo, hi = boxes_array((SHAFT,))
    for y in np.linspace(2.0, 0.2, 90):
        t.move_reel((0.0, float(y), 0.5))
        assert polyline_penetration_m(t.polyline_m(), lo, hi) < 1e-6
    assert len(t.wraps) == 1
    w = t.wraps[0].point_m
    assert abs(w[0] - 1.0) < 1e-6 and abs(w[1] - 1.5) < 1e-6, w
    assert t.static_length_m() > 1.0
    for y in np.linspace(0.2, 2.0, 90):
        t.move_reel((0.0, float(y), 0.5))
        assert polyline_penetration_m(t.polyline_m(), lo, hi) < 1e-6
    assert t.wraps == []
    assert t.static_length_m() == 0.0


def test_the_reel_path_moves_in_straight_lines_through_timed_waypoints() -> None:
    start = np.array([0.0, 0.0, 0.0])
    path = ((2.0, 1.0, 0.0, 0.0), (4.0, 1.0, 2.0, 0.0))
    assert np.allclose(reel_along(path, start, -1.0), start)
    assert np.allclose(reel_along(path, start, 1.0), [0.5, 0.0, 0.0])
    assert np.allclose(reel_along(path, start, 3.0), [1.0, 1.0, 0.0])
    assert np.allclose(reel_along(path, start, 10.0), [1.0, 2.0, 0.0])


def test_a_straight_tether_carries_the_vehicle_along_with_the_reel_a_wrapped_one_does_not(
) -> None:
    cfg = SimConfig(tether_origin_m=(0.5, 0.5, 0.05), start_m=(0.5, 2.5, 1.5), sag=False,
                    gust_std_m_s=0.0, reel_path=((2.0, 1.0, 0.5, 0.05),))
    w = SimWorld(None, config=cfg)
    w.step(0.2)
    w.start_reel_path()
    before = w.uav_m.copy()
    w.step(3.0)
    assert np.allclose(w.reel_m, [1.0, 0.5, 0.05])
    assert np.allclose(w.uav_m - before, [0.5, 0.0, 0.0], atol=0.01), w.uav_m - before

    wrapped = SimConfig(tether_origin_m=(0.5, 0.5, 0.05), start_m=(2.5, 2.5, 1.5), sag=False,
                        gust_std_m_s=0.0, start_contacts_m=((1.5, 1.0, 1.0),),
                        reel_path=((2.0, 0.5, 0.3, 0.05),))
    w = SimWorld(None, config=wrapped, boxes=(SHAFT,))
    assert len(w.tether.wraps) == 1
    w.step(0.2)
    w.start_reel_path()
    before = w.uav_m.copy()
    static0 = w.tether.static_length_m()
    w.step(3.0)
    assert len(w.tether.wraps) == 1
    assert np.allclose(w.uav_m, before, atol=0.01), w.uav_m - before
    assert w.tether.static_length_m() > static0
