"""`missiond run`: the daemon (one asyncio process; see ``missiond.daemon.service``)."""

from __future__ import annotations

import argparse
import logging
import os

_PRIORITY = {logging.DEBUG: 7, logging.INFO: 6, logging.WARNING: 4, logging.ERROR: 3,
             logging.CRITICAL: 2}


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "run",
        help="run the mission daemon (Zenoh telemetry and commands)",
        description="Run the mission daemon. Without arguments: the simulated vehicle, the "
        "bundled studio mission, Zenoh peer listening on tcp/127.0.0.1:7447, id 'uav'.",
    )
    p.add_argument("--config", metavar="FILE", help="daemon config YAML (configs/missiond.yaml)")
    p.add_argument("--id", dest="vehicle_id", metavar="ID",
                   help="vehicle id, the <id> in missiond/<id>/... (default uav)")
    p.add_argument("--mode", choices=("peer", "client", "router"),
                   help="Zenoh session mode (default peer; client: dial a router with "
                   "--connect, listen nowhere unless --listen; a fleet)")
    p.add_argument("--listen", action="append", metavar="ENDPOINT",
                   help="Zenoh listen endpoint (repeatable; default tcp/127.0.0.1:7447)")
    p.add_argument("--connect", action="append", metavar="ENDPOINT",
                   help="Zenoh endpoint to connect to (repeatable)")
    p.add_argument("--state-dir", metavar="DIR",
                   help="journal directory (default $STATE_DIRECTORY or ~/.local/state/missiond)")
    p.add_argument("--mission", metavar="FILE", help="mission YAML loaded at start-up")
    p.add_argument("--autostart", action="store_true",
                   help="plan and fly the start-up mission without waiting for 'start'")
    p.add_argument("--backend", metavar="NAME", help="vehicle backend (default sim)")
    p.add_argument("--vehicle-url", metavar="URL", help="vehicle backend URL / device")
    p.add_argument("--time-scale", type=float, metavar="X",
                   help="sim backend: run the simulated world X times faster than real time; "
                   "fotokite backend: the simulated ground station runs X times faster "
                   "(its --time-scale; the reel's feed-forward is scaled by it)")
    p.add_argument("--rate", type=float, metavar="HZ", help="telemetry rate (default 20 Hz)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import asyncio

    from missiond.config import load_config, with_overrides
    from missiond.daemon.service import run_daemon

    _journald_logging()
    cfg = with_overrides(
        load_config(args.config),
        vehicle_id=args.vehicle_id,
        mode=args.mode,
        listen=args.listen,
        connect=args.connect,
        state_dir=args.state_dir,
        mission=args.mission,
        autostart=args.autostart or None,
        backend=args.backend,
        vehicle_url=args.vehicle_url,
        sim_time_scale=args.time_scale,
        telemetry_rate_hz=args.rate,
    )
    return asyncio.run(run_daemon(cfg))


class _JournaldFormatter(logging.Formatter):
    """``<priority>subject: message``: journald reads the prefix as the syslog level."""

    def format(self, record: logging.LogRecord) -> str:
        prio = _PRIORITY.get(record.levelno, 6)
        return f"<{prio}>{super().format(record)}"


def _journald_logging() -> None:
    # under systemd stderr is a journal stream (JOURNAL_STREAM is set): add level prefixes
    if not os.environ.get("JOURNAL_STREAM"):
        return
    for h in logging.getLogger().handlers:
        h.setFormatter(_JournaldFormatter("%(name)s: %(message)s"))
