"""`missiond plan MISSION.yaml [--planner raycast|contact] [--seed N] -o PLAN.csv`."""

from __future__ import annotations

import argparse
import os
import sys


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("plan", help="plan a mission offline and write the 6-D plan (CSV + JSON)")
    p.add_argument("mission", help="mission YAML")
    p.add_argument("--planner", choices=("raycast", "contact"), help="override planner.kind")
    p.add_argument("--seed", type=int, help="override planner.seed")
    p.add_argument("--samples", type=int, help="override planner.samples")
    p.add_argument("--relaxation", choices=("paper", "taut"), help="contact relaxation rule")
    p.add_argument("-o", "--output", help="PLAN.csv to write (PLAN.json is written beside it)")
    p.add_argument("--legacy", help="also write the lab's legacy 6-column waypoint file")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import json
    import time

    from missiond.limits import check_planner_setting
    from missiond.mission import load_mission, plan_mission
    from planners.errors import InputError
    from planners.plan import plan_metadata, plan_to_csv, plan_to_json, to_legacy

    if args.seed is not None and args.seed < 0:
        raise InputError(f"--seed: must be >= 0, got {args.seed}")
    if args.samples is not None and args.samples < 10:
        raise InputError(f"--samples: must be >= 10, got {args.samples}")
    # a flag is as much work as the mission's planner setting of that name: the same limit
    for name, value in (("seed", args.seed), ("samples", args.samples)):
        if value is not None:
            check_planner_setting(name, value, f"--{name}")
    t0 = time.perf_counter()
    mission = load_mission(args.mission)
    # one set of overrides for the planning and for the metadata's problem, so they cannot drift
    overrides = {"planner": args.planner, "seed": args.seed, "samples": args.samples,
                 "relaxation": args.relaxation}
    result = plan_mission(mission, **overrides)
    problem = mission.problem(**overrides)
    wall = time.perf_counter() - t0
    if not result.ok or result.plan is None:
        raise InputError(f"{args.mission}: planning failed: {result.status.value}: {result.detail}")
    meta = plan_metadata(result, problem, extra={"mission": os.path.abspath(args.mission)})
    if args.output:
        base, _ = os.path.splitext(args.output)
        _write(args.output, plan_to_csv(result.plan))
        _write(base + ".json", plan_to_json(meta))
    if args.legacy:
        _write(args.legacy, to_legacy(result.plan))
    plan = result.plan
    summary = {
        "mission": mission.name,
        "planner": problem.settings.kind,
        "seed": problem.settings.seed,
        "status": result.status.value,
        "waypoints": int(len(plan.waypoints_m)),
        "goals": len(plan.goal_indices),
        "path_length_m": meta["path_length_m"],
        "max_tether_length_m": meta["max_tether_length_m"],
        "max_contact_depth": plan.max_contact_depth(),
        "contacts_formed": plan.contacts_formed,
        "contacts_relaxed": plan.contacts_relaxed,
        "planning_s": round(result.timings_s.get("total_s", 0.0), 4),
        "wall_s": round(wall, 3),
        "output": args.output,
    }
    if args.json:
        print(json.dumps(summary))
    else:
        print(
            f"{mission.name}: {summary['status']} with {summary['planner']} "
            f"(seed {summary['seed']}): {summary['waypoints']} waypoints through "
            f"{summary['goals']} goals, path {summary['path_length_m']:.2f} m, tether up to "
            f"{summary['max_tether_length_m']:.2f} m, contacts formed {plan.contacts_formed} / "
            f"relaxed {plan.contacts_relaxed} (max depth {plan.max_contact_depth()}), "
            f"planned in {summary['planning_s']:.3f} s"
            + (f" -> {args.output}" if args.output else "")
        )
    return 0


def _write(path: str, text: str) -> None:
    """Write atomically so a half-written plan is never left behind."""
    from missiond.safefile import write_atomically

    def write(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)

    write_atomically(path, write)
    sys.stdout.flush()
