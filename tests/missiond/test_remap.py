"""A new map at run time, without the daemon: the state machine's answers to ``MapReplaced``,
the checks behind the verdict (contacts on surfaces, the tether now, what remains of a plan),
reading a ``map`` command's map, and the simulated world taking a new map."""

from __future__ import annotations

import base64
import io
from dataclasses import replace

import numpy as np
import pytest

from hal.sim.world import SimConfig, SimWorld
from missiond.daemon import events as evt
from missiond.daemon import statemachine as sm
from missiond.daemon.events import MapVerdict, MissionState, Phase, PlanPurpose
from missiond.daemon.planning import remaining_goals
from missiond.daemon.remap import FlightNow, decode_b64, map_verdict, read_map, reel_problem
from missiond.mission import load_mission_text, map_digest, save_npz_map
from planners.errors import InputError
from planners.grid import Box, grid_from_boxes
from planners.inflation import uav_space
from planners.plan import Plan
from planners.tether_checks import contact_surface_problem

PLANNED = MissionState(Phase.PLANNED, has_mission=True, has_plan=True)
EXECUTING = replace(PLANNED, phase=Phase.EXECUTING)
PAUSED = replace(PLANNED, phase=Phase.PAUSED)
RETURNING = replace(PLANNED, phase=Phase.RETURNING)
REPLAN = evt.MapReplaced(MapVerdict.REPLAN, "waypoint 4 -> waypoint 5: crosses", "map update")
CLEAR = evt.MapReplaced(MapVerdict.CLEAR, "the plan clears it", "map update")
HOLD = evt.MapReplaced(MapVerdict.HOLD, "contact 1 lies on no obstacle", "map update")


def kinds(effects: tuple[evt.Effect, ...]) -> list[type]:
    return [type(e) for e in effects]


def test_on_the_ground_a_map_that_breaks_the_plan_drops_it_one_that_clears_it_keeps_it() -> None:
    st, eff = sm.step(PLANNED, REPLAN)
    assert st.phase is Phase.LOADED and not st.has_plan and "plan again" in st.reason
    st, eff = sm.step(PLANNED, CLEAR)
    assert st == PLANNED and kinds(eff) == [evt.Info]
    st, eff = sm.step(replace(PLANNED, phase=Phase.LANDED), REPLAN)
    assert st.phase is Phase.LANDED and not st.has_plan and kinds(eff) == [evt.Warn]
    planning = replace(PLANNED, phase=Phase.LOADED, has_plan=False, planning=PlanPurpose.MISSION)
    st, eff = sm.step(planning, CLEAR)
    assert st == planning and kinds(eff) == [evt.CancelPlanning, evt.StartPlanning, evt.Info]


def test_in_flight_a_broken_plan_holds_replans_and_flies_on() -> None:
    st, eff = sm.step(EXECUTING, REPLAN)
    assert st.phase is Phase.PAUSED and st.planning is PlanPurpose.REPLAN and st.replan_follows
    assert kinds(eff) == [evt.Announce, evt.Hold, evt.StartPlanning]
    assert "replanning the goals ahead from here" in st.reason
    r = sm.step(st, evt.ResumeRequested())[1]
    assert kinds(r) == [evt.Reject] and "replanning after a map update" in r[0].reason  # type: ignore[union-attr]
    st, eff = sm.step(st, evt.PlanSucceeded(PlanPurpose.REPLAN, "9 waypoints in 0.1 s"))
    assert st.phase is Phase.EXECUTING and st.planning is None and not st.replan_follows
    assert kinds(eff) == [evt.Announce, evt.InstallPlan, evt.Replanned, evt.FollowPlan]
    replanned = eff[2]
    assert isinstance(replanned, evt.Replanned) and replanned.cause == "map"


def test_paused_by_the_operator_the_replan_is_installed_and_held() -> None:
    st, eff = sm.step(PAUSED, REPLAN)
    assert st.phase is Phase.PAUSED and not st.replan_follows
    assert kinds(eff) == [evt.Hold, evt.StartPlanning, evt.Info]
    st, eff = sm.step(st, evt.PlanSucceeded(PlanPurpose.REPLAN))
    assert st.phase is Phase.PAUSED and "resume flies it" in st.reason
    assert sm.step(st, evt.ResumeRequested())[0].phase is Phase.EXECUTING


def test_no_replan_found_holds_with_the_reason_and_blocks_resume_until_a_clear_map() -> None:
    st, _ = sm.step(EXECUTING, REPLAN)
    st, eff = sm.step(st, evt.PlanFailed(PlanPurpose.REPLAN, "UNREACHABLE: goal 1 hidden"))
    assert st.phase is Phase.PAUSED and kinds(eff) == [evt.Warn]
    assert st.reason == ("replanning after the map update failed, holding: UNREACHABLE: goal 1 "
                         "hidden")
    r = sm.step(st, evt.ResumeRequested())[1]
    assert kinds(r) == [evt.Reject] and "none was found (UNREACHABLE" in r[0].reason  # type: ignore[union-attr]
    goto, eff = sm.step(st, evt.GotoRequested((1.0, 1.0, 1.0)))
    assert goto.planning is PlanPurpose.GOTO and goto.planning_target == (1.0, 1.0, 1.0)
    st, _ = sm.step(st, CLEAR)
    assert st.plan_blocked == "" and sm.step(st, evt.ResumeRequested())[0].phase is Phase.EXECUTING


def test_a_tether_the_map_disagrees_with_holds_and_reports() -> None:
    st, eff = sm.step(EXECUTING, HOLD)
    assert st.phase is Phase.PAUSED and kinds(eff) == [evt.Announce, evt.Hold, evt.Warn]
    assert "contact 1 lies on no obstacle; holding" in st.reason
    assert "cannot resume: contact 1" in sm.step(st, evt.ResumeRequested())[1][0].reason  # type: ignore[union-attr]
    goto = replace(PAUSED, planning=PlanPurpose.GOTO, planning_target=(1.0, 2.0, 1.0))
    st, eff = sm.step(goto, HOLD)
    assert st.planning is None and kinds(eff) == [evt.CancelPlanning, evt.Hold, evt.Warn]


def test_a_goto_being_planned_is_planned_again_on_the_new_map() -> None:
    goto = replace(PAUSED, planning=PlanPurpose.GOTO, planning_target=(1.0, 2.0, 1.0))
    st, eff = sm.step(goto, REPLAN)
    assert st == goto
    assert eff[1] == evt.StartPlanning(PlanPurpose.GOTO, (1.0, 2.0, 1.0))


def test_while_returning_the_return_goes_on_with_a_warning() -> None:
    st, eff = sm.step(RETURNING, REPLAN)
    assert st.phase is Phase.RETURNING and kinds(eff) == [evt.Warn]
    assert "the action under way goes on" in eff[0].text  # type: ignore[union-attr]


# ---------------------------------------------------------------- the checks

STUDIO_BOX = Box((1.32, 1.32, 0.0), (1.65, 1.65, 2.97))


def studio(*boxes: Box, res: tuple[float, float, float] = (0.33, 0.33, 0.297)):  # noqa: ANN201
    return grid_from_boxes(bounds_min_m=(0, 0, 0), bounds_max_m=(3.3, 3.3, 2.97),
                           resolution_m=res, boxes=list(boxes), name="studio")


def test_a_contact_lies_on_an_obstacle_surface_or_the_map_says_why_not() -> None:
    edge = (1.32, 1.65, 0.924)  # the lab's contact on the shaft's edge
    assert contact_surface_problem(studio(STUDIO_BOX), [edge]) is None
    fine = studio(STUDIO_BOX, res=(0.05, 0.05, 0.05))  # another lattice: still on it
    assert contact_surface_problem(fine, [(1.33, 1.64, 0.924)]) is None
    why = contact_surface_problem(studio(), [edge])
    assert why is not None and why.startswith("contact 1 (1.32, 1.65, 0.92) m of the tether "
                                              "lies on no obstacle of map 'studio'")
    block = studio(Box((0.66, 0.66, 0.0), (2.64, 2.64, 2.97)))
    why = contact_surface_problem(block, [edge])
    assert why is not None and "inside an obstacle" in why
    # an obstacle against the map's bound: its face there is a surface (outside is free)
    wall = studio(Box((0.0, 1.32, 0.0), (0.33, 1.65, 2.97)))
    assert contact_surface_problem(wall, [(0.0, 1.32, 1.0)]) is None


ROOM_MISSION = """
name: room
map: {map}
tether: {{origin: [0.05, 0.05, 0.05], max_length: 8.0}}
start: [2.4, 0.6, 1.2]
goals: [[2.4, 2.7, 1.2]]
"""


def line_plan(n: int = 8) -> Plan:
    ys = np.linspace(0.6, 2.7, n)
    w = np.stack([np.full(n, 2.4), ys, np.full(n, 1.2)], axis=1)
    reel = ((0.05, 0.05, 0.05),)
    return Plan(waypoints_m=w, contact_stacks=(reel,) * n, goal_indices=(n - 1,))


def test_the_verdict_checks_what_remains_of_the_plan_and_names_its_waypoints(tmp_path) -> None:
    (tmp_path / "room.yaml").write_text(
        "resolution: [0.33, 0.33, 0.297]\nbounds: {min: [0, 0, 0], max: [3.3, 3.3, 2.97]}\n")
    m = load_mission_text(ROOM_MISSION.format(map="room.yaml"), str(tmp_path))
    wall = studio(Box((1.98, 1.65, 0.0), (3.3, 1.98, 2.97)))
    walled = replace(m, obstacles=wall, map_digest=map_digest(wall))
    plan = line_plan()
    reel = ((0.05, 0.05, 0.05),)
    ground = FlightNow(False, plan, PlanPurpose.MISSION, 0, None, ())
    assert map_verdict(ground, m, uav_space(m.obstacles, 0.1))[0] is MapVerdict.CLEAR
    verdict, why = map_verdict(ground, walled, uav_space(wall, 0.1))
    assert verdict is MapVerdict.REPLAN and why.startswith("the plan no longer clears it: ")
    flying = FlightNow(True, plan, PlanPurpose.MISSION, 3, (2.4, 1.2, 1.2), reel)
    verdict, why = map_verdict(flying, walled, uav_space(wall, 0.1))
    assert verdict is MapVerdict.REPLAN and why.startswith("the plan's waypoints 2-7 no longer")
    assert "waypoint 3 (2.40, 1.50, 1.20) m" in why or "waypoint 4" in why, why
    past = FlightNow(True, plan, PlanPurpose.MISSION, 7, (2.4, 2.5, 1.2), reel)
    assert map_verdict(past, walled, uav_space(wall, 0.1))[0] is MapVerdict.CLEAR
    inside = FlightNow(True, plan, PlanPurpose.MISSION, 5, (2.4, 1.8, 1.2), reel)
    verdict, why = map_verdict(inside, walled, uav_space(wall, 0.1))
    assert verdict is MapVerdict.HOLD and "position estimate (2.40, 1.80, 1.20) m lies in" in why
    behind = FlightNow(True, plan, PlanPurpose.MISSION, 7, (2.4, 2.5, 1.2), reel)
    tall = studio(Box((1.0, 1.0, 0.0), (1.32, 1.32, 2.97)))
    verdict, why = map_verdict(behind, replace(m, obstacles=tall), uav_space(tall, 0.1))
    assert verdict is MapVerdict.HOLD and "runs" in why and "through obstacles" in why
    assert reel_problem(m, wall) is None


def test_the_goals_ahead_are_the_plans_goal_waypoints_from_the_one_flown_to() -> None:
    w = np.asarray([[0, 0, 1], [1, 0, 1], [2, 0, 1], [3, 0, 1]], dtype=np.float64)
    plan = Plan(waypoints_m=w, contact_stacks=(((0.0, 0.0, 0.0),),) * 4, goal_indices=(1, 3))
    assert remaining_goals(plan, 0) == ((1.0, 0.0, 1.0), (3.0, 0.0, 1.0))
    assert remaining_goals(plan, 2) == ((3.0, 0.0, 1.0),)
    assert remaining_goals(plan, 4) == ((3.0, 0.0, 1.0),)
    assert remaining_goals(None, 0) == ()


def test_a_map_commands_map_is_read_bounded_and_refused_in_one_line(tmp_path) -> None:
    grid = studio(STUDIO_BOX)
    buf = io.BytesIO()
    np.savez_compressed(buf, **save_npz_map(grid))
    b64 = base64.b64encode(buf.getvalue()).decode()
    new = read_map("npz_b64", b64, str(tmp_path), [str(tmp_path)])
    assert new.digest == map_digest(grid) and new.source == "<map npz_b64>"
    assert np.array_equal(new.grid.occupied, grid.occupied)
    with pytest.raises(InputError, match="npz_b64: not base64"):
        decode_b64("not base64!")
    with pytest.raises(InputError, match="not an .npz map"):
        read_map("npz_b64", base64.b64encode(b"hello").decode(), str(tmp_path), [str(tmp_path)])
    (tmp_path / "map.txt").write_text("x")
    with pytest.raises(InputError, match="unknown map format '.txt'"):
        read_map("path", "map.txt", str(tmp_path), [str(tmp_path)])
    with pytest.raises(InputError, match="outside the allowed directories"):
        read_map("path", "/etc/hostname", str(tmp_path), [str(tmp_path)])
    with pytest.raises(InputError, match=r"<map yaml>:\d+: bounds"):
        read_map("yaml", "resolution: 0.1\n", str(tmp_path), [str(tmp_path)])


# ---------------------------------------------------------------- the simulated world


def test_the_simulated_world_takes_a_new_map_its_tether_and_body_with_it() -> None:
    cfg = SimConfig(tether_origin_m=(0.05, 0.05, 0.05), start_m=(1.0, 2.4, 1.0), sag=False)
    world = SimWorld(studio(STUDIO_BOX), config=cfg)
    assert world.tether.restore([(1.32, 1.65, 0.9)]) == 1
    world.replace_map(studio(STUDIO_BOX, Box((2.5, 2.5, 0.0), (3.0, 3.0, 1.0))))
    assert len(world.tether.wraps) == 1 and world.collision is None  # its edge is still there
    world.replace_map(studio())  # the shaft gone: the string goes straight
    assert world.tether.wraps == [] and world.collision is None
    world.replace_map(studio(Box((0.8, 2.2, 0.8), (1.2, 2.6, 1.2))))  # a box on the body
    assert world.collision is not None and "touches obstacle box 0" in world.collision


def test_the_journal_keeps_the_new_map_and_a_restart_flies_on_with_it(tmp_path) -> None:
    from missiond.daemon.journal import Journal, MissionRecord, Progress
    from missiond.daemon.restore import read_journal
    from missiond.mission import default_mission_path

    text = default_mission_path().read_text()
    journal = Journal(tmp_path / "state")
    journal.write_mission(MissionRecord("studio", "studio.yaml", text,
                                        str(default_mission_path().parent)))
    journal.write_progress(Progress(phase="loaded", has_mission=True))
    wall = studio(STUDIO_BOX, Box((1.98, 2.31, 0.0), (3.3, 2.64, 2.97)))
    journal.write_map(wall)
    restored = read_journal(journal)
    assert restored is not None and restored.mission.map_digest == map_digest(wall)
    assert np.array_equal(restored.mission.obstacles.occupied, wall.occupied)
    (tmp_path / "state" / "map.npz").write_bytes(b"torn")
    restored = read_journal(journal)
    assert restored is not None and restored.mission.map_digest != map_digest(wall)
    assert any("map.npz" in line and "not an .npz map" in line for line in journal.problems)
    journal.write_map(None)
    assert not (tmp_path / "state" / "map.npz").exists()


def test_missiond_cmd_map_sends_a_file_that_exists_here_as_an_absolute_path(tmp_path,
                                                                             monkeypatch) -> None:
    from missiond.commands.cmd import build_payload

    (tmp_path / "scan.bt").write_bytes(b"x")
    monkeypatch.chdir(tmp_path)
    assert build_payload("map", ["scan.bt"]) == {"path": str(tmp_path / "scan.bt")}
    assert build_payload("map", ["other.bt"]) == {"path": "other.bt"}


@pytest.mark.parametrize("seed", range(5))
def test_voxel_boxes_cover_exactly_the_occupied_voxels(seed) -> None:
    from planners.grid import voxel_boxes

    rng = np.random.default_rng(seed)
    occ = rng.random((9, 7, 6)) < [0.1, 0.5, 0.9][seed % 3]
    base = grid_from_boxes(bounds_min_m=(-1, 0, 0), bounds_max_m=(1.7, 1.4, 0.6),
                           resolution_m=(0.3, 0.2, 0.1), boxes=[])
    grid = base.with_occupied(occ)
    boxes = voxel_boxes(grid)
    assert boxes is not None
    again = grid_from_boxes(bounds_min_m=(-1, 0, 0), bounds_max_m=(1.7, 1.4, 0.6),
                            resolution_m=(0.3, 0.2, 0.1), boxes=list(boxes))
    assert np.array_equal(again.occupied, occ)
    assert voxel_boxes(grid, max_boxes=0) is None or not occ.any()


def test_a_voxel_only_map_is_solid_for_the_simulated_world() -> None:
    from planners.grid import voxel_boxes

    cfg = SimConfig(tether_origin_m=(0.05, 0.05, 0.05), start_m=(1.0, 2.4, 1.0), sag=False)
    world = SimWorld(studio(STUDIO_BOX), config=cfg)
    voxels = studio(Box((0.66, 2.31, 0.0), (1.32, 2.64, 2.97)))
    voxels = voxels.with_occupied(voxels.occupied.copy())  # boxes dropped: voxels only
    assert voxels.boxes == ()
    world.replace_map(voxels)
    assert world.collision is not None and "touches obstacle box 0" in world.collision
    (box,) = voxel_boxes(voxels) or ()  # one box: the voxels are a block
    np.testing.assert_allclose([box.min_m, box.max_m], [(0.66, 2.31, 0.0), (1.32, 2.64, 2.97)])


def test_voxel_boxes_of_a_big_map_cut_at_thread_slabs_still_cover_it_exactly() -> None:
    from planners.grid import voxel_boxes

    rng = np.random.default_rng(7)
    occ = np.zeros((128, 96, 96), dtype=bool)  # > 2**20 voxels: decomposed in two slabs
    for _ in range(40):
        lo = rng.integers(0, [120, 90, 90])
        hi = lo + rng.integers(1, 30, size=3)
        occ[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]] = True
    base = grid_from_boxes(bounds_min_m=(0, 0, 0), bounds_max_m=(6.4, 4.8, 4.8),
                           resolution_m=(0.05, 0.05, 0.05), boxes=[])
    boxes = voxel_boxes(base.with_occupied(occ))
    assert boxes is not None
    again = grid_from_boxes(bounds_min_m=(0, 0, 0), bounds_max_m=(6.4, 4.8, 4.8),
                            resolution_m=(0.05, 0.05, 0.05), boxes=list(boxes))
    assert np.array_equal(again.occupied, occ)


def test_a_world_built_on_a_voxel_only_map_is_solid_from_the_start() -> None:
    voxels = studio(Box((0.66, 2.31, 0.0), (1.32, 2.64, 2.97)))
    voxels = voxels.with_occupied(voxels.occupied.copy())  # boxes dropped: voxels only
    inside = SimConfig(tether_origin_m=(0.05, 0.05, 0.05), start_m=(1.0, 2.4, 1.0), sag=False)
    world = SimWorld(voxels, config=inside)
    world.step(0.05)
    assert world.collision is not None and "touches obstacle box" in world.collision
    clear = SimConfig(tether_origin_m=(0.05, 0.05, 0.05), start_m=(1.0, 1.5, 1.0), sag=False)
    world = SimWorld(voxels, config=clear)
    world.step(0.05)
    assert world.collision is None
