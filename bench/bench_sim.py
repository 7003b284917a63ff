"""Simulated seconds per wall second for a full studio mission (target: >= 50x real time).

    .venv/bin/python bench/bench_sim.py [--runs 5] [--plans auto|project|lab]

Plans the bundled studio relaxation mission once (contact planner; the lab's relaxation
waypoints when the contact planner is not available or with --plans lab), warms up (numba
compiles), then flies it ``--runs`` times with different world seeds and prints the median
speed-up, plus the cost of the parts: world physics step (with its collision, sweep and
reel checks), executor update (with contact tracking and the catenary). Every flight must
complete without a collision.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _plan(source: str):  # type: ignore[no-untyped-def]
    from missiond.executor.runlog import parse_plan_text
    from missiond.mission import data_dir, load_map, load_mission, plan_mission

    studio = load_map(str(data_dir() / "studio-map.yaml"))
    if source in ("auto", "project"):
        try:
            mission = load_mission(data_dir() / "studio-relaxation.yaml")
            res = plan_mission(mission, planner="contact", seed=1)
            if res.ok and res.plan is not None:
                return res.plan, studio, "project contact planner, studio-relaxation.yaml"
        except ImportError:
            pass
        if source == "project":
            raise SystemExit("contact planner not available")
    path = ROOT / "tests" / "data" / "fotokite-iros2018" / "waypoints" / "relaxation.txt"
    return parse_plan_text(path.read_text(), source=str(path)), studio, f"lab plan {path.name}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--plans", choices=("auto", "project", "lab"), default="auto")
    args = ap.parse_args()

    from hal.sim.world import SimConfig, SimWorld
    from hal.types import TetherRates
    from missiond.executor.config import ExecutorConfig
    from missiond.executor.core import ExecutorCore
    from missiond.executor.runlog import simulate_plan

    plan, studio, what = _plan(args.plans)
    reel_m, radius_m = 8.0, 0.2  # the studio missions'
    simulate_plan(plan, studio, seed=0, reel_length_m=reel_m,
                  vehicle_radius_m=radius_m)  # warm-up: numba compile / cache load
    speeds, sims, walls = [], [], []
    for seed in range(1, args.runs + 1):
        t0 = time.perf_counter()
        flight = simulate_plan(plan, studio, seed=seed, executor=ExecutorConfig(),
                               reel_length_m=reel_m, vehicle_radius_m=radius_m)
        wall = time.perf_counter() - t0
        sim = flight.result.duration_s
        assert flight.result.completed, f"seed {seed}: not completed"
        assert flight.result.collision is None, flight.result.collision
        speeds.append(sim / wall)
        sims.append(sim)
        walls.append(wall)

    # parts
    world = SimWorld(studio, config=SimConfig(start_m=(2.6, 0.4, 1.0)), seed=0)
    world.command_rates(TetherRates(0.05, 0.02, 0.1))
    t0 = time.perf_counter()
    world.step(60.0)
    physics_us = (time.perf_counter() - t0) / (60.0 * world.config.physics_rate_hz) * 1e6
    from planners.grid import box_edges

    core = ExecutorCore(plan, edges_m=box_edges(studio.boxes))
    r = world.step(0.1)[-1]
    t0 = time.perf_counter()
    n = 2000
    for k in range(n):
        core.update(r, r.t_s + 1e-4 * k)
    update_us = (time.perf_counter() - t0) / n * 1e6

    print(f"bench_sim: {what}: {len(plan.waypoints_m)} waypoints, "
          f"{plan.contacts_formed} contact(s) formed, {plan.contacts_relaxed} relaxed")
    print(f"  flights:           {args.runs} (seeds 1-{args.runs}), executor 20 Hz, "
          f"physics {world.config.physics_rate_hz:.0f} Hz, sensors 10 Hz")
    print(f"  simulated time:    median {statistics.median(sims):.1f} s per flight")
    print(f"  wall time:         median {statistics.median(walls) * 1e3:.0f} ms per flight")
    print(f"  speed:             median {statistics.median(speeds):.0f}x real time "
          f"(min {min(speeds):.0f}x, max {max(speeds):.0f}x; target >= 50x)")
    print(f"  world step:        {physics_us:.1f} us per physics step")
    print(f"  executor update:   {update_us:.1f} us per control step")
    return 0 if statistics.median(speeds) >= 50.0 else 1


if __name__ == "__main__":
    sys.exit(main())
