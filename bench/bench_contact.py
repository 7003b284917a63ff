"""Contact planner benchmark: paper vs taut relaxation on the bundled missions, the 16 M-voxel
warehouse end to end (inflate, PRM, contacts) with the share of time per stage, and the
contact planner's reachable space.

    .venv/bin/python bench/bench_contact.py [--runs 5] [--seeds 20] [--skip-reach]

Timings are medians of ``--runs`` runs after one warm-up run (numba compiles on first call).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from scenes import WAREHOUSE_REEL_M, warehouse  # noqa: E402

from missiond.mission import data_dir, load_mission  # noqa: E402
from planners.collision import segment_is_free  # noqa: E402
from planners.contact import plan_contact  # noqa: E402
from planners.inflation import inflate  # noqa: E402
from planners.plan import PlannerSettings, PlanningProblem, PlanResult  # noqa: E402
from planners.raycast import straight_reachable  # noqa: E402
from planners.reach_contact import contact_reachable  # noqa: E402

MISSIONS = ("studio-raycast", "studio-relaxation", "studio-two-contacts")
STAGES = ("inflate_s", "prm_build_s", "query_smooth_s", "densify_s", "contacts_s")


def _median_run(problem: PlanningProblem, runs: int) -> tuple[PlanResult, dict[str, float]]:
    plan_contact(problem)  # warm-up
    results = []
    for _ in range(runs):
        t = time.perf_counter()
        r = plan_contact(problem)
        r.timings_s["wall_s"] = time.perf_counter() - t
        results.append(r)
    keys = (*STAGES, "total_s", "wall_s")
    med = {k: statistics.median(r.timings_s.get(k, 0.0) for r in results) for k in keys}
    return results[-1], med


def _shares(t: dict[str, float]) -> str:
    total = t["total_s"] or 1.0
    return "  ".join(
        f"{k.removesuffix('_s')} {1000 * t[k]:.1f} ms ({100 * t[k] / total:.0f} %)" for k in STAGES
    )


def bundled(runs: int) -> None:
    print("## Bundled missions, contact planner: paper vs taut relaxation")
    print("| mission | rule | status | max tether m | final tether m | max contacts | "
          "formed/relaxed | path m | planning ms |")
    print("|---|---|---|---|---|---|---|---|---|")
    shares = []
    for name in MISSIONS:
        mission = load_mission(data_dir() / f"{name}.yaml")
        base = mission.problem(planner="contact")
        for rule in ("paper", "taut"):
            problem = replace(base, settings=replace(base.settings, relaxation=rule))
            r, t = _median_run(problem, runs)
            if r.plan is None:
                print(f"| {name} | {rule} | {r.status.value}: {r.detail} | | | | | | |")
                continue
            lengths = r.plan.tether_lengths_m()
            print(
                f"| {name} | {rule} | {r.status.value} | {lengths.max():.3f} | {lengths[-1]:.3f} "
                f"| {r.plan.max_contact_depth()} | {r.plan.contacts_formed}/"
                f"{r.plan.contacts_relaxed} | {r.stats['path_length_m']:.2f} "
                f"| {1000 * t['total_s']:.1f} |"
            )
            if rule == "paper":
                shares.append((name, t))
    print()
    for name, t in shares:
        print(f"{name} (paper): {_shares(t)}")
    print()


def seed_sweep(seeds: int) -> None:
    print(f"## Paper vs taut over seeds 0-{seeds - 1} (same roadmap and path per seed; "
          "means over the plans)")
    print("| mission | rule | final tether m | max tether m | contacts at the end | "
          "max contacts | formed/relaxed | seeds where taut is shorter at the end |")
    print("|---|---|---|---|---|---|---|---|")
    for name in MISSIONS:
        base = load_mission(data_dir() / f"{name}.yaml").problem(planner="contact")
        rows: dict[str, list[tuple[float, float, int, int, int, int]]] = {"paper": [], "taut": []}
        for seed in range(seeds):
            for rule in rows:
                problem = replace(base, settings=replace(base.settings, relaxation=rule, seed=seed))
                r = plan_contact(problem)
                if r.plan is None:
                    continue
                lengths = r.plan.tether_lengths_m()
                rows[rule].append((lengths[-1], lengths.max(), len(r.plan.contact_stacks[-1]) - 1,
                                   r.plan.max_contact_depth(), r.plan.contacts_formed,
                                   r.plan.contacts_relaxed))
        shorter = sum(t[0] < p[0] - 1e-9 for p, t in zip(rows["paper"], rows["taut"], strict=True))
        for rule, vals in rows.items():
            a = np.asarray(vals, dtype=np.float64)
            print(f"| {name} | {rule} | {a[:, 0].mean():.3f} | {a[:, 1].mean():.3f} | "
                  f"{a[:, 2].mean():.2f} | {a[:, 3].mean():.2f} | {a[:, 4].mean():.2f}/"
                  f"{a[:, 5].mean():.2f} | {shorter if rule == 'taut' else ''} |")
    print()


def random_studio_sweep(count: int) -> None:
    """Random missions (start in view of the reel, three goals anywhere) on the anchors'
    studio: a shaft, three boxes and a hanging plate at 0.05 m."""
    from scenes import studio_fine

    g = studio_fine()
    reel = (0.05, 0.05, 0.05)
    free = np.argwhere(~inflate(g, 0.1).occupied)
    rng = np.random.default_rng(3)
    rows: dict[str, list[tuple[float, float, int, int]]] = {"paper": [], "taut": []}
    hidden = 0
    while len(rows["paper"]) < count:
        pts = [tuple(float(v) for v in g.voxel_centre(free[i])) for i in rng.choice(len(free), 4)]
        if not segment_is_free(g, reel, pts[0]):
            continue
        base = PlanningProblem(
            obstacles=g, tether_origin_m=reel, max_tether_length_m=20.0, vehicle_radius_m=0.1,
            start_m=pts[0], goals_m=tuple(pts[1:]),  # type: ignore[arg-type]
            settings=PlannerSettings(samples=800, seed=len(rows["paper"])),
        )
        out = {rule: plan_contact(replace(base, settings=replace(base.settings, relaxation=rule)))
               for rule in rows}
        if not all(r.ok for r in out.values()):
            continue
        hidden += sum(not segment_is_free(g, reel, q) for q in pts[1:])
        for rule, r in out.items():
            assert r.plan is not None
            lengths = r.plan.tether_lengths_m()
            rows[rule].append((lengths[-1], lengths.max(), len(r.plan.contact_stacks[-1]) - 1,
                               r.plan.contacts_relaxed))
    print(f"## {count} random missions on the anchors' studio ({hidden} of {3 * count} goals "
          "hidden from the reel)")
    for rule, vals in rows.items():
        a = np.asarray(vals, dtype=np.float64)
        print(f"{rule}: final tether {a[:, 0].mean():.3f} m, max tether {a[:, 1].mean():.3f} m, "
              f"contacts at the end {a[:, 2].mean():.2f}, relaxed {a[:, 3].mean():.2f} (means)")
    print()


def warehouse_problem(relaxation: str) -> PlanningProblem:
    grid = warehouse(0)
    reel = WAREHOUSE_REEL_M
    radius = 0.3
    inflated = inflate(grid, radius)
    rng = np.random.default_rng(7)
    free = np.argwhere(~inflated.occupied)
    start = None
    goals: list[tuple[float, float, float]] = []
    while start is None or len(goals) < 3:
        p = grid.voxel_centre(free[rng.integers(len(free))])
        if not 0.8 <= p[2] <= 3.0:
            continue
        sees = segment_is_free(grid, reel, p)
        if start is None:
            if sees and np.linalg.norm(p[:2] - reel[:2]) < 6.0:
                start = p
            continue
        # goals hidden from the reel, well apart
        if not sees and all(np.linalg.norm(p - np.asarray(g)) > 12.0 for g in goals):
            goals.append((float(p[0]), float(p[1]), float(p[2])))
    return PlanningProblem(
        obstacles=grid,
        tether_origin_m=(float(reel[0]), float(reel[1]), float(reel[2])),
        max_tether_length_m=80.0,
        vehicle_radius_m=radius,
        start_m=(float(start[0]), float(start[1]), float(start[2])),
        goals_m=tuple(goals),
        settings=PlannerSettings(kind="contact", samples=1500, seed=0, waypoint_spacing_m=0.1,
                                 relaxation=relaxation),
    )


def warehouse_bench(runs: int) -> None:
    print("## Warehouse: 40 x 40 x 10 m at 0.1 m (16 M voxels), 200 boxes, 3 goals hidden "
          "from the reel")
    for rule in ("paper", "taut"):
        problem = warehouse_problem(rule)
        r, t = _median_run(problem, runs)
        if r.plan is None:
            print(f"{rule}: {r.status.value}: {r.detail}")
            continue
        lengths = r.plan.tether_lengths_m()
        print(
            f"{rule}: {r.status.value}, {len(r.plan.waypoints_m)} waypoints, path "
            f"{r.stats['path_length_m']:.1f} m, tether up to {lengths.max():.2f} m, contacts "
            f"formed/relaxed {r.plan.contacts_formed}/{r.plan.contacts_relaxed}, max depth "
            f"{r.plan.max_contact_depth()}; end to end (median of {runs}) "
            f"{1000 * t['total_s']:.0f} ms"
        )
        print(f"  {_shares(t)}")
    g = warehouse(0)
    inflate(g, 0.3)
    ts = []
    for _ in range(3):
        t0 = time.perf_counter()
        inflate(g, 0.3)
        ts.append(time.perf_counter() - t0)
    print(f"  planners.inflation.inflate(0.3 m): {1000 * statistics.median(ts):.0f} ms")
    print()


def reach_bench() -> None:
    print("## Reachable space: straight vs kinked tether (fractions of UAV-free voxels)")
    for name in MISSIONS[1:2]:
        p = load_mission(data_dir() / f"{name}.yaml").problem()
        _reach_row(f"studio ({name}.yaml)", p)
    _reach_row("warehouse", warehouse_problem("paper"))
    print()


def _reach_row(label: str, p: PlanningProblem) -> None:
    g = p.obstacles
    uav_free = ~inflate(g, p.vehicle_radius_m).occupied
    reel = np.asarray(p.tether_origin_m)
    contact_reachable(g, uav_free, p.tether_origin_m, p.max_tether_length_m, p.start_m)  # warm-up
    t0 = time.perf_counter()
    straight = straight_reachable(g, uav_free, reel, p.max_tether_length_m)
    t1 = time.perf_counter()
    contact = contact_reachable(g, uav_free, p.tether_origin_m, p.max_tether_length_m,
                                p.start_m)
    t2 = time.perf_counter()
    n = int(uav_free.sum())
    print(
        f"{label}: straight {straight.sum() / n:.1%} ({1000 * (t1 - t0):.0f} ms), contact "
        f"{contact.sum() / n:.1%} ({1000 * (t2 - t1):.0f} ms) of {n} UAV-free voxels "
        "(paper, studio: 60 % / 100 %)"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--skip-reach", action="store_true")
    args = ap.parse_args()
    bundled(args.runs)
    seed_sweep(args.seeds)
    random_studio_sweep(30)
    warehouse_bench(args.runs)
    if not args.skip_reach:
        reach_bench()


if __name__ == "__main__":
    main()
