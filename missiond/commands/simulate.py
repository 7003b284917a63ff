"""`missiond simulate fotokite|mavlink`: the simulated world behind a real vehicle protocol.

    missiond simulate fotokite --listen tcp://127.0.0.1:5050     # ground station over TCP
    missiond simulate fotokite --pty                             # ... on a pty (prints its path)
    missiond simulate mavlink --listen udp://127.0.0.1:14540     # a PX4 vehicle on UDP

The world is the bundled studio mission's (map, reel, tether length) unless ``--mission FILE``
names another. The first line on stdout is the URL a driver connects to (``--vehicle-url``);
the peer runs until SIGINT or SIGTERM.
"""

from __future__ import annotations

import argparse
import sys
import urllib.parse
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from hal.peers.fotokite_peer import FotokitePeer
    from hal.peers.mavlink_peer import MavlinkPeer


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "simulate",
        help="run a simulated vehicle behind the Fotokite or MAVLink protocol",
        description="Run the simulated world as a Fotokite Pro ground station (TCP or pty) or a "
        "PX4 MAVLink vehicle (UDP). Prints the URL to give `missiond run --vehicle-url`.",
    )
    p.add_argument("protocol", choices=("fotokite", "mavlink"))
    p.add_argument("--listen", metavar="URL",
                   help="fotokite: tcp://HOST:PORT (default tcp://127.0.0.1:5050); "
                   "mavlink: udp://HOST:PORT (default udp://127.0.0.1:14540); port 0 = any")
    p.add_argument("--pty", action="store_true", help="fotokite: serve on a pseudo-terminal")
    p.add_argument("--mission", metavar="FILE", help="mission YAML whose world to simulate "
                   "(default: the bundled studio mission)")
    p.add_argument("--seed", type=int, default=0, help="simulated world seed (default 0)")
    p.add_argument("--time-scale", type=float, default=1.0, metavar="X",
                   help="run the simulated world X times faster than real time")
    p.add_argument("--reel-connect", metavar="ENDPOINT",
                   help="with a mission reel_path: the scripted ground robot puts the moving "
                   "reel on missiond/<id>/reel through a Zenoh peer connected here (the "
                   "daemon's endpoint, e.g. tcp/127.0.0.1:7447)")
    p.add_argument("--id", default="uav", help="vehicle id of the reel key (default uav)")
    p.add_argument("--truth-log", metavar="CSV", help="append the simulated world's truth "
                   "(true position and contacts, collision, reel) to this CSV at every step")
    p.set_defaults(func=run)


def _host_port(url: str, scheme: str) -> tuple[str, int]:
    from planners.errors import InputError

    u = urllib.parse.urlsplit(url)
    if u.scheme != scheme or u.port is None or not u.hostname:
        raise InputError(f"--listen {url}: expected {scheme}://HOST:PORT")
    return u.hostname, u.port


def run(args: argparse.Namespace) -> int:
    import signal
    import threading

    from hal.peers.model import FlightModel
    from missiond.mission import default_mission_path, load_mission
    from planners.errors import InputError

    if args.time_scale <= 0:
        raise InputError(f"--time-scale {args.time_scale}: expected a positive number")
    mission = load_mission(args.mission or default_mission_path())
    from hal.sim.world import SimConfig

    model = FlightModel.create(
        mission.obstacles,
        tether_origin_m=mission.tether_origin_m,
        reel_length_m=mission.max_tether_length_m,
        seed=args.seed,
        sim_config=SimConfig(reel_path=mission.reel_path,
                             truth_log_path=args.truth_log or ""),
    )
    peer: FotokitePeer | MavlinkPeer
    if args.protocol == "fotokite":
        from hal.peers.fotokite_peer import FotokitePeer, PeerConfig

        fk: FotokitePeer = FotokitePeer(model, PeerConfig(time_scale=args.time_scale))
        if args.pty:
            if args.listen:
                raise InputError("--pty and --listen: choose one")
            url = fk.open_pty()
        else:
            url = fk.listen_tcp(*_host_port(args.listen or "tcp://127.0.0.1:5050", "tcp"))
        peer = fk
    else:
        from hal.peers.mavlink_peer import MavlinkPeer, MavlinkPeerConfig

        if args.pty:
            raise InputError("--pty is for the fotokite ground station")
        mv = MavlinkPeer(model, MavlinkPeerConfig(time_scale=args.time_scale))
        url = mv.listen(*_host_port(args.listen or "udp://127.0.0.1:14540", "udp"))
        peer = mv
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    robot = None
    if mission.reel_path and args.reel_connect:
        from missiond.wire.robot import ReelRobot

        robot = ReelRobot(args.id, model.reel_m, connect=[args.reel_connect])
    elif mission.reel_path:
        print("missiond simulate: the mission has a reel_path; without --reel-connect no "
              "daemon hears the reel move", file=sys.stderr, flush=True)
    peer.start()
    print(url, flush=True)
    print(f"missiond simulate {args.protocol}: world '{mission.name}', connect with "
          f"--backend {'fotokite' if args.protocol == 'fotokite' else 'mavsdk|mavlink'} "
          f"--vehicle-url {url}", file=sys.stderr, flush=True)
    try:
        while not stop.wait(0.2):
            peer.raise_if_failed()
    finally:
        _exit_if_stuck(CLOSE_GRACE_S)
        peer.stop()
        model.world.close()
        if robot is not None:
            robot.close()
    return 0


# Told to stop, the peer closes its transport, the world's truth log and the robot's Zenoh
# session; past this it exits anyway (a session whose other end died mid-close must not keep
# a simulated vehicle alive, e.g. after the demo that started it was killed)
CLOSE_GRACE_S = 10.0


def _exit_if_stuck(grace_s: float) -> None:
    import os
    import threading

    def give_up() -> None:
        print(f"missiond simulate: closing took over {grace_s:g} s; exiting without it",
              file=sys.stderr, flush=True)
        os._exit(1)

    timer = threading.Timer(grace_s, give_up)
    timer.daemon = True
    timer.start()
