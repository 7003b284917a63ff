"""The motion executor: push / pop exactly as the lab's waypoint files imply, holds on bad
sensing, timeouts, and contacts formed in the simulated world where the plan put them."""

from __future__ import annotations

import asyncio
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hal.sim.scenes import LAB_STUDIO_REEL_M, lab_studio
from hal.sim.vehicle import SimVehicle
from hal.sim.world import Fault, FaultKind, SimConfig, SimWorld
from hal.types import TetherReading
from missiond.executor.config import ExecutorConfig
from missiond.executor.core import ExecutorCore, ExecutorState
from missiond.executor.loop import run_executor
from missiond.executor.path import cross_track_m
from missiond.executor.simulated import fly_simulated
from missiond.thresholds import FlightThresholds
from planners.grid import box_edges
from planners.kinematics import tether_from_cartesian
from planners.plan import Plan, parse_legacy, stacks_from_top_contacts

LAB = Path(__file__).resolve().parents[1] / "data" / "fotokite-iros2018" / "waypoints"
LAB_FILES = ("raycasting.txt", "relaxation.txt", "two-contact-points.txt")


# The lab executor's rules: contacts pushed / popped at the plan's waypoint indices, the paper's
# straight-tether formulas, the waypoint itself as the target (what _perfect_reading assumes).
LAB_RULE = dict(sag_compensation=False, setpoint_mode="waypoint", contact_tracking=False)


def _lab_plan(name: str) -> Plan:
    w, c = parse_legacy((LAB / name).read_text(), source=name)
    return Plan(w, stacks_from_top_contacts(c, LAB_STUDIO_REEL_M), (len(w) - 1,))


def _perfect_reading(plan: Plan, i: int, t: float) -> TetherReading:
    """What ideal sensors read with the UAV exactly on waypoint i (the plan's own stack)."""
    stack = plan.contact_stacks[i]
    static = sum(math.dist(a, b) for a, b in zip(stack[:-1], stack[1:], strict=True))
    length, el, az = tether_from_cartesian(plan.waypoints_m[i], stack[-1], static)
    return TetherReading(t, float(length), float(el), float(az))


@pytest.mark.parametrize("name", LAB_FILES)
def test_executor_pushes_and_pops_exactly_as_the_lab_waypoint_files_imply(name: str) -> None:
    plan = _lab_plan(name)
    core = ExecutorCore(plan, ExecutorConfig(acceptance_radius_m=1e-6,
                                             final_acceptance_radius_m=1e-6, **LAB_RULE))
    expected: dict[str, list[tuple[str, int]]] = {
        "raycasting.txt": [],
        "relaxation.txt": [("push", 373), ("pop", 518)],
        "two-contact-points.txt": [("push", 268), ("push", 638)],
    }
    t = 0.0
    seen: list[tuple[str, int]] = []
    for i in range(len(plan.waypoints_m)):
        # the UAV sits on waypoint i: the executor must advance to i + 1 and its stack must
        # be the plan's stack for the waypoint it targets
        t += 0.05
        cmd = core.update(_perfect_reading(plan, i, t), t)
        seen += [(e.kind, e.waypoint_index) for e in cmd.events if e.kind in ("push", "pop")]
        if core.state is ExecutorState.COMPLETED:
            break
        assert core.stack == plan.contact_stacks[core.index]
        assert core.static_length_m == pytest.approx(plan.static_lengths_m()[core.index])
    assert core.state is ExecutorState.COMPLETED
    assert seen == expected[name]


def test_contacts_compare_within_a_tolerance_not_float_equality() -> None:
    plan = _lab_plan("relaxation.txt")
    tops = plan.top_contacts().copy()
    tops[380:400] += 2e-4  # the same contact printed with round-off
    noisy = Plan(plan.waypoints_m, stacks_from_top_contacts(tops, LAB_STUDIO_REEL_M),
                 plan.goal_indices)
    core = ExecutorCore(noisy, ExecutorConfig(acceptance_radius_m=1e-6,
                                              final_acceptance_radius_m=1e-6, **LAB_RULE))
    t = 0.0
    for i in range(len(plan.waypoints_m)):
        t += 0.05
        core.update(_perfect_reading(noisy, i, t), t)
    assert (core.pushes, core.pops) == (1, 1)


def _short_plan() -> Plan:
    wps = np.array([[1.0, 0.4, 1.0], [1.3, 0.6, 1.2], [1.6, 0.8, 1.3]])
    reel = (0.0033, 0.0033, 0.0033)
    return Plan(wps, (((reel),),) * 3, (2,))  # type: ignore[arg-type]


def test_a_stale_sensor_makes_the_vehicle_hold_and_it_resumes_when_readings_return() -> None:
    plan = _lab_plan("raycasting.txt")
    cfg = SimConfig(start_m=tuple(plan.waypoints_m[0]),  # type: ignore[arg-type]
                    faults=(Fault(FaultKind.STALE, start_s=3.0, duration_s=2.0),))
    world = SimWorld(lab_studio(), config=cfg, seed=1)
    core = ExecutorCore(plan)
    held_at = None
    positions = []

    def watch(s) -> None:  # type: ignore[no-untyped-def]
        nonlocal held_at
        if core.state is ExecutorState.HOLDING:
            positions.append(s.true_m.copy())
            held_at = held_at or s.t_s

    result = fly_simulated(world, core, sample_every=1, on_sample=watch)
    kinds = [e.kind for e in result.events]
    assert "hold" in kinds and "resume" in kinds and result.completed
    hold = next(e for e in result.events if e.kind == "hold")
    assert "stale" in hold.detail
    assert 3.0 + 0.5 <= hold.t_s <= 3.0 + 0.5 + 0.2  # staleness bound 0.5 s
    # while holding, the vehicle stops: it drifts only by the lag of the rate response and gusts
    spread = np.ptp(np.asarray(positions[3:]), axis=0)
    assert float(np.max(spread)) < 0.1


def _studio_raycast() -> tuple[Plan, tuple[float, float, float], object]:
    """The project's own straight-tether studio plan (the lab's run within 3 mm of the map's
    edge, where any drift during a hold leaves the map), its reel and map."""
    from missiond.mission import data_dir, load_mission, plan_mission

    mission = load_mission(str(data_dir() / "studio-raycast.yaml"))
    plan = plan_mission(mission).plan
    assert plan is not None
    return plan, mission.tether_origin_m, mission.obstacles


def test_a_dropout_holds_and_an_encoder_spike_is_rejected() -> None:
    plan, reel, grid = _studio_raycast()
    cfg = SimConfig(start_m=tuple(plan.waypoints_m[0]), tether_origin_m=reel,  # type: ignore[arg-type]
                    faults=(Fault(FaultKind.DROPOUT, start_s=2.0, duration_s=1.5),
                            Fault(FaultKind.ENCODER_SPIKE, start_s=5.0, duration_s=0.1,
                                  magnitude=3.0)))
    world = SimWorld(grid, config=cfg, seed=2)  # type: ignore[arg-type]
    core = ExecutorCore(plan)
    result = fly_simulated(world, core)
    holds = [e for e in result.events if e.kind == "hold"]
    assert any("dropout" in e.detail or "stale" in e.detail for e in holds)
    assert any("encoder_spike" in e.detail for e in holds)
    assert result.completed
    assert float(result.cross_track(plan.waypoints_m).max()) < 0.6


def test_stuck_readings_while_commanding_motion_hold_the_vehicle() -> None:
    """Frozen readings stop the motion within ``frozen_hold_s`` (the UAV drifts only by the
    lag of its response and gusts, not for the whole 1.5 s it takes to call them stuck), then
    the executor holds on 'stuck' and resumes. On the project's own studio plan: the lab's
    plans run 0.165 m from the walls, where any drift leaves the map."""
    plan, reel, grid = _studio_raycast()
    cfg = SimConfig(start_m=tuple(plan.waypoints_m[0]), tether_origin_m=reel,  # type: ignore[arg-type]
                    faults=(Fault(FaultKind.STUCK, start_s=2.0, duration_s=4.0),))
    world = SimWorld(grid, config=cfg, seed=3)  # type: ignore[arg-type]
    at_fault: list[np.ndarray] = []

    def watch(s) -> None:  # type: ignore[no-untyped-def]
        if 2.0 <= s.t_s <= 3.5:
            at_fault.append(s.true_m.copy())

    result = fly_simulated(world, ExecutorCore(plan), sample_every=1, on_sample=watch)
    assert any(e.kind == "hold" and "stuck" in e.detail for e in result.events)
    assert result.completed and result.collision is None
    drift = float(np.linalg.norm(at_fault[-1] - at_fault[0]))
    assert drift < 0.4, drift


def test_a_waypoint_out_of_reach_times_out_and_aborts() -> None:
    plan = _short_plan()
    cfg = SimConfig(start_m=(1.0, 0.4, 1.0), reel_speed_max_m_s=0.0, elevation_rate_max_rad_s=0.0)
    world = SimWorld(None, config=cfg, seed=0)
    core = ExecutorCore(plan, ExecutorConfig(thresholds=FlightThresholds(waypoint_timeout_s=3.0),
                                             acceptance_radius_m=0.1,
                                             final_acceptance_radius_m=0.1))
    result = fly_simulated(world, core)
    assert not result.completed and core.state is ExecutorState.ABORTED
    assert result.events[-1].kind == "timeout"
    assert result.duration_s < 6.0


def test_control_rate_below_10_hz_is_refused() -> None:
    with pytest.raises(ValueError, match="control_rate_hz"):
        ExecutorConfig(control_rate_hz=5.0)


@pytest.mark.parametrize("rate_hz", [10.0, 50.0])
def test_the_control_rate_is_configurable(rate_hz: float) -> None:
    plan = _lab_plan("raycasting.txt")
    world = SimWorld(lab_studio(), config=SimConfig(start_m=tuple(plan.waypoints_m[0])),  # type: ignore[arg-type]
                     seed=1)
    result = fly_simulated(world, ExecutorCore(plan, ExecutorConfig(control_rate_hz=rate_hz)),
                           sample_every=1)
    assert result.completed
    assert np.median(np.diff([s.t_s for s in result.samples])) == pytest.approx(1 / rate_hz)


def test_contacts_formed_in_the_simulated_world_match_the_planned_contacts() -> None:
    """Tolerance: 0.05 m across the edge (the lab planned 0.033 m outside the shaft's edges, a
    diagonal 0.047 m) and 0.3 m along it, with sag compensation (the sensed elevation reads
    low, so without it the UAV flies high and the tether touches higher up)."""
    plan = _lab_plan("two-contact-points.txt")
    planned = plan.contact_stacks[-1][1:]
    for seed in (1, 2, 3):
        world = SimWorld(lab_studio(), config=SimConfig(start_m=tuple(plan.waypoints_m[0])),  # type: ignore[arg-type]
                         seed=seed)
        core = ExecutorCore(plan, ExecutorConfig(sag_compensation=True))
        result = fly_simulated(world, core)
        assert result.completed
        formed = world.contact_points_m()[1:]
        assert len(formed) == len(planned) == 2
        for p, q in zip(formed, planned, strict=True):
            assert math.hypot(p[0] - q[0], p[1] - q[1]) < 0.05
            assert abs(p[2] - q[2]) < 0.3


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_contact_tracking_follows_the_physical_tether_not_the_waypoint_index(seed: int) -> None:
    """With the map's edges the executor pushes when the real tether wraps and pops when it
    leaves (within a few readings), on the same edge, at a height within 0.15 m; the lab's
    index rule acts where the plan says, which the acceptance radius moves seconds early."""
    plan = _lab_plan("relaxation.txt")
    grid = lab_studio()
    world = SimWorld(grid, config=SimConfig(start_m=tuple(plan.waypoints_m[0])), seed=seed)  # type: ignore[arg-type]
    core = ExecutorCore(plan, ExecutorConfig(), edges_m=box_edges(grid.boxes))
    wraps: list[tuple[float, int]] = []

    def watch(s) -> None:  # type: ignore[no-untyped-def]
        if not wraps or wraps[-1][1] != s.true_depth:
            wraps.append((s.t_s, s.true_depth))
        if s.true_depth == 1 == s.depth:  # both wrapped: the same edge, a close height
            c, p = core.stack[1], world.contact_points_m()[1]
            assert math.hypot(c[0] - p[0], c[1] - p[1]) < 1e-9
            assert abs(c[2] - p[2]) < 0.15

    result = fly_simulated(world, core, sample_every=1, on_sample=watch)
    assert result.completed
    stack_events = [e for e in result.events if e.kind in ("push", "pop")]
    assert [e.kind for e in stack_events] == ["push", "pop"]
    true_changes = [(t, d) for t, d in wraps[1:]]
    assert [d for _, d in true_changes] == [1, 0]
    for e, (t_true, _) in zip(stack_events, true_changes, strict=True):
        assert abs(e.t_s - t_true) <= 0.35, (e, t_true)


def test_snapshot_carries_the_telemetry_fields() -> None:
    plan = _lab_plan("relaxation.txt")
    core = ExecutorCore(plan)
    core.update(_perfect_reading(plan, 0, 0.1), 0.1)
    snap = core.snapshot().to_dict()
    assert set(snap) >= {"waypoint_index", "waypoint_count", "position", "setpoint", "reading",
                         "contacts", "static_length", "cross_track", "health"}
    assert set(snap["setpoint"]) == set(snap["reading"]) == {"r", "elevation", "azimuth"}
    assert snap["waypoint_count"] == 701 and snap["contacts"] == [list(LAB_STUDIO_REEL_M)]
    assert snap["health"] == ["ok"]


def test_cross_track_is_the_distance_to_the_path_polyline() -> None:
    path = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]])
    assert cross_track_m((0.5, 0.3, 0.0), path) == pytest.approx(0.3)
    assert cross_track_m((1.2, 0.5, 0.0), path) == pytest.approx(0.2)
    assert cross_track_m((2.0, 2.0, 0.0), path) == pytest.approx(math.sqrt(2.0))


def test_the_async_shell_flies_a_sim_vehicle_in_real_time() -> None:
    plan = _short_plan()

    async def main() -> ExecutorState:
        vehicle = SimVehicle(config=SimConfig(start_m=(1.0, 0.4, 1.0)), seed=0, time_scale=4.0)
        await vehicle.connect(timeout_s=2.0)
        try:
            core = ExecutorCore(plan, ExecutorConfig(acceptance_radius_m=0.15,
                                                     final_acceptance_radius_m=0.15,
                                                     thresholds=FlightThresholds(
                                                         stale_after_s=0.5)))
            snaps = []
            async with asyncio.timeout(20.0):
                state = await run_executor(vehicle, core, on_snapshot=snaps.append)
            assert snaps and snaps[-1].waypoint_count == 3
            return state
        finally:
            await vehicle.close()

    assert asyncio.run(main()) is ExecutorState.COMPLETED


def test_sim_vehicle_streams_readings_and_lands() -> None:
    async def main() -> None:
        v = SimVehicle(config=SimConfig(start_m=(0.5, 0.0, 0.8)), seed=0, time_scale=5.0)
        await v.connect(timeout_s=2.0)
        try:
            got = []
            async with asyncio.timeout(5.0):
                async for r in v.readings():
                    got.append(r)
                    if len(got) == 10:
                        break
            loop = asyncio.get_running_loop()
            assert all(loop.time() - r.t_s < 1.0 for r in got)
            assert len({r.t_s for r in got}) == 10
            await v.land(timeout_s=10.0)
            assert v.phase().value == "landed"
        finally:
            await v.close()

    asyncio.run(main())


def test_sim_vehicle_in_simulated_mode_advances_only_when_told() -> None:
    async def main() -> None:
        v = SimVehicle(config=SimConfig(start_m=(0.5, 0.0, 0.8)), seed=0, realtime=False)
        await v.connect(timeout_s=1.0)
        t0 = v.clock()
        await v.advance(2.0)
        assert v.clock() == pytest.approx(t0 + 2.0)
        r = v.latest()
        assert r is not None and r.t_s == pytest.approx(v.clock(), abs=0.1)
        await v.close()

    asyncio.run(main())


def test_sim_vehicle_satisfies_the_vehicle_protocol_structurally() -> None:
    from hal.vehicle import Vehicle

    def accepts(v: Vehicle) -> Vehicle:
        return v

    v = SimVehicle()
    assert accepts(v) is v
    _ = replace  # keep the import used for readers extending these tests


def test_resume_at_restarts_mid_plan_with_the_plans_stack() -> None:
    plan = _lab_plan("two-contact-points.txt")
    core = ExecutorCore(plan, ExecutorConfig(acceptance_radius_m=1e-6,
                                             final_acceptance_radius_m=1e-6, **LAB_RULE))
    core.resume_at(400)
    assert core.stack == plan.contact_stacks[400] and len(core.stack) == 2
    t = 0.0
    for i in range(400, len(plan.waypoints_m)):
        t += 0.05
        core.update(_perfect_reading(plan, i, t), t)
    assert core.state is ExecutorState.COMPLETED
    assert core.stack == plan.contact_stacks[-1] and core.pushes == 1
