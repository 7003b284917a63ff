"""Daemon benchmark: control-loop jitter while the planner works on a large roadmap.

A goto mid-flight replans in the daemon's planning thread while the 20 Hz loop keeps
flying; a planner stage that holds the GIL or takes every core stalls the loop. This starts
the real ``missiond run`` process (simulated vehicle, free loopback port, temporary state and
missions directories), loads a contact mission on a generated 30 x 30 x 6 m hall at 0.1 m
(5.4 M voxels, 120 seeded boxes) with 200 000 PRM samples, plans once to warm up, then plans
``--plans`` more times and reads the loop's own jitter (``status`` with ``loop_since_tick``)
over exactly each planning window.

    .venv/bin/python bench/bench_daemon_planning.py [--plans 3] [--samples 200000] [--json]

Target (issue 5's loop figure, now while planning): loop jitter p99 < 5 ms at 20 Hz.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from bench.bench_daemon import daemon_process, wait_ready  # noqa: E402
from missiond.wire.client import Client  # noqa: E402


def hall_map_yaml(seed: int = 3) -> str:
    """The 30 x 30 x 6 m hall: 120 seeded boxes, the two corners the mission uses kept free."""
    rng = np.random.default_rng(seed)
    lines = ["resolution: 0.1", "bounds: {min: [0, 0, 0], max: [30, 30, 6]}", "obstacles:"]
    for _ in range(120):
        x, y = rng.uniform(1, 28, 2)
        w, d = rng.uniform(0.5, 2.5, 2)
        h = rng.uniform(0.5, 5)
        if (abs(x - 1) < 3 and abs(y - 1) < 3) or (abs(x - 28) < 3 and abs(y - 28) < 3):
            continue
        lines.append(f"  - box: {{min: [{x:.2f}, {y:.2f}, 0.0], "
                     f"max: [{x + w:.2f}, {y + d:.2f}, {h:.2f}]}}")
    return "\n".join(lines) + "\n"


def mission_yaml(samples: int) -> str:
    return f"""name: hall
map: hall-map.yaml
tether: {{origin: [0.5, 0.5, 0.05], max_length: 60.0}}
vehicle: {{radius: 0.2}}
start: [1.0, 1.0, 1.0]
goals: [[28.5, 28.5, 1.0]]
acceptance_radius: 0.3
planner: {{kind: contact, samples: {samples}, seed: 0}}
"""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--plans", type=int, default=3, help="measured plans after the warm-up")
    ap.add_argument("--samples", type=int, default=200_000, help="PRM samples (<= 200000)")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = ap.parse_args()

    with tempfile.TemporaryDirectory(prefix="bench-planning-") as tmp_name:
        tmp = Path(tmp_name)
        (tmp / "hall-map.yaml").write_text(hall_map_yaml())
        (tmp / "hall.yaml").write_text(mission_yaml(args.samples))
        (tmp / "missiond.yaml").write_text(f"missions_dir: {tmp}\n")
        with daemon_process(tmp, "--config", str(tmp / "missiond.yaml")) as endpoint:
            return run(args, endpoint)


def run(args: argparse.Namespace, endpoint: str) -> int:
    rows = []
    with Client("bench", connect=[endpoint]) as c:
        wait_ready(c)
        r = c.cmd("load", {"path": "hall.yaml"}, timeout_s=120)
        if not r.get("ok"):
            raise SystemExit(f"load refused: {r}")
        for i in range(args.plans + 1):
            time.sleep(3.0)  # past the plan verb's rate limit
            tick0 = int(c.cmd("status")["loop"]["ticks"])
            t = time.perf_counter()
            r = c.cmd("plan", {"wait_s": 60}, timeout_s=120)
            wall_s = time.perf_counter() - t
            if not (r.get("ok") and r.get("state") == "planned"):
                raise SystemExit(f"plan failed: {r}")
            loop = c.cmd("status", {"loop_since_tick": tick0})["loop"]
            if i == 0:
                continue  # the warm-up (first-use caches, a cold compile)
            rows.append({"plan_s": round(wall_s, 3), "ticks": loop["samples"],
                         "jitter_ms_p50": loop.get("jitter_ms_p50"),
                         "jitter_ms_p99": loop.get("jitter_ms_p99"),
                         "jitter_ms_max": loop.get("jitter_ms_max")})
    worst = max(float(row["jitter_ms_max"] or 0.0) for row in rows)
    worst_p99 = max(float(row["jitter_ms_p99"] or 0.0) for row in rows)
    if args.json:
        print(json.dumps({"plans": rows, "jitter_ms_p99_worst_plan": worst_p99,
                          "jitter_ms_max": worst}, indent=2))
        return 0
    print(f"missiond planning-jitter bench ({args.samples} samples, 5.4 M-voxel hall, "
          f"{len(rows)} plans)")
    for row in rows:
        print(f"  plan {row['plan_s']:.2f} s, {row['ticks']} ticks: jitter p50 "
              f"{row['jitter_ms_p50']} ms   p99 {row['jitter_ms_p99']} ms   max "
              f"{row['jitter_ms_max']} ms")
    print(f"  worst plan's p99 {worst_p99:.2f} ms (target < 5 ms: "
          f"{'met' if worst_p99 < 5.0 else 'MISSED'}); worst tick {worst:.2f} ms late")
    return 0


if __name__ == "__main__":
    sys.exit(main())
