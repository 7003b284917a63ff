"""`missiond cmd VERB [ARGS]`: a Zenoh client for a running daemon.

    missiond cmd status
    missiond cmd load missions/studio.yaml        # a local file is sent as an absolute path
    missiond cmd plan | start | pause | resume | abort | land
    missiond cmd land emergency=true              # at once, even with the tether wrapped
    missiond cmd goto 1.0 2.5 1.2                 # or: goto '{"target": [1, 2.5, 1.2]}'
    missiond cmd view 0.7 2.6 0.8 standoff_m=2    # or: view robot; view ... max_contacts=0
    missiond cmd telemetry --count 20             # print telemetry samples
    missiond cmd events                           # follow transitions and warnings

The reply JSON goes to stdout; exit status 0 for ``ok: true``, 1 for ``ok: false``,
3 when the daemon does not answer in time.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Any

from missiond.wire.defaults import DEFAULT_ENDPOINT, DEFAULT_VEHICLE_ID
from planners.errors import InputError

STREAMS = ("telemetry", "events")


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "cmd",
        help="send a command to a running daemon over Zenoh",
        description="Send VERB to missiond/<id>/cmd/VERB and print the JSON reply; "
        "'telemetry' and 'events' print samples instead.",
    )
    p.add_argument("verb", metavar="VERB",
                   help="status, load, map, plan, start, pause, resume, abort, land, goto, "
                   "view, override, telemetry, events")
    p.add_argument("args", nargs="*", metavar="ARGS",
                   help="a JSON object, key=value pairs, 'load PATH', 'map PATH' or "
                   "'goto X Y Z', 'view X Y Z|robot [key=value ...]'")
    p.add_argument("--id", dest="vehicle_id", default=DEFAULT_VEHICLE_ID,
                   help=f"vehicle id (default {DEFAULT_VEHICLE_ID})")
    p.add_argument("--connect", action="append", metavar="ENDPOINT",
                   help=f"daemon endpoint, or a fleet's router: --id picks the daemon "
                   f"(default {DEFAULT_ENDPOINT})")
    p.add_argument("--timeout", type=float, default=10.0, metavar="S",
                   help="reply deadline in seconds (default 10)")
    p.add_argument("--raw", action="store_true", help="send ARGS verbatim as the payload")
    p.add_argument("--count", type=int, default=0,
                   help="telemetry/events: stop after N samples (default: follow)")
    p.add_argument("--compact", action="store_true", help="one-line JSON")
    p.set_defaults(func=run)


def build_payload(verb: str, args: list[str]) -> dict[str, Any] | None:
    """ARGS on the command line -> the JSON object sent (None: no payload)."""
    if not args:
        return None
    if len(args) == 1 and args[0].lstrip().startswith("{"):
        try:
            value = json.loads(args[0])
        except json.JSONDecodeError as exc:
            raise InputError(f"cmd {verb}: ARGS is not valid JSON: {exc}") from None
        if not isinstance(value, dict):
            raise InputError(f"cmd {verb}: ARGS must be a JSON object")
        return value
    if verb in ("load", "map") and len(args) == 1 and "=" not in args[0]:
        # a file that exists here is sent as an absolute path (the daemon's working directory
        # is not ours); anything else goes as typed, for the daemon's missions_dir
        path = args[0]
        return {"path": os.path.abspath(path) if os.path.isfile(path) else path}
    if verb == "goto" and len(args) == 3:
        try:
            return {"target": [float(a) for a in args]}
        except ValueError:
            raise InputError(f"cmd goto: X Y Z must be numbers, got {' '.join(args)}") from None
    out: dict[str, Any] = {}
    if verb == "view":
        args, out["target"] = _view_target(args)
    for a in args:
        if "=" not in a:
            raise InputError(f"cmd {verb}: argument '{a}': expected key=value or a JSON object")
        k, v = a.split("=", 1)
        try:
            out[k] = json.loads(v)
        except json.JSONDecodeError:
            out[k] = v
    return out


def _view_target(args: list[str]) -> tuple[list[str], Any]:
    """``view``'s leading target: ``robot`` or X Y Z; the rest are key=value pairs."""
    if args[0] == "robot":
        return args[1:], "robot"
    try:
        return args[3:], [float(a) for a in args[:3]] if len(args) >= 3 else []
    except ValueError:
        raise InputError(f"cmd view: expected 'robot' or X Y Z numbers first, got "
                         f"{' '.join(args[:3])}") from None


def run(args: argparse.Namespace) -> int:
    from missiond.wire.client import Client

    connect = args.connect or [DEFAULT_ENDPOINT]
    indent = None if args.compact else 2
    with Client(args.vehicle_id, connect=connect) as client:
        if args.verb in STREAMS:
            return _follow(client, args.verb, args.count, args.timeout)
        timeout_s = args.timeout
        if args.raw:
            payload: str | None = " ".join(args.args) if args.args else None
        else:
            body = build_payload(args.verb, args.args)
            payload = json.dumps(body) if body is not None else None
            wait = (body or {}).get("wait_s")
            if isinstance(wait, int | float) and not isinstance(wait, bool):
                timeout_s = max(timeout_s, float(wait) + 5.0)  # the reply waits for the planner
        try:
            reply = client.raw(args.verb, payload, timeout_s=timeout_s)
        except TimeoutError as exc:
            print(f"missiond cmd: {exc}", file=sys.stderr)
            return 3
    print(json.dumps(reply, indent=indent))
    return 0 if reply.get("ok") else 1


def _follow(client: Any, stream: str, count: int, timeout_s: float) -> int:
    import queue

    from missiond.wire.contract import events_key, telemetry_key

    key = telemetry_key(client.vid) if stream == "telemetry" else events_key(client.vid)
    q: queue.Queue[dict[str, Any]] = queue.Queue()
    client.subscribe(key, q.put)
    n = 0
    try:
        while count <= 0 or n < count:
            try:
                sample = q.get(timeout=timeout_s if stream == "telemetry" else None)
            except queue.Empty:
                print(f"missiond cmd: no {stream} on {key} within {timeout_s:g} s",
                      file=sys.stderr)
                return 3
            print(json.dumps(sample), flush=True)
            n += 1
    except KeyboardInterrupt:
        pass
    return 0
