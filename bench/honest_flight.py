"""Honest-flight survey: plan and fly every held-out mission (``tests/heldout.py``) for several
seeds in the simulated world, and judge each flight with the independent checker
(``tests/truth.py``: exact box geometry, no project code) on its run log.

    python bench/honest_flight.py [--seeds 4] [--jobs 2] [--json]

Prints per flight: completed, world collisions, the checker's UAV-sphere violations and
deepest tether penetration, mean / max cross-track (true position against the planned path)
and mean cross-track per executor contact count; then the distribution per map and per
contact count. Infeasible missions are flown with their short reel and must be refused.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

PAPER_STRAIGHT_M = 0.5565  # Table I, straight tether


def fly_one(job: tuple[Any, int, float | None, dict[str, float]]) -> dict[str, Any]:
    """Plan and fly one mission with one seed; judge the flight with tests/truth.py."""
    from missiond.executor.config import ExecutorConfig, plan_fit_problem
    from missiond.executor.runlog import run_log_csv, simulate_plan, summarize
    from missiond.mission import load_mission, plan_mission
    from tests import truth

    ho, seed, reel, vehicle = job  # the held-out record, seed, reel override, vehicle
    name = ho.name
    mission = load_mission(str(ho.mission_path))
    t0 = time.perf_counter()
    result = plan_mission(mission, seed=seed)
    row: dict[str, Any] = {"mission": name, "seed": seed, "feasible": ho.feasible}
    if not result.ok or result.plan is None:
        row.update(planned=False, detail=f"{result.status.value}: {result.detail}")
        return row
    plan = result.plan
    cfg = ExecutorConfig(acceptance_radius_m=mission.acceptance_radius_m,
                         final_acceptance_radius_m=mission.acceptance_radius_m)
    reel_m = reel if reel is not None else mission.max_tether_length_m
    why = plan_fit_problem(plan, mission.max_tether_length_m, reel_m, cfg)
    if why is not None:
        row.update(planned=True, refused=why)
        return row
    from hal.sim.world import SimConfig
    from missiond.calibration import sim_config

    flight = simulate_plan(plan, mission.obstacles, seed=seed, executor=cfg, reel_length_m=reel_m,
                           vehicle_radius_m=mission.vehicle_radius_m,
                           sim=sim_config(vehicle, SimConfig()))
    s = summarize(flight)
    log = run_log_csv(flight)
    # obstacles: the UAV sphere; the map: its centre (the map bounds are no walls)
    check = truth.check_run_log(log, ho.boxes, (-1e9,) * 3, (1e9,) * 3, ho.radius_m, ho.reel_m)
    centre = truth.check_run_log(log, (), ho.bounds_min, ho.bounds_max, 0.0, ho.reel_m)
    row.update(
        planned=True, refused=None, completed=s["completed"], duration_s=s["duration_s"],
        waypoints=s["waypoints"], world_collisions=s["collisions"],
        world_penetration_mm=round(1000 * s["max_tether_penetration_m"], 3),
        sphere_violations=int(check["sphere_violations"])  # type: ignore[call-overload]
        + int(centre["sphere_violations"]),  # type: ignore[call-overload]
        first_violation=check["first_violation"] or centre["first_violation"],
        truth_penetration_mm=round(
            1000 * float(check["max_tether_penetration_m"]), 3),  # type: ignore[arg-type]
        end_stop_hits=s["reel_end_stop_hits"],
        mean_ct_m=s["mean_cross_track_m"], max_ct_m=s["max_cross_track_m"],
        ct_by_contacts_m=s["cross_track_by_contacts_m"],
        pushes=s["contacts_formed"], pops=s["contacts_relaxed"],
        wraps=s["tether_wraps_formed"], releases=s["tether_wraps_released"],
        collision=s["collision"], wall_s=round(time.perf_counter() - t0, 1),
        plan_contacts=plan.contacts_formed,
    )
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--only", help="comma-separated mission names")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--vehicle", metavar="PARAMS.yaml",
                    help="fly the vehicle of a calibration file (its vehicle section; the "
                    "sensing stays the world's default)")
    args = ap.parse_args()
    vehicle: dict[str, float] = {}
    if args.vehicle:
        from missiond.calibration import load_params

        vehicle = load_params(Path(args.vehicle).read_text(), source=args.vehicle,
                              sections=("vehicle",))
    from tests import heldout

    out = Path(tempfile.mkdtemp(prefix="missiond-heldout-"))
    missions = heldout.build_all(out)
    if args.only:
        keep = set(args.only.split(","))
        missions = [m for m in missions if m.name in keep]
    jobs = [(m, seed, None if m.feasible else m.short_reel_m, vehicle)
            for m in missions for seed in range(args.seeds)]
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(fly_one, jobs))
    if args.json:
        print(json.dumps(rows, indent=1))
        return 0
    print(f"{'mission':<24} seed  result      coll  viol  pen mm  mean ct  max ct  "
          "by contacts (m)                 push/pop  wrap/rel  time")
    bad = 0
    for r in rows:
        if not r.get("planned"):
            print(f"{r['mission']:<24} {r['seed']:>4}  NOT PLANNED {r['detail']}")
            bad += r["feasible"]
            continue
        if r.get("refused"):
            ok = not r["feasible"]
            bad += not ok
            verdict = "expected" if ok else "WRONG"
            print(f"{r['mission']:<24} {r['seed']:>4}  refused     ({verdict}) {r['refused']}")
            continue
        res = "completed" if r["completed"] else "FAILED"
        clean = (r["completed"] and r["world_collisions"] == 0 and r["sphere_violations"] == 0
                 and r["truth_penetration_mm"] <= 5.0 and r["mean_ct_m"] < PAPER_STRAIGHT_M)
        bad += not clean
        by = " ".join(f"{k}:{v:.3f}" for k, v in r["ct_by_contacts_m"].items())
        print(f"{r['mission']:<24} {r['seed']:>4}  {res:<10} {r['world_collisions']:>5} "
              f"{r['sphere_violations']:>5} {r['truth_penetration_mm']:>7.2f} "
              f"{r['mean_ct_m']:>8.3f} {r['max_ct_m']:>7.3f}  {by:<30} "
              f"{r['pushes']:>3}/{r['pops']:<3}  {r['wraps']:>3}/{r['releases']:<3} "
              f"{r['duration_s']:>6.1f}s")
        if r["collision"] or r["first_violation"]:
            print(f"    {r['collision'] or r['first_violation']}")
    print(f"\n{len(rows)} flights, {bad} not clean (clean: completed, no collision, no "
          f"sphere violation, penetration <= 5 mm, mean cross-track < {PAPER_STRAIGHT_M} m)")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
