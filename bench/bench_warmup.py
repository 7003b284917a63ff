"""Kernel warm-up benchmark: the control loop while a fresh install compiles its kernels.

Run from the project root: ``.venv/bin/python bench/bench_warmup.py [--ref TREE]``.

Starts the real daemon (``missiond run``, the simulated vehicle on the ground, no mission
flown) with an empty ``NUMBA_CACHE_DIR`` and follows telemetry's ``kernels`` until ``ready``;
the loop's jitter (the daemon's own measurement, ``status`` with ``loop_since_tick``) over
the warm-up is printed against the same figure over the 10 s after it, measured in the same
run. ``--ref TREE`` runs another checkout's daemon the same way beside it (the warm-up in the
daemon's planner thread before it moved to a child process).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
VID = "bench"


def free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def run_tree(tree: Path, timeout_s: float) -> dict[str, Any]:
    """One cold start of ``tree``'s daemon: loop figures over its warm-up and after it."""
    from missiond.wire.client import Client

    work = Path(tempfile.mkdtemp(prefix="bench-warmup-"))
    endpoint = free_endpoint()
    env = dict(os.environ, NUMBA_CACHE_DIR=str(work / "kernels"), PYTHONPATH=str(tree))
    log = (work / "daemon.log").open("wb")
    proc = subprocess.Popen(
        [sys.executable, "-m", "missiond.cli", "run", "--id", VID, "--listen", endpoint,
         "--state-dir", str(work / "state"), "--config",
         str(tree / "configs" / "missiond.yaml")],
        cwd=tree, env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        with Client(VID, connect=[endpoint], retry_connect=True) as c:
            if not c.wait_for_daemon(60.0):
                raise SystemExit(f"{tree}: the daemon did not answer within 60 s")
            tick0 = int(c.cmd("status")["loop"]["ticks"])
            t0 = time.monotonic()
            states: list[str] = []
            while time.monotonic() - t0 < timeout_s:
                k = c.cmd("status")["kernels"]
                if not states or states[-1] != k["state"]:
                    states.append(str(k["state"]))
                if k["state"] in ("ready", "failed"):
                    break
                time.sleep(0.2)
            warm_s = time.monotonic() - t0
            tick1 = int(c.cmd("status")["loop"]["ticks"])
            during = c.cmd("status", {"loop_since_tick": tick0})["loop"]
            time.sleep(10.0)
            after = c.cmd("status", {"loop_since_tick": tick1})["loop"]
    finally:
        proc.terminate()
        proc.wait(30)
        log.close()
        shutil.rmtree(work, ignore_errors=True)
    return {"tree": str(tree), "states": states, "warm_up_s": round(warm_s, 1),
            "during": {k: during.get(k) for k in ("samples", "jitter_ms_p50", "jitter_ms_p99",
                                                  "jitter_ms_max", "tick_ms_p99")},
            "after": {k: after.get(k) for k in ("samples", "jitter_ms_p50", "jitter_ms_p99",
                                                "jitter_ms_max", "tick_ms_p99")}}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ref", type=Path, help="another checkout to run the same way")
    ap.add_argument("--timeout", type=float, default=300.0, help="warm-up limit, s")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    trees = [ROOT] + ([args.ref.resolve()] if args.ref else [])
    out = [run_tree(t, args.timeout) for t in trees]
    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    for r in out:
        d, a = r["during"], r["after"]
        print(f"{r['tree']}: warm-up {r['warm_up_s']} s ({' -> '.join(r['states'])})")
        print(f"  loop during it: jitter p50 {d['jitter_ms_p50']} ms, p99 {d['jitter_ms_p99']} ms,"
              f" max {d['jitter_ms_max']} ms ({d['samples']} ticks)")
        print(f"  loop after it:  jitter p50 {a['jitter_ms_p50']} ms, p99 {a['jitter_ms_p99']} ms,"
              f" max {a['jitter_ms_max']} ms ({a['samples']} ticks)")
        if a["jitter_ms_p99"]:
            print(f"  p99 during / after: {d['jitter_ms_p99'] / a['jitter_ms_p99']:.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
