"""The simulated world: determinism, sensing, rate limits, sag, a tether that wraps and unwraps
by its own geometry, and injectable faults. Real parts only."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hal.sim.scenes import LAB_STUDIO_SHAFT, lab_studio
from hal.sim.tether import PhysicalTether
from hal.sim.world import Fault, FaultKind, SimConfig, SimWorld
from hal.types import TetherRates, TetherSetpoint
from planners.grid import Box, box_edges, grid_from_boxes
from planners.kinematics import tether_from_cartesian

QUIET = dict(angle_noise_rad=0.0, angle_bias_std_rad=0.0, gust_std_m_s=0.0,
             contact_slip_std_m=0.0, angle_quantum_rad=0.0, sag=False)


def _fly(world: SimWorld, rates: TetherRates, seconds: float) -> list:
    world.command_rates(rates)
    return world.step(seconds)


def test_same_seed_gives_identical_readings_and_other_seeds_differ() -> None:
    def run(seed: int) -> list[tuple[float, float, float, float]]:
        w = SimWorld(lab_studio(), seed=seed, config=SimConfig(start_m=(1.0, 0.3, 1.0)))
        rs = _fly(w, TetherRates(0.1, 0.05, 0.1), 5.0)
        return [(r.t_s, r.tether_length_m, r.elevation_rad, r.azimuth_rad) for r in rs]

    assert run(3) == run(3)
    assert run(3) != run(4)


def test_readings_arrive_at_10_hz_quantised_to_hundredths_of_a_radian() -> None:
    w = SimWorld(None, seed=1)
    rs = w.step(10.0)
    assert len(rs) == 100
    dts = np.diff([r.t_s for r in rs])
    assert np.allclose(dts, 0.1, atol=1e-6)
    for r in rs:
        assert r.elevation_rad * 100 == pytest.approx(round(r.elevation_rad * 100), abs=1e-6)
        assert r.azimuth_rad * 100 == pytest.approx(round(r.azimuth_rad * 100), abs=1e-6)
        assert r.tether_length_m * 1000 == pytest.approx(round(r.tether_length_m * 1000),
                                                        abs=1e-6)


def test_angle_and_reel_rates_are_limited_like_the_fotokite() -> None:
    cfg = SimConfig(start_m=(1.5, 0.0, 1.0), **QUIET)
    w = SimWorld(None, config=cfg, seed=0)
    _, el0, az0 = tether_from_cartesian(w.uav_m, cfg.tether_origin_m)
    _fly(w, TetherRates(5.0, 5.0, 5.0), 2.0)
    length, el1, az1 = tether_from_cartesian(w.uav_m, cfg.tether_origin_m)
    assert float(el1 - el0) <= 0.25 * 2.0 + 1e-9
    assert float(az1 - az0) <= 0.2 * 2.0 + 1e-9
    assert float(length) - math.dist((1.5, 0.0, 1.0), cfg.tether_origin_m) <= 0.5 * 2.0 + 1e-9
    assert float(el1 - el0) > 0.25 * 1.0  # and it does move at close to the limit


@pytest.mark.parametrize("at_uav", [True, False])
def test_sag_bends_the_sensed_elevation_more_so_far_from_the_reel(at_uav: bool) -> None:
    """A catenary is steeper than its chord at the upper (UAV) end and flatter at the lower
    end: sensed at the UAV (the Fotokite, the paper's flights came out low) the elevation reads
    high; sensed at the reel it reads low; either error grows with the span."""
    cfg = SimConfig(**{**QUIET, "sag": True, "angle_sensor_at_uav": at_uav})
    errors = []
    for dist in (1.0, 3.0, 8.0):
        w = SimWorld(None, config=_with_start(cfg, (dist, 0.0, dist)), seed=0)
        r = w.step(0.1)[-1]
        _, el, _ = tether_from_cartesian(w.uav_m, cfg.tether_origin_m)
        errors.append((r.elevation_rad - float(el)) * (1.0 if at_uav else -1.0))
        # the encoder pays out the arc, longer than the chord
        assert r.tether_length_m >= math.dist(w.uav_m, cfg.tether_origin_m) - 1e-3
    assert 0.0 < errors[0] < errors[1] < errors[2]


def _with_start(cfg: SimConfig, start: tuple[float, float, float]) -> SimConfig:
    from dataclasses import replace

    return replace(cfg, start_m=start)


def test_tether_wraps_on_the_shaft_edge_and_unwraps_when_the_uav_comes_back() -> None:
    # UAV on the +x side of the shaft, circling counter-clockwise about the reel's vertical:
    # the string meets the vertical edge (x_max, y_min) and bends there.
    shaft = LAB_STUDIO_SHAFT
    t = PhysicalTether((0.0, 0.0, 0.5), (shaft,), (2.6, 0.4, 1.0))
    path_out = [(2.6, 0.4 + 0.02 * k, 1.0) for k in range(150)]  # along +y behind the shaft
    for p in path_out:
        t.move_uav(np.asarray(p))
    assert len(t.wraps) == 1
    w = t.wraps[0].point_m
    assert w[0] == pytest.approx(shaft.max_m[0]) and w[1] == pytest.approx(shaft.min_m[1])
    assert shaft.min_m[2] <= w[2] <= shaft.max_m[2]
    # taut string: reel -> wrap -> UAV is the total length
    assert t.length_m() == pytest.approx(
        math.dist((0.0, 0.0, 0.5), w) + math.dist(w, path_out[-1]))
    for p in reversed(path_out):
        t.move_uav(np.asarray(p))
    assert t.wraps == []
    assert (t.formed, t.relaxed) == (1, 1)


def test_tether_going_round_two_edges_keeps_both_wraps() -> None:
    shaft = LAB_STUDIO_SHAFT
    t = PhysicalTether((0.0, 0.0, 0.5), (shaft,), (2.6, 0.4, 1.0))
    for k in range(150):
        t.move_uav(np.asarray((2.6, 0.4 + 0.02 * k, 1.0)))
    for k in range(150):
        t.move_uav(np.asarray((2.6 - 0.02 * k, 3.4, 1.0)))
    assert len(t.wraps) == 2
    xy = [tuple(np.round(w.point_m[:2], 6)) for w in t.wraps]
    assert xy == [(shaft.max_m[0], shaft.min_m[1]), (shaft.max_m[0], shaft.max_m[1])]


def test_box_edges_are_the_twelve_edges_of_each_box() -> None:
    e0, e1 = box_edges((Box((0, 0, 0), (1, 2, 3)),))
    lengths = sorted(np.round(np.linalg.norm(e1 - e0, axis=1), 9))
    assert lengths == [1.0] * 4 + [2.0] * 4 + [3.0] * 4


def test_contact_points_slip_along_their_edge_but_stay_on_it() -> None:
    grid = grid_from_boxes(bounds_min_m=(0, 0, 0), bounds_max_m=(3.3, 3.3, 2.97),
                           resolution_m=0.33, boxes=(LAB_STUDIO_SHAFT,))
    cfg = SimConfig(start_m=(2.6, 0.4, 1.0), contact_slip_std_m=0.01, contact_slip_max_m=0.05)
    w = SimWorld(grid, config=cfg, seed=2)
    w.command_rates(TetherRates(0.0, 0.0, 0.2))
    seen = set()
    for _ in range(100):
        w.step(0.1)
        if w.tether.wraps:
            p = w.tether.wraps[0].point_m
            seen.add(round(float(p[2]), 4))
            assert p[0] in (1.32, 1.65) and p[1] in (1.32, 1.65)
    assert len(seen) > 5


@pytest.mark.parametrize("kind", list(FaultKind))
def test_injected_faults_show_up_in_the_readings(kind: FaultKind) -> None:
    cfg = SimConfig(faults=(Fault(kind, start_s=2.05, duration_s=1.0, magnitude=2.0),))
    w = SimWorld(None, config=cfg, seed=0)
    w.command_rates(TetherRates(0.1, 0.05, 0.1))
    before = w.step(2.0)
    during = w.step(1.0)
    after = w.step(1.0)
    assert len(before) == 20 and len(after) == 10
    if kind is FaultKind.DROPOUT:
        assert during == []
    elif kind is FaultKind.STALE:
        assert {r.t_s for r in during} == {before[-1].t_s}
    elif kind is FaultKind.STUCK:
        assert {r.tether_length_m for r in during} == {before[-1].tether_length_m}
        assert len({r.t_s for r in during}) == len(during)
    else:
        jumps = np.diff([r.tether_length_m for r in [before[-1], *during]])
        assert max(jumps) > 1.9 and sorted(jumps)[-2] < 0.1


def test_onboard_setpoint_regulator_flies_to_a_tether_setpoint() -> None:
    w = SimWorld(None, config=SimConfig(start_m=(1.0, 0.0, 1.0)), seed=0)
    w.step(0.2)
    w.command_setpoint(TetherSetpoint(tether_length_m=2.0, elevation_rad=0.5, azimuth_rad=0.6))
    r = w.step(20.0)[-1]
    assert r.tether_length_m == pytest.approx(2.0, abs=0.02)
    assert r.elevation_rad == pytest.approx(0.5, abs=0.03)
    assert r.azimuth_rad == pytest.approx(0.6, abs=0.03)


def test_an_angle_sensor_at_the_uav_end_reads_the_elevation_high_instead() -> None:
    cfg = _with_start(SimConfig(**{**QUIET, "sag": True, "angle_sensor_at_uav": True}),
                      (2.0, 0.0, 2.0))
    w = SimWorld(None, config=cfg, seed=0)
    r = w.step(0.1)[-1]
    _, el, _ = tether_from_cartesian(w.uav_m, cfg.tether_origin_m)
    assert r.elevation_rad > float(el) + 0.01
