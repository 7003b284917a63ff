"""`missiond plot plan|run|reach|robot ... -o OUT.png|.svg`: pictures of plans, flights,
reach, a flight beside a ground robot."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("plot", help="draw a plan, a flight's run log or reachability slices "
                       "(PNG, SVG or PDF by the output suffix)")
    kinds = p.add_subparsers(dest="kind", metavar="KIND", required=True)

    pp = kinds.add_parser("plan", help="3-D and top view of a plan on its mission's map")
    pp.add_argument("plan", help="PLAN.json, PLAN.csv (its .json beside it is preferred) or "
                    "a lab legacy waypoint file")
    pp.add_argument("--mission", required=True, help="the mission YAML the plan is for")
    pp.add_argument("--at", help="waypoint indices (0-based, comma separated) whose tether "
                    "chain is drawn (default: around each contact change and the last)")
    _figure_output(pp, title=True)

    pr = kinds.add_parser("run", help="planned vs flown path and cross-track error over time")
    pr.add_argument("run_log", metavar="RUN.csv", help="run log from 'missiond fly --log'")
    pr.add_argument("--plan", help="the plan that was flown (JSON, CSV or legacy)")
    pr.add_argument("--mission", help="mission YAML: draws its map; without --plan, plans it "
                    "(deterministic for the mission's seed)")
    _figure_output(pr, title=True)

    pz = kinds.add_parser("reach", help="reachability slices, straight vs kinked tether")
    pz.add_argument("mission", help="mission YAML")
    pz.add_argument("--heights", default="0.5,1.5",
                    help="slice heights in metres, comma separated (default 0.5,1.5)")
    _figure_output(pz, title=False)

    pg = kinds.add_parser("robot", help="a flight beside a ground robot: reel and UAV paths, "
                          "contacts, viewpoints (the flight.json of 'missiond demo robot')")
    pg.add_argument("flight", metavar="FLIGHT.json", help="flight.json from 'missiond demo robot'")
    _figure_output(pg, title=True)


def _figure_output(kind: argparse.ArgumentParser, *, title: bool) -> None:
    """The options every kind of plot ends with: its title (where it has one), the file."""
    if title:
        kind.add_argument("--title", help="figure title")
    kind.add_argument("-o", "--output", required=True, help="OUT.png | OUT.svg | OUT.pdf")
    kind.set_defaults(func=run)


def _numbers(text: str, what: str) -> list[float]:
    from planners.errors import InputError

    try:
        vals = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise InputError(f"{what}: expected comma-separated numbers, got '{text}'") from None
    if not vals:
        raise InputError(f"{what}: expected at least one number, got '{text}'")
    return vals


def _indices(text: str, what: str) -> list[int]:
    from planners.errors import InputError

    vals = _numbers(text, what)
    if any(v != int(v) for v in vals):
        raise InputError(f"{what}: expected whole waypoint indices, got '{text}'")
    return [int(v) for v in vals]


def run(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")  # headless whatever the environment says

    from missiond.mission import load_mission, plan_mission
    from missiond.ui import plots
    from planners.errors import InputError

    plots.check_output(args.output)  # fail before any planning work
    if args.kind == "plan":
        mission = load_mission(args.mission)
        plan = plots.load_plan_file(args.plan, mission.tether_origin_m)
        at = _indices(args.at, "--at") if args.at else None
        fig = plots.plan_figure(mission, plan, at=at, title=args.title)
    elif args.kind == "run":
        try:
            with open(args.run_log, encoding="utf-8") as fh:
                text = fh.read()
        except OSError as exc:
            raise InputError(f"{args.run_log}: cannot read run log ({exc.strerror})") from None
        log = plots.parse_run_log(text, source=args.run_log)
        flown_in = load_mission(args.mission) if args.mission else None
        plan = None
        if args.plan:
            plan = plots.load_plan_file(
                args.plan, flown_in.tether_origin_m if flown_in is not None else None)
        elif flown_in is not None:
            result = plan_mission(flown_in)
            if not result.ok or result.plan is None:
                raise InputError(f"{args.mission}: planning failed: {result.status.value}: "
                                 f"{result.detail}")
            plan = result.plan
        fig = plots.run_figure(log, plan=plan, mission=flown_in, title=args.title)
    elif args.kind == "robot":
        import json

        try:
            with open(args.flight, encoding="utf-8") as fh:
                flight = json.load(fh)
        except (OSError, ValueError) as exc:
            raise InputError(f"{args.flight}: cannot read the flight ({exc})") from None
        if not isinstance(flight, dict) or "bounds" not in flight:
            raise InputError(f"{args.flight}: not a flight.json of 'missiond demo robot'")
        from missiond.ui.robot_plot import ground_robot_figure

        fig = ground_robot_figure(flight, title=args.title)
    else:
        mission = load_mission(args.mission)
        heights = _numbers(args.heights, "--heights")
        fig = plots.reach_figure(mission, heights)
    out = plots.save(fig, args.output)
    print(out)
    return 0
