"""`missiond fly`: plan a mission (or read a plan) and fly it in the simulated world on the
simulated clock, faster than real time; print a summary and optionally write the run log."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "fly",
        help="fly a mission or plan in the simulated world",
        description="Plan MISSION.yaml (or read --plan PLAN: plan JSON, 6-D CSV or the lab's "
        "legacy waypoint files, auto-detected) and fly it in the simulated world faster than "
        "real time. Prints completed, duration, mean / max cross-track error (true position "
        "against the planned path) and the error per contact count.",
    )
    p.add_argument("mission", nargs="?", metavar="MISSION.yaml",
                   help="mission file (default: the bundled studio relaxation mission)")
    p.add_argument("--plan", metavar="PLAN", help="fly this plan file instead of planning")
    p.add_argument("--map", metavar="MAP", help="map for --plan (default: the mission's, else "
                   "the bundled studio)")
    p.add_argument("--planner", choices=("raycast", "contact"), help="override the planner")
    p.add_argument("--seed", type=int, default=0, help="planner and world seed (default 0)")
    p.add_argument("--log", metavar="RUN.csv", help="write the run log here")
    p.add_argument("--rate-hz", type=float, default=20.0, help="control rate (>= 10, default 20)")
    p.add_argument("--sag-compensation", action=argparse.BooleanOptionalAction, default=True,
                   help="estimate the position through the tether's catenary (default on; "
                   "--no-sag-compensation flies the straight-tether formulas of the paper)")
    p.add_argument("--contact-tracking", action=argparse.BooleanOptionalAction, default=True,
                   help="estimate the contacts from sensing and the map's edges (default on; "
                   "--no-contact-tracking pushes and pops them at the plan's waypoints)")
    p.add_argument("--executor", choices=("missiond", "lab"), default="missiond",
                   help="missiond's executor (default) or the lab's, as it flew the paper's "
                   "trials (docs/lab-executor.md; ignores the options below but --rate-hz)")
    p.add_argument("--setpoint", choices=("path", "waypoint"), default="path",
                   help="steer at a point on the path ahead (default) or at the waypoint")
    p.add_argument("--vehicle", metavar="PARAMS.yaml",
                   help="fly the simulated vehicle of a calibration (missiond calibrate; e.g. "
                   "configs/sim-fotokite.yaml): its vehicle section, at the world's 10 Hz "
                   "sensing")
    p.add_argument("--reel-length", type=float, metavar="M",
                   help="the simulated reel's capacity (default: the mission's "
                   "tether.max_length)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from missiond.executor.config import executor_config, plan_fit_problem
    from missiond.executor.runlog import parse_plan_text, simulate_plan, summarize, to_json
    from missiond.limits import MAX_RATE_HZ, check_planner_setting
    from missiond.mission import (
        default_mission_path,
        load_map,
        load_mission,
        plan_mission,
        read_text_file,
    )
    from planners.errors import InputError
    from planners.plan_check import plan_problem

    if not args.rate_hz >= 10.0:
        raise InputError(f"--rate-hz: {args.rate_hz}: the control rate must be at least 10 Hz")
    if args.rate_hz > MAX_RATE_HZ:
        raise InputError(f"--rate-hz: {args.rate_hz}: the control rate must be at most "
                         f"{MAX_RATE_HZ:g} Hz (steps per simulated second)")
    if args.seed < 0:
        raise InputError(f"--seed: must be >= 0, got {args.seed}")
    check_planner_setting("seed", args.seed, "--seed")
    if args.reel_length is not None and not args.reel_length > 0:
        raise InputError(f"--reel-length: {args.reel_length}: expected a length > 0 m")
    mission = None
    if args.mission or not args.plan:
        mission = load_mission(args.mission or default_mission_path())
    # the vehicle: the mission's, else the bundled studio mission's (the lab's plans are its)
    vehicle_mission = mission or load_mission(default_mission_path())
    mission_max = vehicle_mission.max_tether_length_m
    reel = args.reel_length if args.reel_length is not None else mission_max
    acceptance = mission.acceptance_radius_m if mission is not None else 0.4
    if args.plan:
        path = Path(args.plan)
        plan = parse_plan_text(read_text_file(str(path), "plan"), source=str(path))
        if args.map:
            grid = load_map(args.map)
        elif mission is not None:
            grid = mission.obstacles
        else:
            from missiond.mission import data_dir

            grid = load_map(str(data_dir() / "studio-map.yaml"))
        why = plan_problem(plan, grid, vehicle_radius_m=vehicle_mission.vehicle_radius_m,
                           max_tether_length_m=mission_max)
        if why is not None:
            raise InputError(f"missiond fly: {path}: refused before take-off: {why}")
        planned_by = str(path)
    else:
        assert mission is not None
        result = plan_mission(mission, planner=args.planner, seed=args.seed)
        if not result.ok or result.plan is None:
            print(f"missiond fly: planning failed: {result.status.value}: {result.detail}")
            return 1
        plan = result.plan
        grid = mission.obstacles
        planned_by = f"{mission.name} ({args.planner or mission.planner.kind} planner)"
    # the lab's executor ignores missiond's own options
    own: dict[str, Any] = {} if args.executor == "lab" else {
        "sag_compensation": args.sag_compensation, "contact_tracking": args.contact_tracking,
        "setpoint_mode": args.setpoint}
    cfg = executor_config(args.executor, control_rate_hz=args.rate_hz,
                          acceptance_radius_m=acceptance, final_acceptance_radius_m=acceptance,
                          **own)
    why = plan_fit_problem(plan, mission_max, reel, cfg)
    if why is not None:
        raise InputError(f"missiond fly: refused before take-off: {why}")
    sim = None
    if args.vehicle:
        from hal.sim.world import SimConfig
        from missiond.calibration import load_params, sim_config

        vpath = Path(args.vehicle)
        sim = sim_config(load_params(read_text_file(str(vpath), "vehicle parameters"),
                                     source=str(vpath),
                                     sections=("vehicle",)), SimConfig())
    flight = simulate_plan(plan, grid, seed=args.seed, executor=cfg, reel_length_m=reel,
                           vehicle_radius_m=vehicle_mission.vehicle_radius_m, sim=sim)
    summary = summarize(flight)
    summary["plan"] = planned_by
    summary["seed"] = args.seed
    if args.log:
        from missiond.executor.runlog import run_log_csv

        try:
            Path(args.log).write_text(run_log_csv(flight))
        except OSError as exc:
            raise InputError(f"{args.log}: cannot write run log: {exc.strerror}") from None
    if args.json:
        print(to_json(summary))
        return 0 if summary["completed"] else 1
    print(f"plan:          {planned_by}, {summary['waypoints']} waypoints, "
          f"{plan.contacts_formed} contacts planned, {plan.contacts_relaxed} relaxed")
    print(f"completed:     {'yes' if summary['completed'] else 'NO'} in "
          f"{summary['duration_s']:.1f} s simulated (seed {args.seed})")
    print(f"cross-track:   mean {summary['mean_cross_track_m']:.3f} m, "
          f"max {summary['max_cross_track_m']:.3f} m (true position vs planned path)")
    for depth, err in summary["cross_track_by_contacts_m"].items():
        print(f"  {depth} contact{'s' if depth != 1 else ''}:    mean {err:.3f} m")
    if summary["collision"]:
        print(f"COLLISION:     {summary['collision']}")
    print(f"physics:       {summary['collisions']} collisions, tether penetration "
          f"{summary['max_tether_penetration_m'] * 1000:.1f} mm max, reel end stop reached "
          f"{summary['reel_end_stop_hits']} times (reel {reel:.2f} m)")
    print(f"contacts:      executor pushed {summary['contacts_formed']}, popped "
          f"{summary['contacts_relaxed']}; physical tether wrapped "
          f"{summary['tether_wraps_formed']},"
          f" released {summary['tether_wraps_released']}")
    for e in summary["events"]:
        if e["kind"] in ("push", "pop", "hold", "resume", "timeout"):
            print(f"  t={e['t_s']:7.2f} s  {e['kind']:<7} {e['detail']}")
    if args.log:
        print(f"run log:       {args.log}")
    return 0 if summary["completed"] else 1

