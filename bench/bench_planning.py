"""Planning-core benchmark: reachability, PRM vs OMPL, segment checks, `missiond plan` wall.

Run from the project root: ``.venv/bin/python bench/bench_planning.py`` (``--quick`` for a
smaller run, ``--skip-cli`` / ``--skip-ompl`` / ``--skip-octomap`` to leave parts out).
Prints a table; figures are medians of several runs after a warm-up, ours and the
comparison interleaved so that machine noise hits both. Needs ``ompl`` and ``pyoctomap``
(the ``bench`` extra) for the comparison columns.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.scenes import (  # noqa: E402
    ROOT,
    STUDIO_MISSION,
    WAREHOUSE_REEL_M,
    studio,
    studio_fine,
    warehouse,
)
from planners.collision import segments_hit_voxels  # noqa: E402
from planners.grid import OccupancyGrid  # noqa: E402
from planners.inflation import inflate  # noqa: E402
from planners.kinematics import polyline_length_m  # noqa: E402
from planners.prm import build_roadmap, query_path  # noqa: E402
from planners.raycast import straight_reachable, straight_reachable_walk  # noqa: E402
from planners.validity import GridMotionValidator  # noqa: E402

ROWS: list[tuple[str, str, str, str]] = []


def row(work: str, scene: str, value: str, note: str = "") -> None:
    ROWS.append((work, scene, value, note))
    print(f"  {work:<44} {scene:<12} {value:>16}  {note}", flush=True)


def timed(fn: Callable[[], Any], runs: int) -> tuple[float, Any]:
    """Median wall time of ``runs`` calls after one warm-up call; returns (s, last result)."""
    out = fn()
    ts = []
    for _ in range(runs):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts), out


def ms(s: float) -> str:
    return f"{s * 1e3:.2f} ms"


# ---------------------------------------------------------------- scenes


class Scene:
    def __init__(
        self, name: str, grid: OccupancyGrid, reel: np.ndarray, radius_m: float,
        start: tuple[float, float, float], goal: tuple[float, float, float],
    ) -> None:
        self.name = name
        self.grid = grid
        self.reel = np.asarray(reel, dtype=np.float64)
        self.radius_m = radius_m
        self.cspace = inflate(grid, radius_m)
        self.uav_free = ~self.cspace.occupied
        self.start = np.asarray(start, dtype=np.float64)
        self.goal = np.asarray(goal, dtype=np.float64)
        # long enough to reach every voxel: the tether length is not what is measured
        self.tether_m = float(np.linalg.norm(grid.max_m - grid.origin_m)) + 1.0


def scenes(quick: bool) -> list[Scene]:
    out = [
        Scene("studio", studio(), np.array([0.05, 0.05, 0.05]), 0.2,
              (0.5, 1.5, 1.0), (2.8, 1.5, 1.0)),
        Scene("studio-fine", studio_fine(), np.array([0.1, 1.65, 0.05]), 0.1,
              (0.5, 1.65, 1.0), (2.8, 1.65, 1.0)),
    ]
    if not quick:
        g = warehouse()
        # start and goal in free space on opposite sides of the hall, moved off obstacles
        inflated = inflate(g, 0.2)
        start = _free_near(inflated, (2.0, 2.0, 1.0))
        goal = _free_near(inflated, (38.0, 38.0, 1.0))
        out.append(Scene("warehouse", g, WAREHOUSE_REEL_M, 0.2, start, goal))
    return out


def _free_near(g: OccupancyGrid, p: tuple[float, float, float]) -> tuple[float, float, float]:
    free = np.argwhere(~g.occupied)
    centres = g.voxel_centre(free)
    best = centres[np.argmin(np.linalg.norm(centres - np.asarray(p), axis=1))]
    return (float(best[0]), float(best[1]), float(best[2]))


# ---------------------------------------------------------------- reachability


def bench_reach(sc: Scene, runs: int, octomap: bool, octomap_subset: int) -> None:
    g = sc.grid
    t_ours, reach = timed(
        lambda: straight_reachable(g, sc.uav_free, sc.reel, sc.tether_m), runs
    )
    n_vox = g.occupied.size
    row("reachability, ours (exact box sweep)", sc.name, ms(t_ours),
        f"{n_vox / t_ours / 1e6:.1f} M voxels/s, {int(reach.sum())} reachable of "
        f"{int(sc.uav_free.sum())} UAV-free")
    t = time.perf_counter()
    ref = straight_reachable_walk(g, sc.uav_free, sc.reel, sc.tether_m)
    t_walk = time.perf_counter() - t
    bad = int(np.count_nonzero(ref != reach))
    row("reachability, brute-force exact walk", sc.name, ms(t_walk),
        f"disagreement {bad} voxels; sweep {t_walk / t_ours:.0f}x faster")
    if not octomap:
        return
    if not np.allclose(g.resolution_m, g.resolution_m[0]):
        row("reachability, OctoMap castRay per voxel", sc.name, "n/a",
            "OctoMap voxels are cubes; this map's are not")
        return
    t_oct, n_cast, t_build = _octomap_cast(sc, reach, octomap_subset)
    row("reachability, OctoMap castRay per voxel", sc.name, f"{t_oct:.2f} s",
        f"extrapolated from {n_cast} rays (+{t_build:.2f} s tree build); "
        f"ours {t_oct / t_ours:.0f}x faster")


def _octomap_cast(sc: Scene, reach: np.ndarray, subset: int) -> tuple[float, int, float]:
    import pyoctomap

    g = sc.grid
    res = float(g.resolution_m[0])
    t = time.perf_counter()
    tree = pyoctomap.OcTree(res)
    occ_centres = g.voxel_centre(np.argwhere(g.occupied))
    # a hair off the centre so that float round-off cannot put a point in a neighbour's key
    tree.updateNodes(np.ascontiguousarray(occ_centres + 1e-6 * res), True)
    tree.updateInnerOccupancy()
    t_build = time.perf_counter() - t
    # the same work as ours: every UAV-free voxel within the tether length
    dist = np.linalg.norm(g.voxel_centre(np.argwhere(sc.uav_free)) - sc.reel, axis=1)
    candidates = np.argwhere(sc.uav_free)[dist <= sc.tether_m]
    rng = np.random.default_rng(0)
    pick = candidates[rng.choice(len(candidates), size=min(subset, len(candidates)),
                                 replace=False)]
    targets = g.voxel_centre(pick)
    end = np.zeros(3)
    origin = sc.reel.copy()
    hits = 0
    t = time.perf_counter()
    for p in targets:
        d = p - origin
        r = float(np.sqrt(d @ d))
        if tree.castRay(origin, d, end, True, r):
            hits += 1
    per_ray = (time.perf_counter() - t) / len(targets)
    return per_ray * len(candidates), len(targets), t_build


# ---------------------------------------------------------------- PRM vs OMPL


def bench_prm(sc: Scene, sizes: list[int], runs: int, ompl_runs: int, use_ompl: bool) -> None:
    g = sc.cspace
    v = GridMotionValidator(g)
    t = time.perf_counter()
    v.clearance()
    row("PRM validator setup (clearance map)", sc.name, ms(time.perf_counter() - t),
        "once per map, like OMPL's setup(); not in the build times")
    for n in sizes:
        builds: list[float] = []
        queries: list[float] = []
        lengths: list[float] = []
        solved = 0
        rm = build_roadmap(v, g.origin_m, g.max_m, n, np.random.default_rng(99))
        for seed in range(runs):
            t = time.perf_counter()
            rm = build_roadmap(v, g.origin_m, g.max_m, n, np.random.default_rng(seed))
            builds.append(time.perf_counter() - t)
            t = time.perf_counter()
            # start and goal join like OMPL's milestones (its k = 10 nearest), so the
            # path lengths compare the roadmaps
            path = query_path(rm, v, sc.start, sc.goal, connect_tries=10)
            queries.append(time.perf_counter() - t)
            if path is not None:
                solved += 1
                lengths.append(polyline_length_m(path))
        b_ours = statistics.median(builds)
        q_ours = statistics.median(queries)
        len_ours = statistics.median(lengths) if lengths else float("nan")
        row(f"PRM n={n}: build, ours", sc.name, ms(b_ours),
            f"{len(rm.edges)} edges; query {ms(q_ours)}; path {len_ours:.3f} m "
            f"({solved}/{runs} solved)")
        if not use_ompl:
            continue
        py = _ompl_prm(sc, n, ompl_runs, python_checker=True)
        floor = _ompl_prm(sc, n, ompl_runs, python_checker=False)
        row(f"PRM n={n}: build, OMPL + Python checker", sc.name, ms(py["build"]),
            f"query {ms(py['query'])}; path {py['length']:.3f} m; "
            f"ours {py['build'] / b_ours:.1f}x faster")
        row(f"PRM n={n}: build, OMPL all-valid (C++ floor)", sc.name, ms(floor["build"]),
            f"ours {floor['build'] / b_ours:.1f}x faster")
        row(f"PRM n={n}: path length ours / OMPL", sc.name,
            f"{len_ours / py['length']:.3f}",
            f"raw roadmap paths, medians over seeds; {py['clipping']} of {py['solved']} "
            "OMPL paths cross an occupied voxel by the exact walk")


def _ompl_prm(sc: Scene, n: int, runs: int, *, python_checker: bool) -> dict[str, float]:
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_NONE)
    g = sc.cspace
    space = ob.RealVectorStateSpace(3)
    bounds = ob.RealVectorBounds(3)
    for ax in range(3):
        bounds.setLow(ax, float(g.origin_m[ax]))
        bounds.setHigh(ax, float(g.max_m[ax]))
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    occ = g.occupied
    ox, oy, oz = (float(c) for c in g.origin_m)
    rx, ry, rz = (float(c) for c in g.resolution_m)
    n0, n1, n2 = occ.shape

    def valid(s: Any) -> bool:  # the obvious Python checker: one voxel lookup
        i = int((s[0] - ox) / rx)
        j = int((s[1] - oy) / ry)
        k = int((s[2] - oz) / rz)
        return 0 <= i < n0 and 0 <= j < n1 and 0 <= k < n2 and not occ[i, j, k]

    if python_checker:
        si.setStateValidityChecker(valid)
    else:
        si.setStateValidityChecker(ob.AllValidStateValidityChecker(si))
    # motion resolution: one voxel (a fraction of the space's maximum extent)
    si.setStateValidityCheckingResolution(float(np.min(g.resolution_m)) / si.getMaximumExtent())
    si.setup()
    builds: list[float] = []
    queries: list[float] = []
    lengths: list[float] = []
    clipping_paths = 0
    for _ in range(runs + 1):
        prm = og.PRM(si)
        pdef = ob.ProblemDefinition(si)
        start = space.allocState()
        goal = space.allocState()
        for ax in range(3):
            start[ax] = float(sc.start[ax])
            goal[ax] = float(sc.goal[ax])
        pdef.setStartAndGoalStates(start, goal)
        prm.setProblemDefinition(pdef)
        prm.setup()
        t = time.perf_counter()
        prm.growRoadmapPtc(ob.PlannerTerminationCondition(lambda p=prm: p.milestoneCount() >= n))
        builds.append(time.perf_counter() - t)
        if python_checker:
            t = time.perf_counter()
            status = prm.solve(ob.timedPlannerTerminationCondition(2.0))
            queries.append(time.perf_counter() - t)
            if "Exact" in str(status):
                sol = pdef.getSolutionPath()
                lengths.append(sol.length())
                # OMPL checks a motion at one-voxel steps; the exact walk re-checks it
                pts = np.array([[sol.getState(i)[ax] for ax in range(3)]
                                for i in range(sol.getStateCount())])
                clipped = segments_hit_voxels(occ, g.origin_m, g.resolution_m,
                                              np.ascontiguousarray(pts[:-1]),
                                              np.ascontiguousarray(pts[1:]))
                clipping_paths += int(clipped.any())
    builds = builds[1:]  # the first run is the warm-up
    return {
        "build": statistics.median(builds),
        "query": statistics.median(queries[1:]) if len(queries) > 1 else float("nan"),
        "length": statistics.median(lengths) if lengths else float("nan"),
        "solved": len(lengths),
        "clipping": clipping_paths,
    }


# ---------------------------------------------------------------- segment checks


def bench_segments(sc: Scene, count: int) -> None:
    g = sc.grid
    rng = np.random.default_rng(0)
    lo, hi = g.origin_m, g.max_m
    a = rng.uniform(lo, hi, size=(count, 3))
    direction = rng.normal(size=(count, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    length = rng.uniform(5, 20, size=(count, 1)) * float(np.min(g.resolution_m))
    b = np.clip(a + direction * length, lo, hi)
    reel = np.ascontiguousarray(np.broadcast_to(sc.reel, (count, 3)))
    for label, aa, bb in (("short 5-20 voxels", a, b), ("reel to random point", reel, a)):
        ca = np.ascontiguousarray(aa)
        cb = np.ascontiguousarray(bb)

        def check(ca: np.ndarray = ca, cb: np.ndarray = cb) -> Any:
            return segments_hit_voxels(g.occupied, g.origin_m, g.resolution_m, ca, cb)

        t, _ = timed(check, 3)
        row(f"segment checks, {label}", sc.name, f"{count / t / 1e6:.2f} M/s",
            "exact walk, batch, 2 threads")


# ---------------------------------------------------------------- CLI wall time


def bench_cli(runs: int) -> None:
    exe = ROOT / ".venv" / "bin" / "missiond"
    cmd = [str(exe) if exe.exists() else "missiond", "plan", str(STUDIO_MISSION)]
    tmp = tempfile.mkdtemp(prefix="missiond-bench-")
    try:
        env = dict(os.environ, NUMBA_CACHE_DIR=os.path.join(tmp, "numba"))
        out = os.path.join(tmp, "plan.csv")
        walls = []
        for i in range(runs + 1):
            t = time.perf_counter()
            proc = subprocess.run([*cmd, "-o", out], env=env, capture_output=True, text=True)
            walls.append(time.perf_counter() - t)
            if proc.returncode != 0:
                row("missiond plan studio-raycast", "studio", "FAILED", proc.stderr.strip())
                return
            if i == 0:
                row("missiond plan, cold (empty numba cache)", "studio", f"{walls[0]:.2f} s",
                    "fresh process, compiles and caches every kernel")
        warm = statistics.median(walls[1:])
        row("missiond plan, warm (cached kernels)", "studio", f"{warm:.2f} s",
            f"fresh process each, median of {runs}; target < 2 s")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="studio scenes only, fewer runs")
    ap.add_argument("--skip-ompl", action="store_true")
    ap.add_argument("--skip-octomap", action="store_true")
    ap.add_argument("--skip-cli", action="store_true")
    ap.add_argument("--octomap-subset", type=int, default=20000)
    args = ap.parse_args()
    import numba

    runs = 3 if args.quick else 5
    print(f"missiond planning bench: numba {numba.__version__}, {numba.get_num_threads()} "
          f"threads, numpy {np.__version__}, {os.cpu_count()} CPUs, load average "
          f"{os.getloadavg()[0]:.1f} (other processes share the cores: compare ratios)")
    for sc in scenes(args.quick):
        print(f"\n[{sc.name}] {sc.grid.shape} voxels at {sc.grid.resolution_m.tolist()} m, "
              f"{sc.grid.occupied.mean():.1%} occupied, reel {sc.reel.tolist()}")
        bench_reach(sc, runs, not args.skip_octomap, args.octomap_subset)
        # PRM: 11 seeds of ours (path-length medians settle), 5 of OMPL's (3 with --quick)
        bench_prm(sc, [500, 2000, 10000], 11, runs, not args.skip_ompl)
        bench_segments(sc, 200_000 if args.quick else 1_000_000)
    if not args.skip_cli:
        print("\n[missiond plan configs/studio-raycast.yaml]")
        bench_cli(3 if args.quick else 5)
    print(f"\nsummary (load average at the end {os.getloadavg()[0]:.1f})")
    width = max(len(r[0]) for r in ROWS)
    for work, scene, value, note in ROWS:
        print(f"| {work:<{width}} | {scene:<11} | {value:>14} | {note} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
