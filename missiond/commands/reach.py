"""`missiond reach MISSION.yaml [--json]`: straight vs contact reachability of the map."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("reach", help="reachable share of the free space, straight vs kinked tether")
    p.add_argument("mission", help="mission YAML")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import json

    from missiond.mission import load_mission
    from planners.reach import reachability

    mission = load_mission(args.mission)
    r = reachability(mission.problem())
    if args.json:
        print(json.dumps(r))
        return 0
    sf = r["straight_fraction"]
    cf = r["contact_fraction"]
    print(f"{mission.name}: {r['voxels']} voxels, {r['free_voxels']} free, "
          f"{r['uav_free_voxels']} UAV-free")
    print(f"  straight tether: {r['straight_reachable']} voxels ({sf:.1%})   paper: 60 %")
    if cf is not None:
        print(f"  kinked tether:   {r['contact_reachable']} voxels ({cf:.1%})   paper: 100 %")
    else:
        print("  kinked tether:   contact planner not built yet")
    return 0
