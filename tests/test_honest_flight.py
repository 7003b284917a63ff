"""Honest flight: on held-out maps the simulated world lets neither the UAV body nor its tether
through an obstacle, and the executor flies every feasible mission to completion; infeasible
ones are refused before take-off.

Every flight is judged from its run log by ``tests/truth.py`` (exact box geometry, no project
code): the UAV sphere against the boxes, its centre against the map's bounds, the tether
polyline reel -> ``true_contacts`` -> UAV against the boxes.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from hal.sim.world import SimConfig, SimWorld
from hal.types import Health, TetherRates
from missiond.cli import main
from planners.grid import Box
from tests import heldout, truth

PAPER_STRAIGHT_M = 0.5565  # Table I, straight tether: every flight must beat it


@pytest.fixture(scope="module")
def missions(tmp_path_factory: pytest.TempPathFactory) -> dict[str, heldout.HeldOut]:
    return {h.name: h for h in heldout.build_all(tmp_path_factory.mktemp("heldout"))}


def _judge(ho: heldout.HeldOut, log_text: str) -> dict[str, object]:
    """Obstacles against the UAV sphere; the map against its centre (bounds are no walls)."""
    body = truth.check_run_log(log_text, ho.boxes, (-1e9,) * 3, (1e9,) * 3, ho.radius_m,
                               ho.reel_m)
    centre = truth.check_run_log(log_text, (), ho.bounds_min, ho.bounds_max, 0.0, ho.reel_m)
    return {"rows": body["rows"], "penetration_m": body["max_tether_penetration_m"],
            "violations": int(body["sphere_violations"]) + int(centre["sphere_violations"]),
            "first": body["first_violation"] or centre["first_violation"],
            "collision_rows": body["collision_rows"]}


def _fly(ho: heldout.HeldOut, seed: int, tmp: Path, capsys: pytest.CaptureFixture[str],
         *extra: str) -> tuple[int, dict[str, object], str]:
    log = tmp / f"{ho.name}-{seed}.csv"
    rc = main(["fly", str(ho.mission_path), "--seed", str(seed), "--json", "--log", str(log),
               *extra])
    out = json.loads(capsys.readouterr().out)
    return rc, out, log.read_text()


FEASIBLE = ["hall_pillars_raycast", "hall_pillars_contact", "room_slab_partition",
            "corridor_maze", "paper_room", "anisotropic", "long_tether"]


@pytest.mark.slow
@pytest.mark.parametrize("name", FEASIBLE)
def test_feasible_held_out_missions_fly_clean_for_every_seed(
        name: str, missions: dict[str, heldout.HeldOut], tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    ho = missions[name]
    assert ho.feasible
    for seed in (0, 1, 2):
        rc, out, log = _fly(ho, seed, tmp_path, capsys)
        j = _judge(ho, log)
        where = f"{name} seed {seed}"
        assert rc == 0 and out["completed"], (where, out["collision"], out["events"][-3:])
        assert out["collisions"] == 0 and j["collision_rows"] == 0, where
        assert j["violations"] == 0, (where, j["first"])
        assert j["penetration_m"] <= 0.005, (where, j["penetration_m"])
        # the world's own check agrees with the independent one
        assert out["max_tether_penetration_m"] <= 0.005
        assert out["mean_cross_track_m"] < PAPER_STRAIGHT_M, (where, out["mean_cross_track_m"])
        assert j["rows"] > 10
        if ho.planner == "contact":  # the tether did wrap: the check saw contacts
            assert out["tether_wraps_formed"] >= 1, where
            assert "|" in log or any(r.split(",")[-2] for r in log.splitlines()[1:]), where


def test_a_mission_the_reel_cannot_fly_is_refused_before_take_off(
        missions: dict[str, heldout.HeldOut], tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    ho = missions["reel_too_short"]
    assert not ho.feasible and ho.short_reel_m is not None and ho.needs_reel_m is not None
    log = tmp_path / "refused.csv"
    rc = main(["fly", str(ho.mission_path), "--reel-length", str(ho.short_reel_m),
               "--log", str(log)])
    err = capsys.readouterr().err
    assert rc == 2
    line = err.strip().splitlines()[-1]
    assert "refused before take-off" in line
    assert f"{ho.max_length_m:.2f} m" in line and f"{ho.short_reel_m:.2f} m" in line
    assert not log.exists()  # nothing flew
    # the same mission on its own, long enough reel flies
    rc, out, _ = _fly(ho, 0, tmp_path, capsys)
    assert rc == 0 and out["completed"] and out["reel_end_stop_hits"] == 0


def test_fly_json_and_run_log_carry_the_ground_truth(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    log = tmp_path / "run.csv"
    assert main(["fly", "--seed", "1", "--json", "--log", str(log)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"collisions", "max_tether_penetration_m", "reel_end_stop_hits"} <= set(out)
    head, *rows = log.read_text().splitlines()
    cols = head.split(",")
    assert cols[-2:] == ["true_contacts", "collision"]
    assert cols[:17] == ("t_s,true_x,true_y,true_z,est_x,est_y,est_z,sp_r,sp_elevation,"
                         "sp_azimuth,rd_r,rd_elevation,rd_azimuth,stack_depth,true_depth,"
                         "waypoint_index,cross_track_m").split(",")
    depth = cols.index("true_depth")
    for r in rows:
        f = r.split(",")
        pts = truth.parse_true_contacts(f[-2])
        assert len(pts) == int(f[depth])  # one point per physical wrap
        assert f[-1] == "0"
    assert any(truth.parse_true_contacts(r.split(",")[-2]) for r in rows)  # it did wrap


# ---------------------------------------------------------------- the world's guarantees

def _boxes(draw: st.DrawFn) -> list[Box]:
    out = []
    for _ in range(draw(st.integers(1, 4))):
        x = draw(st.floats(0.8, 3.2))
        y = draw(st.floats(0.8, 3.2))
        w = draw(st.floats(0.05, 0.8))
        d = draw(st.floats(0.05, 0.8))
        z0 = draw(st.floats(0.0, 1.5))
        h = draw(st.floats(0.1, 2.5))
        out.append(Box((x, y, z0), (x + w, y + d, z0 + h)))
    return out


@st.composite
def scenes(draw: st.DrawFn) -> tuple[list[Box], list[tuple[float, float, float]], int]:
    boxes = _boxes(draw)
    rates = [(draw(st.floats(-0.3, 0.3)), draw(st.floats(-0.25, 0.25)),
              draw(st.floats(-0.2, 0.2))) for _ in range(draw(st.integers(2, 6)))]
    return boxes, rates, draw(st.integers(0, 2**16))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenes())
def test_the_tether_never_passes_through_a_box(scene) -> None:  # type: ignore[no-untyped-def]
    """Random boxes, random rate commands (with gusts, slip and sensing on): at every sample
    the string reel -> wraps -> UAV lies outside every box by the independent checker; when
    the UAV body touches a box the world stops it there and says so."""
    boxes, rates, seed = scene
    cfg = SimConfig(tether_origin_m=(0.1, 0.1, 0.05), start_m=(0.4, 0.3, 0.9),
                    contact_slip_std_m=0.005, reel_length_m=12.0)
    world = SimWorld(None, config=cfg, seed=seed, boxes=tuple(boxes))
    tb = [(b.min_m, b.max_m) for b in boxes]
    # a start inside a box proves nothing (judged by the independent checker, not the world)
    assume(truth.sphere_collides(world.uav_m, cfg.vehicle_radius_m, tb, (-1e9,) * 3,
                                 (1e9,) * 3) is None)
    for rate in rates:
        world.command_rates(TetherRates(*rate))
        for _ in range(20):
            readings = world.step(0.1)
            pts = world.tether.polyline_m()
            assert truth.polyline_penetration_m(pts, tb) <= 1e-6, world.tether.wraps
            if world.collided:
                assert readings and readings[-1].health & Health.COLLISION
                # the body really touched where the world says (by the independent checker),
                # and the world stopped it on its last free position, one step short of that
                hit = world.collision_point_m
                assert hit is not None
                why = truth.sphere_collides(hit, cfg.vehicle_radius_m + 1e-9, tb,
                                            (-1e9,) * 3, (1e9,) * 3)
                assert why is not None
                assert float(np.linalg.norm(hit - world.uav_m)) < 0.05
                return
            assert truth.sphere_collides(world.uav_m, cfg.vehicle_radius_m, tb,
                                         (-1e9,) * 3, (1e9,) * 3) is None
    assert world.tether.guard_hits == 0


def test_flying_into_a_wall_is_a_terminal_collision() -> None:
    wall = Box((2.0, -1.0, 0.0), (2.2, 3.0, 3.0))
    cfg = SimConfig(tether_origin_m=(0.0, 0.0, 0.05), start_m=(1.0, 0.5, 1.0),
                    gust_std_m_s=0.0)
    world = SimWorld(None, config=cfg, seed=0, boxes=(wall,))
    world.command_rates(TetherRates(0.3, 0.0, 0.0))  # straight out, at the wall
    readings = []
    for _ in range(100):
        readings += world.step(0.1)
    assert world.collided and world.collision is not None
    assert "touches obstacle box 0" in world.collision
    assert world.uav_m[0] + cfg.vehicle_radius_m >= 2.0 - 0.01  # stopped at the wall
    assert world.uav_m[0] + cfg.vehicle_radius_m <= 2.0 + 1e-9
    stopped = world.uav_m.copy()
    world.command_rates(TetherRates(-0.3, 0.1, 0.1))
    world.step(1.0)
    assert np.array_equal(world.uav_m, stopped)  # terminal: nothing moves any more
    assert readings[-1].health & Health.COLLISION


def test_leaving_the_map_is_a_collision() -> None:
    from planners.grid import grid_from_boxes

    grid = grid_from_boxes(bounds_min_m=(0.0, 0.0, 0.0), bounds_max_m=(3.0, 3.0, 2.0),
                           resolution_m=(0.1, 0.1, 0.1), boxes=())
    cfg = SimConfig(tether_origin_m=(0.5, 0.5, 0.05), start_m=(0.5, 0.5, 1.5),
                    gust_std_m_s=0.0, max_elevation_rad=1.55)
    world = SimWorld(grid, config=cfg, seed=0)
    world.command_rates(TetherRates(0.4, 0.0, 0.0))  # up, through the 2 m ceiling
    world.step(3.0)
    assert world.collided and "left the map (z = " in (world.collision or "")


def test_the_reel_stops_at_its_capacity_and_says_so() -> None:
    cfg = SimConfig(tether_origin_m=(0.0, 0.0, 0.05), start_m=(1.0, 0.0, 1.0),
                    reel_length_m=3.0, gust_std_m_s=0.0)
    world = SimWorld(None, config=cfg, seed=0)
    world.command_rates(TetherRates(0.5, 0.0, 0.0))
    readings = world.step(8.0)
    assert world.end_stop_hits == 1 and world.at_end_stop
    assert readings[-1].health & Health.END_STOP
    assert readings[-1].tether_length_m <= 3.0 + 0.002  # the encoder's tick
    world.command_rates(TetherRates(-0.2, 0.0, 0.0))
    readings = world.step(1.0)
    assert not world.at_end_stop and not readings[-1].health & Health.END_STOP
    world.command_rates(TetherRates(0.5, 0.0, 0.0))
    world.step(3.0)
    assert world.end_stop_hits == 2


@settings(max_examples=200, deadline=None)
@given(st.floats(0.05, 40.0), st.floats(-1.4, 1.4), st.floats(0.0, 0.1), st.floats(1.0, 6.0))
def test_the_executors_catenary_inverts_the_worlds(d_chord: float, el_chord: float,
                                                   weight: float, tension: float) -> None:
    """Two implementations, two directions: the world finds the catenary through both ends
    (what the sensors see); the executor finds the chord from what they see."""
    from hal.sim.catenary import span_seen
    from planners.catenary import chord_from_span, chord_from_span_lower

    d = d_chord * math.cos(el_chord)
    z = d_chord * math.sin(el_chord)
    arc, el_uav, el_low = span_seen(d, z, weight, tension)
    assert arc >= math.hypot(d, z) - 1e-9
    if weight * arc > 0.5 * tension:  # too heavy to hang taut: outside the model's use
        return
    for got in (chord_from_span(arc, el_uav, weight, tension),
                chord_from_span_lower(arc, el_low, weight, tension)):
        assert got[0] == pytest.approx(d, abs=1e-5)  # 10 um: rounding of nearly weightless
        assert got[1] == pytest.approx(z, abs=1e-5)  # spans, far below any sensor's step


def test_a_wrap_released_is_not_reformed_by_chatter_at_the_straight_line() -> None:
    """Hysteresis: a UAV wobbling by less than RELEASE_SIN about the line where the string runs
    straight past an edge wraps it once and keeps it; a real turn away releases it."""
    from hal.sim.tether import RELEASE_SIN, PhysicalTether

    shaft = Box((1.32, 1.32, 0.0), (1.65, 1.65, 2.97))
    reel = np.array([0.0033, 0.0033, 1.0])
    edge = np.array([1.65, 1.32, 1.0])
    along = (edge - reel) / np.linalg.norm(edge - reel)
    across = np.array([-along[1], along[0], 0.0])
    beyond = edge + 1.0 * along  # 1 m past the edge, on the straight line
    t = PhysicalTether(tuple(reel), (shaft,), beyond - 0.02 * across)
    wobble = 0.5 * RELEASE_SIN  # radians at 1 m: metres
    for k in range(200):
        t.move_uav(beyond + (wobble if k % 2 else -wobble) * across)
        assert truth.polyline_penetration_m(t.polyline_m(), [(shaft.min_m, shaft.max_m)]) <= 1e-9
    assert (t.formed, t.relaxed) == (1, 0)
    t.move_uav(beyond - 0.05 * across)  # turned away for real
    assert (t.formed, t.relaxed) == (1, 1) and not t.wraps


def test_take_off_needs_a_straight_tether_and_a_crash_refuses_every_command() -> None:
    import asyncio

    from hal.errors import VehicleRejected
    from hal.sim.vehicle import SimVehicle

    async def run() -> None:
        shaft = Box((1.0, -1.0, 0.0), (1.2, 1.0, 3.0))
        world = SimWorld(None, config=SimConfig(tether_origin_m=(0.0, 0.0, 0.05),
                                                start_m=(0.5, -1.5, 1.0), gust_std_m_s=0.0),
                         seed=0, boxes=(shaft,))
        v = SimVehicle(world, realtime=False)
        await v.connect(timeout_s=1.0)
        world.tether.move_uav(np.array([1.6, 0.0, 1.0]))  # around the wall's end
        world.tether.move_uav(np.array([1.6, 1.5, 1.0]))
        assert world.tether.wraps
        with pytest.raises(VehicleRejected) as exc:
            await v.take_off(timeout_s=1.0)
        assert exc.value.reason == "tether not straight"
        # landing reels the UAV into its contact, as a real reel would: a collision
        with pytest.raises(VehicleRejected) as exc2:
            await v.land(timeout_s=30.0)
        assert exc2.value.reason == "collision" and world.collided
        with pytest.raises(VehicleRejected):
            await v.command_rates(TetherRates(0.1, 0.0, 0.0))
        await v.close()

    asyncio.run(run())
