"""`missiond replay-log LOG.txt [--json]`: re-derive a lab flight log's positions from its
tether readings and contact column (validates ``planners.kinematics`` against real data); the
log format is ``missiond.lablog``'s. With ``--simulate``: fly the log's targets in the
calibrated simulated Fotokite (``missiond.calibration``) and compare.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from planners.errors import InputError

if TYPE_CHECKING:
    from missiond.lablog import LogRow


@dataclass(frozen=True, slots=True)
class ReplayResult:
    rows: int
    worst_residual_m: float
    mean_residual_m: float
    worst_line: int
    pushes: int
    pops: int
    max_depth: int
    contacts_lab: tuple[tuple[float, float, float], ...]


def replay(rows: list[LogRow], *, tolerance_m: float = 1e-3) -> ReplayResult:
    """Rebuild the contact stack and static length from the contact column (the lab's push /
    pop rule) and re-derive every position from the tether reading, in the project frame."""
    import numpy as np

    from missiond.lablog import LAB_REEL
    from planners.kinematics import (
        StackAction,
        azimuth_from_lab,
        cartesian_from_tether,
        static_tether_length_m,
        update_contact_stack,
        world_from_lab,
    )

    reel = tuple(float(v) for v in world_from_lab(LAB_REEL))
    stack: tuple[tuple[float, float, float], ...] = (reel,)  # type: ignore[assignment]
    pushes = pops = max_depth = 0
    residuals = np.empty(len(rows))
    for i, row in enumerate(rows):
        cp = world_from_lab(row.contact_lab)
        stack, action = update_contact_stack(stack, cp, tolerance_m=tolerance_m)
        pushes += action is StackAction.PUSH
        pops += action is StackAction.POP
        max_depth = max(max_depth, len(stack) - 1)
        r, theta, phi_lab = row.tether_lab
        if r <= 0.0:  # the executor's first row: no reading yet, position is the reel
            p = np.asarray(stack[-1])
        else:
            p = cartesian_from_tether(
                r, theta, azimuth_from_lab(phi_lab), stack[-1], static_tether_length_m(stack)
            )
        residuals[i] = float(np.linalg.norm(p - world_from_lab(row.position_lab)))
    worst = int(np.argmax(residuals))
    contacts: list[tuple[float, float, float]] = []
    for row in rows:
        if row.contact_lab not in contacts:
            contacts.append(row.contact_lab)
    return ReplayResult(
        rows=len(rows),
        worst_residual_m=float(residuals[worst]),
        mean_residual_m=float(residuals.mean()),
        worst_line=rows[worst].line,
        pushes=pushes,
        pops=pops,
        max_depth=max_depth,
        contacts_lab=tuple(contacts),
    )


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "replay-log",
        help="re-derive a lab flight log's positions from its tether readings",
        description="Rebuild the contact stack and static tether length from a Fotokite "
        "executor log (oredions/Fotokite, 2018) and re-derive every position from the tether "
        "reading; prints the worst and mean residual against the logged positions.",
    )
    p.add_argument("logs", nargs="+", metavar="LOG.txt")
    p.add_argument("--json", action="store_true", help="print one JSON object per log")
    p.add_argument("--simulate", action="store_true",
                   help="fly the log's targets with the lab's executor in the calibrated "
                   "simulated Fotokite and compare duration, estimate path length, time per "
                   "waypoint and distance to target with the log")
    p.add_argument("--params", metavar="PARAMS.yaml",
                   help="vehicle parameters for --simulate (default: the bundled "
                   "sim-fotokite.yaml, from missiond calibrate)")
    p.set_defaults(func=run)


def default_params_path() -> Path:
    from missiond.mission import data_dir

    return data_dir() / "sim-fotokite.yaml"


def _simulate(args: argparse.Namespace) -> int:
    from missiond.calibration import compare, load_params, read_log_flights
    from missiond.mission import read_text_file

    ppath = Path(args.params) if args.params else default_params_path()
    params = load_params(read_text_file(str(ppath), "parameters"), source=str(ppath))
    results = []
    for flight, name in zip(read_log_flights(args.logs), args.logs, strict=True):
        r = compare(flight, params)
        results.append({"log": name, "params": str(ppath), **r})
    if args.json:
        print(json.dumps(results[0] if len(results) == 1 else results, indent=1))
        return 0
    keys = (("duration_s", "duration s"), ("estimate_path_m", "estimate path m"),
            ("waypoint_time_mean_s", "time/waypoint mean s"),
            ("waypoint_time_p95_s", "time/waypoint p95 s"),
            ("mean_distance_to_target_m", "distance to target m"))
    for r in results:
        print(f"{r['log']}  (simulated with {r['params']})")
        print(f"  {'':<22} {'logged':>9} {'simulated':>10}")
        for k, label in keys:
            print(f"  {label:<22} {r['logged'][k]:>9.3f} {r['simulated'][k]:>10.3f}")
        print(f"  {'completed':<22} {str(r['logged']['completed']):>9} "
              f"{str(r['simulated']['completed']):>10}")
    return 0


def run(args: argparse.Namespace) -> int:
    from missiond.lablog import read_lab_logs

    if args.simulate:
        return _simulate(args)
    if args.params:
        raise InputError("--params: only with --simulate")
    results: list[dict[str, Any]] = []
    for name, rows in read_lab_logs(args.logs):
        res = replay(rows)
        results.append(
            {
                "log": name,
                "rows": res.rows,
                "worst_residual_m": res.worst_residual_m,
                "worst_line": res.worst_line,
                "mean_residual_m": res.mean_residual_m,
                "pushes": res.pushes,
                "pops": res.pops,
                "max_contact_depth": res.max_depth,
            }
        )
    if args.json:
        print(json.dumps(results[0] if len(results) == 1 else results, indent=1))
        return 0
    print(f"{'log':<52} {'rows':>5} {'worst mm':>9} {'line':>5} {'mean mm':>8} {'push':>4} "
          f"{'pop':>3} {'depth':>5}")
    for r in results:
        print(
            f"{r['log']:<52} {r['rows']:>5} {r['worst_residual_m'] * 1e3:>9.4f} "
            f"{r['worst_line']:>5} {r['mean_residual_m'] * 1e3:>8.4f} {r['pushes']:>4} "
            f"{r['pops']:>3} {r['max_contact_depth']:>5}"
        )
    return 0
