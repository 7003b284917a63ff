"""`missiond calibrate LOG... -o PARAMS.yaml`: fit the simulated Fotokite to the lab's flight logs
(``missiond.calibration``) and report the fit per log, fitted and held out.

Held out: the logs are dealt into ``--folds`` folds (default 2) in turn, plan by plan, so that
flights of one plan fall into different folds (``missiond.calibration.deal_folds``); each
fold's logs are judged with the parameters fitted on the other folds. The file gets the
parameters fitted on all the logs, with the per-log figures of both as its provenance.
"""

from __future__ import annotations

import argparse
import datetime
import json
from dataclasses import replace
from pathlib import Path
from typing import Any


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "calibrate",
        help="fit the simulated Fotokite to the lab's flight logs",
        description="Replay each log's own targets and contact stack in the simulated studio "
        "with the lab's executor and fit the vehicle's parameters (reel speed, response time, "
        "wobble, telemetry delay, angle noise) to the logged durations, estimate path "
        "lengths and times per waypoint; write them with their provenance.",
    )
    p.add_argument("logs", nargs="+", metavar="LOG.txt")
    p.add_argument("-o", "--output", required=True, metavar="PARAMS.yaml")
    p.add_argument("--folds", type=int, default=2,
                   help="held-out folds (default 2; 1: no held-out report)")
    p.add_argument("--max-evals", type=int, default=60,
                   help="simulated flights of all fitted logs per fit (default 60)")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=run)


def command_line(args: argparse.Namespace) -> str:
    """The command that reproduces this calibration."""
    return (f"missiond calibrate {' '.join(args.logs)} -o {args.output} --folds {args.folds} "
            f"--max-evals {args.max_evals}")


def rounded(params: dict[str, float]) -> dict[str, float]:
    return {k: round(float(v), 5) for k, v in params.items()}


def run(args: argparse.Namespace) -> int:
    from missiond.calibration import compare, deal_folds, fit, params_yaml, read_log_flights
    from planners.errors import InputError

    if args.folds < 1 or args.max_evals < 1:
        raise InputError(f"--folds {args.folds} / --max-evals {args.max_evals}: expected >= 1")
    flights = read_log_flights(args.logs)
    folds = min(args.folds, len(flights))
    held_out: dict[str, Any] = {}
    if folds > 1:
        fold_of = deal_folds(flights, folds)
        for k in range(folds):
            train = [f for i, f in enumerate(flights) if fold_of[i] != k]
            test = [f for i, f in enumerate(flights) if fold_of[i] == k]
            res = fit(train, max_evals=args.max_evals)
            fold_params = rounded(res.params)
            for f in test:
                held_out[f.name] = {**compare(f, fold_params),
                                    "fitted_on": [t.name for t in train],
                                    "params": fold_params}
    held_out = dict(sorted(held_out.items()))
    final = fit(flights, max_evals=args.max_evals)
    final = replace(final, params=rounded(final.params))  # what the file holds is what is judged
    fitted_on = {f.name: compare(f, final.params) for f in flights}
    out = Path(args.output)
    try:
        out.write_text(params_yaml(final, logs=args.logs, held_out=held_out,
                                   fitted_on=fitted_on,
                                   date=datetime.date.today().isoformat(),
                                   command=command_line(args), folds=folds))
    except OSError as exc:
        raise InputError(f"{out}: cannot write: {exc.strerror}") from None
    report = {"params": final.params, "objective": final.objective,
              "evaluations": final.evaluations, "fit": fitted_on, "held_out": held_out,
              "output": str(out)}
    if args.json:
        print(json.dumps(report, indent=1))
        return 0
    print(f"calibrated on {len(flights)} logs ({final.evaluations} evaluations, distance "
          f"{final.objective:.4f}): " + ", ".join(f"{k} {v:.4g}" for k, v in
                                                   final.params.items()))
    print(f"{'log':<16} {'':>8} {'duration log/sim s':>20} {'error':>7} "
          f"{'estimate path log/sim m':>25} {'error':>7}")
    for label, table in (("fit", fitted_on), ("held out", held_out)):
        for name, r in table.items():
            lg, sm = r["logged"], r["simulated"]
            print(f"{name:<16} {label:>8} {lg['duration_s']:>9.1f} / {sm['duration_s']:<8.1f} "
                  f"{r['duration_error']:>+7.1%} {lg['estimate_path_m']:>12.2f} / "
                  f"{sm['estimate_path_m']:<10.2f} {r['path_error']:>+7.1%}")
    print(f"written: {out}")
    return 0
