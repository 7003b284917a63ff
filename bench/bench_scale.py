"""Scale benchmark: the generated building floor (``bench/building.py``) at about 1 M, 16 M,
60 M and 480 M voxels; per size the time of each planning stage and the peak memory per voxel,
with numpy's ``count_nonzero`` over the occupancy measured in the same process as the yardstick.

    .venv/bin/python bench/bench_scale.py [--sizes 1e6,16e6,60e6,480e6] [--runs 3]

Each size runs in a fresh child process (so ``ru_maxrss`` is that size's own peak): one
warm-up pass on the 1 M floor (kernels loaded from the cache or compiled), then the target
floor. Stages: ``uav_space`` (inflation + map-edge margin), exact straight-tether reachability
(``straight_reachable``), the PRM at n = 10 000 (clearance setup, build, one query corridor to
a far room) and with n, and ``plan_contact`` end to end (inflate, PRM, contacts: three goals in
the corner rooms). Memory: tracemalloc's peak of numpy's allocations per stage (bytes/voxel),
and the process's peak RSS above its RSS before the floor was built (numba's own allocations
included). Times are medians of ``--runs`` (one above 100 M voxels) after the warm-up; the
machine is shared, so trust the ratios more than the seconds.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time
import tracemalloc
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from building import BUILDING_REEL_M, building, resolution_for, voxel_count  # noqa: E402

from planners.bits import count_occupied, invert, words_of  # noqa: E402
from planners.contact import plan_contact  # noqa: E402
from planners.grid import CSpace, OccupancyGrid, PackedGrid  # noqa: E402
from planners.inflation import uav_space  # noqa: E402
from planners.plan import PlannerSettings, PlanningProblem  # noqa: E402
from planners.prm import build_roadmap, query_path  # noqa: E402
from planners.raycast import straight_reachable, straight_reachable_bits  # noqa: E402
from planners.straight import plan_raycast  # noqa: E402
from planners.validity import GridMotionValidator, clearance_map  # noqa: E402

RADIUS_M = 0.15
TETHER_M = 80.0
START_M = (22.0, 12.5, 1.2)                       # in the first corridor, seen by the reel
GOALS_M = ((5.0, 45.0, 1.5), (45.0, 37.5, 1.5), (5.0, 5.0, 1.5))  # rooms, a corridor; hidden
RAYCAST_GOAL_M = (40.0, 12.5, 1.5)  # along the first corridor: the reel sees it
PRM_SIZES = (1_000, 10_000, 100_000)


def _rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def _peak_rss_bytes() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def _free_near(inflated: CSpace, p: tuple[float, float, float]) -> tuple[float, ...]:
    """The UAV-free voxel centre nearest ``p`` (the same world point at every resolution)."""
    idx = np.asarray(inflated.voxel_of(p))
    r = max(1, int(np.ceil(1.0 / float(inflated.resolution_m.min()))))
    lo = np.maximum(idx - r, 0)
    hi = np.minimum(idx + r + 1, inflated.shape)
    sub = ~inflated.occupied_block(lo, hi)
    cand = np.argwhere(sub) + lo
    if not len(cand):
        raise RuntimeError(f"no UAV-free voxel within 1 m of {p}")
    best = cand[np.argmin(np.sum((cand - idx) ** 2, axis=1))]
    return tuple(float(v) for v in inflated.voxel_centre(best))


def _reset_peak_rss() -> None:
    """Start a new peak-RSS window (Linux: ``clear_refs`` 5 resets ``VmHWM``)."""
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")


def _window_peak_rss_bytes() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    raise RuntimeError("no VmHWM in /proc/self/status")


STAGE_PEAKS: dict[str, int] = {}  # per stage: peak RSS during its first call


def _measure(fn: Callable[[], Any], runs: int, stage: str = "") -> tuple[float, int, Any]:
    """Median seconds of ``runs`` calls, and tracemalloc's peak bytes over one more call made
    first (tracemalloc slows Python's allocations, so that call is not timed); that call's
    peak RSS goes to ``STAGE_PEAKS[stage]``."""
    _reset_peak_rss()
    tracemalloc.start()
    tracemalloc.reset_peak()
    out = fn()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    if stage:
        STAGE_PEAKS[stage] = _window_peak_rss_bytes()
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), peak, out


def _reach_stage(g: OccupancyGrid, inflated: CSpace, runs: int, out: dict[str, Any]) -> None:
    """Exact straight reachability, as the straight planner asks it (packed with a packed
    C-space: ``planners.straight.reduced_space``)."""
    n = g.voxel_count
    if isinstance(inflated, PackedGrid):
        free_bits = invert(inflated.bits)
        out["uav_free"] = count_occupied(free_bits) / n
        out["reach_s"], out["reach_peak_b"], reach_bits = _measure(
            lambda: straight_reachable_bits(g, free_bits, BUILDING_REEL_M, TETHER_M), runs,
            "reach")
        out["reachable"] = count_occupied(reach_bits) / n
        return
    free = inflated.free_mask()
    out["uav_free"] = float(np.count_nonzero(free)) / n
    out["reach_s"], out["reach_peak_b"], reach = _measure(
        lambda: straight_reachable(g, free, BUILDING_REEL_M, TETHER_M), runs, "reach")
    out["reachable"] = float(np.count_nonzero(reach)) / n


def run_size(resolution_m: float, runs: int) -> dict[str, Any]:
    """Every stage on the floor at ``resolution_m``; seconds and bytes."""
    out: dict[str, Any] = {"resolution_m": resolution_m}
    rss0 = _rss_bytes()
    t = time.perf_counter()
    g = building(resolution_m)
    out["build_s"] = time.perf_counter() - t
    n = g.occupied.size
    out["voxels"] = n
    out["occupied"] = float(np.count_nonzero(g.occupied)) / n
    out["ref_count_nonzero_s"], _, _ = _measure(lambda: np.count_nonzero(g.occupied), max(runs, 5))
    out["inflate_s"], out["inflate_peak_b"], inflated = _measure(
        lambda: uav_space(g, RADIUS_M), runs, "inflate")
    out["cspace_bytes"] = (words_of(inflated.bits).nbytes if isinstance(inflated, PackedGrid)
                           else inflated.occupied.nbytes)
    _reach_stage(g, inflated, runs, out)  # its grids go when it returns
    start = _free_near(inflated, START_M)
    goals = tuple(_free_near(inflated, q) for q in GOALS_M)
    raycast_goal = _free_near(inflated, RAYCAST_GOAL_M)
    # PRM at n = 10 000: clearance setup (once per validator), build, one query
    validator = GridMotionValidator(inflated)
    out["prm_setup_s"], out["prm_setup_peak_b"], _ = _measure(
        lambda: clearance_map(inflated), runs)
    validator.clearance()
    for samples in PRM_SIZES:
        rng_seed = [0]

        def build(samples: int = samples, rng_seed: list[int] = rng_seed) -> Any:
            rng_seed[0] += 1
            return build_roadmap(validator, g.origin_m, g.max_m, samples,
                                 np.random.default_rng(rng_seed[0]))

        s, peak, roadmap = _measure(build, runs, f"prm_build_{samples}")
        out[f"prm_build_{samples}_s"] = s
        out[f"prm_build_{samples}_peak_b"] = peak
        def query(roadmap: Any = roadmap) -> Any:
            return query_path(roadmap, validator, np.asarray(start), np.asarray(goals[0]))

        s, _, path = _measure(query, runs)
        out[f"prm_query_{samples}_s"] = s
        out[f"prm_query_{samples}_found"] = path is not None
    validator = inflated = None  # type: ignore[assignment]
    problem = PlanningProblem(
        obstacles=g, tether_origin_m=tuple(float(v) for v in BUILDING_REEL_M),  # type: ignore[arg-type]
        max_tether_length_m=TETHER_M, vehicle_radius_m=RADIUS_M, start_m=start,  # type: ignore[arg-type]
        goals_m=goals,  # type: ignore[arg-type]
        settings=PlannerSettings(kind="contact", samples=10_000, seed=0, waypoint_spacing_m=0.1),
    )
    out["contact_s"], out["contact_peak_b"], result = _measure(lambda: plan_contact(problem), runs,
                                                               "contact")
    out["contact_status"] = result.status.value
    out["contact_detail"] = result.detail
    out["contact_stages_s"] = {k: round(v, 4) for k, v in result.timings_s.items()}
    if result.plan is not None:
        out["contact_waypoints"] = len(result.plan.waypoints_m)
        out["contact_max_depth"] = result.plan.max_contact_depth()
    seen = replace(problem, goals_m=(raycast_goal,),  # type: ignore[arg-type]
                   settings=replace(problem.settings, kind="raycast"))
    out["raycast_s"], _, result = _measure(lambda: plan_raycast(seen), runs, "raycast")
    out["raycast_status"] = result.status.value
    out["peak_rss_above_start_b"] = _peak_rss_bytes() - rss0
    out["stage_peak_above_start_b"] = {k: v - rss0 for k, v in STAGE_PEAKS.items()}
    return out


def child(resolution_m: float, runs: int) -> None:
    run_size(resolution_for(1e6), 1)  # warm-up: kernels from the cache, or compiled
    print(json.dumps(run_size(resolution_m, runs)), flush=True)


def floor_problem(g: OccupancyGrid, kind: str) -> PlanningProblem:
    """The floor's contact problem (three hidden rooms), or its straight-tether one (a goal
    the reel sees)."""
    inflated = uav_space(g, RADIUS_M)
    start = _free_near(inflated, START_M)
    goals = (tuple(_free_near(inflated, q) for q in GOALS_M) if kind == "contact"
             else (_free_near(inflated, RAYCAST_GOAL_M),))
    return PlanningProblem(
        obstacles=g, tether_origin_m=tuple(float(v) for v in BUILDING_REEL_M),  # type: ignore[arg-type]
        max_tether_length_m=TETHER_M, vehicle_radius_m=RADIUS_M, start_m=start,  # type: ignore[arg-type]
        goals_m=goals,  # type: ignore[arg-type]
        settings=PlannerSettings(kind=kind, samples=10_000, seed=0, waypoint_spacing_m=0.1),
    )


def pipeline_child(resolution_m: float, kind: str) -> None:
    """One planner end to end on the floor in a fresh process, after a warm-up on the 1 M
    floor: its wall time and its peak RSS above the RSS before the floor was built (the map's
    1 B per voxel included), ``clear_refs`` resetting the peak after the warm-up."""
    plan = plan_contact if kind == "contact" else plan_raycast
    plan(floor_problem(building(resolution_for(1e6)), kind))
    rss0 = _rss_bytes()
    g = building(resolution_m)
    problem = floor_problem(g, kind)
    _reset_peak_rss()
    t = time.perf_counter()
    result = plan(problem)
    elapsed = time.perf_counter() - t
    print(json.dumps({"kind": kind, "voxels": g.voxel_count, "s": elapsed,
                      "status": result.status.value,
                      "stages_s": {k: round(v, 3) for k, v in result.timings_s.items()},
                      "peak_above_start_b": _window_peak_rss_bytes() - rss0}), flush=True)


def _ratio(a: float, b: float) -> str:
    return f"{a / b:.1f}x" if b > 0 else "-"


def table(rows: list[dict[str, Any]]) -> None:
    base = rows[0]
    print("\n| stage | " + " | ".join(
        f"{r['voxels'] / 1e6:.0f} M ({r['resolution_m']:g} m)" for r in rows) + " |")
    print("|---|" + "---|" * len(rows))

    def line(label: str, key: str, unit: str = "ms") -> None:
        cells = []
        for r in rows:
            v = r[key]
            cell = f"{1000 * v:.1f}" if unit == "ms" else f"{v:.2f}"
            if r is not base:
                cell += f" ({_ratio(v, base[key])})"
            cells.append(cell)
        print(f"| {label} | " + " | ".join(cells) + " |")

    line("build the floor (rasterise boxes) ms", "build_s")
    line("**reference** `np.count_nonzero(occupied)` ms", "ref_count_nonzero_s")
    line("uav_space (inflate + edges) ms", "inflate_s")
    line("exact straight reachability ms", "reach_s")
    line("PRM clearance setup ms", "prm_setup_s")
    for n in PRM_SIZES:
        line(f"PRM build n = {n} ms", f"prm_build_{n}_s")
        line(f"PRM query n = {n} ms", f"prm_query_{n}_s")
    line("contact plan end to end (n = 10 000) ms", "contact_s")
    print("| ratio to the reference: reach / contact plan | " + " | ".join(
        f"{r['reach_s'] / r['ref_count_nonzero_s']:.0f} / "
        f"{r['contact_s'] / r['ref_count_nonzero_s']:.0f}" for r in rows) + " |")
    print("| contact plan status, waypoints | " + " | ".join(
        f"{r['contact_status']} {r.get('contact_waypoints', '')}" for r in rows) + " |")
    print("| PRM query found a path (1k / 10k / 100k) | " + " | ".join(
        "/".join("y" if r[f"prm_query_{n}_found"] else "n" for n in PRM_SIZES)
        for r in rows) + " |")
    for label, key in (("numpy peak, uav_space", "inflate_peak_b"),
                       ("numpy peak, reachability", "reach_peak_b"),
                       ("numpy peak, PRM setup", "prm_setup_peak_b"),
                       ("numpy peak, PRM build n = 10 000", "prm_build_10000_peak_b"),
                       ("numpy peak, contact plan", "contact_peak_b"),
                       ("process peak RSS above start", "peak_rss_above_start_b")):
        print(f"| {label} B/voxel | " + " | ".join(
            f"{r[key] / r['voxels']:.2f}" for r in rows) + " |")
    for kind in ("contact", "raycast"):
        print(f"| {kind} plan alone, fresh process: s / status / peak RSS above start B/voxel"
              " (the map's 1 B included) | " + " | ".join(
                  "-" if r.get(f"{kind}_pipeline") is None else
                  f"{r[f'{kind}_pipeline']['s']:.2f} / {r[f'{kind}_pipeline']['status']} / "
                  f"{r[f'{kind}_pipeline']['peak_above_start_b'] / r['voxels']:.2f}"
                  for r in rows) + " |")
    print("| C-space held, B/voxel | " + " | ".join(
        f"{r['cspace_bytes'] / r['voxels']:.3f}" for r in rows) + " |")
    print("| occupied / UAV-free / reachable | " + " | ".join(
        f"{r['occupied']:.1%} / {r['uav_free']:.1%} / {r['reachable']:.1%}" for r in rows)
        + " |")
    for r in rows:
        print(f"  {r['voxels'] / 1e6:.0f} M contact stages: {r['contact_stages_s']} "
              f"{r['contact_detail']}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", default="1e6,16e6,60e6,480e6",
                    help="approximate voxel counts, comma-separated")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--child", type=float, help=argparse.SUPPRESS)
    ap.add_argument("--pipeline", choices=("contact", "raycast"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child is not None and args.pipeline:
        pipeline_child(args.child, args.pipeline)
        return 0
    if args.child is not None:
        child(args.child, args.runs)
        return 0
    print(f"load average {os.getloadavg()[0]:.2f}, {os.cpu_count()} cores")
    rows = []
    for size in (float(s) for s in args.sizes.split(",")):
        res = 0.05 if abs(size - 60e6) < 1 else 0.025 if abs(size - 480e6) < 1 else (
            resolution_for(size))
        print(f"  {voxel_count(res) / 1e6:.1f} M voxels at {res} m ...", flush=True)
        runs = args.runs if size < 1e8 else 1  # one timed run of each stage at 480 M
        proc = subprocess.run([sys.executable, __file__, "--child", str(res), "--runs",
                               str(runs)], capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            print(f"  failed ({proc.returncode}): {proc.stderr.strip()[-800:]}")
            continue
        rows.append(json.loads(proc.stdout.strip().splitlines()[-1]))
        for kind in ("contact", "raycast"):
            proc = subprocess.run([sys.executable, __file__, "--child", str(res), "--pipeline",
                                   kind], capture_output=True, text=True, check=False)
            if proc.returncode != 0:
                print(f"  {kind} failed ({proc.returncode}): {proc.stderr.strip()[-800:]}")
                rows[-1][f"{kind}_pipeline"] = None
                continue
            rows[-1][f"{kind}_pipeline"] = json.loads(proc.stdout.strip().splitlines()[-1])
        print(f"    {json.dumps(rows[-1])}", flush=True)
    if rows:
        table(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
