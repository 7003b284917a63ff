"""`missiond dashboard [--id ID] [--connect ENDPOINT]`: the operator's terminal view of one
daemon, or (no ``--id``) of every daemon reachable at the endpoint."""

from __future__ import annotations

import argparse

from missiond.wire.defaults import DEFAULT_ENDPOINT, DEFAULT_GROUND_TOKEN


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "dashboard",
        help="live terminal view of running daemons over Zenoh (keys: p pause, r resume, "
        "l land, Tab next daemon, q quit)",
    )
    p.add_argument("--id", default=None,
                   help="vehicle id of the daemon (default: every daemon found by its "
                   "missiond/<id>/alive token, e.g. a fleet behind a router; Tab shows the next)")
    p.add_argument(
        "--connect", action="append", metavar="ENDPOINT",
        help="Zenoh endpoint of the daemon or of a fleet's router, repeatable "
        f"(default: {DEFAULT_ENDPOINT})",
    )
    p.add_argument(
        "--ground-token", default=None, metavar="KEY",
        help="the ground robot's liveliness key, '{id}' is the vehicle id "
        f"(default: {DEFAULT_GROUND_TOKEN}; '' to not watch it)",
    )
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="quit after S seconds (for demos and tests)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import asyncio
    import sys

    from missiond.ui.dashboard import run_dashboard
    from planners.errors import InputError

    if not sys.stdout.isatty():
        raise InputError("dashboard: stdout is not a terminal; run it in a terminal (or tmux), "
                         "or use 'missiond cmd status' for a one-shot view")
    if args.duration is not None and args.duration <= 0:
        raise InputError(f"--duration: must be > 0, got {args.duration}")
    connect = args.connect or [DEFAULT_ENDPOINT]
    return asyncio.run(
        run_dashboard(args.id, connect, ground_key=args.ground_token, duration_s=args.duration)
    )
