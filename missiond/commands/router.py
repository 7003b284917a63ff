"""`missiond router [--listen ENDPOINT]`: a Zenoh router for a fleet, when ``zenohd`` is not
installed.

Daemons run in client mode (``missiond run --id uav1 --mode client --connect ENDPOINT``) and
dial it; ``missiond cmd --id uav1`` and ``missiond dashboard`` connect to the same endpoint
and reach every daemon behind it. It routes and holds nothing else (no storage, no scouting)
and runs until SIGINT or SIGTERM.
"""

from __future__ import annotations

import argparse

from missiond.wire.defaults import DEFAULT_ENDPOINT
from planners.errors import InputError


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "router",
        help="run a Zenoh router that a fleet of client-mode daemons dials",
        description="Run a Zenoh router session (the zenoh package's own router; zenohd does "
        "the same) until SIGINT or SIGTERM.",
    )
    p.add_argument("--listen", action="append", metavar="ENDPOINT",
                   help=f"endpoint to listen on, repeatable (default {DEFAULT_ENDPOINT})")
    p.add_argument("--config-file", default="", metavar="FILE",
                   help="a Zenoh json5 config (e.g. TLS); --listen still applies on top")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import logging
    import signal

    import zenoh

    from missiond.wire.contract import BusError
    from missiond.wire.session import session_config

    listen = args.listen or [DEFAULT_ENDPOINT]
    for e in listen:
        if "/" not in e:
            raise InputError(f"--listen: '{e}' is not a Zenoh endpoint like '{DEFAULT_ENDPOINT}'")
    # blocked before Zenoh starts its threads, which inherit the mask: the stop signal then
    # reaches only the sigwait below (a handler could run on any thread and leave the main
    # thread asleep)
    stop_signals = {signal.SIGINT, signal.SIGTERM}
    signal.pthread_sigmask(signal.SIG_BLOCK, stop_signals)
    try:
        session = zenoh.open(session_config(mode="router", listen=listen,
                                            config_file=args.config_file))
    except zenoh.ZError as exc:
        text = str(exc).split(" at /", 1)[0]
        raise BusError(f"zenoh: cannot open the router session on {','.join(listen)}: "
                       f"{text}; is another router using this endpoint?") from None
    log = logging.getLogger("missiond.router")
    log.info("zenoh router %s listening on %s", session.zid(), ",".join(listen))
    print(f"router listening on {','.join(listen)}", flush=True)
    try:
        got = signal.sigwait(stop_signals)
        log.info("%s: closing the router", signal.Signals(got).name)
    finally:
        session.close()
    return 0
