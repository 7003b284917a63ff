"""`missiond demo robot`: a tethered flight beside a ground robot, end to end, on this machine.

    missiond demo robot [--out DIR] [--time-scale X] [--short]

Starts the daemon (``missiond run``, its own state directory and a free port) flying the
real Fotokite driver against ``missiond simulate fotokite`` (the simulated world behind the
ground-station protocol; its mission's ``reel_path`` drives the reel 3 m and its robot puts
the reel on ``missiond/<id>/reel``), then plays a small scripted robot from this process
(``missiond.demo``): it plans and starts a mission, sends a ``map`` with a wall its sensors
found (the simulated world has it from the start), asks for a ``view`` of a point behind the
pillar, then ``view robot`` while the reel drives, and lands. Prints a summary, writes
``flight.json`` (what was recorded) and ``ground-robot.png`` (the plot) to ``--out``.
"""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "demo",
        help="run a self-contained demo (robot: the UAV beside a driving ground robot)",
        description="Run a demo end to end on this machine: the daemon, a simulated vehicle "
        "peer and a scripted ground robot over Zenoh on loopback.",
    )
    p.add_argument("which", choices=("robot",), help="robot: a flight beside a ground robot "
                   "that drives the reel, sends a map update and asks for views")
    p.add_argument("--out", metavar="DIR", default="missiond-demo",
                   help="where flight.json, ground-robot.png and the logs go "
                   "(default ./missiond-demo)")
    p.add_argument("--time-scale", type=float, default=3.0, metavar="X",
                   help="run the simulated world X times faster than real time (default 3)")
    p.add_argument("--short", action="store_true",
                   help="skip the view of the point behind the pillar (a shorter flight)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from missiond.demo import run_robot_demo
    from planners.errors import InputError

    if not 0.5 <= args.time_scale <= 10.0:
        raise InputError(f"--time-scale {args.time_scale}: expected 0.5 to 10")
    return run_robot_demo(args.out, time_scale=args.time_scale, short=args.short,
                          as_json=args.json)
