"""`missiond experiment paper [--json]`: the reference paper's exploratory trials in the
simulated studio, next to its Table I: the executor as the paper describes it, with each of
missiond's additions (sag compensation, contact tracking), and missiond's default executor, in
the same run on the same worlds.

Sets (six trials each, trial seeds 1-6 drive the simulated world):
1. straight tether: reachable-space reduction by ray casting (``studio-raycast.yaml``);
2. one contact with relaxation (``studio-relaxation.yaml``);
3. two contacts without relaxation (``studio-two-contacts.yaml``).

Plans come from the project's planners (``--plans project``; each trial plans with its own seed
and re-draws, up to ``--attempts`` times, until the plan has the set's contact pattern) or
from the lab's real waypoint files (``--plans lab``, the plans the paper flew).
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from missiond.mission import Mission
    from planners.plan import Plan

PAPER_TABLE_I_M = {1: 0.5565, 2: 0.9623, 3: 1.0942}
PAPER_PER_CONTACTS_M = {0: 0.4198, 1: 1.3602, 2: 1.7634}


@dataclass(frozen=True, slots=True)
class TrialSet:
    number: int
    name: str
    mission: str       # bundled mission file
    planner: str
    lab_file: str      # lab waypoint file (tests/data copy, shipped as missiond data? no: path)
    want_formed: int
    want_relaxed: int


SETS = (
    TrialSet(1, "straight tether (ray casting)", "studio-raycast.yaml", "raycast",
             "raycasting.txt", 0, 0),
    TrialSet(2, "1 contact w/ relaxation", "studio-relaxation.yaml", "contact",
             "relaxation.txt", 1, 1),
    TrialSet(3, "2 contacts w/o relaxation", "studio-two-contacts.yaml", "contact",
             "two-contact-points.txt", 2, 0),
)

# "paper": the executor as the paper describes it (waypoint targets, one PID per tether
# coordinate, contacts pushed and popped at the plan's waypoints, straight-tether formulas);
# "sag" and "contact" add one of missiond's additions each; "missiond" is the default executor
# (path following, cartesian control, contacts tracked from sensing, sag compensated)
_PAPER = {"sag_compensation": False, "contact_tracking": False, "setpoint_mode": "waypoint",
          "control_law": "axes"}
VARIANTS: dict[str, dict[str, Any]] = {
    "paper": _PAPER,
    "sag": {**_PAPER, "sag_compensation": True},
    "contact": {**_PAPER, "contact_tracking": True},
    "missiond": {},
}
# what each variant reports of its flight (``runlog.summarize``), and what the trial's row
# takes from the paper's variant
VARIANT_FIELDS = ("completed", "mean_cross_track_m", "max_cross_track_m",
                  "cross_track_by_contacts_m", "duration_s", "contacts_formed",
                  "contacts_relaxed", "tether_wraps_formed", "tether_wraps_released",
                  "collisions", "collision", "max_tether_penetration_m")
TRIAL_FIELDS = ("completed", "mean_cross_track_m", "max_cross_track_m", "contacts_formed",
                "contacts_relaxed")


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "experiment",
        help="reproduce the paper's trials in the simulated studio",
        description="Run the reference paper's three trial sets (six trials each) in the "
        "simulated studio and print mean cross-track errors next to the paper's Table I, with "
        "sag compensation and contact-position correction off and on.",
    )
    p.add_argument("name", choices=("paper",), help="which experiment")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plans", choices=("auto", "project", "lab"), default="auto",
                   help="where plans come from (auto: the project's planners when the contact "
                   "planner is available, else the lab's waypoint files)")
    p.add_argument("--lab-dir", metavar="DIR", help="the lab's waypoints/ directory "
                   "(default: tests/data/fotokite-iros2018/waypoints of this checkout)")
    p.add_argument("--trials", type=int, default=6, help="trials per set (default 6)")
    p.add_argument("--attempts", type=int, default=8,
                   help="planner re-draws per trial to get the set's contact pattern")
    p.add_argument("--vehicle", metavar="PARAMS.yaml",
                   help="fly the simulated vehicle of a calibration (missiond calibrate; e.g. "
                   "configs/sim-fotokite.yaml): its vehicle section, at the world's 10 Hz "
                   "sensing, as missiond fly --vehicle (default: the world's own vehicle)")
    p.set_defaults(func=run)


def _lab_dir(arg: str | None) -> Path:
    if arg:
        return Path(arg)
    return Path(__file__).resolve().parents[2] / "tests" / "data" / "fotokite-iros2018" / (
        "waypoints")


def _project_plan(ts: TrialSet, mission: Mission, seed: int,
                  attempts: int) -> tuple[Plan | None, int, str]:
    from missiond.mission import plan_mission

    detail = ""
    for k in range(attempts):
        planner_seed = seed + 1000 * k
        res = plan_mission(mission, planner=ts.planner, seed=planner_seed)
        if not res.ok or res.plan is None:
            detail = f"{res.status.value}: {res.detail}"
            continue
        plan = res.plan
        depth_end = len(plan.contact_stacks[-1]) - 1
        if (plan.contacts_formed == ts.want_formed and plan.contacts_relaxed == ts.want_relaxed
                and depth_end == ts.want_formed - ts.want_relaxed):
            return plan, planner_seed, ""
        detail = (f"planner seed {planner_seed}: {plan.contacts_formed} formed, "
                  f"{plan.contacts_relaxed} relaxed")
    return None, -1, detail


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from missiond.executor.config import ExecutorConfig
    from missiond.executor.runlog import parse_plan_text, simulate_plan, summarize
    from missiond.limits import MAX_TRIALS_OR_ATTEMPTS
    from missiond.mission import data_dir, load_map, load_mission
    from planners.errors import InputError
    from planners.plan_check import plan_problem

    for flag, value in (("--trials", args.trials), ("--attempts", args.attempts)):
        if not 1 <= value <= MAX_TRIALS_OR_ATTEMPTS:
            raise InputError(f"{flag}: expected 1 to {MAX_TRIALS_OR_ATTEMPTS}, got {value}")
    source = args.plans
    if source == "auto":
        try:
            import planners.contact  # noqa: F401

            source = "project"
        except ImportError:
            source = "lab"
    sim = None
    if args.vehicle:
        from hal.sim.world import SimConfig
        from missiond.calibration import load_params, sim_config
        from missiond.mission import read_text_file

        sim = sim_config(load_params(read_text_file(args.vehicle, "vehicle parameters"),
                                     source=args.vehicle, sections=("vehicle",)), SimConfig())
    studio = load_map(str(data_dir() / "studio-map.yaml"))
    lab_plans: dict[int, Plan] = {}
    if source == "lab":
        d = _lab_dir(args.lab_dir)
        for ts in SETS:
            path = d / ts.lab_file
            try:
                text = path.read_text()
            except OSError as exc:
                raise InputError(f"{path}: cannot read lab plan: {exc.strerror} "
                                 "(pass --lab-dir)") from None
            lab_plans[ts.number] = parse_plan_text(text, source=str(path))
    t_start = time.perf_counter()
    trials: list[dict[str, Any]] = []
    for ts in SETS:
        mission = load_mission(data_dir() / ts.mission)
        if source == "lab":
            why = plan_problem(lab_plans[ts.number], studio,
                               vehicle_radius_m=mission.vehicle_radius_m,
                               max_tether_length_m=mission.max_tether_length_m)
            if why is not None:
                raise InputError(f"{_lab_dir(args.lab_dir) / ts.lab_file}: refused before "
                                 f"take-off: {why}")
        for trial in range(1, args.trials + 1):
            seed = trial
            if source == "lab":
                plan: Plan | None = lab_plans[ts.number]
                planner_seed, why = -1, ""
            else:
                plan, planner_seed, why = _project_plan(ts, mission, seed, args.attempts)
            row: dict[str, Any] = {"set": ts.number, "trial": trial, "seed": seed,
                                   "planner_seed": planner_seed, "plans": source}
            if plan is None:
                row.update({"completed": False, "mean_cross_track_m": None,
                            "max_cross_track_m": None, "contacts_formed": 0,
                            "contacts_relaxed": 0, "detail": f"no plan: {why}"})
                trials.append(row)
                continue
            variants: dict[str, dict[str, Any]] = {}
            for vname, opts in VARIANTS.items():
                cfg = ExecutorConfig(acceptance_radius_m=mission.acceptance_radius_m,
                                     final_acceptance_radius_m=mission.acceptance_radius_m,
                                     **opts)
                s = summarize(simulate_plan(plan, studio, seed=seed, executor=cfg, sim=sim,
                                            reel_length_m=mission.max_tether_length_m,
                                            vehicle_radius_m=mission.vehicle_radius_m))
                variants[vname] = {k: s[k] for k in VARIANT_FIELDS}
            base = variants["paper"]
            row.update({
                **{k: base[k] for k in TRIAL_FIELDS},
                "planned_contacts_formed": plan.contacts_formed,
                "planned_contacts_relaxed": plan.contacts_relaxed,
                "waypoints": int(len(plan.waypoints_m)),
                "variants": variants,
            })
            trials.append(row)
    wall = time.perf_counter() - t_start

    sets: dict[str, Any] = {}
    for ts in SETS:
        rows = [t for t in trials if t["set"] == ts.number]
        flown = [t for t in rows if "variants" in t]
        entry: dict[str, Any] = {
            "name": ts.name,
            "trials": len(rows),
            "completed": sum(1 for t in rows if t["completed"]),
            "paper_mean_cross_track_m": PAPER_TABLE_I_M[ts.number],
        }
        for vname in VARIANTS:
            vals = [t["variants"][vname]["mean_cross_track_m"] for t in flown]
            entry[f"mean_cross_track_m_{vname}"] = round(float(np.mean(vals)), 4) if vals else None
            entry[f"completed_{vname}"] = sum(
                1 for t in flown if t["variants"][vname]["completed"])
        entry["mean_cross_track_m"] = entry["mean_cross_track_m_paper"]
        entry["max_cross_track_m"] = (
            round(float(np.max([t["max_cross_track_m"] for t in flown])), 4) if flown else None)
        sets[str(ts.number)] = entry
    per_contacts: dict[str, dict[str, float]] = {}
    for vname in VARIANTS:
        acc: dict[int, list[float]] = {}
        for t in trials:
            if t["set"] == 1 or "variants" not in t:
                continue  # the paper's per-contact profile is over the contact sets
            for d, e in t["variants"][vname]["cross_track_by_contacts_m"].items():
                acc.setdefault(int(d), []).append(float(e))
        per_contacts[vname] = {str(d): round(float(np.mean(v)), 4) for d, v in sorted(acc.items())}
    reach: dict[str, Any] = {}
    try:
        from planners.reach import reachability

        r = reachability(load_mission(data_dir() / "studio-relaxation.yaml").problem())
        reach = {"straight_fraction": r.get("straight_fraction"),
                 "contact_fraction": r.get("contact_fraction"),
                 "paper_straight_fraction": 0.60, "paper_contact_fraction": 1.0}
    except Exception as exc:  # reachability is context, not the experiment: report, go on
        reach = {"error": f"{type(exc).__name__}: {exc}"}
    out = {
        "experiment": "paper",
        "plans": source,
        "vehicle": args.vehicle or "the simulated world's own",
        "trials": trials,
        "sets": sets,
        "cross_track_by_contacts_m": per_contacts,
        "paper_cross_track_by_contacts_m": {str(k): v for k, v in PAPER_PER_CONTACTS_M.items()},
        "reachability": reach,
        "wall_s": round(wall, 2),
    }
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        _print_table(out)
    # the exit status judges what missiond flies: its default executor on every trial
    return 0 if all(t.get("variants", {}).get("missiond", {}).get("completed")
                    for t in trials) else 1


def _print_table(out: dict[str, Any]) -> None:
    sets = out["sets"]
    print(f"missiond experiment paper: {len(out['trials'])} trials in the simulated studio, "
          f"plans from {'the lab' if out['plans'] == 'lab' else 'the project planners'} "
          f"({out['wall_s']:.1f} s wall); vehicle: {out['vehicle']}")
    print()
    print("Mean cross-track error (m), true position vs planned path")
    head = f"{'trial':<6}" + "".join(f"{sets[k]['name']:>28}" for k in ("1", "2", "3"))
    print(head)
    trials = out["trials"]
    n = max(t["trial"] for t in trials)
    for i in range(1, n + 1):
        cells = []
        for k in (1, 2, 3):
            t = next(t for t in trials if t["set"] == k and t["trial"] == i)
            v = t["mean_cross_track_m"]
            mark = "" if t["completed"] else " (incomplete)"
            cells.append(f"{v:.4f}{mark}" if v is not None else "no plan")
        print(f"{i:<6}" + "".join(f"{c:>28}" for c in cells))
    print(f"{'mean':<6}" + "".join(f"{sets[k]['mean_cross_track_m_paper']:>28.4f}"
                                   for k in ("1", "2", "3")))
    print(f"{'paper':<6}" + "".join(f"{sets[k]['paper_mean_cross_track_m']:>28.4f}"
                                    for k in ("1", "2", "3")))
    print(f"{'done':<6}" + "".join(f"{str(sets[k]['completed']) + '/' + str(sets[k]['trials']):>28}"
                                   for k in ("1", "2", "3")))
    print()
    print("Beyond the paper (set means, m):")
    print(f"{'variant':<34}" + "".join(f"{'set ' + k:>10}" for k in ("1", "2", "3")))
    labels = {"paper": "as in the paper", "sag": "+ sag compensation",
              "contact": "+ contact tracking", "missiond": "missiond executor (default)"}
    for v, label in labels.items():
        print(f"{label:<34}" + "".join(f"{sets[k][f'mean_cross_track_m_{v}']:>10.4f}"
                                       for k in ("1", "2", "3")))
    print()
    print("Error per contact count over sets 2-3 (m):")
    pc = out["cross_track_by_contacts_m"]
    paper = out["paper_cross_track_by_contacts_m"]
    print(f"{'contacts':<34}" + "".join(f"{d:>10}" for d in ("0", "1", "2")))
    for v, label in labels.items():
        print(f"{label:<34}" + "".join(
            f"{pc[v][d]:>10.4f}" if d in pc[v] else f"{'-':>10}" for d in ("0", "1", "2")))
    print(f"{'paper (one trial, Fig. 9)':<34}" + "".join(f"{paper[d]:>10.4f}"
                                                      for d in ("0", "1", "2")))
    r = out["reachability"]
    if "straight_fraction" in r and r["straight_fraction"] is not None:
        cf = r["contact_fraction"]
        print()
        print(f"Reachable free space: straight tether {r['straight_fraction']:.1%} (paper 60 %), "
              f"kinked tether {cf:.1%} (paper 100 %)" if cf is not None else
              f"Reachable free space: straight tether {r['straight_fraction']:.1%} (paper 60 %)")
